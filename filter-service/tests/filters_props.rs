//! Property and long-run tests of the filter family: finite output for finite input over
//! hostile streams (NaN, ±Inf, 1e30 spikes, f64::MAX, gaps, broken time steps), P symmetric
//! and positive semi-definite, R̂ and Q̂ within their clamps, α within [α_min, 1]; recovery
//! from an isolated 1000σ spike; a run of 10⁶ steps.

use mti_filter::config::{FilterConfig, InitialState, Statistic};
use mti_filter::filters::{
    ImuFilter, Kf, Msharkf, RAW_Q_OVER_R, StepInput, StepOutput, TriadResolved, build,
};
use mti_schemas::Algorithm;
use mti_schemas::flags::filter as fl;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const RATE_HZ: f64 = 100.0;
const TRUTH_GYR: [f64; 3] = [0.01, -0.02, 0.03];
const TRUTH_ACC: [f64; 3] = [0.05, -0.1, 9.81];

/// Per-sample white-noise σ of gyr and acc at the default figures, u.
fn sigmas() -> [f64; 2] {
    let c = FilterConfig::default();
    [c.gyr.noise_density, c.acc.noise_density].map(|n| n * RATE_HZ.sqrt())
}

fn adaptive() -> impl Strategy<Value = Algorithm> {
    prop_oneof![
        Just(Algorithm::Kf),
        Just(Algorithm::Shakf),
        Just(Algorithm::Arkf),
        Just(Algorithm::Msharkf),
    ]
}

fn config() -> impl Strategy<Value = FilterConfig> {
    (
        adaptive(),
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(algorithm, axis, adapt_q, means, x0_zero)| {
            let mut c = FilterConfig {
                algorithm,
                ..FilterConfig::default()
            };
            for t in [&mut c.gyr, &mut c.acc] {
                t.statistic = if axis {
                    Statistic::Axis
                } else {
                    Statistic::Triad
                };
                t.adapt_q = adapt_q;
                t.estimate_means = means;
                if x0_zero {
                    t.x0 = InitialState::Value(0.0);
                }
            }
            c
        })
}

/// One input value in units of σ around the truth, or a hostile one (absolute).
#[derive(Debug, Clone, Copy)]
enum Val {
    Noise(f64),
    Jump(f64),
    Bad(f64),
}

fn val() -> impl Strategy<Value = Val> {
    prop_oneof![
        80 => (-3.0..3.0f64).prop_map(Val::Noise),
        5 => (-1e4..1e4f64).prop_map(Val::Jump),
        2 => Just(Val::Bad(f64::NAN)),
        1 => Just(Val::Bad(f64::INFINITY)),
        1 => Just(Val::Bad(f64::NEG_INFINITY)),
        2 => prop_oneof![Just(1e30), Just(-1e30)].prop_map(Val::Bad),
        1 => prop_oneof![Just(f64::MAX), Just(-f64::MAX), Just(1e300), Just(-1e-300)]
            .prop_map(Val::Bad),
    ]
}

fn timing() -> impl Strategy<Value = (f64, u32)> {
    prop_oneof![
        40 => Just((0.01, 0)),
        5 => (0.005..0.02f64).prop_map(|dt| (dt, 0)),
        2 => (1u32..10).prop_map(|n| (0.01 * f64::from(n + 1), n)),
        1 => Just((10.0, 1000)),
        1 => Just((0.01, u32::MAX)),
        1 => prop_oneof![Just(0.0), Just(-1.0), Just(f64::NAN), Just(1e9), Just(f64::INFINITY)]
            .prop_map(|dt| (dt, 0)),
    ]
}

fn stream(len: std::ops::Range<usize>) -> impl Strategy<Value = Vec<((f64, u32), [Val; 6])>> {
    prop::collection::vec((timing(), prop::array::uniform6(val())), len)
}

fn values(v: &[Val; 6]) -> ([f64; 3], [f64; 3]) {
    let s = sigmas();
    let mut g = [0.0; 3];
    let mut a = [0.0; 3];
    for k in 0..6 {
        let (truth, sigma) = if k < 3 {
            (TRUTH_GYR[k], s[0])
        } else {
            (TRUTH_ACC[k - 3], s[1])
        };
        let x = match v[k] {
            Val::Noise(u) | Val::Jump(u) => truth + u * sigma,
            Val::Bad(x) => x,
        };
        if k < 3 { g[k] = x } else { a[k - 3] = x }
    }
    (g, a)
}

