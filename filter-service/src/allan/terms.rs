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
//! By default N and K come from the whole-curve model σ²(τ) = c₋₂/τ² + N²/τ + c₀ + K²τ/3
//! ([`fit_variance_model`], IEEE Std 952 Annex C): weighted non-negative least squares on the
//! Allan variance, each point weighted by edf/(2σ⁴) (its chi-squared variance), iterated with
//! the model's σ² and the edf of the noise that dominates there. It uses every τ, so the
//! white part under the rising branch is accounted for instead of cut away. The local fits
//! (a fixed slope, each τ weighted by its equivalent degrees of freedom: the variance of ln σ̂
//! is about 1/(2·edf)) remain as the fallback and for `model_fit = false`.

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
    /// Read N and K from the whole-curve Allan variance model ([`fit_variance_model`]:
    /// σ² = c₋₂/τ² + N²/τ + c₀ + K²τ/3 by weighted non-negative least squares) instead of
    /// the local fixed-slope fits, which stay the fallback when the model lacks the term.
    /// Default true: over generated 3-hour records of white noise plus rate random walk it
    /// halves the error of K (see `examples/allan_kstudy.rs`).
    pub model_fit: bool,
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
            model_fit: true,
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
    /// The whole-curve variance model, if [`TermOptions::model_fit`] is set and it fitted.
    pub model: Option<VarianceModel>,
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
    // the whole-curve variance model, when asked for: its −½ and +½ lines replace the local
    // fits (N at τ = 1 s, K at τ = 3 s); the fit ranges become where each term dominates
    if opt.model_fit
        && let Some(model) =
            fit_variance_model(&taus[..n], &adev[..n], &m[..n], n_phase, 0.0, f64::INFINITY)
    {
        let dominated = |j: usize| -> Option<(f64, f64)> {
            let idx: Vec<usize> = (0..n)
                .filter(|&i| {
                    let parts = model.parts(taus[i]);
                    parts[j] > 0.0 && parts.iter().all(|&p| p <= parts[j])
                })
                .collect();
            Some((taus[*idx.first()?], taus[*idx.last()?]))
        };
        if let Some(nd) = model.n() {
            out.n = Some(nd);
            out.n_fit_taus_s = dominated(1);
        }
        if let Some(k) = model.k() {
            out.k = Some(k);
            out.k_fit_taus_s = dominated(3);
        }
        out.model = Some(model);
    }
    out
}

/// The exponents p of the power-law terms of the Allan variance model σ²(τ) = Σ c_p τ^p
/// fitted by [`fit_variance_model`]: −2 white phase/quantisation, −1 white rate (N²), 0
/// flicker rate ((0.664·B)², the flat part), +1 rate random walk (K²/3).
pub const MODEL_EXPONENTS: [i32; 4] = [-2, -1, 0, 1];

/// The Allan variance of a first-order Gauss–Markov process of unit variance and correlation
/// time `t_c` (s) at τ (s): (2·T/τ)·[1 − T/(2τ)·(3 − 4e^(−τ/T) + e^(−2τ/T))], u² per u²
/// (its series 2x/3 − x²/2, x = τ/T, for small x). It rises like a random walk for τ ≪ T,
/// peaks near τ = 1.89·T and falls like white noise beyond.
pub fn gauss_markov_avar(tau: f64, t_c: f64) -> f64 {
    let x = tau / t_c;
    if x < 1e-3 {
        return 2.0 * x / 3.0 - x * x / 2.0;
    }
    (2.0 / x) * (1.0 - (3.0 - 4.0 * (-x).exp() + (-2.0 * x).exp()) / (2.0 * x))
}

/// The Allan variance model σ²(τ) = c₋₂/τ² + c₋₁/τ + c₀ + c₁·τ + σ²_GM·GM(τ; T) (IEEE Std 952
/// Annex C, NIST SP1065 §5, with an optional Gauss–Markov bias), fitted to the whole curve
/// with non-negative coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VarianceModel {
    /// c_p for p = −2, −1, 0, +1 ([`MODEL_EXPONENTS`]), in u²·s^p (all ≥ 0).
    pub coef: [f64; 4],
    /// The Gauss–Markov term, if any: (its variance σ²_GM, u²; its correlation time T, s)
    /// (see [`gauss_markov_avar`]).
    pub gauss_markov: Option<(f64, f64)>,
}

