//! What msharkf learns from the data beside the paper's recursions (`docs/msharkf.md`
//! §Learning the noise and the process noise):
//!
//! - **The measurement noise R̂**, from where motion is not. White noise is flat up to
//!   Nyquist; a platform's motion lives at low frequencies and its vibration in bands. The
//!   third difference Δ³z (normalised to unit white-noise gain, /√20) removes a signal's
//!   value, slope and curvature, and passes white noise unchanged; its lag-2 form (zeros at
//!   DC and at Nyquist, peak at f_s/4) does the same for a different band. Each feeds a
//!   Sage–Husa recursion of its own (the paper's step-5 form, with this residual in place of
//!   the innovation, each term clipped at 3σ so that impacts and steps barely count), and R̂ is
//!   the smaller: a vibration line in one band does not reach the other.
//! - Beside them, a **spectral floor**: every 64 samples a Hann-windowed periodogram, whose
//!   median over the upper half band (f_s/4 – f_s/2) is the white-noise level there (a median
//!   over 16 bins ignores a few vibration lines; motion has no power there). Blocks enter a
//!   forgetting mean, each clipped at 3× it. R̂ is the smallest of the three: the
//!   differences are fooled by lines, the periodogram by steps, not both by the same motion.
//! - **The process noise Q̂_aa**, from a bank of fixed-gain smoothers run beside the filter,
//!   one per smoothing time constant τ_j. Each is scored on the recent samples by its
//!   estimated mean-square error, the unbiased risk (z − y_j)² + 2·R̂·K_j (Mallows' C_p,
//!   Stein's unbiased risk estimate) in an exponential window of max(W0, m·τ_j); Q̂_aa is the
//!   process noise whose steady-state gain is the best-scoring smoother's. A smoother that lags
//!   a motion scores its lag at once, so the filter gives up smoothing when it starts to cost
//!   accuracy, and returns to it when the long smoothers score well again.

/// Smoothing time constants of the bank, s (0: the raw measurement).
pub const BANK_TAU_S: [f64; BANK] = [
    0.0, 0.005, 0.02, 0.08, 0.32, 1.28, 5.12, 20.48, 81.92, 327.68,
];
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
pub const BLOCK: usize = 64;
/// Mean of the average of the 8th and 9th of 16 sorted Exp(1) draws (the block median of a
/// white periodogram in units of its mean).
const MEDIAN16_MEAN: f64 = 0.725_3;
/// Weight of a new block in the spectral floor.
const BLOCK_WEIGHT: f64 = 1.0 / 16.0;
/// Blocks that enter the floor unclipped, as a plain mean, replacing the prior.
const YOUNG_BLOCKS: u32 = 4;

/// Constants of the spectral floor: the Hann window and the FFT's tables.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SpectralConsts {
    hann: [f64; BLOCK],
    /// Σ w².
    hann_power: f64,
    /// e^(−2πi k/BLOCK) for k < BLOCK/2, (re, im).
    twiddle: [(f64, f64); BLOCK / 2],
    bitrev: [u8; BLOCK],
}

impl SpectralConsts {
    /// The tables.
    pub fn new() -> Self {
        let n = BLOCK as f64;
        let hann: [f64; BLOCK] = std::array::from_fn(|i| {
            0.5 * (1.0 - (2.0 * std::f64::consts::PI * i as f64 / n).cos())
        });
        let twiddle = std::array::from_fn(|k| {
            let a = -2.0 * std::f64::consts::PI * k as f64 / n;
            (a.cos(), a.sin())
        });
        let bits = BLOCK.trailing_zeros();
        let bitrev = std::array::from_fn(|i| ((i as u32).reverse_bits() >> (32 - bits)) as u8);
        Self {
            hann_power: hann.iter().map(|w| w * w).sum(),
            hann,
            twiddle,
            bitrev,
        }
    }