/// Checks the invariants of one step's output and of every axis's state.
fn check_step(
    f: &dyn ImuFilter,
    p: &[TriadResolved; 2],
    g: &[f64; 3],
    a: &[f64; 3],
    out: &StepOutput,
) -> Result<(), TestCaseError> {
    let z: Vec<f64> = g.iter().chain(a).copied().collect();
    let y: Vec<f64> = out.gyr.iter().chain(&out.acc).copied().collect();
    for k in 0..6 {
        let pk = &p[k / 3];
        if z[k].is_finite() {
            prop_assert!(
                y[k].is_finite(),
                "axis {k}: input {} gave output {}",
                z[k],
                y[k]
            );
        }
        prop_assert!(
            out.alpha[k] >= pk.alpha_min && out.alpha[k] <= 1.0,
            "α {}",
            out.alpha[k]
        );
        prop_assert!(
            out.r_hat[k] >= pk.r_min && out.r_hat[k] <= pk.r_max,
            "R̂ {}",
            out.r_hat[k]
        );
        let st = f.axis_state(k).expect("state");
        if !st.live {
            continue;
        }
        let [[p00, p01], [p10, p11]] = st.p;
        prop_assert!(st.x.iter().all(|x| x.is_finite()), "x {:?}", st.x);
        prop_assert!(
            [p00, p01, p11].iter().all(|x| x.is_finite()),
            "P {:?}",
            st.p
        );
        prop_assert_eq!(p01, p10);
        prop_assert!(p00 >= 0.0 && p11 >= 0.0, "P {:?}", st.p);
        prop_assert!(
            p00 * p11 - p01 * p01 >= -1e-9 * p00 * p11,
            "P not PSD {:?}",
            st.p
        );
        prop_assert!(st.r_hat >= pk.r_min && st.r_hat <= pk.r_max);
        prop_assert!(st.alpha >= pk.alpha_min && st.alpha <= 1.0);
        // with q_estimator = "risk" Q̂_aa comes from the bank: at most RAW_Q_OVER_R·R̂ (the R̂
        // it was set with may since have moved by one step's adaptation)
        let q_ceiling = pk.q_a_max.max(pk.q_a).max(1.01 * RAW_Q_OVER_R * pk.r_max);
        prop_assert!(
            st.q_hat[0] >= pk.q_a && st.q_hat[0] <= q_ceiling,
            "Q̂ {:?}",
            st.q_hat
        );
        prop_assert!(st.q_hat[1] >= pk.q_b && st.q_hat[1] <= pk.q_b_max.max(pk.q_b));
    }
    Ok(())
}

fn params(c: &FilterConfig) -> [TriadResolved; 2] {
    *Msharkf::new(c, RATE_HZ).expect("params").params()
}

proptest! {
    #[test]
    fn hostile_streams_keep_every_invariant(cfg in config(), s in stream(50..400)) {
        let p = params(&cfg);
        let mut f = build(&cfg, RATE_HZ).expect("build");
        let mut out = StepOutput::default();
        let (g, a) = values(&s[0].1);
        f.init(&g, &a, &mut out);
        check_step(f.as_ref(), &p, &g, &a, &out)?;
        for ((dt_s, missed), v) in &s[1..] {
            let (gyr, acc) = values(v);
            f.step(&StepInput { dt_s: *dt_s, missed: *missed, gyr, acc }, &mut out);
            check_step(f.as_ref(), &p, &gyr, &acc, &out)?;
            prop_assert_eq!(out.flags & fl::GAP != 0, *missed > 0);
            let bad = gyr.iter().any(|x| x.is_nan() || x.abs() > p[0].max_abs)
                || acc.iter().any(|x| x.is_nan() || x.abs() > p[1].max_abs);
            prop_assert_eq!(out.flags & fl::NONFINITE_INPUT != 0, bad);
        }
    }

    #[test]
    fn an_isolated_1000_sigma_spike_is_gone_within_5_samples(
        alg in adaptive(),
        seed in any::<u64>(),
        axis in 0usize..6,
        sign in prop_oneof![Just(1.0), Just(-1.0)],
    ) {
        let cfg = FilterConfig { algorithm: alg, ..FilterConfig::default() };
        let s = sigmas();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut f = build(&cfg, RATE_HZ).expect("build");
        let mut out = StepOutput::default();
        // Gaussian noise clipped at ±4σ: the adaptive filters follow a ≥ 5σ noise sample
        // in part by design (to them it is the start of a manoeuvre), which is not what this
        // test is about.
        let sample = |rng: &mut ChaCha8Rng| -> ([f64; 3], [f64; 3]) {
            let mut g = TRUTH_GYR;
            let mut a = TRUTH_ACC;
            let mut n = || rng.sample::<f64, _>(StandardNormal).clamp(-4.0, 4.0);
            for x in &mut g { *x += s[0] * n() }
            for x in &mut a { *x += s[1] * n() }
            (g, a)
        };
        let (g, a) = sample(&mut rng);
        f.init(&g, &a, &mut out);
        let spike_at = 3000;
        for k in 1..spike_at + 100 {
            let (mut gyr, mut acc) = sample(&mut rng);
            if k == spike_at {
                let v = if axis < 3 { &mut gyr[axis] } else { &mut acc[axis - 3] };
                *v += sign * 1000.0 * s[axis / 3];
            }
            f.step(&StepInput { dt_s: 0.01, missed: 0, gyr, acc }, &mut out);
            if k == spike_at && matches!(alg, Algorithm::Arkf | Algorithm::Msharkf) {
                prop_assert!(out.flags & fl::OUTLIER != 0);
            }
            if k >= spike_at + 5 || (1000..spike_at).contains(&k) {
                let y = out.gyr.iter().chain(&out.acc);
                let truth = TRUTH_GYR.iter().chain(&TRUTH_ACC);
                for (i, (y, t)) in y.zip(truth).enumerate() {
                    prop_assert!((y - t).abs() <= 3.0 * s[i / 3],
                        "{alg} step {k} axis {i}: error {} σ", (y - t) / s[i / 3]);
                }
            }
        }
    }

}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2))]
    #[test]
    fn a_million_steps_stay_bounded_and_smooth(seed in any::<u64>()) {
        million_steps(seed)?;
    }
}

