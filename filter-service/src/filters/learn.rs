//! What msharkf learns from the data beside the paper's recursions (`docs/msharkf.md`
//! §Learning the noise and the process noise):
//!
//! - **The measurement noise R̂**, from where motion is not. White noise is flat up to
//!   Nyquist; a platform's motion lives at low frequencies and its vibration in bands. The
//!   third difference Δ³z (normalised to unit white-noise gain, /√20) removes a signal's
//!   value, slope and curvature, and passes white noise unchanged; its lag-2 form (zeros at
//!   DC and at Nyquist, peak at f_s/4) does the same for a different band. Their power is
//!   a plain mean over the first 15 residuals, then the median of those so far, then tracked
//!   as a median (a quantile tracker: impacts and heel strikes move a median, not a mean).
//! - Beside them, a **spectral floor**: every 64 samples a Hann-windowed periodogram over
//!   f_s/16 – f_s/2; each bin enters a forgetting mean (clipped at 3× it), and the floor is
//!   the band's lower quartile of those means, corrected for its bias (a quarter of the band
//!   free of vibration is enough). R̂ is the smaller of the differences and the floor: the
//!   differences are fooled by lines, the periodogram by steps, not both by the same motion.
//!   Before the first block R̂ is at most the prior R0; while the floor has at most four
//!   blocks, R̂ is the floor alone (the smaller of two noisy estimates is biased low),
//!   unless it is more than twice the differences' estimate (motion fills its band).
//! - **The process noise Q̂_aa**, from a bank of fixed-gain smoothers run beside the filter,
//!   one per smoothing time constant τ_j. Each is scored by its estimated mean-square error,
//!   the unbiased risk (z − y_j)² + 2·R̂·K_j (Mallows' C_p, Stein's unbiased risk estimate),
//!   over two exponential windows: a short one (seconds) that sees a lag at once, and a long
//!   one (a minute) that resolves the small differences between long smoothers at rest. A
//!   smoother is admitted while its short-window score is within a margin of the best one's;
//!   among the admitted, the best long-window score wins, and Q̂_aa is the process noise whose
//!   steady-state gain is that smoother's. So the filter gives up smoothing as soon as a
//!   motion makes it cost accuracy, and at rest it smooths as long as the data supports.

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};
use std::sync::Arc;

/// Smoothing time constants of the bank, s (0: the raw measurement).
pub const BANK_TAU_S: [f64; BANK] = [
    0.0, 0.005, 0.02, 0.08, 0.32, 1.28, 5.12, 20.48, 81.92, 327.68,
];
/// The short window's admission margin while it is young: this many times R̂/√n beside
/// the margin, for n samples scored.
const YOUNG_MARGIN: f64 = 2.0;
/// Difference residuals that set R̂ (their mean, then their median) before the quantile
/// tracker takes over.
const NOISE_YOUNG: u32 = 256;
/// From this many difference residuals on, R̂ is their median (at 16, 32, … and at
/// [`NOISE_YOUNG`]), not their mean.
const YOUNG_MEDIAN_FIRST: usize = 16;
/// Weight of R̂'s prior in the plain mean, samples.
const NOISE_PRIOR: f64 = 8.0;
/// The bank holds its longest smoother while fewer than 1/this samples are scored (as long
/// as R̂ is still young).
const WARM_WEIGHT: f64 = 1.0 / BLOCK as f64;
/// While the short window is young (n samples scored), the newest sample weighs this many
/// times 1/n.
const YOUNG_RECENCY: f64 = 2.0;
/// Number of smoothers in the bank.
pub const BANK: usize = 10;
/// 1 / median of χ²₁ (the median of d² is 0.4549 σ² for white noise d).
const CHI2_1_MEDIAN_INV: f64 = 1.0 / 0.454_936;
/// Smallest relative step of the median tracker.
const MEDIAN_STEP_MIN: f64 = 1e-3;
/// Q/R of the raw member (gain 1), dimensionless: large enough that the filter follows; the
/// largest Q̂_aa/R̂ the bank sets.
pub const RAW_Q_OVER_R: f64 = 1e3;