    /// The white-noise variance a block's upper-band periodogram median says, u².
    #[cold]
    fn floor(&self, block: &[f64; BLOCK]) -> f64 {
        let mean = block.iter().sum::<f64>() / BLOCK as f64;
        let mut re = [0.0; BLOCK];
        let mut im = [0.0; BLOCK];
        for i in 0..BLOCK {
            re[self.bitrev[i] as usize] = (block[i] - mean) * self.hann[i];
        }
        let mut len = 2;
        while len <= BLOCK {
            let half = len / 2;
            let step = BLOCK / len;
            for start in (0..BLOCK).step_by(len) {
                for k in 0..half {
                    let (wr, wi) = self.twiddle[k * step];
                    let (a, b) = (start + k, start + k + half);
                    let tr = wr * re[b] - wi * im[b];
                    let ti = wr * im[b] + wi * re[b];
                    re[b] = re[a] - tr;
                    im[b] = im[a] - ti;
                    re[a] += tr;
                    im[a] += ti;
                }
            }
            len *= 2;
        }
        let mut p: [f64; BLOCK / 4] = std::array::from_fn(|j| {
            let k = BLOCK / 4 + j;
            re[k] * re[k] + im[k] * im[k]
        });
        p.sort_unstable_by(f64::total_cmp);
        let med = 0.5 * (p[BLOCK / 8 - 1] + p[BLOCK / 8]);
        med / (MEDIAN16_MEAN * self.hann_power)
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
    /// Weight of the newest sample in smoother j's score.
    pub w: [f64; BANK],
    /// Q/R whose steady-state local-level gain is K_j: K²/(1 − K).
    pub q_over_r: [f64; BANK],
}

impl BankConsts {
    /// The bank at `rate_hz`, scored over `window_taus`·τ_j clamped to [`window_s`,
    /// `window_max_s`].
    pub fn new(rate_hz: f64, window_s: f64, window_taus: f64, window_max_s: f64) -> Self {
        let k = BANK_TAU_S.map(|t| 1.0 / (1.0 + t * rate_hz));
        let w = BANK_TAU_S.map(|t| {
            let win = (window_taus * t).min(window_max_s).max(window_s);
            1.0 / (rate_hz * win).max(1.0)
        });
        let q_over_r = k.map(|k| {
            if k >= 1.0 {
                RAW_Q_OVER_R
            } else {
                (k * k / (1.0 - k)).min(RAW_Q_OVER_R)
            }
        });
        Self { k, w, q_over_r }
    }
}

/// The learning state of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Learner {
    /// Past measurements z_{k−1} … z_{k−6}, u.
    hist: [f64; 6],
    /// How many of `hist` hold a measurement of the current run (≤ 6).
    filled: u8,
    /// Noise power of the two difference residuals, u².
    pub power: [f64; 2],
    /// The smoothers' outputs, u.
    y: [f64; BANK],
    /// Their scores (estimated MSE + R̂), u².
    risk: [f64; BANK],
    /// Mean of their squared residuals (z − y_j)², u².
    sq: [f64; BANK],
    /// Their current gains: a growing mean (g ← g/(1 + g), 1/n) until it reaches K_j.
    gain: [f64; BANK],
    /// The scores' weight of the newest sample while they are younger than their window
    /// (1/n, by the same recursion).
    score_weight: f64,
    /// Index of the best-scoring smoother.
    pub best: usize,
    /// The current block of the spectral floor, and how many samples it holds.
    block: [f64; BLOCK],
    in_block: usize,
    /// The spectral floor, u².
    pub floor: f64,
    /// Blocks seen since the start.
    blocks: u32,
}

impl Learner {
    /// A learner that starts at measurement `z` with prior noise `r0`.
    pub fn start(z: f64, r0: f64, bank: &BankConsts) -> Self {
        let risk = bank.k.map(|k| r0 * (1.0 + k / (2.0 - k)));
        let mut l = Learner {
            hist: [z; 6],
            filled: 1,
            power: [r0; 2],
            y: [z; BANK],
            sq: std::array::from_fn(|j| risk[j] - 2.0 * r0 * bank.k[j]),
            risk,
            gain: [1.0; BANK],
            score_weight: 1.0,
            best: 0,
            block: [0.0; BLOCK],
            in_block: 0,
            floor: r0,
            blocks: 0,
        };
        l.best = l.argmin();
        l
    }

    /// Forgets the measurement history (after a gap or a non-finite sample): the differences
    /// restart, the bank keeps its state.
    pub fn break_history(&mut self) {
        self.filled = 0;
        self.in_block = 0;
    }

    fn argmin(&self) -> usize {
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
    pub fn noise(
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
            // the first blocks replace the prior (a growing mean), later ones are clipped
            self.blocks = self.blocks.saturating_add(1);
            let young = self.blocks <= YOUNG_BLOCKS;
            let mut f = spectral.floor(&self.block);
            if !young {
                f = f.min(3.0 * self.floor);
            }
            let weight = BLOCK_WEIGHT.max(1.0 / f64::from(self.blocks));
            let next = self.floor + weight * (f - self.floor);
            // max/min also map a NaN to the bound
            self.floor = next.max(r_min).min(r_max);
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
        // the median of d² (0.4549 σ² for white noise) by a multiplicative quantile tracker:
        // a tenth of the samples hit by heel strikes or impacts move it by a tenth of a
        // quantile, where they would double a mean
        // larger steps while young, to reach the level fast from a wrong prior
        let step = (1.0 - b)
            .max(MEDIAN_STEP_MIN)
            .max((4.0 * self.score_weight).min(0.1));
        for (power, d) in self.power.iter_mut().zip(d) {
            let above = d * d * CHI2_1_MEDIAN_INV > *power;
            let p = *power * if above { 1.0 + step } else { 1.0 - step };
            // max/min also map a NaN to the bound
            *power = p.max(r_min).min(r_max);
        }
        Some(self.power[0].min(self.power[1]).min(self.floor))
    }

    /// Runs the bank on measurement `z` with noise `r`; returns the best smoother's index.
    #[inline]
    pub fn bank(&mut self, z: f64, r: f64, c: &BankConsts) -> usize {
        let young = self.score_weight;
        self.score_weight = young / (1.0 + young);
        for j in 0..BANK {
            let u = z - self.y[j];
            let k = self.gain[j];
            self.y[j] += k * u;
            let e = (1.0 - k) * u;
            self.sq[j] += c.w[j].max(young) * (e * e - self.sq[j]);
            // the score with today's R̂: an R̂ that was still settling does not linger in
            // a long smoother's window
            self.risk[j] = self.sq[j] + 2.0 * r * k;
            self.gain[j] = (k / (1.0 + k)).max(c.k[j]);
        }
        let best = self.argmin();
        self.best = best;
        best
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
        let bank = BankConsts::new(100.0, 1.0, 4.0, 8.0);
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
    fn spectral_floor_ignores_a_vibration_line_the_differences_take_for_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let sigma = 0.01;
        let bank = BankConsts::new(400.0, 1.0, 4.0, 8.0);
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
