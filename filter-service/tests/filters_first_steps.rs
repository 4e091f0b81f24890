//! The first steps of kf, shakf, arkf and msharkf (and option variants) against numbers an
//! independent Python implementation of `docs/msharkf.md` printed
//! (`scripts/first_steps.py` → `scripts/first_steps.out`).

use mti_filter::config::{
    FilterConfig, InitialState, NoiseEstimator, QEstimator, Statistic, TriadParams,
};
use mti_filter::filters::{ImuFilter, Msharkf, StepInput, StepOutput, build};
use mti_schemas::Algorithm;

const REFERENCE: &str = include_str!("../scripts/first_steps.out");
const RATE_HZ: f64 = 100.0;
const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

/// The script's INPUTS: (dt_s, missed, gyr, acc); the first row is the init sample.
type Input = (f64, u32, [f64; 3], [f64; 3]);
const INPUTS: [Input; 13] = [
    (0.0, 0, [0.10, -0.05, 0.02], [0.1, -0.2, NAN]),
    (0.01, 0, [0.12, -0.02, 0.05], [0.15, -0.1, 9.8]),
    (0.0105, 0, [0.05, -0.09, -0.01], [0.05, -0.25, 9.75]),
    (0.0095, 0, [0.35, 0.22, 0.30], [0.3, 0.1, 9.9]),
    (0.03, 2, [0.40, 0.25, 0.33], [0.2, -0.3, 9.85]),
    (0.01, 0, [NAN, 0.20, 0.31], [INF, -0.2, 9.8]),
    (0.01, 0, [5.0, 4.0, -3.0], [0.1, -0.2, 9.81]),
    (0.0, 0, [0.38, 0.21, 0.29], [0.12, -0.22, 9.79]),
    (0.01, 0, [0.36, 0.26, 0.27], [0.5, 0.3, 10.4]),
    (0.01, 0, [0.37, 0.24, 0.32], [0.11, -0.21, 9.8]),
    (0.01, 0, [0.30, 0.20, 0.28], [0.13, -0.19, 9.82]),
    (0.01, 0, [0.33, 0.23, 0.30], [0.1, -0.2, 9.8]),
    (-1.0, 0, [0.31, 0.22, 0.29], [0.12, -0.18, 9.81]),
];

/// The script's BASE parameters of one triad: r0, q_a, q_b, beta, p0, b, r_min_factor,
/// r_max_factor.
fn base(v: [f64; 8]) -> TriadParams {
    TriadParams {
        r0: Some(v[0]),
        q_a: Some(v[1]),
        q_b: Some(v[2]),
        beta: Some(v[3]),
        p0: Some(v[4]),
        b: v[5],
        c0: 1.2,
        c1: 4.5,
        alpha_min: 1e-6,
        r_min_factor: v[6],
        r_max_factor: v[7],
        // the script follows docs/msharkf.md: the per-sample statistic, the paper's triad t,
        // R̂ from the innovations, no Q̂ unless a case asks for it
        statistic_memory: 1.0,
        statistic: Statistic::Triad,
        noise_estimator: NoiseEstimator::Innovation,
        q_estimator: QEstimator::Matching,
        adapt_q: false,
        ..TriadParams::mti10_gyr()
    }
}

/// The config of one case line: `case <name> <algorithm> key=value…`.
fn config(alg: &str, overrides: &[&str]) -> FilterConfig {
    let mut c = FilterConfig {
        algorithm: alg.parse().expect("algorithm"),
        gyr: base([0.01, 1e-4, 1e-5, 0.5, 0.01, 0.9, 0.1, 10.0]),
        acc: base([0.04, 4e-4, 2e-5, 0.2, 0.05, 0.8, 0.5, 3.0]),
        ..FilterConfig::default()
    };
    for o in overrides {
        let (k, v) = o.split_once('=').expect("key=value");
        for t in [&mut c.gyr, &mut c.acc] {
            match k {
                "statistic" => {
                    t.statistic = if v == "axis" {
                        Statistic::Axis
                    } else {
                        Statistic::Triad
                    }
                }
                "adapt_q" => t.adapt_q = v == "True",
                "estimate_means" => t.estimate_means = v == "True",
                "b_q" => t.b_q = v.parse().expect("b_q"),
                "q_max_factor" => t.q_max_factor = v.parse().expect("q_max_factor"),
                "q_gain" => t.q_gain = v.parse().expect("q_gain"),
                "x0" => t.x0 = InitialState::Value(v.parse().expect("x0")),
                _ => panic!("unknown override {k}"),
            }
        }
    }
    c
}

