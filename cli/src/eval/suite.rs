//! The scenario suite (`mti eval --suite`): every motion class at every noise scale and rate,
//! each case simulated once and scored for every algorithm and the hindsight oracle.

use super::{metrics, oracle, run_filter};
use mti_driver::sim::{NoiseConfig, Profile, SimConfig, Simulator};
use mti_filter::config::FilterConfig;
use mti_schemas::flags::present;
use mti_schemas::{Algorithm, RawImuSample};
use serde::Serialize;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The suite's motion classes, in report order.
pub(crate) const CLASSES: [(&str, Profile); 7] = [
    ("rest", Profile::Static),
    ("hover", Profile::Hover),
    ("aggressive", Profile::Aggressive),
    ("gait", Profile::Gait),
    ("vehicle", Profile::Vehicle),
    ("gimbal", Profile::Gimbal),
    ("steps", Profile::Steps),
];
/// Sensor noise as multiples of the configured figures.
pub(crate) const NOISE_SCALES: [f64; 4] = [0.5, 1.0, 1.5, 2.0];
/// Stream rates, Hz.
pub(crate) const RATES_HZ: [f64; 3] = [100.0, 400.0, 1000.0];
/// First seed of the tuning set (defaults were chosen on these only).
pub(crate) const TUNING_SEED_BASE: u64 = 1_000;
/// First seed of the test set (acceptance is checked on these).
pub(crate) const TEST_SEED_BASE: u64 = 50_000;

/// Which seeds a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum SeedSet {
    /// The seeds the defaults were tuned on.
    Tuning,
    /// The seeds acceptance is checked on (never tuned on).
    Test,
}

/// One case of the suite.
#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Case {
    /// Motion class.
    pub class: &'static str,
    /// Noise scale.
    pub noise_scale: f64,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Simulator seed.
    pub seed: u64,
    /// Length, s.
    pub duration_s: f64,
    #[serde(skip)]
    profile: Profile,
}

/// RMSE per axis of one sensor pair.
#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Rmse {
    /// Gyroscope x, y, z, rad/s.
    pub gyr: [f64; 3],
    /// Accelerometer x, y, z, m/s².
    pub acc: [f64; 3],
}

impl Rmse {
    fn of(r: [f64; 6]) -> Self {
        Self {
            gyr: [r[0], r[1], r[2]],
            acc: [r[3], r[4], r[5]],
        }
    }

    /// Mean over the three axes of (gyr, acc).
    pub(crate) fn means(&self) -> [f64; 2] {
        [metrics::mean3(&self.gyr), metrics::mean3(&self.acc)]
    }
}

/// One line of `mti eval --suite --json`: one case and algorithm.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct SuiteLine {
    /// The case.
    #[serde(flatten)]
    pub case: Case,
    /// Which seed set the seed is from.
    pub seed_set: SeedSet,
    /// `raw`, an algorithm's name, or `oracle`.
    pub algorithm: String,
    /// RMSE per axis against truth.
    pub rmse: Rmse,
    /// The raw stream's RMSE on this case.
    pub raw_rmse: Rmse,
    /// The hindsight oracle's RMSE on this case.
    pub oracle_rmse: Rmse,
}

/// The cases of the suite; `duration_s` overrides every case's length (default: rest 300 s,
/// the others 120 s).
pub(crate) fn cases(set: SeedSet, duration_s: Option<f64>) -> Vec<Case> {
    let base = match set {
        SeedSet::Tuning => TUNING_SEED_BASE,
        SeedSet::Test => TEST_SEED_BASE,
    };
    let mut out = Vec::new();
    for (ci, &(class, profile)) in CLASSES.iter().enumerate() {
        for (si, &noise_scale) in NOISE_SCALES.iter().enumerate() {
            for (ri, &rate_hz) in RATES_HZ.iter().enumerate() {
                let default = if profile == Profile::Static {
                    300.0
                } else {
                    120.0
                };
                out.push(Case {
                    class,
                    noise_scale,
                    rate_hz,
                    seed: base + (ci * 100 + si * 10 + ri) as u64,
                    duration_s: duration_s.unwrap_or(default),
                    profile,
                });
            }
        }
    }
    out
}

/// The noise levels scaled by `k` (white, bias instability, rate random walk, turn-on bias).
pub(crate) fn scaled(noise: &NoiseConfig, k: f64) -> NoiseConfig {
    let mut n = *noise;
    for t in [&mut n.gyr, &mut n.acc] {
        t.noise_density *= k;
        t.bias_instability *= k;
        t.rate_random_walk *= k;
        t.turn_on_bias *= k;
    }
    n.mag_noise_density *= k;
    n
}

