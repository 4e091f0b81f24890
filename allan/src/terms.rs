//! IEEE Std 952 noise terms read from an Allan deviation curve ([`NoiseTerms`]): N (white rate
//! noise, u/√Hz, read at τ = 1 s), B (bias instability, u, with the τ where it was read) and K
//! (rate random walk, u/√s, read at τ = 3 s).
//!
//! By default N and K come from a whole-curve model of the Allan variance with a Gauss–Markov
//! bias ([`fit_variance_model_terms`], IEEE Std 952 Annex C); the local fits of a fixed slope
//! remain as the fallback and for `model_fit = false`. The method is described in
//! `docs/allan.md`.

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
    /// Read N and K from the whole-curve Allan variance model ([`fit_variance_model_terms`])
    /// instead of the local fixed-slope fits, which stay the fallback when the model lacks
    /// the term — except K where the model has a Gauss–Markov bias and no random walk (the
    /// curve's rise is the bias's flank: K is `None`). Default true: on generated records it
    /// recovers K better than the +½ fit, with or without a Gauss–Markov bias (figures in
    /// `EVALUATION.md`, from `filter-service/examples/allan_kstudy.rs`).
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
    // fits (N at τ = 1 s, K at τ = 3 s); the fit ranges become where each term dominates.
    // Where the model has a Gauss–Markov bias but no random walk, the rise of the curve is
    // the bias's flank and there is no K (the local +½ fit would read the flank).
    let model_opt = ModelFit {
        extra_max_tau_fraction: opt.b_max_tau_fraction,
        ..ModelFit::default()
    };
    if opt.model_fit
        && let Some(model) =
            fit_variance_model_terms(&taus[..n], &adev[..n], &m[..n], n_phase, &model_opt)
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
        } else if model.gauss_markov.is_some() {
            out.k = None;
            out.k_fit_taus_s = None;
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
/// equivalent degrees of freedom (Greenhall) combined over the model's terms at that τ,
/// with the model selection of [`fit_variance_model_terms`] (all terms, the Gauss–Markov one
/// included). Points with τ outside [`tau_lo`, `tau_hi`] (s) are left out. `None` if no point
/// is usable.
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
    /// Try a Gauss–Markov bias term. Default true.
    pub gauss_markov: bool,
    /// The flat term c₀ and the Gauss–Markov term must dominate the model at some τ up to
    /// this fraction of the record's length (as the B search of
    /// [`TermOptions::b_max_tau_fraction`]: longer τ have too few degrees of freedom to tell a
    /// flat part or a hump from a rising branch), and a Gauss–Markov term's peak (1.89·T) and
    /// twice its τ must lie there too. Default 0.1.
    pub extra_max_tau_fraction: f64,
}