struct Row {
    y: Vec<f64>,
    alpha: Vec<f64>,
    r_hat: Vec<f64>,
    flags: u32,
}

fn parse_row(line: &str) -> Row {
    let w: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(
        (w[2], w[9], w[16], w[23]),
        ("y", "alpha", "rhat", "flags"),
        "{line}"
    );
    let nums = |from: usize| -> Vec<f64> {
        w[from..from + 6]
            .iter()
            .map(|s| s.parse().expect("number"))
            .collect()
    };
    Row {
        y: nums(3),
        alpha: nums(10),
        r_hat: nums(17),
        flags: w[24].parse().expect("flags"),
    }
}

fn close(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b || (a - b).abs() <= 1e-9 * b.abs().max(1e-3)
}

/// Equal within 1e-9 of the expected value itself.
fn close_rel(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * b.abs()
}

fn check(case: &str, k: usize, got: &StepOutput, want: &Row) {
    let y: Vec<f64> = got.gyr.iter().chain(&got.acc).copied().collect();
    for (what, g, w) in [
        ("y", &y[..], &want.y),
        ("alpha", &got.alpha[..], &want.alpha),
        ("r_hat", &got.r_hat[..], &want.r_hat),
    ] {
        for i in 0..6 {
            assert!(
                close(g[i], w[i]),
                "{case} step {k} {what}[{i}]: rust {} python {}",
                g[i],
                w[i]
            );
        }
    }
    assert_eq!(got.flags, want.flags, "{case} step {k} flags");
}

#[test]
fn first_steps_match_the_independent_script() {
    let mut cases = 0;
    let mut lines = REFERENCE
        .lines()
        .take_while(|l| !l.starts_with("learn "))
        .filter(|l| !l.starts_with('#'))
        .peekable();
    while let Some(head) = lines.next() {
        let w: Vec<&str> = head.split_whitespace().collect();
        assert_eq!(w[0], "case", "{head}");
        let (name, alg) = (w[1], w[2]);
        let cfg = config(alg, &w[3..]);
        let mut f = build(&cfg, RATE_HZ).expect("build");
        assert_eq!(f.algorithm().name(), alg);
        let mut out = StepOutput::default();
        for (k, (dt_s, missed, gyr, acc)) in INPUTS.iter().enumerate() {
            let want = parse_row(lines.next().expect("step line"));
            if k == 0 {
                f.init(gyr, acc, &mut out);
            } else {
                let input = StepInput {
                    dt_s: *dt_s,
                    missed: *missed,
                    gyr: *gyr,
                    acc: *acc,
                };
                f.step(&input, &mut out);
            }
            check(name, k, &out, &want);
        }
        assert!(lines.peek().is_none_or(|l| l.starts_with("case")));
        cases += 1;
    }
    assert_eq!(cases, 8);
}