/// Block length of the spectral floor, samples.
pub(crate) const BLOCK: usize = 64;
/// First periodogram bin of the spectral floor's band (f_s/16: below it motion lives).
const BAND_FIRST: usize = BLOCK / 16;
/// Bins of the band, f_s/16 up to (not including) Nyquist.
pub(crate) const BAND: usize = BLOCK / 2 - BAND_FIRST;
/// Weight of a new block in the per-bin means of the floor (once 1/blocks is below it).
const BLOCK_WEIGHT: f64 = 1.0 / 32.0;
/// While the floor is young it stands alone unless it is more than this many times the
/// differences' estimate: then motion fills its band, and the differences are the lower bound.
const FLOOR_TRUST: f64 = 2.0;
/// Blocks before the floor counts towards R̂; they enter the per-bin means unclipped.
const YOUNG_BLOCKS: u32 = 4;
/// The floor is this quantile of the band's per-bin means: a quarter of the band free of
/// vibration is enough.
const FLOOR_QUANTILE: usize = BAND / 4;
/// The standard normal's quantile at [`FLOOR_QUANTILE`]/[`BAND`] (25 %), for the bias of a low
/// quantile of per-bin means that each scatter by 1/√M around the noise level.
const Z_QUARTER: f64 = 0.674;

/// Constants of the spectral floor: the Hann window and the planned real FFT of a block.
#[derive(Clone)]
pub(crate) struct SpectralConsts {
    hann: [f64; BLOCK],
    /// Σ w².
    hann_power: f64,
    /// The forward real FFT of [`BLOCK`] samples (`realfft`, planned once).
    fft: Arc<dyn RealToComplex<f64>>,
}

impl std::fmt::Debug for SpectralConsts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpectralConsts")
            .field("block", &BLOCK)
            .field("hann_power", &self.hann_power)
            .finish_non_exhaustive()
    }
}

impl SpectralConsts {
    /// The window and the plan.
    pub(crate) fn new() -> Self {
        let n = BLOCK as f64;
        let hann: [f64; BLOCK] = std::array::from_fn(|i| {
            0.5 * (1.0 - (2.0 * std::f64::consts::PI * i as f64 / n).cos())
        });
        Self {
            hann_power: hann.iter().map(|w| w * w).sum(),
            hann,
            fft: RealFftPlanner::<f64>::new().plan_fft_forward(BLOCK),
        }
    }

    /// The periodogram of a block over the band, scaled so that white noise of variance R
    /// reads R in every bin on average, u²; `None` if the FFT refuses its buffers (it cannot
    /// with these lengths).
    #[cold]
    fn band(&self, block: &[f64; BLOCK]) -> Option<[f64; BAND]> {
        let mean = block.iter().sum::<f64>() / BLOCK as f64;
        let mut windowed: [f64; BLOCK] = std::array::from_fn(|i| (block[i] - mean) * self.hann[i]);
        let mut spectrum = [Complex::new(0.0, 0.0); BLOCK / 2 + 1];
        let mut scratch = [Complex::new(0.0, 0.0); BLOCK];
        let scratch = scratch.get_mut(..self.fft.get_scratch_len())?;
        self.fft
            .process_with_scratch(&mut windowed, &mut spectrum, scratch)
            .ok()?;
        Some(std::array::from_fn(|j| {
            spectrum[BAND_FIRST + j].norm_sqr() / self.hann_power
        }))
    }
}

impl Default for SpectralConsts {
    fn default() -> Self {
        Self::new()
    }
}

/// The bank's constants at one stream rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BankConsts {
    /// Gain K_j = 1/(1 + τ_j f_s).
    pub k: [f64; BANK],
    /// Weight of the newest sample in the short-window scores.
    pub w_short: f64,
    /// Weight of the newest sample in the long-window scores.
    pub w_long: f64,
    /// Admission margin of the short-window score, fraction of R̂.
    pub margin: f64,
    /// Each smoother's score on white noise at its gain K_j, in units of R: the mean squared
    /// residual 2(1 − K)²/(2 − K) plus 2K. The long window's prior.
    pub white: [f64; BANK],
}

/// `x` limited to [`lo`, `hi`] by two selects, which compile to plain `maxsd`/`minsd` where
/// `f64::max`/`min` need a NaN fix-up: a NaN maps to `lo`, as with `x.max(lo).min(hi)`.
#[inline(always)]
pub(crate) fn clamp_sel(x: f64, lo: f64, hi: f64) -> f64 {
    let x = if x > lo { x } else { lo };
    if x < hi { x } else { hi }
}