impl Default for ModelFit {
    fn default() -> Self {
        Self {
            tau_lo: 0.0,
            tau_hi: f64::INFINITY,
            use_terms: [true; 4],
            gauss_markov: true,
            extra_max_tau_fraction: 0.1,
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
    /// 3-hour records of white noise plus rate random walk this gives a smaller error of K
    /// than the dominant term's edf, or than a bound on the cross term
    /// (σ⁴ / (Σ part/√edf)²), although the latter is closer to the simulated variances.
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

    /// The deviance of `model`: Σ edf/2·(r − ln r − 1), r = σ̂²/σ²_model, the negative
    /// chi-squared log-likelihood of the points (up to a constant), taken as independent.
    fn deviance(&self, model: &VarianceModel) -> f64 {
        let mut dev = 0.0;
        for (k, (&t, &y)) in self.taus.iter().zip(&self.y).enumerate() {
            let mu = model.avar(t);
            if mu.is_nan() || mu <= 0.0 {
                return f64::INFINITY;
            }
            let r = y / mu;
            dev += self.edf_of(k, model, t) / 2.0 * (r - r.ln() - 1.0);
        }
        dev
    }
}

/// Indices in [`VarianceModel::parts`]: white rate and rate random walk, the IEEE Std 952
/// N and K lines, are the base of every model; the others are extra terms.
const WHITE: usize = 1;
const FLAT: usize = 2;
const RRW: usize = 3;
const GM: usize = 4;

/// Correlation times tried for the Gauss–Markov term, per decade (8 gave the same errors of K
/// in `filter-service/examples/allan_kstudy.rs`, at twice the cost).
const GM_GRID_PER_DECADE: f64 = 4.0;

/// [`fit_variance_model`] with the options of [`ModelFit`]: only the power-law terms whose flag
/// in `use_terms` is set (the others are held at 0), τ within [`tau_lo`, `tau_hi`] s.
///
/// Model selection. The base model is white rate noise plus rate random walk (the N and K
/// lines); the extra terms — white phase c₋₂, the flat part c₀, and with `gauss_markov` a
/// Gauss–Markov bias of correlation time T on a log grid (4 per decade, from the shortest τ to
/// `extra_max_tau_fraction`/(2·1.89) of the record, the best T then refined between its grid
/// neighbours by golden section) — are tried in every combination, except that the candidates
/// with the Gauss–Markov term keep c₋₂ as chosen without it (a short-τ term, independent of
/// the bias; this halves the cost). Each candidate is fitted (iteratively reweighted
/// non-negative least squares) and admitted only if every term it keeps dominates the model
/// somewhere (IEEE Std 952's condition for reading a term: a region of its slope; a base term
/// that does not is dropped and the candidate refitted); the flat and Gauss–Markov terms must dominate at some τ up to
/// `extra_max_tau_fraction` of the record, and the flat term not at the longest τ (a flat
/// tail of a few degrees of freedom is the random walk's scatter, not a floor: read as a
/// floor, it took K to 0 in some generated records of white noise plus rate random walk).
/// The candidate kept minimises the quasi-likelihood criterion D/φ + 2·p: D the
/// deviance (Σ edf/2·(r − ln r − 1), the points taken as independent), φ = max(1, ρ/2) with ρ
/// the points per decade (neighbouring overlapping Allan variances are strongly correlated:
/// on white noise plus rate random walk, adding a spurious term lowers D by about ρ/2 times
/// what independent points would give), p the extra parameters (1 for c₋₂ and c₀, 2 for the
/// Gauss–Markov term); N and K are free. So an extra term must lower D by more than ρ per
/// parameter: at 10 points per decade 10, 20 for a Gauss–Markov bias.
///
/// How well it recovers K, against the exact maximum likelihood and without the Gauss–Markov
/// term, is measured by `filter-service/examples/allan_kstudy.rs` (results in
/// `EVALUATION.md`, § Allan deviation).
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
        extra_max_tau_fraction,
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
    let (t_first, t_last) = (data.taus[0], data.taus[data.taus.len() - 1]);
    let per_decade = if data.taus.len() > 1 && t_last > t_first {
        (data.taus.len() - 1) as f64 / (t_last / t_first).log10()
    } else {
        1.0
    };
    let phi = (per_decade / 2.0).max(1.0);
    let record_s = (n_phase.saturating_sub(1)) as f64 * t_first / m[idx[0]] as f64;
    let extra_tau_max = extra_max_tau_fraction * record_s;
    let rules = Admit {
        extra_tau_max,
        last_tau: t_last,
    };
    let t_hi = extra_tau_max / (2.0 * 1.89);
    let gm_grid: Vec<f64> = if gauss_markov && t_hi > t_first {
        let steps = ((t_hi / t_first).log10() * GM_GRID_PER_DECADE)
            .ceil()
            .max(1.0) as usize;
        (0..=steps)
            .map(|s| t_first * (t_hi / t_first).powf(s as f64 / steps as f64))
            .collect()
    } else {
        Vec::new()
    };
    // candidates without the Gauss–Markov term, every combination of c₋₂ and c₀; then with
    // it, c₋₂ as chosen so far (a short-τ term, independent of the bias) and c₀ or not
    let consider = |want_q: bool, want_f: bool, gm: Option<f64>| -> Option<(f64, VarianceModel)> {
        if (want_q && !use_terms[0]) || (want_f && !use_terms[FLAT]) {
            return None;
        }
        let active = [
            want_q,
            use_terms[WHITE],
            want_f,
            use_terms[RRW],
            gm.is_some(),
        ];
        let model = fit_admitted(&data, active, gm, &rules)?;
        let p = usize::from(want_q) + usize::from(want_f) + 2 * usize::from(gm.is_some());
        Some((data.deviance(&model) / phi + 2.0 * p as f64, model))
    };
    let mut best: Option<(f64, VarianceModel)> = None;
    for (want_q, want_f) in [(false, false), (true, false), (false, true), (true, true)] {
        keep_better(&mut best, consider(want_q, want_f, None));
    }
    let want_q = best.as_ref().is_some_and(|(_, m)| m.coef[0] > 0.0);
    for &t in &gm_grid {
        for want_f in [false, true] {
            keep_better(&mut best, consider(want_q, want_f, Some(t)));
        }
    }
    // the best correlation time between the grid's neighbours: golden-section search on ln T
    if let Some((_, bm)) = &best
        && let Some((_, t0)) = bm.gauss_markov
        && gm_grid.len() > 1
    {
        let (want_q, want_f) = (bm.coef[0] > 0.0, bm.coef[FLAT] > 0.0);
        let step = (gm_grid[1] / gm_grid[0]).ln();
        let (mut lo, mut hi) = (t0.ln() - step, (t0.ln() + step).min(t_hi.ln()));
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let mut eval = |x: f64| {
            let c = consider(want_q, want_f, Some(x.exp()));
            let score = c.as_ref().map_or(f64::INFINITY, |(s, _)| *s);
            keep_better(&mut best, c);
            score
        };
        let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (mut f1, mut f2) = (eval(x1), eval(x2));
        for _ in 0..6 {
            if f1 <= f2 {
                hi = x2;
                (x2, f2) = (x1, f1);
                x1 = hi - g * (hi - lo);
                f1 = eval(x1);
            } else {
                lo = x1;
                (x1, f1) = (x2, f2);
                x2 = lo + g * (hi - lo);
                f2 = eval(x2);
            }
        }
    }
    best.map(|(_, m)| m)
}

/// Keeps the candidate `c` (score, model) in `best` if its score is lower.
fn keep_better(best: &mut Option<(f64, VarianceModel)>, c: Option<(f64, VarianceModel)>) {
    if let Some((score, model)) = c
        && best.as_ref().is_none_or(|(b, _)| score < *b)
    {
        *best = Some((score, model));
    }
}

/// Where the extra terms must show (see [`fit_variance_model_terms`]).
struct Admit {
    /// The flat and Gauss–Markov terms must dominate at some τ up to this, s.
    extra_tau_max: f64,
    /// The longest τ of the curve, s: the flat term must not dominate there.
    last_tau: f64,
}

/// The fit of one candidate (the columns `active`, the Gauss–Markov term of correlation time
/// `gm`), or `None` if it is not admitted: an extra term (c₋₂, c₀, Gauss–Markov) fitted at 0
/// (the candidate without it is tried on its own) or not dominating where it must. A base term
/// (white rate, rate random walk) that dominates nowhere is dropped and the rest refitted.
fn fit_admitted(
    data: &FitData,
    mut active: [bool; 5],
    gm: Option<f64>,
    rules: &Admit,
) -> Option<VarianceModel> {
    loop {
        let model = fit_irls(data, active, gm)?;
        let present = |j: usize| {
            if j < 4 {
                model.coef[j] > 0.0
            } else {
                model.gauss_markov.is_some()
            }
        };
        if [0, FLAT, GM].iter().any(|&j| active[j] && !present(j)) {
            return None;
        }
        let mut dominates = [false; 5];
        let mut dominates_early = [false; 5];
        let mut share = [0.0f64; 5];
        let mut flat_at_end = false;
        for &t in &data.taus {
            let parts = model.parts(t);
            let top = parts.iter().cloned().fold(0.0, f64::max);
            let total: f64 = parts.iter().sum();
            if top <= 0.0 {
                continue;
            }
            for j in 0..5 {
                share[j] = share[j].max(parts[j] / total);
                if parts[j] > 0.0 && parts[j] >= top {
                    dominates[j] = true;
                    dominates_early[j] |= t <= rules.extra_tau_max;
                    flat_at_end |= j == FLAT && t >= rules.last_tau;
                }
            }
        }
        if flat_at_end
            || (present(FLAT) && !dominates_early[FLAT])
            || (present(GM) && !dominates_early[GM])
            || (present(0) && !dominates[0])
        {
            return None;
        }
        // a base term that is not seen: drop the least visible one and refit
        let unseen = [WHITE, RRW]
            .into_iter()
            .filter(|&j| present(j) && !dominates[j])
            .min_by(|&a, &b| share[a].total_cmp(&share[b]));
        match unseen {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{TauSpec, averaging_factors};

    const FS: f64 = 100.0;
    const SAMPLES: usize = 3 * 3600 * 100;

    /// The exact (noise-free) curve of `model` at 10 τ per decade over a 3-hour record.
    fn exact_curve(model: &VarianceModel) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
        let m = averaging_factors(&TauSpec::PerDecade(10), SAMPLES, FS).unwrap();
        let taus: Vec<f64> = m.iter().map(|&mj| mj as f64 / FS).collect();
        let adev = taus.iter().map(|&t| model.avar(t).sqrt()).collect();
        (taus, adev, m)
    }

    fn fit(model: &VarianceModel, opt: &ModelFit) -> VarianceModel {
        let (taus, adev, m) = exact_curve(model);
        fit_variance_model_terms(&taus, &adev, &m, SAMPLES + 1, opt).expect("a model")
    }

    /// The simulator's accelerometer: N 80 µg/√Hz, K 2e-5 m/s²/√s, and its 60 s Gauss–Markov
    /// bias of B = 40 µg (σ_GM = 0.664·B/0.6175).
    fn acc_levels(with_bias: bool) -> VarianceModel {
        let (n, k, b) = (80e-6 * 9.80665, 2e-5, 40e-6 * 9.80665);
        let sd = 0.664 * b / 0.6175;
        VarianceModel {
            coef: [0.0, n * n, 0.0, k * k / 3.0],
            gauss_markov: with_bias.then_some((sd * sd, 60.0)),
        }
    }

    #[test]
    fn white_noise_and_random_walk_need_no_extra_term() {
        let truth = acc_levels(false);
        let got = fit(&truth, &ModelFit::default());
        assert_eq!(got.gauss_markov, None, "{got:?}");
        assert_eq!((got.coef[0], got.coef[FLAT]), (0.0, 0.0), "{got:?}");
        assert!((got.n().unwrap() / truth.n().unwrap() - 1.0).abs() < 1e-3);
        assert!((got.k().unwrap() / truth.k().unwrap() - 1.0).abs() < 1e-2);
    }

    #[test]
    fn a_gauss_markov_flank_is_not_read_as_random_walk() {
        let truth = acc_levels(true);
        let got = fit(&truth, &ModelFit::default());
        let (var, t) = got.gauss_markov.expect("a Gauss–Markov term");
        assert!((t / 60.0 - 1.0).abs() < 0.1, "T {t}");
        assert!(
            (var / truth.gauss_markov.unwrap().0 - 1.0).abs() < 0.1,
            "{got:?}"
        );
        assert!(
            (got.k().unwrap() / truth.k().unwrap() - 1.0).abs() < 0.1,
            "{got:?}"
        );
        // without the term, the flank is read as rate random walk
        let without = fit(
            &truth,
            &ModelFit {
                gauss_markov: false,
                ..ModelFit::default()
            },
        );
        assert!(
            without.k().unwrap() > 2.0 * truth.k().unwrap(),
            "{without:?}"
        );
    }
}