impl VarianceModel {
    /// The terms' values at τ (s): the four power laws of [`MODEL_EXPONENTS`], then the
    /// Gauss–Markov term, u².
    pub fn parts(&self, tau: f64) -> [f64; 5] {
        let mut out = [0.0; 5];
        for (j, (&p, &c)) in MODEL_EXPONENTS.iter().zip(&self.coef).enumerate() {
            out[j] = c * tau.powi(p);
        }
        if let Some((v, t)) = self.gauss_markov {
            out[4] = v * gauss_markov_avar(tau, t);
        }
        out
    }

    /// The model's Allan variance at τ (s), u².
    pub fn avar(&self, tau: f64) -> f64 {
        self.parts(tau).iter().sum()
    }

    /// White-noise density N = √c₋₁, u/√Hz (σ of the −½ line at τ = 1 s). `None` if the
    /// term is absent.
    pub fn n(&self) -> Option<f64> {
        (self.coef[1] > 0.0).then(|| self.coef[1].sqrt())
    }

    /// Rate random walk K = √(3·c₁), u/√s (the +½ line σ = K·√(τ/3) read at τ = 3 s).
    /// `None` if the term is absent.
    pub fn k(&self) -> Option<f64> {
        (self.coef[3] > 0.0).then(|| (3.0 * self.coef[3]).sqrt())
    }

    /// The noise exponent α of the term that dominates the model at τ (s): 1 for τ^−2
    /// (flicker/white phase: the edf of α = 1 is the cautious one), 0, −1 (flicker, and the
    /// Gauss–Markov bias), −2.
    pub fn dominant_alpha(&self, tau: f64) -> i32 {
        let parts = self.parts(tau);
        let mut best = (0usize, -1.0f64);
        for (j, &v) in parts.iter().enumerate() {
            if v > best.1 {
                best = (j, v);
            }
        }
        [1, 0, -1, -2, -1][best.0]
    }
}

/// Non-negative least squares for a tiny basis (≤ 5 columns) from its weighted Gram matrix
/// `g` (k×k, row-major), `b` = Xᵀ W y and `yy` = yᵀ W y: every subset of the active columns
/// (`active`) is solved unconstrained and the feasible (all ≥ 0) solution with the smallest
/// weighted residual is kept, which is the exact NNLS optimum. Columns are pre-scaled by the
/// caller. `None` if nothing fits.
fn nnls_gram(g: &[[f64; 5]; 5], b: &[f64; 5], yy: f64, active: [bool; 5]) -> Option<[f64; 5]> {
    let mut best: Option<(f64, [f64; 5])> = None;
    for mask in 1u32..32 {
        let act: Vec<usize> = (0..5)
            .filter(|&j| mask & (1 << j) != 0 && active[j])
            .collect();
        if act.len() != mask.count_ones() as usize {
            continue;
        }
        let na = act.len();
        // Gaussian elimination with partial pivoting on the na×na system
        let mut a = [[0.0f64; 6]; 5];
        for (r, &jr) in act.iter().enumerate() {
            for (c, &jc) in act.iter().enumerate() {
                a[r][c] = g[jr][jc];
            }
            a[r][na] = b[jr];
        }
        let mut singular = false;
        for col in 0..na {
            let piv = (col..na)
                .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
                .unwrap_or(col);
            if a[piv][col].abs() <= 1e-12 || a[piv][col].is_nan() {
                singular = true;
                break;
            }
            a.swap(col, piv);
            for r in 0..na {
                if r != col {
                    let f = a[r][col] / a[col][col];
                    let pivot_row = a[col];
                    for (x, p) in a[r][col..=na].iter_mut().zip(&pivot_row[col..=na]) {
                        *x -= f * p;
                    }
                }
            }
        }
        if singular {
            continue;
        }
        let mut coef = [0.0f64; 5];
        for (r, &j) in act.iter().enumerate() {
            coef[j] = a[r][na] / a[r][r];
        }
        if coef.iter().any(|c| !c.is_finite() || *c < 0.0) {
            continue;
        }
        // weighted SSR = yᵀWy − 2 cᵀb + cᵀGc
        let mut ssr = yy;
        for i in 0..5 {
            ssr -= 2.0 * coef[i] * b[i];
            for j in 0..5 {
                ssr += coef[i] * g[i][j] * coef[j];
            }
        }
        if best.as_ref().is_none_or(|(s, _)| ssr < *s) {
            best = Some((ssr, coef));
        }
    }
    best.map(|(_, c)| c)
}

