//! Unit tests of `mti_filter::allan`: input errors, the cumulative-sum method against the
//! definition, white noise against N/√τ, τ lists, exports.

use mti_filter::allan::*;
use mti_filter::config::FilterConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn white(seed: u64, len: usize, sd: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..len)
        .map(|_| 1.5 + sd * rng.sample::<f64, _>(StandardNormal))
        .collect()
}

#[test]
fn bad_input_is_a_typed_error() {
    let o = AllanOptions::default();
    assert_eq!(analyse_axis(&[], 100.0, &o), Err(AllanError::Empty));
    assert!(matches!(
        analyse_axis(&[1.0, 2.0], 100.0, &o),
        Err(AllanError::TooShort { n: 2, .. })
    ));
    assert!(matches!(
        analyse_axis(&[1.0, f64::NAN, 2.0, 3.0], 100.0, &o),
        Err(AllanError::NonFinite { index: 1, .. })
    ));
    assert!(matches!(
        analyse_axis(&[1.0; 10], 0.0, &o),
        Err(AllanError::BadRate(_))
    ));
    let o2 = AllanOptions {
        taus: TauSpec::Taus(vec![1e6]),
        ..o.clone()
    };
    assert_eq!(
        analyse_axis(&[1.0, 2.0, 3.0, 4.0], 100.0, &o2),
        Err(AllanError::NoValidTaus)
    );
    let o3 = AllanOptions {
        taus: TauSpec::PerDecade(0),
        ..o
    };
    assert!(analyse_axis(&[1.0; 10], 1.0, &o3).is_err());
    // a constant record: zero deviation, no panic
    let a = analyse_axis(&[2.0; 100], 10.0, &AllanOptions::default()).unwrap();
    assert!(a.adev.iter().all(|&v| v == 0.0));
}

#[test]
fn cumulative_sum_equals_the_definition() {
    let y = white(1, 2_001, 0.7);
    let c = oadev(&y, 50.0, &TauSpec::PerDecade(20)).unwrap();
    for (&m, &d) in c.m.iter().zip(&c.adev) {
        let naive = oadev_naive(&y, 50.0, m).unwrap();
        assert!(((d - naive) / naive).abs() < 1e-10, "m {m}: {d} vs {naive}");
    }
    assert_eq!(*c.m.last().unwrap(), 1000); // (N - 1)/2, on the 20-per-decade grid
}

#[test]
fn white_noise_reads_n_over_sqrt_tau() {
    let (fs, n) = (100.0f64, 2e-3);
    let y = white(2, 360_000, n * fs.sqrt());
    let a = analyse_axis(&y, fs, &AllanOptions::default()).unwrap();
    for (i, (&t, &d)) in a.taus_s.iter().zip(&a.adev).enumerate() {
        if t <= 10.0 {
            let want = n / t.sqrt();
            assert!(((d - want) / want).abs() < 0.05, "tau {t}: {d} vs {want}");
            // the 1-σ interval brackets the estimate
            assert!(a.ci_low[i] < d && d < a.ci_high[i]);
        }
    }
    let s = local_slopes(&a.taus_s, &a.adev, 0.25);
    for (&t, &sl) in a.taus_s.iter().zip(&s) {
        if t <= 10.0 {
            assert!((sl + 0.5).abs() < 0.05, "slope {sl} at {t}");
        }
    }
    assert!((a.n.unwrap() / n - 1.0).abs() < 0.01, "{:?}", a.n);
    let j = serde_json::to_value(&a).unwrap();
    for key in [
        "taus_s", "adev", "ci_low", "ci_high", "N", "B", "B_tau_s", "K",
    ] {
        assert!(j.get(key).is_some(), "{key}");
    }
}

#[test]
fn per_decade_taus_are_unique_and_bounded() {
    let m = averaging_factors(&TauSpec::PerDecade(10), 1_000_000, 100.0).unwrap();
    assert_eq!(m[0], 1);
    assert!(m.windows(2).all(|w| w[0] < w[1]));
    assert!(*m.last().unwrap() <= 499_999);
    let m = averaging_factors(&TauSpec::Taus(vec![0.05, 0.025, 0.02, 0.0]), 1000, 100.0).unwrap();
    assert_eq!(m, vec![2, 5]);
}

#[test]
fn exports_load_as_filter_config_and_kalibr() {
    let (fs, n) = (100.0f64, 5e-4);
    let y = white(3, 100_000, n * fs.sqrt());
    let a = analyse_axis(&y, fs, &AllanOptions::default()).unwrap();
    let axes = [a.clone(), a.clone(), a];
    let mut f = triad_params_from(&axes);
    f.rate_random_walk = Some(3e-6);
    let toml_text = emit_config(&f, &f, "test data");
    let table: toml::Table = toml_text.parse().unwrap();
    let cfg: FilterConfig = table["filter"].clone().try_into().unwrap();
    cfg.validate("emitted").unwrap();
    assert!((cfg.gyr.noise_density / n - 1.0).abs() < 0.02);
    assert_eq!(cfg.acc.rate_random_walk, 3e-6);
    let y = kalibr_yaml(&f, &f, fs, "/imu0").unwrap();
    for key in [
        "gyroscope_noise_density:",
        "gyroscope_random_walk:",
        "accelerometer_noise_density:",
        "accelerometer_random_walk:",
    ] {
        assert!(y.contains(key), "{key}");
    }
    let none = TriadFigures::default();
    assert!(matches!(
        kalibr_yaml(&none, &f, fs, "/imu0"),
        Err(AllanError::MissingTerm { .. })
    ));
}