/// The smaller of `a` and `b` by a select (`b` if `a` is NaN).
#[inline(always)]
fn min_sel(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// Q/R whose steady-state local-level gain is `k`: K²/(1 − K), at most [`RAW_Q_OVER_R`].
#[inline]
pub(crate) fn q_over_r(k: f64) -> f64 {
    // both sides computed, so that the choice is a select (k = 1, the raw smoother, and a
    // long one alternate as data)
    let below = 1.0 - k;
    let q = min_sel(k * k / below, RAW_Q_OVER_R);
    if below > 0.0 { q } else { RAW_Q_OVER_R }
}

impl BankConsts {
    /// The bank at `rate_hz`, scored over `window_s` (short) and `long_window_s`, admitting
    /// smoothers within `margin`·R̂ of the best short-window score.
    pub(crate) fn new(rate_hz: f64, window_s: f64, long_window_s: f64, margin: f64) -> Self {
        let k = BANK_TAU_S.map(|t| 1.0 / (1.0 + t * rate_hz));
        let weight = |win: f64| 1.0 / (rate_hz * win).max(1.0);
        Self {
            k,
            w_short: weight(window_s),
            w_long: weight(long_window_s.max(window_s)),
            margin,
            white: k.map(|k| 2.0 * (1.0 - k) * (1.0 - k) / (2.0 - k) + 2.0 * k),
        }
    }
}

/// The learning state of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Learner {
    /// Past measurements z_{k−1} … z_{k−6}, u.
    hist: [f64; 6],
    /// How many of `hist` hold a measurement of the current run (≤ 6).
    filled: u8,
    /// The configured noise R0, u²: R̂'s ceiling until the spectral floor has a block.
    prior: f64,
    /// Noise power of the two difference residuals, u².
    pub power: [f64; 2],
    /// Difference residuals seen since the start (the first [`NOISE_YOUNG`] set the level
    /// directly).
    diff_n: u32,
    /// The young residuals d² of both bands (the first [`NOISE_YOUNG`]), u².
    young_d2: [[f64; NOISE_YOUNG as usize]; 2],
    /// The smoothers' outputs, u.
    y: [f64; BANK],
    /// Their short-window scores (estimated MSE + R̂), u².
    risk: [f64; BANK],
    /// Short-window mean of their squared residuals (z − y_j)², u².
    sq: [f64; BANK],
    /// Long-window mean of the same, the data's part, u²: the window's prior weight
    /// `long_prior` rests on each smoother's white-noise value, in units of today's R̂.
    sq_long: [f64; BANK],
    /// The weight the long window still gives its prior (1 at the start, decaying by the
    /// window's weight per sample).
    long_prior: f64,
    /// The scores' weight of the newest sample while they are younger than their window
    /// (1/n, by the same recursion).
    score_weight: f64,
    /// Index of the best-scoring smoother.
    pub best: usize,
    /// This sample's long-window scores, u², from [`Learner::score`] for
    /// [`Learner::choose`].
    long: [f64; BANK],
    /// This sample's growing-mean gain 1/n (a smoother applies the larger of it and K_j).
    growing: f64,
    /// How far above the best short-window score a smoother is still admitted this sample,
    /// u².
    admit_margin: f64,
    /// Whether this sample's scores are too young to choose by (the longest smoother holds).
    warm: bool,
    /// The current block of the spectral floor, and how many samples it holds.
    block: [f64; BLOCK],
    in_block: usize,
    /// The band's per-bin periodogram means, u².
    psd: [f64; BAND],
    /// The spectral floor: a low quantile of `psd`, corrected for its bias, u².
    pub floor: f64,
    /// Blocks seen since the start.
    blocks: u32,
}

impl Learner {
    /// A learner that starts at measurement `z` with prior noise `r0`.
    pub(crate) fn start(z: f64, r0: f64, bank: &BankConsts) -> Self {
        let risk = bank.k.map(|k| r0 * (1.0 + k / (2.0 - k)));
        let sq = std::array::from_fn(|j| risk[j] - 2.0 * r0 * bank.k[j]);
        let mut l = Learner {
            hist: [z; 6],
            filled: 1,
            prior: r0,
            power: [r0; 2],
            diff_n: 0,
            young_d2: [[0.0; NOISE_YOUNG as usize]; 2],
            y: [z; BANK],
            sq,
            sq_long: [0.0; BANK],
            long_prior: 1.0,
            risk,
            score_weight: 1.0,
            best: 0,
            long: [0.0; BANK],
            growing: 1.0,
            admit_margin: 0.0,
            warm: true,
            block: [0.0; BLOCK],
            in_block: 0,
            psd: [r0; BAND],
            floor: r0,
            blocks: 0,
        };
        l.best = l.argmin_risk();
        l
    }

