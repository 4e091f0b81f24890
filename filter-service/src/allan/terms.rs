//! IEEE Std 952 noise terms read from an Allan deviation curve.
//!
//! - N (white rate noise: angle random walk of a gyroscope, velocity random walk of an
//!   accelerometer), u/√Hz: a line of slope −½ fitted where the curve's local slope is ≈ −½,
//!   read at τ = 1 s (σ = N/√τ).
//! - B (bias instability), u: the σ of the flat part divided by 0.664 (σ = 0.664·B for flicker
//!   rate noise), and the τ where it was read.
//! - K (rate random walk), u/√s: a line of slope +½ fitted where the local slope is ≈ +½, read
//!   at τ = 3 s (σ = K·√(τ/3)).
//!
//! The fits use a fixed slope and weight each τ by its equivalent degrees of freedom (the
//! variance of ln σ̂ is about 1/(2·edf)), so the many-sample short τ dominate N and the
//! long-τ scatter is averaged for K.

use super::AllanError;

/// The IEEE Std 952 flicker-floor factor: σ_flat = 0.664·B (√(2 ln 2/π)).
pub const FLICKER_FACTOR: f64 = 0.664;

/// Where a term's line is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum FitRange {
    /// Where the local slope is within the tolerance of the line's slope (see
    /// [`TermOptions`]).
    #[default]
    Auto,
    /// Every τ within [lo, hi], s.
    Taus(f64, f64),
}

/// How the noise terms are read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TermOptions {
    /// Width of the window for the local log–log slope: ± this many decades of τ. Default
    /// 0.25.
    pub slope_window_decades: f64,
    /// Region of the N fit. Default [`FitRange::Auto`]: the shortest-τ run of points whose
    /// local slope is within `n_slope_tol` of −½.
    pub n_range: FitRange,
    /// Tolerance on the slope for the automatic N region. Default 0.1.
    pub n_slope_tol: f64,
    /// Region of the K fit. Default [`FitRange::Auto`]: from the first τ beyond B_τ where
    /// the local slope is above ½ − `k_slope_tol` and the white-noise line N/√τ carries
    /// under half the variance, to the longest τ; the white part N²/τ is subtracted from σ²
    /// before the fit. Without N: the longest-τ run of points whose local slope is within
    /// `k_slope_tol` of +½.
    pub k_range: FitRange,
    /// Tolerance on the slope for the automatic K region. Default 0.25.
    pub k_slope_tol: f64,
    /// The flat part for B is the longest (in log τ) run of points with |local slope| within
    /// this tolerance. B_τ is the top of the highest hump (slope rising then falling) inside
    /// a flat run — a Gauss–Markov bias, whose flat part is its peak — or else the minimum of
    /// the widest flat run (the IEEE Std 952 reading, min σ / 0.664, for the valley between
    /// the white-noise and rate-random-walk branches). Without a flat part, the curve's
    /// minimum. Default 0.1.
    pub flat_slope_tol: f64,
    /// B is searched among τ up to this fraction of the record's length (longer τ have too
    /// few degrees of freedom to call a run of points flat). Default 0.1.
    pub b_max_tau_fraction: f64,
}

impl Default for TermOptions {
    fn default() -> Self {
        Self {
            slope_window_decades: 0.25,
            n_range: FitRange::Auto,
            n_slope_tol: 0.1,
            k_range: FitRange::Auto,
            k_slope_tol: 0.25,
            flat_slope_tol: 0.1,
            b_max_tau_fraction: 0.1,
        }
    }
}

impl TermOptions {
    /// Checks the values' ranges.
    pub fn validate(&self) -> Result<(), AllanError> {
        let bad = |name, reason: String| Err(AllanError::BadOption { name, reason });
        if !(self.slope_window_decades > 0.0 && self.slope_window_decades <= 2.0) {
            return bad(
                "slope_window_decades",
                format!("{} not in (0, 2]", self.slope_window_decades),
            );
        }
        for (name, v) in [
            ("n_slope_tol", self.n_slope_tol),
            ("k_slope_tol", self.k_slope_tol),
            ("flat_slope_tol", self.flat_slope_tol),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(name, format!("{v} not in (0, 1]"));
            }
        }
        if !(self.b_max_tau_fraction > 0.0 && self.b_max_tau_fraction <= 0.5) {
            return bad(
                "b_max_tau_fraction",
                format!("{} not in (0, 0.5]", self.b_max_tau_fraction),
            );
        }
        for (name, r) in [("n_range", self.n_range), ("k_range", self.k_range)] {
            if let FitRange::Taus(lo, hi) = r
                && !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo)
            {
                return bad(name, format!("[{lo}, {hi}] s is not a range of positive τ"));
            }
        }
        Ok(())
    }
}

