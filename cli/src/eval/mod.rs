//! `mti eval`: the filters scored against the simulator's truth, like the paper's tables.
//!
//! Each scenario is simulated once; every algorithm then runs over the same raw stream
//! through [`FilterBank`], the code path of the service. Truth for scoring is the physical
//! signal plus the constant turn-on bias (`docs/msharkf.md` §Scoring).

pub(crate) mod allan;
pub(crate) mod metrics;
pub(crate) mod oracle;
pub(crate) mod suite;

use mti_driver::sim::{NoiseConfig, Profile, SimConfig, Simulator};
use mti_filter::bank::FilterBank;
use mti_filter::config::FilterConfig;
use mti_schemas::flags::present;
use mti_schemas::{Algorithm, RawImuSample};
use serde::Serialize;

/// A scored scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Scenario {
    /// 1 h at rest (gravity on z).
    Static,
    /// 10 min UAV-like flight.
    Dynamic,
    /// 10 min: rest, manoeuvres, rest, slow cruise.
    Mixed,
}

impl Scenario {
    /// The three scenarios, in report order.
    pub(crate) const ALL: [Scenario; 3] = [Scenario::Static, Scenario::Dynamic, Scenario::Mixed];

    /// The motion profile.
    pub(crate) fn profile(self) -> Profile {
        match self {
            Scenario::Static => Profile::Static,
            Scenario::Dynamic => Profile::Drone,
            Scenario::Mixed => Profile::Mixed,
        }
    }

    /// The default length, s.
    pub(crate) fn default_duration_s(self) -> f64 {
        match self {
            Scenario::Static => 3600.0,
            Scenario::Dynamic | Scenario::Mixed => 600.0,
        }
    }

    /// The lower-case name.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Scenario::Static => "static",
            Scenario::Dynamic => "dynamic",
            Scenario::Mixed => "mixed",
        }
    }
}

/// One simulated run: the raw stream and the scoring truth per sample (gyr x, y, z, acc x,
/// y, z).
pub(crate) struct Recording {
    /// Raw samples as the driver would publish them.
    pub raw: Vec<RawImuSample>,
    /// Scoring truth per sample.
    pub truth: Vec<[f64; 6]>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
}

/// Simulates a scenario; `progress` is called with the fraction done.
pub(crate) fn simulate(
    scenario: Scenario,
    rate_hz: f64,
    duration_s: f64,
    seed: u64,
    noise: NoiseConfig,
    mut progress: impl FnMut(f64),
) -> Recording {
    let n = (duration_s * rate_hz).round().max(2.0) as usize;
    let mut sim = Simulator::new(&SimConfig {
        rate_hz,
        seed,
        profile: scenario.profile(),
        noise,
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
        if k % 16384 == 0 {
            progress(k as f64 / n as f64);
        }
    }
    Recording {
        raw,
        truth,
        rate_hz,
    }
}

/// Filters a recording with `config`; returns the output per sample (gyr x, y, z, acc x,
/// y, z). `Algorithm::None` gives the raw values.
pub(crate) fn run_filter(rec: &Recording, config: &FilterConfig) -> Vec<[f64; 6]> {
    let mut bank = FilterBank::new(config.clone());
    rec.raw
        .iter()
        .map(|r| {
            let f = bank.process(r);
            [f.gyr[0], f.gyr[1], f.gyr[2], f.acc[0], f.acc[1], f.acc[2]]
        })
        .collect()
}

/// The name under which an algorithm is reported (`raw` for `none`).
pub(crate) fn report_name(a: Algorithm) -> &'static str {
    match a {
        Algorithm::None => "raw",
        other => other.name(),
    }
}
