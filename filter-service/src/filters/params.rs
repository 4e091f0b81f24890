//! The parameters of one triad resolved at a stream rate: every derived default filled in
//! (`docs/msharkf.md` §Parameters).

use crate::config::{InitialState, NoiseEstimator, QEstimator, Statistic, TriadParams};

/// Allan-deviation peak of a first-order Gauss–Markov process of unit σ (at τ ≈ 1.89·τ_c).
/// The simulator scales its bias so that this peak reads 0.664·B; the default `q_b` inverts
/// that scaling.
pub const GM_ALLAN_PEAK: f64 = 0.6184;

/// The flat part of an Allan deviation plot of bias instability B reads 0.664·B (IEEE 952).
pub const BI_ALLAN_FACTOR: f64 = 0.664;

/// One triad's parameters at one stream rate; units `u` are the signal's (rad/s or m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriadResolved {
    /// Stream rate f_s the per-sample values refer to, Hz.
    pub rate_hz: f64,
    /// Largest plausible |value|, u (beyond: treated as non-finite).
    pub max_abs: f64,
    /// Measurement noise R0, u².
    pub r0: f64,
    /// Process noise of `a` per sample at f_s, u².
    pub q_a: f64,
    /// Process noise of `b` per sample at f_s, u².
    pub q_b: f64,
    /// Bias correlation rate β, 1/s.
    pub beta: f64,
    /// Initial covariance P0 = p0·I, u².
    pub p0: f64,
    /// Initial state.
    pub x0: InitialState,
    /// Forgetting factor of R̂ (and r̂), dimensionless.
    pub b: f64,
    /// Lower threshold of the three-segment factor, dimensionless.
    pub c0: f64,
    /// Upper threshold of the three-segment factor, dimensionless.
    pub c1: f64,
    /// Smallest adaptive factor, dimensionless.
    pub alpha_min: f64,
    /// Lower clamp of R̂, u².
    pub r_min: f64,
    /// Upper clamp of R̂, u².
    pub r_max: f64,
    /// The robust statistic.
    pub statistic: Statistic,
    /// Weight λ of the newest sample in the running mean of t².
    pub statistic_memory: f64,
    /// Whether Q̂ adapts (shakf, msharkf).
    pub adapt_q: bool,
    /// Forgetting factor of Q̂ (and q̂), dimensionless.
    pub b_q: f64,
    /// Upper clamp of Q̂_aa, u².
    pub q_a_max: f64,
    /// Upper clamp of Q̂_bb, u².
    pub q_b_max: f64,
    /// Ratio of mean v² to mean c above which Q̂_aa grows, dimensionless.
    pub q_trigger: f64,
    /// Fraction of the innovation-variance excess added to Q̂_aa per sample, dimensionless.
    pub q_gain: f64,
    /// Whether the noise means q̂, r̂ are estimated (shakf, msharkf).
    pub estimate_means: bool,
    /// Where msharkf's R̂ comes from.
    pub noise_estimator: NoiseEstimator,
    /// How msharkf adapts Q̂_aa.
    pub q_estimator: QEstimator,
    /// Short scoring memory of the bank, s.
    pub risk_window_s: f64,
    /// Long scoring memory of the bank, s.
    pub risk_long_window_s: f64,
    /// Admission margin of the short-window score, fraction of R̂.
    pub risk_margin: f64,
}

impl TriadResolved {
    /// Fills the derived defaults of `p` at `rate_hz` (which must be positive and finite):
    /// r0 = N²·f_s; q_a = K²/f_s; β = 1/τ_c; q_b = σ_b²·(1 − φ²) with
    /// σ_b = 0.664·B/[`GM_ALLAN_PEAK`] and φ = 1 − β/f_s (clamped to [0, 1]); p0 = r0.
    pub fn resolve(p: &TriadParams, rate_hz: f64) -> Self {
        let r0 = p.r0.unwrap_or(p.noise_density * p.noise_density * rate_hz);
        let q_a = p
            .q_a
            .unwrap_or(p.rate_random_walk * p.rate_random_walk / rate_hz);
        let beta = p.beta.unwrap_or(1.0 / p.bias_corr_time_s);
        let q_b = p.q_b.unwrap_or_else(|| {
            let sigma = BI_ALLAN_FACTOR * p.bias_instability / GM_ALLAN_PEAK;
            let phi = (1.0 - beta / rate_hz).clamp(0.0, 1.0);
            sigma * sigma * (1.0 - phi * phi)
        });
        Self {
            rate_hz,
            max_abs: p.max_abs,
            r0,
            q_a,
            q_b,
            beta,
            p0: p.p0.unwrap_or(r0),
            x0: p.x0,
            b: p.b,
            c0: p.c0,
            c1: p.c1,
            alpha_min: p.alpha_min,
            r_min: p.r_min_factor * r0,
            r_max: p.r_max_factor * r0,
            statistic: p.statistic,
            statistic_memory: p.statistic_memory,
            adapt_q: p.adapt_q,
            b_q: p.b_q,
            q_a_max: p.q_max_factor * q_a,
            q_b_max: p.q_max_factor * q_b,
            q_trigger: p.q_trigger,
            q_gain: p.q_gain,
            estimate_means: p.estimate_means,
            noise_estimator: p.noise_estimator,
            q_estimator: p.q_estimator,
            risk_window_s: p.risk_window_s,
            risk_long_window_s: p.risk_long_window_s,
            risk_margin: p.risk_margin,
        }
    }
}
