//! How well a record of a given length can pin the rate random walk K at all: the Cramér–Rao
//! bound of any unbiased estimator, whatever it does with the samples, for white noise of
//! density N plus rate random walk K. The derivation is in `docs/allan.md`; what it means at
//! the simulator's levels is in `EVALUATION.md`.

/// The Cramér–Rao bound on the standard deviation of ln K̂ (dimensionless; the relative
/// standard error of K̂ for small errors) for a record of `duration_s` seconds of white noise
/// of density `noise_density` (u/√Hz) plus rate random walk `rate_random_walk` (u/√s), both
/// unknown. `None` for a record shorter than 4 s or a non-positive or non-finite level.
pub fn k_sd_ln_bound(noise_density: f64, rate_random_walk: f64, duration_s: f64) -> Option<f64> {
    let (n, k) = (noise_density, rate_random_walk);
    if !(n.is_finite() && k.is_finite() && n > 0.0 && k > 0.0 && duration_s.is_finite()) {
        return None;
    }
    if duration_s < 4.0 {
        return None;
    }
    // differences of the 1 s means: one fewer than the whole seconds in the record
    let len = duration_s.floor() as usize - 1;
    let (mut f00, mut f01, mut f11) = (0.0, 0.0, 0.0);
    for j in 1..len.div_ceil(2) {
        let w = 2.0 * std::f64::consts::PI * j as f64 / len as f64;
        let (a, b) = (2.0 / 3.0 + w.cos() / 3.0, 2.0 - 2.0 * w.cos());
        let s = k * k * a + n * n * b;
        f00 += a * a / (s * s);
        f01 += a * b / (s * s);
        f11 += b * b / (s * s);
    }
    let det = f00 * f11 - f01 * f01;
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    Some((f11 / det).sqrt() / (2.0 * k * k))
}

/// The shortest record, s, whose [`k_sd_ln_bound`] at these levels is at most `goal`
/// (dimensionless sd of ln K), to about 1 %; `None` for bad levels, a non-positive goal, or
/// beyond `max_s`. The bound falls faster than 1/√length while the record is short and only
/// as 1/√length once the walk dominates a good part of the spectrum, so it is searched, not
/// extrapolated.
pub fn k_record_length_for(
    noise_density: f64,
    rate_random_walk: f64,
    goal: f64,
    max_s: f64,
) -> Option<f64> {
    if !(goal.is_finite() && goal > 0.0) {
        return None;
    }
    let meets = |t: f64| k_sd_ln_bound(noise_density, rate_random_walk, t).map(|b| b <= goal);
    let mut hi = 8.0;
    while !meets(hi)? {
        hi *= 2.0;
        if hi > 2.0 * max_s {
            return None;
        }
    }
    let mut lo = hi / 2.0;
    while hi / lo > 1.01 {
        let mid = (lo * hi).sqrt();
        if meets(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    (hi <= max_s).then_some(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GYR: (f64, f64) = (5.235_987_755_982_989e-4, 3.0e-6);
    const ACC: (f64, f64) = (80e-6 * 9.80665, 2.0e-5);

    #[test]
    fn the_bound_falls_as_one_over_root_length_once_the_record_is_long() {
        let b3 = k_sd_ln_bound(GYR.0, GYR.1, 3.0 * 3600.0).unwrap();
        let b12 = k_sd_ln_bound(GYR.0, GYR.1, 12.0 * 3600.0).unwrap();
        // the number of ordinates below the crossover grows as the length
        assert!((b3 / b12 - 2.0).abs() < 0.15, "{b3} {b12}");
        assert!((0.17..0.20).contains(&b3), "gyr 3 h: {b3}");
        let acc = k_sd_ln_bound(ACC.0, ACC.1, 3.0 * 3600.0).unwrap();
        assert!((0.075..0.095).contains(&acc), "acc 3 h: {acc}");
    }

    #[test]
    fn the_bound_depends_on_the_levels_only_through_their_ratio() {
        let a = k_sd_ln_bound(GYR.0, GYR.1, 5000.0).unwrap();
        let b = k_sd_ln_bound(7.0 * GYR.0, 7.0 * GYR.1, 5000.0).unwrap();
        assert!((a / b - 1.0).abs() < 1e-9, "{a} {b}");
        // a stronger walk against the same white noise is pinned better
        assert!(k_sd_ln_bound(GYR.0, 3.0 * GYR.1, 5000.0).unwrap() < a);
    }

    #[test]
    fn the_length_for_a_goal_is_where_the_bound_reaches_it() {
        let t = k_record_length_for(GYR.0, GYR.1, 0.10, 1e7).unwrap();
        let at = k_sd_ln_bound(GYR.0, GYR.1, t).unwrap();
        assert!(at <= 0.10 && at > 0.099, "{t} s: {at}");
        // 12 hours give 9.1 %, so 10 % takes a little less
        assert!((8.0 * 3600.0..12.0 * 3600.0).contains(&t), "{t}");
        assert_eq!(k_record_length_for(GYR.0, GYR.1, 0.10, 3600.0), None);
        assert_eq!(k_record_length_for(GYR.0, GYR.1, 0.0, 1e7), None);
    }

    #[test]
    fn bad_inputs_give_none() {
        assert_eq!(k_sd_ln_bound(0.0, 1.0, 1e4), None);
        assert_eq!(k_sd_ln_bound(1.0, -1.0, 1e4), None);
        assert_eq!(k_sd_ln_bound(1.0, 1.0, f64::NAN), None);
        assert_eq!(k_sd_ln_bound(1.0, 1.0, 3.0), None);
        assert_eq!(k_sd_ln_bound(f64::INFINITY, 1.0, 1e4), None);
    }
}