fn simulate(case: &Case, noise: &NoiseConfig) -> super::Recording {
    let n = (case.duration_s * case.rate_hz).round().max(2.0) as usize;
    let mut sim = Simulator::new(&SimConfig {
        rate_hz: case.rate_hz,
        seed: case.seed,
        profile: case.profile,
        noise: scaled(noise, case.noise_scale),
    });
    let mut raw = Vec::with_capacity(n);
    let mut truth = Vec::with_capacity(n);
    let mut ticks = mti_driver::source::clock::Unwrapper::<32>::default();
    for k in 0..n {
        let s = sim.next_sample();
        let (tg, ta) = s.scoring_truth();
        raw.push(RawImuSample {
            seq: k as u64,
            session: 1,
            packet_counter: k as u64,
            sample_time_fine: ticks.unwrap(u64::from(s.sample_time_fine)),
            stamp_ns: (s.t_s * 1e9) as u64,
            present: present::INERTIAL,
            status_word: s.status_word,
            acc: s.acc,
            gyr: s.gyr,
            mag: s.mag,
            temperature: s.temperature,
            ..Default::default()
        });
        truth.push([tg[0], tg[1], tg[2], ta[0], ta[1], ta[2]]);
    }
    super::Recording {
        raw,
        truth,
        rate_hz: case.rate_hz,
    }
}

/// An algorithm of the suite: a report name and its configuration.
pub(crate) type Entry = (String, FilterConfig);

/// Runs every case on `threads` threads; `tick` is called once per finished case. Lines come
/// back in case order, per case: the entries in order, then `oracle`.
pub(crate) fn run(
    cases: &[Case],
    set: SeedSet,
    noise: &NoiseConfig,
    entries: &[Entry],
    oracle_base: &FilterConfig,
    threads: usize,
    tick: impl Fn() + Sync,
) -> Vec<SuiteLine> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Vec<SuiteLine>)>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(case) = cases.get(i) else { break };
                    let lines = run_case(case, set, noise, entries, oracle_base);
                    if let Ok(mut r) = results.lock() {
                        r.push((i, lines));
                    }
                    tick();
                }
            });
        }
    });
    let mut r = results.into_inner().unwrap_or_default();
    r.sort_by_key(|(i, _)| *i);
    r.into_iter().flat_map(|(_, l)| l).collect()
}

fn run_case(
    case: &Case,
    set: SeedSet,
    noise: &NoiseConfig,
    entries: &[Entry],
    oracle_base: &FilterConfig,
) -> Vec<SuiteLine> {
    let rec = simulate(case, noise);
    let raw = Rmse::of(metrics::rmse(
        &rec.raw
            .iter()
            .map(|r| [r.gyr[0], r.gyr[1], r.gyr[2], r.acc[0], r.acc[1], r.acc[2]])
            .collect::<Vec<_>>(),
        &rec.truth,
    ));
    let o = oracle::search(&rec, oracle_base, || {});
    let oracle = Rmse::of(metrics::rmse(&o.output, &rec.truth));
    let mut lines = Vec::with_capacity(entries.len() + 1);
    let mut push = |name: &str, r: Rmse| {
        lines.push(SuiteLine {
            case: *case,
            seed_set: set,
            algorithm: name.to_owned(),
            rmse: r,
            raw_rmse: raw,
            oracle_rmse: oracle,
        })
    };
    for (name, config) in entries {
        let r = if config.algorithm == Algorithm::None {
            raw
        } else {
            Rmse::of(metrics::rmse(&run_filter(&rec, config), &rec.truth))
        };
        push(name, r);
    }
    push("oracle", oracle);
    lines
}

/// Relative slack on "≤ raw" where the oracle itself gains nothing (oracle ≥ raw/(1+slack)).
pub(crate) const RAW_SLACK: f64 = 0.02;
/// The acceptance ceiling on RMSE / oracle RMSE.
pub(crate) const ORACLE_CEILING: f64 = 1.5;

/// The bound "≤ raw" allows on a case for a sensor of raw RMSE `raw` and oracle RMSE `oracle`.
pub(crate) fn raw_bound(raw: f64, oracle: f64) -> f64 {
    if oracle * (1.0 + RAW_SLACK) >= raw {
        raw * (1.0 + RAW_SLACK)
    } else {
        raw
    }
}

/// What fails acceptance on one line (empty when it passes): per sensor, worse than raw on a
/// moving case, or beyond 1.5× the oracle.
pub(crate) fn failures(l: &SuiteLine) -> Vec<String> {
    let mut out = Vec::new();
    let m = l.rmse.means();
    let raw = l.raw_rmse.means();
    let o = l.oracle_rmse.means();
    for (k, sensor) in ["gyr", "acc"].iter().enumerate() {
        if l.case.class != "rest" && m[k] > raw_bound(raw[k], o[k]) {
            out.push(format!(
                "{sensor}: {:.4e} > raw {:.4e} ({:.3}×)",
                m[k],
                raw[k],
                m[k] / raw[k]
            ));
        }
        if m[k] > ORACLE_CEILING * o[k] {
            out.push(format!(
                "{sensor}: {:.4e} > {ORACLE_CEILING}× oracle {:.4e} ({:.3}×)",
                m[k],
                o[k],
                m[k] / o[k]
            ));
        }
    }
    out
}