/// Fits the [`VarianceModel`] to an Allan deviation curve (`taus` s, `adev` u, averaging
/// factors `m`, `n_phase` = samples + 1) by iteratively reweighted non-negative least squares
/// on the Allan variance: each point is weighted by 1/Var(σ̂²) = edf/(2·σ²_model⁴), its
/// equivalent degrees of freedom (Greenhall) combined over the model's terms at that τ. Points with τ outside [`tau_lo`, `tau_hi`] (s) are left out. `None` if no point is
/// usable. See [`fit_variance_model_terms`].
pub fn fit_variance_model(
    taus: &[f64],
    adev: &[f64],
    m: &[usize],
    n_phase: usize,
    tau_lo: f64,
    tau_hi: f64,
) -> Option<VarianceModel> {
    fit_variance_model_terms(
        taus,
        adev,
        m,
        n_phase,
        &ModelFit {
            tau_lo,
            tau_hi,
            ..ModelFit::default()
        },
    )
}

/// Options of [`fit_variance_model_terms`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelFit {
    /// Shortest τ used, s. Default 0.
    pub tau_lo: f64,
    /// Longest τ used, s. Default ∞.
    pub tau_hi: f64,
    /// Which power-law terms of [`MODEL_EXPONENTS`] may be used. Default all.
    pub use_terms: [bool; 4],
    /// Try a Gauss–Markov bias term. Default false.
    pub gauss_markov: bool,
}

impl Default for ModelFit {
    fn default() -> Self {
        Self {
            tau_lo: 0.0,
            tau_hi: f64::INFINITY,
            use_terms: [true; 4],
            gauss_markov: false,
        }
    }
}

/// Points of a fit: their τ (s), observed σ² (u²) and degrees of freedom for α = 1, 0, −1, −2.
struct FitData {
    taus: Vec<f64>,
    y: Vec<f64>,
    edf: Vec<[f64; 4]>,
}

impl FitData {
    /// The degrees of freedom of point `k` under `model`: where several terms carry the
    /// variance, each term's estimate has variance 2·part²/edf of its own noise, and the
    /// sum's edf is σ⁴ / Σ part²/edf (the terms taken as independent). Over 200 generated
    /// 3-hour records this gives K 11.6 % mean |error|, the dominant term's edf 11.9 %.
    fn edf_of(&self, k: usize, model: &VarianceModel, tau: f64) -> f64 {
        let parts = model.parts(tau);
        let total: f64 = parts.iter().sum();
        let alpha_index = [0usize, 1, 2, 3, 2]; // τ⁻², τ⁻¹, flat, τ, Gauss–Markov
        let inv: f64 = parts
            .iter()
            .zip(alpha_index)
            .map(|(&p, a)| p * p / self.edf[k][a])
            .sum();
        if total > 0.0 && inv > 0.0 {
            total * total / inv
        } else {
            self.edf[k][1]
        }
    }
}