/// 10⁶ msharkf steps of a static sensor with white noise and a slow Gauss–Markov bias, with a
/// NaN, a 1e30 spike and a gap every 10⁴ samples.
fn million_steps(seed: u64) -> Result<(), TestCaseError> {
    const N: usize = 1_000_000;
    let cfg = FilterConfig::default();
    let p = params(&cfg);
    let s = sigmas();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = Msharkf::new(&cfg, RATE_HZ).expect("build");
    let mut out = StepOutput::default();
    let mut bias = [0.0f64; 6];
    let phi = 1.0 - 1.0 / (60.0 * RATE_HZ);
    let bias_drive = [p[0].q_b.sqrt(), p[1].q_b.sqrt()];
    let (mut sq_raw, mut sq_out, mut count) = (0.0, 0.0, 0usize);
    f.init(&TRUTH_GYR, &TRUTH_ACC, &mut out);
    for k in 1..N {
        let mut z = [0.0; 6];
        let mut truth = [0.0; 6];
        for i in 0..6 {
            let t = if i < 3 {
                TRUTH_GYR[i]
            } else {
                TRUTH_ACC[i - 3]
            };
            bias[i] = phi * bias[i] + bias_drive[i / 3] * rng.sample::<f64, _>(StandardNormal);
            truth[i] = t + bias[i];
            z[i] = truth[i] + s[i / 3] * rng.sample::<f64, _>(StandardNormal);
        }
        let (mut missed, mut dt_s) = (0, 0.01);
        match k % 10_000 {
            1000 => z[1] = f64::NAN,
            2000 => z[4] = 1e30,
            3000 => (missed, dt_s) = (5, 0.06),
            _ => {}
        }
        let gyr = [z[0], z[1], z[2]];
        let acc = [z[3], z[4], z[5]];
        f.step(
            &StepInput {
                dt_s,
                missed,
                gyr,
                acc,
            },
            &mut out,
        );
        let y = [
            out.gyr[0], out.gyr[1], out.gyr[2], out.acc[0], out.acc[1], out.acc[2],
        ];
        prop_assert!(y.iter().all(|v| v.is_finite()), "step {k}: {y:?}");
        prop_assert_eq!(out.flags & fl::DIVERGENCE_RESET, 0);
        if k > 10_000 && k % 10_000 > 2100 {
            for i in 0..6 {
                sq_raw += ((z[i] - truth[i]) / s[i / 3]).powi(2);
                sq_out += ((y[i] - truth[i]) / s[i / 3]).powi(2);
            }
            count += 6;
        }
    }
    for i in 0..6 {
        let st = f.axis_state(i).expect("state");
        let pk = &p[i / 3];
        prop_assert!(
            st.p[0][0] + st.p[1][1] < 10.0 * pk.r0,
            "axis {i}: P {:?}",
            st.p
        );
        prop_assert!(st.r_hat >= pk.r_min && st.r_hat <= pk.r_max);
        // R̂ recovers the true white-noise variance (within 25 %: ±5 σ of a 1000-sample window).
        prop_assert!(
            (st.r_hat / pk.r0 - 1.0).abs() < 0.25,
            "axis {i}: R̂/R0 {}",
            st.r_hat / pk.r0
        );
    }
    let (rms_raw, rms_out) = (
        (sq_raw / count as f64).sqrt(),
        (sq_out / count as f64).sqrt(),
    );
    let r_ratio: Vec<f64> = (0..6)
        .map(|i| f.axis_state(i).map_or(0.0, |s| s.r_hat / p[i / 3].r0))
        .collect();
    eprintln!("10^6 steps: raw RMS {rms_raw:.4} σ, msharkf RMS {rms_out:.4} σ, R̂/R0 {r_ratio:.3?}");
    prop_assert!((rms_raw - 1.0).abs() < 0.01, "raw RMS {rms_raw} σ");
    // At rest the filter smooths the white noise at least 3× (RMS in units of σ).
    prop_assert!(
        rms_out < rms_raw / 3.0,
        "filtered RMS {rms_out} σ vs raw {rms_raw} σ"
    );
    Ok(())
}

