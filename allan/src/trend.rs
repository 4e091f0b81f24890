//! The rate ramp: IEEE Std 952's R (u/s), the least-squares slope of the rate against time,
//! against the slope rate random walk alone leaves by chance ([`chance_slope_sd`]).
//! [`AllanOptions::detrend`] (`mti allan --detrend`) removes that straight line before the
//! analysis; it is an option for a record that drifts, not the default. Why, and what a ramp
//! does to K, are in `docs/allan.md` (figures in `EVALUATION.md`).
//!
//! [`AllanOptions::detrend`]: super::AllanOptions::detrend

use super::compensated_sum;

/// The least-squares slope of rate samples `y` taken at `fs` Hz against time, u/s (the rate
/// ramp R). `None` for fewer than two samples or a rate that is not positive and finite.
pub fn rate_ramp(y: &[f64], fs: f64) -> Option<f64> {
    let n = y.len();
    if n < 2 || !(fs.is_finite() && fs > 0.0) {
        return None;
    }
    let mid = (n as f64 - 1.0) / 2.0;
    // Σ (i − mid)² = n (n² − 1) / 12, exactly
    let nf = n as f64;
    let sxx = nf * (nf * nf - 1.0) / 12.0;
    let sxy = compensated_sum(y.iter().enumerate().map(|(i, &v)| (i as f64 - mid) * v));
    let per_sample = sxy / sxx;
    per_sample.is_finite().then_some(per_sample * fs)
}

/// The rate at sample `i` of a record of `n` samples on the straight line of slope `ramp`
/// (u/s) through zero at the record's middle, u: what [`super::Phase::from_rate_without_ramp`]
/// subtracts.
pub fn ramp_at(i: usize, n: usize, fs: f64, ramp: f64) -> f64 {
    ramp * (i as f64 - (n as f64 - 1.0) / 2.0) / fs
}

/// The standard deviation of the slope rate random walk K (u/√s) alone leaves on a record of
/// `duration_s` seconds, u/s: K·√(1.2/T).
pub fn chance_slope_sd(k: f64, duration_s: f64) -> f64 {
    k * (1.2 / duration_s).sqrt()
}

/// The Allan deviation of a rate ramp R (u/s) at τ (s), u: R·τ/√2.
pub fn ramp_adev(ramp: f64, tau_s: f64) -> f64 {
    ramp.abs() * tau_s / std::f64::consts::SQRT_2
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn a_straight_line_gives_its_slope(
            n in 2usize..5000,
            fs in 1.0f64..2000.0,
            a in -10.0f64..10.0,
            r in -1e-3f64..1e-3,
        ) {
            let y: Vec<f64> = (0..n).map(|i| a + r * i as f64 / fs).collect();
            let got = rate_ramp(&y, fs).unwrap_or(f64::NAN);
            prop_assert!((got - r).abs() <= 1e-9 * (1.0 + r.abs()) + 1e-12 * a.abs() * fs,
                "slope {got} for {r}");
            // removing it leaves a constant
            let rest: Vec<f64> = y.iter().enumerate().map(|(i, v)| v - ramp_at(i, n, fs, got)).collect();
            let spread = rest.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - rest.iter().copied().fold(f64::INFINITY, f64::min);
            prop_assert!(spread <= 1e-9 * (1.0 + a.abs()), "left {spread}");
        }
    }

    #[test]
    fn degenerate_records_have_no_slope() {
        assert_eq!(rate_ramp(&[], 100.0), None);
        assert_eq!(rate_ramp(&[1.0], 100.0), None);
        assert_eq!(rate_ramp(&[1.0, 2.0], 0.0), None);
        assert_eq!(rate_ramp(&[1.0, 2.0], 1.0), Some(1.0));
    }

    /// The chance slope of a random walk: over many generated walks the slope's standard
    /// deviation is K·√(1.2/T).
    #[test]
    fn a_random_walk_leaves_the_chance_slope() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (fs, n, k): (f64, usize, f64) = (10.0, 20_000, 1e-3);
        let mut slopes = Vec::new();
        for _ in 0..400 {
            let mut w = 0.0;
            let y: Vec<f64> = (0..n)
                .map(|_| {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    w += k * z / fs.sqrt();
                    w
                })
                .collect();
            slopes.push(rate_ramp(&y, fs).unwrap_or(f64::NAN));
        }
        let sd = (slopes.iter().map(|s| s * s).sum::<f64>() / slopes.len() as f64).sqrt();
        let want = chance_slope_sd(k, n as f64 / fs);
        // 400 draws: the sd of an sd estimate is 1/√800 = 3.5 %
        assert!((sd / want - 1.0).abs() < 0.12, "sd {sd} vs {want}");
    }

    #[test]
    fn the_ramp_deviation_has_slope_one() {
        assert!((ramp_adev(2.0, 3.0) - 6.0 / 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(ramp_adev(-2.0, 3.0), ramp_adev(2.0, 3.0));
    }
}