/// The terms and where they were read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NoiseTerms {
    /// White-noise density N, u/√Hz.
    pub n: Option<f64>,
    /// The τ range [lo, hi] of the N fit, s.
    pub n_fit_taus_s: Option<(f64, f64)>,
    /// Bias instability B, u.
    pub b: Option<f64>,
    /// The τ where B was read, s.
    pub b_tau_s: Option<f64>,
    /// Rate random walk K, u/√s.
    pub k: Option<f64>,
    /// The τ range [lo, hi] of the K fit, s.
    pub k_fit_taus_s: Option<(f64, f64)>,
}

/// The local log–log slope d ln σ / d ln τ at each τ: the least-squares slope over the points
/// within ± `window_decades` of it (at least its two neighbours). NaN where fewer than two
/// points are available.
pub fn local_slopes(taus: &[f64], adev: &[f64], window_decades: f64) -> Vec<f64> {
    let lt: Vec<f64> = taus.iter().map(|t| t.log10()).collect();
    let ls: Vec<f64> = adev.iter().map(|s| s.log10()).collect();
    let n = lt.len();
    (0..n)
        .map(|i| {
            let mut lo = i;
            while lo > 0 && lt[i] - lt[lo - 1] <= window_decades {
                lo -= 1;
            }
            let mut hi = i;
            while hi + 1 < n && lt[hi + 1] - lt[i] <= window_decades {
                hi += 1;
            }
            lo = lo.min(i.saturating_sub(1));
            hi = hi.max((i + 1).min(n - 1));
            let pts = lo..=hi;
            let cnt = (hi - lo + 1) as f64;
            if cnt < 2.0 {
                return f64::NAN;
            }
            let mx = pts.clone().map(|j| lt[j]).sum::<f64>() / cnt;
            let my = pts.clone().map(|j| ls[j]).sum::<f64>() / cnt;
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for j in pts {
                sxy += (lt[j] - mx) * (ls[j] - my);
                sxx += (lt[j] - mx) * (lt[j] - mx);
            }
            if sxx > 0.0 && sxy.is_finite() {
                sxy / sxx
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// Maximal runs [start, end] of consecutive indices satisfying `pred`.
fn runs(n: usize, pred: impl Fn(usize) -> bool) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for i in 0..n {
        match (pred(i), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i - 1));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, n - 1));
    }
    out
}

/// Fits ln σ = c + slope·ln τ with the slope fixed, weights `w`, over indices `idx`; returns
/// e^c (σ of the line at τ = 1 s).
fn fixed_slope_fit(
    taus: &[f64],
    adev: &[f64],
    w: &[f64],
    slope: f64,
    idx: impl Iterator<Item = usize>,
) -> Option<f64> {
    let (mut sw, mut swy) = (0.0, 0.0);
    for i in idx {
        if adev[i] > 0.0 && adev[i].is_finite() && w[i] > 0.0 && w[i].is_finite() {
            sw += w[i];
            swy += w[i] * (adev[i].ln() - slope * taus[i].ln());
        }
    }
    (sw > 0.0).then(|| (swy / sw).exp())
}