#[test]
fn every_algorithm_builds_and_init_outputs_the_sample() {
    for alg in Algorithm::ALL {
        let cfg = FilterConfig {
            algorithm: alg,
            ..FilterConfig::default()
        };
        let mut f = build(&cfg, 100.0).expect("build");
        assert_eq!(f.algorithm(), alg);
        let mut out = StepOutput::default();
        f.init(&[0.1, 0.2, 0.3], &[0.0, 0.0, 9.81], &mut out);
        assert_eq!(out.gyr, [0.1, 0.2, 0.3]);
        assert_eq!(out.acc, [0.0, 0.0, 9.81]);
        assert_eq!(out.alpha, [1.0; 6]);
        assert_eq!(out.flags, 0);
    }
    assert!(build(&FilterConfig::default(), 0.0).is_err());
    assert!(build(&FilterConfig::default(), f64::NAN).is_err());
    let mut bad = FilterConfig::default();
    bad.gyr.alpha_min = 0.0;
    let e = build(&bad, 100.0).err().expect("range error").to_string();
    assert!(e.contains("filter.gyr.alpha_min"), "{e}");
}

#[test]
fn defaults_derive_from_the_noise_figures() {
    let f = Msharkf::new(&FilterConfig::default(), 100.0).expect("build");
    let [g, a] = f.params();
    let n_g = 0.03_f64.to_radians();
    assert!((g.r0 - n_g * n_g * 100.0).abs() < 1e-18);
    assert_eq!(g.p0, g.r0);
    assert!((g.q_a - 3e-6 * 3e-6 / 100.0).abs() < 1e-24);
    assert!((g.beta - 1.0 / 60.0).abs() < 1e-15);
    let sigma = 0.664 * (18.0_f64 / 3600.0).to_radians() / 0.6184;
    let phi = 1.0 - 1.0 / 60.0 / 100.0;
    assert!((g.q_b - sigma * sigma * (1.0 - phi * phi)).abs() < 1e-22);
    let n_a = 80e-6 * 9.80665;
    assert!((a.r0 - n_a * n_a * 100.0).abs() < 1e-15);
    // the clamp: R̂ is learned from the data within 0.01–4 R0 (EVALUATION.md)
    assert!((a.r_min - 0.01 * a.r0).abs() < 1e-18 && (a.r_max - 4.0 * a.r0).abs() < 1e-15);
    assert_eq!((g.c0, g.statistic_memory), (1.5, 0.15));
}

/// The parameters of one `params <triad> key=value…` line of a learning case: msharkf's
/// default learning (R̂ from the differences and the spectral floor, Q̂_aa from the bank, the
/// normalised statistic) with the script's noise figures; the per-sample statistic.
fn learn_params(line: &str) -> TriadParams {
    let mut t = TriadParams {
        statistic_memory: 1.0,
        statistic: Statistic::Normalised,
        noise_estimator: NoiseEstimator::Difference,
        q_estimator: QEstimator::Risk,
        adapt_q: true,
        x0: InitialState::First,
        estimate_means: false,
        ..TriadParams::mti10_gyr()
    };
    for kv in line.split_whitespace().skip(2) {
        let (k, v) = kv.split_once('=').expect("key=value");
        let x: f64 = v.parse().expect("number");
        match k {
            "r0" => t.r0 = Some(x),
            "q_a" => t.q_a = Some(x),
            "q_b" => t.q_b = Some(x),
            "beta" => t.beta = Some(x),
            "p0" => t.p0 = Some(x),
            "b" => t.b = x,
            "c0" => t.c0 = x,
            "c1" => t.c1 = x,
            "alpha_min" => t.alpha_min = x,
            "r_min_factor" => t.r_min_factor = x,
            "r_max_factor" => t.r_max_factor = x,
            "risk_window_s" => t.risk_window_s = x,
            "risk_long_window_s" => t.risk_long_window_s = x,
            "risk_margin" => t.risk_margin = x,
            _ => panic!("unknown parameter {k}"),
        }
    }
    t
}

/// One `at <k> y … alpha … rhat … qaa … best … flags <f>` line of a learning case.
struct LearnRow {
    step: usize,
    row: Row,
    q_aa: Vec<f64>,
    best: Vec<usize>,
}