    /// Forgets the measurement history (after a gap or a non-finite sample): the differences
    /// restart, the bank keeps its state.
    pub(crate) fn break_history(&mut self) {
        self.filled = 0;
        self.in_block = 0;
    }

    /// The smoother of the best short-window score.
    fn argmin_risk(&self) -> usize {
        let mut best = 0;
        for j in 1..BANK {
            if self.risk[j] < self.risk[best] {
                best = j;
            }
        }
        best
    }

    /// Learns from measurement `z`; returns R̂ (clamped to [r_min, r_max]), or `None` while the
    /// history is too short to form the residuals. `b` is the forgetting factor.
    #[inline]
    pub(crate) fn noise(
        &mut self,
        z: f64,
        b: f64,
        r_min: f64,
        r_max: f64,
        spectral: &SpectralConsts,
    ) -> Option<f64> {
        self.block[self.in_block] = z;
        self.in_block += 1;
        if self.in_block == BLOCK {
            self.in_block = 0;
            // the first blocks replace the prior (a growing mean), later ones are clipped at
            // 3× a bin's mean (a step leaks into every bin of its block)
            self.blocks = self.blocks.saturating_add(1);
            let young = self.blocks <= YOUNG_BLOCKS;
            let weight = BLOCK_WEIGHT.max(1.0 / f64::from(self.blocks));
            let band = spectral.band(&self.block).unwrap_or(self.psd);
            for (m, p) in self.psd.iter_mut().zip(band) {
                let p = if young { p } else { p.min(3.0 * *m) };
                let next = *m + weight * (p - *m);
                // max/min also map a NaN to the bound
                *m = next.max(r_min).min(r_max);
            }
            let mut sorted = self.psd;
            sorted.select_nth_unstable_by(FLOOR_QUANTILE, f64::total_cmp);
            // each bin's mean holds about M blocks' worth (a plain mean of `blocks`, then
            // an exponential one of (2 − w)/w), so white noise scatters it by 1/√M and its
            // quartile sits 0.674/√M low
            let m_eff = f64::from(self.blocks).min((2.0 - BLOCK_WEIGHT) / BLOCK_WEIGHT);
            let bias = (1.0 - Z_QUARTER / m_eff.sqrt()).max(0.25);
            self.floor = (sorted[FLOOR_QUANTILE] / bias).max(r_min).min(r_max);
        }
        let h = self.hist;
        self.hist = [z, h[0], h[1], h[2], h[3], h[4]];
        if self.filled < 6 {
            self.filled += 1;
            return None;
        }
        let inv = 1.0 / 20f64.sqrt();
        let d = [
            (z - 3.0 * h[0] + 3.0 * h[1] - h[2]) * inv,
            (z - 3.0 * h[1] + 3.0 * h[3] - h[5]) * inv,
        ];
        // while young, the plain mean of d² over both bands (unbiased, and settled within a
        // few per cent by its end; a quantile tracker starting from a wrong prior wanders by
        // tens of per cent, and the smaller of two such is biased low)
        self.diff_n = self.diff_n.saturating_add(1);
        if self.diff_n <= NOISE_YOUNG {
            let n = self.diff_n as usize;
            for (band, d) in self.young_d2.iter_mut().zip(d) {
                if let Some(slot) = band.get_mut(n - 1) {
                    *slot = d * d;
                }
            }
            if n < YOUNG_MEDIAN_FIRST {
                // the prior counts as NOISE_PRIOR samples: the first few residuals alone
                // would set R̂ anywhere within a decade
                let w = 1.0 / (f64::from(self.diff_n) + NOISE_PRIOR);
                for (mean, d) in self.power.iter_mut().zip(d) {
                    let m = *mean + w * (d * d - *mean);
                    // also maps a NaN to the bound
                    *mean = clamp_sel(m, r_min, r_max);
                }
            } else if n.is_power_of_two() || n == NOISE_YOUNG as usize {
                // the median of the residuals so far: heel strikes and impacts move a mean
                for (power, band) in self.power.iter_mut().zip(&self.young_d2) {
                    let mut v = *band;
                    let v = &mut v[..n];
                    let (_, median, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
                    *power = clamp_sel(*median * CHI2_1_MEDIAN_INV, r_min, r_max);
                }
            }
            let mean = 0.5 * (self.power[0] + self.power[1]);
            return Some(self.combine(mean));
        }
        // the median of d² (0.4549 σ² for white noise) by a multiplicative quantile tracker:
        // a tenth of the samples hit by heel strikes or impacts move it by a tenth of a
        // quantile, where they would double a mean
        // larger steps while young, to reach the level fast from a wrong prior
        let step = clamp_sel(1.0 - b, MEDIAN_STEP_MIN, f64::INFINITY);
        let step = clamp_sel(min_sel(4.0 * self.score_weight, 0.1), step, f64::INFINITY);
        for (power, d) in self.power.iter_mut().zip(d) {
            let above = d * d * CHI2_1_MEDIAN_INV > *power;
            let p = *power * if above { 1.0 + step } else { 1.0 - step };
            // also maps a NaN to the bound
            *power = clamp_sel(p, r_min, r_max);
        }
        Some(self.combine(min_sel(self.power[0], self.power[1])))
    }

    /// R̂ from the differences' estimate `diff` and the spectral floor: before the first
    /// block, `diff` but at most the prior (a vibration would pass for noise, and α must
    /// still see a motion); while the floor is young, the floor alone (the smaller of two
    /// noisy estimates is biased low) unless it is over [`FLOOR_TRUST`] times `diff`, where
    /// motion fills its band and `diff` is the better bound; then the smaller of the two.
    #[inline]
    fn combine(&self, diff: f64) -> f64 {
        match self.blocks {
            0 => min_sel(diff, self.prior),
            b if b <= YOUNG_BLOCKS => {
                if self.floor > FLOOR_TRUST * diff {
                    diff
                } else {
                    self.floor
                }
            }
            _ => min_sel(diff, self.floor),
        }
    }

    /// The bank's first stage on measurement `z` with noise `r`: every smoother steps and its
    /// scores move. The engine runs it on all six axes before their [`Learner::choose`], so
    /// that the six choices, each a chain of reductions, overlap in the processor.
    #[inline]
    pub(crate) fn score(&mut self, z: f64, r: f64, c: &BankConsts) {
        let young = self.score_weight;
        self.score_weight = young / (1.0 + young);
        // every smoother starts as the same growing mean (gain 1/n, the first sample
        // counting as one) until its gain reaches K_j
        let growing = self.score_weight;
        // while young, the short window weighs its last n/2 samples or so, not all n: a step at
        // the start would otherwise count against the long smoothers for the whole window
        let w_short = clamp_sel(
            min_sel(YOUNG_RECENCY * young, 1.0),
            c.w_short,
            f64::INFINITY,
        );
        let w_long = c.w_long;
        self.long_prior *= 1.0 - w_long;
        let prior = self.long_prior;
        let (two_r, prior_r, young_r) = (2.0 * r, prior * r, 2.0 * (1.0 - prior) * r);
        // plain arithmetic and selects only, so that the loop vectorises
        for j in 0..BANK {
            let k = if c.k[j] > growing { c.k[j] } else { growing };
            let u = z - self.y[j];
            self.y[j] += k * u;
            let e = (1.0 - k) * u;
            let e2 = e * e;
            self.sq[j] += w_short * (e2 - self.sq[j]);
            self.sq_long[j] += w_long * (e2 - self.sq_long[j]);
            // the score with today's R̂: an R̂ that was still settling does not linger in
            // the windows
            self.risk[j] = self.sq[j] + two_r * k;
            self.long[j] = self.sq_long[j] + prior_r * c.white[j] + young_r * k;
        }
        // While the short window holds few samples its scores are noisy (a standard error of
        // about R̂/√n between the raw and a long smoother), so the margin starts wider.
        self.admit_margin = (c.margin + YOUNG_MARGIN * young.sqrt()) * r;
        self.growing = growing;
        self.warm = young > WARM_WEIGHT;
    }

    /// The bank's second stage, after [`Learner::score`] of the same sample: picks the
    /// smoother and returns the gain it applied to the sample (while it is young, a growing
    /// mean's 1/n rather than its K_j).
    #[inline]
    pub(crate) fn choose(&mut self, c: &BankConsts) -> f64 {
        // selects, not branches: which smoother wins is data, and mispredicted branches
        // cost more than the arithmetic
        let mut best_short = self.risk[0];
        for &risk in &self.risk[1..] {
            best_short = if risk < best_short { risk } else { best_short };
        }
        // among the smoothers the short window admits, the best long-window score; a tie
        // (young smoothers are still the same growing mean) goes to the longer one
        let admit = best_short + self.admit_margin;
        let mut best = 0;
        let mut best_long = f64::INFINITY;
        for (j, (&short, &long)) in self.risk.iter().zip(&self.long).enumerate() {
            let take = (short <= admit) & (long <= best_long);
            best = if take { j } else { best };
            best_long = if take { long } else { best_long };
        }
        // while R̂ is still settling from its prior, the scores compare against a wrong R̂
        // (the raw smoother's score is 2·R̂): hold the longest smoother, the filter's own
        // growing mean, and let α follow a motion
        let best = if self.warm { BANK - 1 } else { best };
        self.best = best;
        let k = c.k.get(best).copied().unwrap_or(1.0);
        if k > self.growing { k } else { self.growing }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    #[test]
    fn noise_estimate_is_not_fooled_by_smooth_motion() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let sigma = 0.01;
        let bank = BankConsts::new(100.0, 1.0, 8.0, 0.01);
        let mut l = Learner::start(0.0, 1e-6, &bank);
        let spectral = SpectralConsts::new();
        let mut r = 0.0;
        for k in 0..20_000 {
            let t = k as f64 / 100.0;
            // 1 rad/s at 0.5 Hz plus a ramp: a motion 100× the noise
            let z = (2.0 * std::f64::consts::PI * 0.5 * t).sin()
                + 0.1 * t
                + sigma * rng.sample::<f64, _>(StandardNormal);
            if let Some(v) = l.noise(z, 0.999, 1e-12, 1.0, &spectral) {
                r = v;
            }
        }
        assert!(
            (r.sqrt() / sigma - 1.0).abs() < 0.1,
            "σ̂ {} vs {sigma}",
            r.sqrt()
        );
        assert!(
            (l.floor.sqrt() / sigma - 1.0).abs() < 0.1,
            "floor {}",
            l.floor.sqrt()
        );
    }

    #[test]
    fn young_noise_estimate_is_not_fooled_by_heel_strikes() {
        // a walker's heel strikes at 100 Hz (a 25 Hz ring of 50σ decaying in 30 ms, 1.9 steps
        // a second) fill the floor's band and lift the residuals' mean: while R̂ is young it
        // must still come from the noise, not from them (the prior 4× too high)
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let sigma = 0.005;
        let bank = BankConsts::new(100.0, 1.0, 8.0, 0.01);
        let mut l = Learner::start(0.0, 4.0 * sigma * sigma, &bank);
        let spectral = SpectralConsts::new();
        let mut worst: f64 = 0.0;
        for k in 0..400 {
            let t = k as f64 / 100.0;
            let since = t % (1.0 / 1.9);
            let strike = 50.0
                * sigma
                * (-since / 0.03).exp()
                * (2.0 * std::f64::consts::PI * 25.0 * since + 0.3).sin();
            let z = strike + sigma * rng.sample::<f64, _>(StandardNormal);
            if let Some(r) = l.noise(z, 0.999, 1e-12, 1.0, &spectral)
                && t >= 0.7
            {
                worst = worst.max(r / (sigma * sigma));
            }
        }
        // (31× with the residuals' mean and the floor alone while young)
        assert!(worst < 5.0, "R̂ up to {worst:.1}× the noise while young");
    }

    #[test]
    fn spectral_floor_ignores_a_vibration_line_the_differences_take_for_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let sigma = 0.01;
        let bank = BankConsts::new(400.0, 1.0, 8.0, 0.01);
        let spectral = SpectralConsts::new();
        let mut l = Learner::start(0.0, sigma * sigma, &bank);
        let mut r = 0.0;
        for k in 0..40_000 {
            let t = k as f64 / 400.0;
            // a 95 Hz rotor line 10× the noise, near f_s/4 where both differences pass it
            let z = 0.1 * (2.0 * std::f64::consts::PI * 95.0 * t).sin()
                + sigma * rng.sample::<f64, _>(StandardNormal);
            if let Some(v) = l.noise(z, 0.999, 1e-12, 1.0, &spectral) {
                r = v;
            }
        }
        assert!(l.power[0] > 4.0 * sigma * sigma, "differences see the line");
        assert!(
            (r.sqrt() / sigma - 1.0).abs() < 0.15,
            "σ̂ {} vs {sigma}",
            r.sqrt()
        );
    }
}
