//! Scores of a filtered stream against truth: RMSE, lag by cross-correlation, 90 % rise time
//! on steps.

use serde::Serialize;

/// RMSE per axis (gyr x, y, z in rad/s, acc x, y, z in m/s²).
pub(crate) fn rmse(out: &[[f64; 6]], truth: &[[f64; 6]]) -> [f64; 6] {
    let mut sum = [0.0; 6];
    for (o, t) in out.iter().zip(truth) {
        for i in 0..6 {
            let e = o[i] - t[i];
            sum[i] += e * e;
        }
    }
    let n = out.len().min(truth.len()).max(1) as f64;
    sum.map(|s| (s / n).sqrt())
}

/// The mean of three axes.
pub(crate) fn mean3(v: &[f64]) -> f64 {
    v.iter().take(3).sum::<f64>() / 3.0
}

/// Lag of the output behind the truth, ms, per sensor.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub(crate) struct Lag {
    /// Delay that maximises the cross-correlation of output and truth, gyroscope axes
    /// pooled, ms.
    pub gyr: f64,
    /// The same for the accelerometer axes, ms.
    pub acc: f64,
    /// Median 90 % rise time after the truth's rate steps (gyroscope), ms; `null` without
    /// steps.
    pub rise_90_gyr: Option<f64>,
}

/// Largest delay searched, samples.
const MAX_LAG: usize = 100;

/// The delay (samples) in 0..=MAX_LAG maximising Σ (out[k+d] − mean)(truth[k] − mean) over
/// the axes `axes`.
fn xcorr_lag(out: &[[f64; 6]], truth: &[[f64; 6]], axes: std::ops::Range<usize>) -> usize {
    let n = out.len().min(truth.len());
    if n <= MAX_LAG + 1 {
        return 0;
    }
    let mean = |v: &[[f64; 6]], i: usize| v[..n].iter().map(|s| s[i]).sum::<f64>() / n as f64;
    let means: Vec<(f64, f64)> = axes
        .clone()
        .map(|i| (mean(out, i), mean(truth, i)))
        .collect();
    let mut best = (0, f64::NEG_INFINITY);
    for d in 0..=MAX_LAG {
        let mut c = 0.0;
        for (j, i) in axes.clone().enumerate() {
            let (mo, mt) = means[j];
            for k in 0..n - d {
                c += (out[k + d][i] - mo) * (truth[k][i] - mt);
            }
        }
        let c = c / (n - d) as f64;
        if c > best.1 {
            best = (d, c);
        }
    }
    best.0
}

/// Median 90 % rise time after steps of the gyroscope truth: a step is a jump of the truth
/// of more than `min_step` rad/s in one sample; the rise time is how long the output takes to
/// cover 90 % of the jump (from the level before it), capped at 0.5 s.
fn rise_time_ms(out: &[[f64; 6]], truth: &[[f64; 6]], rate_hz: f64, min_step: f64) -> Option<f64> {
    let cap = (0.5 * rate_hz) as usize;
    let mut times = Vec::new();
    for k in 1..truth.len().min(out.len()) {
        for i in 0..3 {
            let jump = truth[k][i] - truth[k - 1][i];
            if jump.abs() < min_step {
                continue;
            }
            let before = out[k - 1][i];
            let target = 0.9 * jump;
            let end = (k + cap).min(out.len());
            let reached = (k..end).find(|&j| (out[j][i] - before) * jump.signum() >= target.abs());
            let samples = reached.map_or(cap, |j| j - k + 1);
            times.push(samples as f64 * 1000.0 / rate_hz);
        }
    }
    if times.is_empty() {
        return None;
    }
    times.sort_by(f64::total_cmp);
    Some(times[times.len() / 2])
}

/// The lag figures of one output.
pub(crate) fn lag(out: &[[f64; 6]], truth: &[[f64; 6]], rate_hz: f64) -> Lag {
    let ms = 1000.0 / rate_hz;
    Lag {
        gyr: xcorr_lag(out, truth, 0..3) as f64 * ms,
        acc: xcorr_lag(out, truth, 3..6) as f64 * ms,
        rise_90_gyr: rise_time_ms(out, truth, rate_hz, 0.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_lag_and_rise_time_of_a_known_delay() {
        // truth: a step every 200 samples on gyr x; output: the truth delayed by 3 samples
        let truth: Vec<[f64; 6]> = (0..2000)
            .map(|k| {
                let v = if (k / 200) % 2 == 0 { 0.0 } else { 1.0 };
                [v, 0.0, 0.0, 0.5 * v, 0.0, 0.0]
            })
            .collect();
        let out: Vec<[f64; 6]> = (0..2000).map(|k| truth[k.max(3) - 3]).collect();
        let l = lag(&out, &truth, 100.0);
        assert_eq!(l.gyr, 30.0);
        assert_eq!(l.acc, 30.0);
        assert_eq!(l.rise_90_gyr, Some(40.0)); // reached at the 4th sample after the jump
        let r = rmse(&truth, &truth);
        assert_eq!(r, [0.0; 6]);
        let shifted: Vec<[f64; 6]> = truth
            .iter()
            .map(|t| [t[0] + 0.5, t[1], t[2], t[3], t[4], t[5] - 2.0])
            .collect();
        let r = rmse(&shifted, &truth);
        assert!((r[0] - 0.5).abs() < 1e-12 && (r[5] - 2.0).abs() < 1e-12);
    }
}