fn parse_learn_row(line: &str) -> LearnRow {
    let w: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(
        (w[0], w[2], w[9], w[16], w[23], w[30], w[37]),
        ("at", "y", "alpha", "rhat", "qaa", "best", "flags"),
        "{line}"
    );
    let nums = |from: usize| -> Vec<f64> {
        w[from..from + 6]
            .iter()
            .map(|s| s.parse().expect("number"))
            .collect()
    };
    LearnRow {
        step: w[1].parse().expect("step"),
        row: Row {
            y: nums(3),
            alpha: nums(10),
            r_hat: nums(17),
            flags: w[38].parse().expect("flags"),
        },
        q_aa: nums(24),
        best: w[31..37]
            .iter()
            .map(|s| s.parse().expect("index"))
            .collect(),
    }
}

/// One `in <k> dt_s missed gyr×3 acc×3` line.
fn parse_input(line: &str) -> Input {
    let w: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(w[0], "in", "{line}");
    let v = |i: usize| -> f64 { w[i].parse().expect("number") };
    (
        v(2),
        w[3].parse().expect("missed"),
        [v(4), v(5), v(6)],
        [v(7), v(8), v(9)],
    )
}

/// msharkf with its default learning over several hundred samples (the differences' young
/// mean and its hand-over to the median tracker at 256, the spectral floor's blocks, the
/// bank's warm hold of 64 samples, a rate step, a vibration line, a gap and non-finite
/// samples): outputs, α, R̂, Q̂_aa and the bank's winner per axis at the printed steps.
#[test]
fn learning_matches_the_independent_script() {
    let mut lines = REFERENCE
        .lines()
        .skip_while(|l| !l.starts_with("learn "))
        .peekable();
    let mut cases = 0;
    while let Some(head) = lines.next() {
        let w: Vec<&str> = head.split_whitespace().collect();
        assert_eq!((w[0], w[2]), ("learn", "msharkf"), "{head}");
        let (name, n): (&str, usize) = (w[1], w[3].parse().expect("length"));
        let gyr = learn_params(lines.next().expect("params gyr"));
        let acc = learn_params(lines.next().expect("params acc"));
        let cfg = FilterConfig {
            algorithm: Algorithm::Msharkf,
            gyr,
            acc,
            ..FilterConfig::default()
        };
        let inputs: Vec<Input> = (0..n)
            .map(|_| parse_input(lines.next().expect("input line")))
            .collect();
        let mut want = Vec::new();
        while lines.peek().is_some_and(|l| l.starts_with("at ")) {
            want.push(parse_learn_row(lines.next().expect("at line")));
        }
        assert!(want.len() > 100, "{name}: {} checked steps", want.len());
        let mut f = Msharkf::new(&cfg, RATE_HZ).expect("build");
        let mut out = StepOutput::default();
        let mut next = want.iter().peekable();
        for (k, (dt_s, missed, gyr, acc)) in inputs.iter().enumerate() {
            if k == 0 {
                f.init(gyr, acc, &mut out);
            } else {
                let input = StepInput {
                    dt_s: *dt_s,
                    missed: *missed,
                    gyr: *gyr,
                    acc: *acc,
                };
                f.step(&input, &mut out);
            }
            let Some(w) = next.next_if(|w| w.step == k) else {
                continue;
            };
            check(name, k, &out, &w.row);
            for i in 0..6 {
                let s = f.axis_state(i).expect("axis");
                // R̂ and Q̂_aa are small numbers (down to 1e-6 u²): relative to themselves
                assert!(
                    close_rel(out.r_hat[i], w.row.r_hat[i]),
                    "{name} step {k} r_hat[{i}]: rust {} python {}",
                    out.r_hat[i],
                    w.row.r_hat[i]
                );
                assert!(
                    close_rel(s.q_hat[0], w.q_aa[i]),
                    "{name} step {k} q_aa[{i}]: rust {} python {}",
                    s.q_hat[0],
                    w.q_aa[i]
                );
                assert_eq!(s.bank_best, w.best[i], "{name} step {k} bank_best[{i}]");
            }
        }
        assert!(next.peek().is_none(), "{name}: steps beyond the input");
        cases += 1;
    }
    assert_eq!(cases, 1);
}