#[test]
fn a_non_finite_axis_only_predicts() {
    let cfg = FilterConfig {
        algorithm: Algorithm::Kf,
        ..FilterConfig::default()
    };
    let mut f = build(&cfg, RATE_HZ).expect("build");
    let mut out = StepOutput::default();
    f.init(&TRUTH_GYR, &TRUTH_ACC, &mut out);
    let before = f.axis_state(0).expect("state");
    let before_y = f.axis_state(1).expect("state");
    let gyr = [f64::NAN, 0.5, TRUTH_GYR[2]];
    f.step(
        &StepInput {
            dt_s: 0.01,
            missed: 0,
            gyr,
            acc: TRUTH_ACC,
        },
        &mut out,
    );
    assert_eq!(out.flags, fl::NONFINITE_INPUT);
    let after = f.axis_state(0).expect("state");
    // x0 = "first" starts b at 0, so the prediction keeps x and grows P by Q.
    assert_eq!(after.x, before.x);
    assert_eq!(out.gyr[0], TRUTH_GYR[0]);
    assert!(after.p[0][0] > before.p[0][0]);
    // the finite axes of the same triad did update.
    assert!(
        out.gyr[1] > TRUTH_GYR[1] && f.axis_state(1).expect("state").p[0][0] < before_y.p[0][0]
    );
}

#[test]
fn an_axis_without_a_first_value_passes_raw_and_starts_later() {
    let mut f = build(&FilterConfig::default(), RATE_HZ).expect("build");
    let mut out = StepOutput::default();
    f.init(&[f64::NAN, 0.0, 0.0], &TRUTH_ACC, &mut out);
    assert!(out.gyr[0].is_nan() && out.flags == fl::NONFINITE_INPUT);
    assert!(!f.axis_state(0).expect("state").live);
    let input = StepInput {
        dt_s: 0.01,
        missed: 0,
        gyr: [0.25, 0.0, 0.0],
        acc: TRUTH_ACC,
    };
    f.step(&input, &mut out);
    assert_eq!(out.gyr[0], 0.25);
    assert!(f.axis_state(0).expect("state").live);
}

#[test]
fn absurd_values_count_as_non_finite() {
    let cfg = FilterConfig {
        algorithm: Algorithm::Arkf,
        ..FilterConfig::default()
    };
    let mut f = build(&cfg, RATE_HZ).expect("build");
    let mut out = StepOutput::default();
    f.init(&TRUTH_GYR, &TRUTH_ACC, &mut out);
    let before = f.axis_state(3).expect("state");
    let acc = [1e30, TRUTH_ACC[1], TRUTH_ACC[2]];
    f.step(
        &StepInput {
            dt_s: 0.01,
            missed: 0,
            gyr: TRUTH_GYR,
            acc,
        },
        &mut out,
    );
    assert_eq!(out.flags, fl::NONFINITE_INPUT);
    assert_eq!(out.acc[0], TRUTH_ACC[0]);
    assert_eq!(f.axis_state(3).expect("state").x, before.x);
}

#[test]
fn an_overflowing_state_is_reset_from_the_sample() {
    let mut cfg = FilterConfig::default();
    cfg.gyr.max_abs = f64::MAX;
    let mut f = build(&cfg, RATE_HZ).expect("build");
    let mut out = StepOutput::default();
    f.init(&[-f64::MAX, 0.0, 0.0], &TRUTH_ACC, &mut out);
    let input = StepInput {
        dt_s: 0.01,
        missed: 0,
        gyr: [f64::MAX, 0.0, 0.0],
        acc: TRUTH_ACC,
    };
    f.step(&input, &mut out);
    assert!(
        out.flags & fl::DIVERGENCE_RESET != 0,
        "flags {:#x}",
        out.flags
    );
    assert_eq!(out.gyr[0], f64::MAX);
    let st = f.axis_state(0).expect("state");
    assert_eq!(st.x, [f64::MAX, 0.0]);
}

