//! `mti eval [--scenario static|dynamic|mixed|all] [--json]`: every algorithm scored against
//! the simulator's truth.

use crate::common::Common;
use crate::eval::{self, Scenario, allan, metrics, oracle, suite};
use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mti_driver::config::DriverConfig;
use mti_filter::config::{FilterConfig, NoiseEstimator, QEstimator};
use mti_schemas::Algorithm;
use serde::Serialize;

/// Arguments of `mti eval`.
#[derive(Debug, Args)]
pub(crate) struct EvalArgs {
    /// Which scenario: static (1 h), dynamic (10 min), mixed (10 min) or all.
    #[arg(long, default_value = "all")]
    scenario: ScenarioArg,
    /// One JSON object per scenario and algorithm.
    #[arg(long)]
    json: bool,
    /// Simulator seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Length of every scenario, s (default: static 3600, the others 600).
    #[arg(long)]
    duration: Option<f64>,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Multiplies every noise level of `[driver.noise]` (white, bias instability, rate random
    /// walk, turn-on bias) by this factor.
    #[arg(long, default_value_t = 1.0)]
    noise_scale: f64,
    /// Run the scenario suite instead (every motion class × noise scale 0.5, 1, 1.5, 2 ×
    /// rate 100, 400, 1000 Hz); `--duration` sets every case's length (default rest 300 s,
    /// the others 120 s); `--scenario`, `--seed`, `--rate` and `--noise-scale` do not apply.
    #[arg(long)]
    suite: bool,
    /// The suite's seed set: `test` (acceptance) or `tuning` (what the defaults were tuned on).
    #[arg(long, default_value = "test")]
    seeds: suite::SeedSet,
    /// Worker threads of the suite.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ScenarioArg {
    Static,
    Dynamic,
    Mixed,
    All,
}

/// Lag figures of one result.
#[derive(Debug, Serialize)]
struct RmsePair {
    gyr: [f64; 3],
    acc: [f64; 3],
}

/// One line of `--json`.
#[derive(Debug, Serialize)]
struct EvalLine {
    scenario: &'static str,
    algorithm: &'static str,
    /// Per axis: gyr in rad/s, acc in m/s².
    rmse: RmsePair,
    lag_ms: metrics::Lag,
    /// The oracle's hindsight q_a per sensor (oracle only).
    #[serde(skip_serializing_if = "Option::is_none")]
    oracle_q: Option<[f64; 2]>,
    /// Static scenario only: the Allan terms of the output per axis (N, B, B_tau_s, K,
    /// adev_1s; SI units).
    #[serde(skip_serializing_if = "Option::is_none")]
    allan: Option<Vec<allan::AxisTerms>>,
}

fn scaled(noise: &mti_driver::sim::NoiseConfig, k: f64) -> mti_driver::sim::NoiseConfig {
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

/// Runs `mti eval`.
pub(crate) fn run(common: &Common, args: EvalArgs) -> Result<()> {
    let file = common.file()?;
    let driver: DriverConfig = file.section("driver")?;
    let filter: FilterConfig = file.section("filter")?;
    driver.validate(&file.origin())?;
    filter.validate(&file.origin())?;
    mti_schemas::config::check_range("command line", "--rate", args.rate, 1.0, 2000.0)?;
    mti_schemas::config::check_range("command line", "--noise-scale", args.noise_scale, 0.0, 1e3)?;
    if let Some(s) = args.duration {
        mti_schemas::config::check_range("command line", "--duration", s, 1.0, 1e7)?;
    }
    if args.suite {
        return run_suite(&args, &driver, &filter);
    }
    let noise = scaled(&driver.noise, args.noise_scale);
    let scenarios: Vec<Scenario> = match args.scenario {
        ScenarioArg::Static => vec![Scenario::Static],
        ScenarioArg::Dynamic => vec![Scenario::Dynamic],
        ScenarioArg::Mixed => vec![Scenario::Mixed],
        ScenarioArg::All => Scenario::ALL.to_vec(),
    };
    let algorithms = [
        Algorithm::None,
        Algorithm::Kf,
        Algorithm::Shakf,
        Algorithm::Arkf,
        Algorithm::Msharkf,
    ];
    // steps: simulate (20) + 5 algorithms (5 each) + oracle (34 passes) per scenario
    let per = 20 + 5 * algorithms.len() as u64 + 34;
    let bar = ProgressBar::with_draw_target(
        Some(per * scenarios.len() as u64),
        ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:>10} [{bar:30}] {percent:>3}% {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut lines = Vec::new();
    for sc in scenarios {
        bar.set_message(sc.name());
        let duration = args.duration.unwrap_or(sc.default_duration_s());
        let start = bar.position();
        let rec = eval::simulate(sc, args.rate, duration, args.seed, noise, |f| {
            bar.set_position(start + (f * 20.0) as u64)
        });
        bar.set_position(start + 20);
        let mut push = |name: &'static str, out: &[[f64; 6]], q: Option<[f64; 2]>| {
            let r = metrics::rmse(out, &rec.truth);
            let terms = (sc == Scenario::Static).then(|| allan::terms(out, rec.rate_hz));
            lines.push(EvalLine {
                scenario: sc.name(),
                algorithm: name,
                rmse: RmsePair {
                    gyr: [r[0], r[1], r[2]],
                    acc: [r[3], r[4], r[5]],
                },
                lag_ms: metrics::lag(out, &rec.truth, rec.rate_hz),
                oracle_q: q,
                allan: terms,
            });
        };
        for a in algorithms {
            let mut c = filter.clone();
            c.algorithm = a;
            let out = eval::run_filter(&rec, &c);
            push(eval::report_name(a), &out, None);
            bar.inc(5);
        }
        let o = oracle::search(&rec, &filter, || bar.inc(1));
        push("oracle", &o.output, Some([o.q_gyr, o.q_acc]));
    }
    bar.finish_and_clear();
    if args.json {
        for l in &lines {
            println!("{}", serde_json::to_string(l)?);
        }
    } else {
        print_tables(&lines);
        print_allan_table(&lines);
    }
    Ok(())
}

/// The static scenario's Allan table (the paper's Table 1): per axis the Allan deviation at
/// τ = 1 s (for the raw stream's white noise it is N; a filtered stream has no slope −½
/// region to read N from, `--json` still gives the analysis' N) and B.
fn print_allan_table(lines: &[EvalLine]) {
    use mti_filter::allan::units;
    let rows: Vec<(&str, &Vec<allan::AxisTerms>)> = lines
        .iter()
        .filter_map(|l| Some((l.algorithm, l.allan.as_ref()?)))
        .collect();
    if rows.is_empty() {
        return;
    }
    println!(
        "\nstatic: Allan deviation per axis x y z (IEEE Std 952): σ(1 s) (= N for white noise) and B = min σ/0.664"
    );
    println!(
        "{:<9} {:>26} {:>26} {:>26} {:>26}",
        "algorithm", "gyr σ(1 s) (°/√h)", "gyr B (°/h)", "acc σ(1 s) (µg/√Hz)", "acc B (µg)"
    );
    for (name, t) in rows {
        let col = |r: std::ops::Range<usize>, b: bool, conv: fn(f64) -> f64| {
            t[r].iter()
                .map(|a| {
                    let v = if b { a.b } else { a.adev_1s };
                    v.map_or("-".to_owned(), |x| format!("{:.3}", conv(x)))
                })
                .map(|s| format!("{s:>8}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!(
            "{:<9} {:>26} {:>26} {:>26} {:>26}",
            name,
            col(0..3, false, units::arw_to_deg_per_rt_h),
            col(0..3, true, units::rad_s_to_deg_per_h),
            col(3..6, false, units::vrw_to_ug_per_rt_hz),
            col(3..6, true, units::m_s2_to_ug),
        );
    }
}

fn print_tables(lines: &[EvalLine]) {
    let mut scenario = "";
    let mut raw = (1.0, 1.0);
    for l in lines {
        let g = metrics::mean3(&l.rmse.gyr);
        let a = metrics::mean3(&l.rmse.acc);
        if l.scenario != scenario {
            scenario = l.scenario;
            println!(
                "\n{scenario}: RMSE against truth (mean of 3 axes), ratio raw / algorithm, lag"
            );
            println!(
                "{:<9} {:>12} {:>12} {:>7} {:>12} {:>7} {:>9} {:>9} {:>10}",
                "algorithm",
                "gyr (°/s)",
                "gyr (rad/s)",
                "raw/x",
                "acc (m/s²)",
                "raw/x",
                "lag gyr",
                "lag acc",
                "rise90 gyr"
            );
        }
        if l.algorithm == "raw" {
            raw = (g, a);
        }
        println!(
            "{:<9} {:>12.4e} {:>12.4e} {:>7.1} {:>12.4e} {:>7.1} {:>6.0} ms {:>6.0} ms {:>10}",
            l.algorithm,
            g.to_degrees(),
            g,
            raw.0 / g,
            a,
            raw.1 / a,
            l.lag_ms.gyr,
            l.lag_ms.acc,
            l.lag_ms
                .rise_90_gyr
                .map_or("-".to_owned(), |r| format!("{r:.0} ms")),
        );
    }
}

/// The algorithms the suite scores, in report order (`raw` first).
fn suite_entries(filter: &FilterConfig) -> Vec<suite::Entry> {
    let with = |a: Algorithm| {
        let mut c = filter.clone();
        c.algorithm = a;
        c
    };
    // today's msharkf before issue 14: R̂ from the innovations capped at R0, Q̂ by triggered
    // covariance matching on the accelerometer only
    let mut v1 = with(Algorithm::Msharkf);
    for t in [&mut v1.gyr, &mut v1.acc] {
        t.noise_estimator = NoiseEstimator::Innovation;
        t.q_estimator = QEstimator::Matching;
        t.r_max_factor = 1.0;
    }
    v1.gyr.adapt_q = false;
    v1.gyr.b_q = 0.999;
    v1.gyr.q_max_factor = 1e4;
    // windowed innovation covariance matching (Mehra 1970, Mohamed & Schwarz 1999): R̂ and Q̂
    // both from the innovations, R̂ free to learn a noisier sensor
    let mut cm = v1.clone();
    for t in [&mut cm.gyr, &mut cm.acc] {
        t.r_max_factor = 100.0;
        t.adapt_q = true;
        t.b_q = 0.99;
        t.q_max_factor = 1e10;
    }
    vec![
        ("raw".to_owned(), with(Algorithm::None)),
        ("kf".to_owned(), with(Algorithm::Kf)),
        ("shakf".to_owned(), with(Algorithm::Shakf)),
        ("msharkf-v1".to_owned(), v1),
        ("innov-cm".to_owned(), cm),
        ("msharkf".to_owned(), with(Algorithm::Msharkf)),
    ]
}

fn run_suite(args: &EvalArgs, driver: &DriverConfig, filter: &FilterConfig) -> Result<()> {
    let cases = suite::cases(args.seeds, args.duration);
    let bar = ProgressBar::with_draw_target(Some(cases.len() as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{spinner} suite [{bar:30}] {pos}/{len} cases {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let entries = suite_entries(filter);
    let lines = suite::run(
        &cases,
        args.seeds,
        &driver.noise,
        &entries,
        filter,
        args.threads,
        || bar.inc(1),
    );
    bar.finish_and_clear();
    if args.json {
        for l in &lines {
            println!("{}", serde_json::to_string(l)?);
        }
    } else {
        print_suite(&lines, "msharkf");
    }
    Ok(())
}

/// The suite's table for `algorithm`: per case the mean-of-axes RMSE of raw, the algorithm
/// and the oracle per sensor, the ratios, and the worst cases.
fn print_suite(lines: &[suite::SuiteLine], algorithm: &str) {
    println!(
        "{:<10} {:>5} {:>5} {:>6} | {:>9} {:>9} {:>9} {:>6} {:>6} | {:>9} {:>9} {:>9} {:>6} {:>6}",
        "class",
        "noise",
        "Hz",
        "seed",
        "gyr raw",
        algorithm,
        "oracle",
        "/raw",
        "/orc",
        "acc raw",
        algorithm,
        "oracle",
        "/raw",
        "/orc"
    );
    let mut worst_raw: [(f64, String); 2] = Default::default();
    let mut worst_oracle: [(f64, String); 2] = Default::default();
    let mut failing = 0;
    for l in lines.iter().filter(|l| l.algorithm == algorithm) {
        let m = l.rmse.means();
        let raw = l.raw_rmse.means();
        let o = l.oracle_rmse.means();
        let c = &l.case;
        let name = format!("{} ×{} {} Hz", c.class, c.noise_scale, c.rate_hz);
        for k in 0..2 {
            if c.class != "rest" && m[k] / raw[k] > worst_raw[k].0 {
                worst_raw[k] = (m[k] / raw[k], name.clone());
            }
            if m[k] / o[k] > worst_oracle[k].0 {
                worst_oracle[k] = (m[k] / o[k], name.clone());
            }
        }
        let f = suite::failures(l);
        if !f.is_empty() {
            failing += 1;
        }
        println!(
            "{:<10} {:>5} {:>5} {:>6} | {:>9.3e} {:>9.3e} {:>9.3e} {:>6.3} {:>6.3} | {:>9.3e} {:>9.3e} {:>9.3e} {:>6.3} {:>6.3}{}",
            c.class,
            c.noise_scale,
            c.rate_hz,
            c.seed,
            raw[0],
            m[0],
            o[0],
            m[0] / raw[0],
            m[0] / o[0],
            raw[1],
            m[1],
            o[1],
            m[1] / raw[1],
            m[1] / o[1],
            if f.is_empty() {
                String::new()
            } else {
                format!("  FAIL {}", f.join("; "))
            }
        );
    }
    for (k, sensor) in ["gyr", "acc"].iter().enumerate() {
        println!(
            "worst {sensor}: {algorithm}/raw {:.3} ({}), {algorithm}/oracle {:.3} ({})",
            worst_raw[k].0, worst_raw[k].1, worst_oracle[k].0, worst_oracle[k].1
        );
    }
    println!("cases failing acceptance: {failing}");
}