/// [`fit_variance_model`] with the options of [`ModelFit`]: only the power-law terms whose flag
/// in `use_terms` is set (the others are held at 0), τ within [`tau_lo`, `tau_hi`] s.
///
/// Term selection: a fitted term that dominates the model at none of the curve's τ is not
/// identified by the curve (it has no region of its slope, IEEE Std 952's condition for
/// reading it): the least visible such term is dropped and the model refitted, until every
/// term left dominates somewhere. With `gauss_markov`, a Gauss–Markov bias term is tried with
/// correlation times T
/// on a log grid (8 per decade, from the shortest τ to a twelfth of the record, so that its
/// peak at 1.89·T and the fall after it are on the curve); the model kept is the one of least
/// gamma deviance Σ edf/2·(y/μ − ln(y/μ) − 1) (the chi-squared likelihood of the points) plus
/// one per free parameter (T counts). It is off in [`fit_variance_model`]: on records of white
/// noise plus rate random walk alone, a Gauss–Markov term of long T mimics the random walk
/// and doubles the error of K (`examples/allan_kstudy.rs`); on records with a Gauss–Markov
/// bias it did not stop the bias's rising flank from being read as rate random walk either.
pub fn fit_variance_model_terms(
    taus: &[f64],
    adev: &[f64],
    m: &[usize],
    n_phase: usize,
    opt: &ModelFit,
) -> Option<VarianceModel> {
    let ModelFit {
        tau_lo,
        tau_hi,
        use_terms,
        gauss_markov,
    } = *opt;
    let idx: Vec<usize> = (0..taus.len().min(adev.len()).min(m.len()))
        .filter(|&i| adev[i].is_finite() && adev[i] > 0.0 && taus[i] >= tau_lo && taus[i] <= tau_hi)
        .collect();
    if idx.is_empty() {
        return None;
    }
    let data = FitData {
        taus: idx.iter().map(|&i| taus[i]).collect(),
        y: idx.iter().map(|&i| adev[i] * adev[i]).collect(),
        edf: idx
            .iter()
            .map(|&i| {
                [1, 0, -1, -2].map(|a| super::edf::edf_oadev(a, m[i], n_phase).unwrap_or(1.0))
            })
            .collect(),
    };
    let score = |model: &VarianceModel| -> f64 {
        let mut dev = 0.0;
        for (k, (&t, &y)) in data.taus.iter().zip(&data.y).enumerate() {
            let mu = model.avar(t);
            if mu.is_nan() || mu <= 0.0 {
                return f64::INFINITY;
            }
            let r = y / mu;
            let e = data.edf_of(k, model, t);
            dev += e / 2.0 * (r - r.ln() - 1.0);
        }
        let free =
            model.coef.iter().filter(|&&c| c > 0.0).count() + model.gauss_markov.map_or(0, |_| 2);
        dev + free as f64
    };
    let mut best = fit_pruned(&data, use_terms, None).map(|mdl| (score(&mdl), mdl));
    let record_s = (n_phase.saturating_sub(1)) as f64 * data.taus[0] / m[idx[0]] as f64;
    let (t_lo, t_hi) = (data.taus[0], record_s / 12.0);
    if gauss_markov && t_hi > t_lo {
        let steps = ((t_hi / t_lo).log10() * 8.0).ceil() as usize;
        for s in 0..=steps {
            let t_c = t_lo * (t_hi / t_lo).powf(s as f64 / steps.max(1) as f64);
            if let Some(mdl) = fit_pruned(&data, use_terms, Some(t_c)) {
                let sc = score(&mdl);
                if best.as_ref().is_none_or(|(b, _)| sc < *b) {
                    best = Some((sc, mdl));
                }
            }
        }
    }
    best.map(|(_, m)| m)
}