#[test]
fn a_gap_predicts_over_the_missing_samples() {
    // kf with b = 0 after init: a gap of n samples grows P_aa by n·q_a·(ΔT·f_s).
    let cfg = FilterConfig {
        algorithm: Algorithm::Kf,
        ..FilterConfig::default()
    };
    let mut f = Kf::new(&cfg, RATE_HZ).expect("build");
    let q_a = f.params()[0].q_a;
    let mut out = StepOutput::default();
    f.init(&TRUTH_GYR, &TRUTH_ACC, &mut out);
    let p0 = f.axis_state(0).expect("state").p;
    let input = StepInput {
        dt_s: 0.05,
        missed: 4,
        gyr: [f64::NAN; 3],
        acc: TRUTH_ACC,
    };
    f.step(&input, &mut out);
    assert_eq!(out.flags, fl::GAP | fl::NONFINITE_INPUT);
    let p = f.axis_state(0).expect("state").p;
    assert!(
        (p[0][0] - p0[0][0] - 5.0 * q_a).abs() < 1e-20,
        "{} vs {}",
        p[0][0] - p0[0][0],
        5.0 * q_a
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// Issue 14, acceptance 5: with the default configuration msharkf learns the noise of a
    /// unit 0.5–2× as noisy as configured (`noise_std` within 25 %: a strong line next to
    /// the periodogram's band leaks into its edge bins) while the body moves (a sinusoid up
    /// to 200σ at up to 2 Hz, and a 95 Hz vibration line on the accelerometer up to 20σ at
    /// 400 Hz), and its output is never further from the truth than the raw measurement.
    #[test]
    fn msharkf_learns_any_units_noise_while_moving(
        scale in 0.5f64..2.0,
        amp in 0.0f64..200.0,
        freq in 0.05f64..2.0,
        line in 0.0f64..20.0,
        seed in any::<u64>(),
    ) {
        let rate: f64 = 400.0;
        let cfg = FilterConfig::default();
        let sigma0 = [cfg.gyr.noise_density, cfg.acc.noise_density].map(|n| n * rate.sqrt());
        let mut f = Msharkf::new(&cfg, rate).expect("build");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = StepOutput::default();
        f.init(&TRUTH_GYR, &TRUTH_ACC, &mut out);
        let (mut sq_raw, mut sq_out) = ([0.0; 2], [0.0; 2]);
        let n = 40_000;
        for k in 1..n {
            let t = k as f64 / rate;
            let mut z = [0.0; 6];
            let mut truth = [0.0; 6];
            for i in 0..6 {
                let s0 = sigma0[i / 3];
                let base = if i < 3 { TRUTH_GYR[i] } else { TRUTH_ACC[i - 3] };
                let mut x = base + amp * s0 * (2.0 * std::f64::consts::PI * freq * t + i as f64).sin();
                if i >= 3 {
                    x += line * s0 * (2.0 * std::f64::consts::PI * 95.0 * t).sin();
                }
                truth[i] = x;
                z[i] = x + scale * s0 * rng.sample::<f64, _>(StandardNormal);
            }
            f.step(
                &StepInput {
                    dt_s: 1.0 / rate,
                    missed: 0,
                    gyr: [z[0], z[1], z[2]],
                    acc: [z[3], z[4], z[5]],
                },
                &mut out,
            );
            if k > n / 2 {
                let y = [out.gyr[0], out.gyr[1], out.gyr[2], out.acc[0], out.acc[1], out.acc[2]];
                for i in 0..6 {
                    sq_raw[i / 3] += (z[i] - truth[i]).powi(2);
                    sq_out[i / 3] += (y[i] - truth[i]).powi(2);
                }
            }
        }
        for i in 0..6 {
            let want = scale * sigma0[i / 3];
            prop_assert!(
                (out.noise_std[i] / want - 1.0).abs() < 0.25,
                "axis {i}: σ̂ {} vs {want}",
                out.noise_std[i]
            );
            prop_assert!(out.smoothing_tau_s[i] >= 0.0 && out.smoothing_tau_s[i].is_finite());
        }
        for s in 0..2 {
            prop_assert!(
                sq_out[s] <= 1.02 * sq_raw[s],
                "sensor {s}: filtered MSE {} vs raw {}",
                sq_out[s],
                sq_raw[s]
            );
        }
    }
}