/// Reads N, B and K from a curve (`taus` s, `adev` u, averaging factors `m`) and its local
/// slopes `slopes` (see [`local_slopes`]); `record_s` is the record's length, s. Each fit
/// weights its points by the degrees of freedom of the noise its line stands for (white rate
/// for N, random-walk rate for K), not by those of the auto-identified noise.
pub fn noise_terms(
    taus: &[f64],
    adev: &[f64],
    m: &[usize],
    slopes: &[f64],
    record_s: f64,
    opt: &TermOptions,
) -> NoiseTerms {
    let n = taus.len().min(adev.len()).min(m.len()).min(slopes.len());
    let mut out = NoiseTerms::default();
    if n == 0 {
        return out;
    }
    let fs = m[0] as f64 / taus[0];
    let n_phase = (record_s * fs).round() as usize + 1;
    let weights = |alpha: i32| -> Vec<f64> {
        m[..n]
            .iter()
            .map(|&mj| super::edf::edf_oadev(alpha, mj, n_phase).unwrap_or(0.0))
            .collect()
    };
    let w_white = weights(0);
    let w_rrw = weights(-2);
    let in_range = |lo: f64, hi: f64| -> Vec<(usize, usize)> {
        runs(n, |i| {
            taus[i] >= lo * (1.0 - 1e-12) && taus[i] <= hi * (1.0 + 1e-12)
        })
    };
    // N: slope −½, read at τ = 1 s
    let n_run = match opt.n_range {
        FitRange::Auto => runs(n, |i| (slopes[i] + 0.5).abs() <= opt.n_slope_tol)
            .into_iter()
            .next(),
        FitRange::Taus(lo, hi) => in_range(lo, hi).into_iter().next(),
    };
    if let Some((a, b)) = n_run {
        out.n = fixed_slope_fit(taus, adev, &w_white, -0.5, a..=b);
        out.n_fit_taus_s = out.n.map(|_| (taus[a], taus[b]));
    }
    // B: the flat part, among the τ up to `b_max_tau_fraction` of the record
    let t_max = opt.b_max_tau_fraction * record_s;
    let flat = runs(n, |i| {
        slopes[i].abs() <= opt.flat_slope_tol && taus[i] <= t_max
    });
    // a hump (slope + then −) inside a flat run is a Gauss–Markov bias: read its top;
    // otherwise the widest flat run's minimum (the valley of IEEE Std 952)
    let hump = flat
        .iter()
        .filter_map(|&(a, b)| {
            let top = (a..=b).max_by(|&i, &j| adev[i].total_cmp(&adev[j]))?;
            let rises = (a..top).any(|i| slopes[i] > 0.0) || (top > 0 && slopes[top - 1] > 0.0);
            let falls = (top + 1..=b).any(|i| slopes[i] < 0.0);
            (rises && falls && top > a && top < b).then_some(top)
        })
        .max_by(|&i, &j| adev[i].total_cmp(&adev[j]));
    let widest = flat.iter().copied().max_by(|x, y| {
        let wx = taus[x.1].ln() - taus[x.0].ln();
        let wy = taus[y.1].ln() - taus[y.0].ln();
        wx.total_cmp(&wy)
    });
    let at = match (hump, widest) {
        (Some(top), _) => Some(top),
        (None, Some((a, b))) => (a..=b).min_by(|&i, &j| adev[i].total_cmp(&adev[j])),
        // no flat part: the curve's minimum (a bound, the curve may still be falling)
        (None, None) => (0..n)
            .filter(|&i| adev[i].is_finite() && taus[i] <= t_max)
            .min_by(|&i, &j| adev[i].total_cmp(&adev[j])),
    };
    if let Some(i) = at {
        out.b = Some(adev[i] / FLICKER_FACTOR);
        out.b_tau_s = Some(taus[i]);
    }
    // K: slope +½, σ = K·√(τ/3): the line's value at τ = 1 s is K/√3
    let sqrt3 = 3f64.sqrt();
    let k_run = match (opt.k_range, out.n) {
        (FitRange::Taus(lo, hi), _) => in_range(lo, hi)
            .into_iter()
            .next_back()
            .map(|r| (r, adev.to_vec())),
        (FitRange::Auto, Some(nd)) => {
            // the rising branch beyond the flat part, where white noise carries under half
            // the variance, to the longest τ; the white part N²/τ is subtracted first
            // (a valley's B_τ bounds the start: before it, the flat part would bias K up)
            let start = if hump.is_none() {
                out.b_tau_s.unwrap_or(0.0)
            } else {
                0.0
            };
            let resid: Vec<f64> = (0..n)
                .map(|i| {
                    let r = adev[i] * adev[i] - nd * nd / taus[i];
                    if r > 0.0 { r.sqrt() } else { f64::NAN }
                })
                .collect();
            runs(n, |i| {
                taus[i] >= start
                    && nd * nd / taus[i] < 0.5 * adev[i] * adev[i]
                    && slopes[i] > 0.5 - opt.k_slope_tol
            })
            .first()
            .map(|&(a, _)| ((a, n - 1), resid))
            .or_else(|| {
                runs(n, |i| (slopes[i] - 0.5).abs() <= opt.k_slope_tol)
                    .into_iter()
                    .next_back()
                    .map(|r| (r, adev.to_vec()))
            })
        }
        (FitRange::Auto, None) => runs(n, |i| (slopes[i] - 0.5).abs() <= opt.k_slope_tol)
            .into_iter()
            .next_back()
            .map(|r| (r, adev.to_vec())),
    };
    if let Some(((a, b), curve)) = k_run {
        out.k = fixed_slope_fit(taus, &curve, &w_rrw, 0.5, a..=b).map(|c| c * sqrt3);
        out.k_fit_taus_s = out.k.map(|_| (taus[a], taus[b]));
    }
    out
}