/// The fit with term selection (see [`fit_variance_model_terms`]) for one Gauss–Markov
/// correlation time `gm` (s) or none.
fn fit_pruned(data: &FitData, use_terms: [bool; 4], gm: Option<f64>) -> Option<VarianceModel> {
    let mut active = [
        use_terms[0],
        use_terms[1],
        use_terms[2],
        use_terms[3],
        gm.is_some(),
    ];
    loop {
        let model = fit_irls(data, active, gm)?;
        let mut share = [0.0f64; 5];
        let mut dominates = [false; 5];
        for &t in &data.taus {
            let parts = model.parts(t);
            let total: f64 = parts.iter().sum();
            if total.is_nan() || total <= 0.0 {
                continue;
            }
            let top = parts.iter().cloned().fold(0.0, f64::max);
            for j in 0..5 {
                share[j] = share[j].max(parts[j] / total);
                dominates[j] |= parts[j] > 0.0 && parts[j] >= top;
            }
        }
        let present = |j: usize| {
            if j < 4 {
                model.coef[j] > 0.0
            } else {
                model.gauss_markov.is_some()
            }
        };
        let drop = (0..5)
            .filter(|&j| present(j) && !dominates[j])
            .min_by(|&a, &b| share[a].total_cmp(&share[b]));
        match drop {
            Some(4) => return None, // this T's term is not seen: not a candidate
            Some(j) => active[j] = false,
            None => return Some(model),
        }
    }
}

/// One IRLS fit with the columns `active` (the four power laws, then the Gauss–Markov term
/// of correlation time `gm`).
fn fit_irls(data: &FitData, active: [bool; 5], gm: Option<f64>) -> Option<VarianceModel> {
    let n = data.y.len();
    let col = |j: usize, t: f64| -> f64 {
        if !active[j] {
            0.0
        } else if j < 4 {
            t.powi(MODEL_EXPONENTS[j])
        } else {
            gm.map_or(0.0, |tc| gauss_markov_avar(t, tc))
        }
    };
    let cols: Vec<[f64; 5]> = data
        .taus
        .iter()
        .map(|&t| [0, 1, 2, 3, 4].map(|j| col(j, t)))
        .collect();
    // start: white-rate degrees of freedom, observed variances
    let mut w: Vec<f64> = (0..n)
        .map(|k| data.edf[k][1] / (2.0 * data.y[k] * data.y[k]))
        .collect();
    let mut model = VarianceModel::default();
    for _ in 0..8 {
        // scaled weighted Gram matrix
        let mut scale = [0.0f64; 5];
        for (k, c) in cols.iter().enumerate() {
            for j in 0..5 {
                scale[j] += w[k] * c[j] * c[j];
            }
        }
        let scale = scale.map(|s| {
            if s > 0.0 && s.is_finite() {
                s.sqrt()
            } else {
                0.0
            }
        });
        let act = [0, 1, 2, 3, 4].map(|j| active[j] && scale[j] > 0.0);
        let mut g = [[0.0f64; 5]; 5];
        let mut b = [0.0f64; 5];
        let mut yy = 0.0;
        for (k, c) in cols.iter().enumerate() {
            let x = [0, 1, 2, 3, 4].map(|j| if act[j] { c[j] / scale[j] } else { 0.0 });
            for i in 0..5 {
                b[i] += w[k] * x[i] * data.y[k];
                for j in 0..5 {
                    g[i][j] += w[k] * x[i] * x[j];
                }
            }
            yy += w[k] * data.y[k] * data.y[k];
        }
        let coef = nnls_gram(&g, &b, yy, act)?;
        let coef = [0, 1, 2, 3, 4].map(|j| if act[j] { coef[j] / scale[j] } else { 0.0 });
        let next = VarianceModel {
            coef: [coef[0], coef[1], coef[2], coef[3]],
            gauss_markov: gm.filter(|_| coef[4] > 0.0).map(|t| (coef[4], t)),
        };
        let converged = next
            .coef
            .iter()
            .chain(next.gauss_markov.as_ref().map(|g| &g.0))
            .zip(
                model
                    .coef
                    .iter()
                    .chain(model.gauss_markov.as_ref().map(|g| &g.0)),
            )
            .all(|(a, b)| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()))
            && next.gauss_markov.is_some() == model.gauss_markov.is_some();
        model = next;
        if converged {
            break;
        }
        for (k, wk) in w.iter_mut().enumerate() {
            let t = data.taus[k];
            let s2 = model.avar(t);
            if s2 > 0.0 && s2.is_finite() {
                *wk = data.edf_of(k, &model, t) / (2.0 * s2 * s2);
            }
        }
    }
    Some(model)
}
