//! The one engine behind `kf`, `shakf`, `arkf` and `msharkf`: six axes in two triads, the
//! robust statistic and three-segment factor, the Sage–Husa R̂ and the robustness rules
//! (`docs/msharkf.md` §One step, §Robustness). The algorithms differ only in [`Mode`].

use super::axis::{Axis, Predict};
use super::learn::{BankConsts, BankScores, Learner, SpectralConsts, q_over_r};
use super::params::TriadResolved;
use super::{BuildError, StepInput, StepOutput};
use crate::config::{FilterConfig, InitialState, NoiseEstimator, QEstimator, Statistic};
use mti_schemas::flags::filter as fl;

/// How R̂ is estimated (step 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NoiseMode {
    /// Fixed R0 (`kf`, `arkf`).
    Fixed,
    /// Sage–Husa on every sample, v² unbounded (`shakf`).
    Every,
    /// Sage–Husa with v² bounded by c1²·c, only for samples with t ≤ c1 (`msharkf`).
    Gated,
}

/// What distinguishes the algorithms of the family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Mode {
    /// Three-segment α (steps 3–4); otherwise α = 1.
    pub robust: bool,
    /// The R̂ estimator.
    pub noise: NoiseMode,
}

/// tr P beyond this many times max(R0, P0) counts as divergence.
const P_BOUND_FACTOR: f64 = 1e12;
/// |a| or |b| beyond this many times `max_abs` counts as a runaway state.
const X_BOUND_FACTOR: f64 = 1e3;
/// The largest time step used per predicted sample, s: longer pauses predict as this long.
const MAX_STEP_S: f64 = 10.0;

/// A snapshot of one axis's internal state, for tests and diagnostics. Units `u` are the
/// signal's (rad/s for gyr, m/s² for acc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisSnapshot {
    /// State estimate [a, b], u.
    pub x: [f64; 2],
    /// Covariance P (symmetric), u².
    pub p: [[f64; 2]; 2],
    /// Measurement-noise estimate R̂, u².
    pub r_hat: f64,
    /// Process-noise estimate diag(Q̂) per sample at the stream rate, u².
    pub q_hat: [f64; 2],
    /// The last adaptive factor α applied, dimensionless (1 when no update ran).
    pub alpha: f64,
    /// Whether the axis holds a state (false until its first finite measurement).
    pub live: bool,
    /// Index into [`super::BANK_TAU_S`] of the best-scoring smoother of the bank (msharkf with
    /// `q_estimator = "risk"`; 0 otherwise).
    pub bank_best: usize,
    /// msharkf's noise estimates behind R̂: the two difference bands and the spectral floor,
    /// u² (the prior R0 before any data).
    pub noise_parts: [f64; 3],
}

/// The six-axis engine.
#[derive(Debug, Clone)]
pub(crate) struct Core {
    mode: Mode,
    /// Resolved parameters of gyr (0) and acc (1).
    params: [TriadResolved; 2],
    /// gyr x, y, z, acc x, y, z.
    axes: [Axis; 6],
    /// Nominal sample period 1/f_s, s.
    period_s: f64,
    /// Divergence bound on tr P per triad, u².
    p_bound: [f64; 2],
    /// Runaway bound on |a|, |b| per triad, u.
    x_bound: [f64; 2],
    /// Running mean of t² per statistic (index 3·triad for `triad`, the axis for `axis`).
    t2_mean: [f64; 6],
    /// What each axis learns (msharkf's R̂ from differences, the bank behind Q̂).
    learn: [Learner; 6],
    /// The bank's constants per triad.
    bank: [BankConsts; 2],
    /// The spectral floor's tables.
    spectral: SpectralConsts,
    /// Per triad: R̂ from differences (msharkf, `noise_estimator = "difference"`).
    learn_r: [bool; 2],
    /// Per triad: Q̂_aa from the bank (msharkf, `adapt_q`, `q_estimator = "risk"`).
    learn_q: [bool; 2],
}

impl Core {
    /// Validates `config` and resolves its parameters at `rate_hz`.
    pub(crate) fn new(config: &FilterConfig, rate_hz: f64, mode: Mode) -> Result<Core, BuildError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(BuildError::Rate(rate_hz));
        }
        config.validate("filter")?;
        let params = [
            TriadResolved::resolve(&config.gyr, rate_hz),
            TriadResolved::resolve(&config.acc, rate_hz),
        ];
        let p_bound = params.map(|p| P_BOUND_FACTOR * p.r0.max(p.p0));
        let x_bound = params.map(|p| X_BOUND_FACTOR * p.max_abs);
        let bank = params.map(|p| {
            BankConsts::new(
                rate_hz,
                p.risk_window_s,
                p.risk_long_window_s,
                p.risk_margin,
            )
        });
        let msharkf = mode.noise == NoiseMode::Gated;
        let learn_r = params.map(|p| msharkf && p.noise_estimator == NoiseEstimator::Difference);
        let learn_q = params.map(|p| msharkf && p.adapt_q && p.q_estimator == QEstimator::Risk);
        Ok(Core {
            mode,
            params,
            axes: [Axis::EMPTY; 6],
            period_s: 1.0 / rate_hz,
            p_bound,
            x_bound,
            t2_mean: [1.0; 6],
            learn: [Learner::start(0.0, params[0].r0, &bank[0]); 6],
            bank,
            spectral: SpectralConsts::new(),
            learn_r,
            learn_q,
        })
    }

    /// The resolved parameters of gyr (0) and acc (1).
    pub(crate) fn params(&self) -> &[TriadResolved; 2] {
        &self.params
    }

    /// A snapshot of axis `i` (0–2 gyr x, y, z; 3–5 acc x, y, z), `None` past 5.
    pub(crate) fn axis_state(&self, i: usize) -> Option<AxisSnapshot> {
        let a = self.axes.get(i)?;
        Some(AxisSnapshot {
            x: a.x,
            p: [[a.p[0], a.p[1]], [a.p[1], a.p[2]]],
            r_hat: a.r,
            q_hat: a.q,
            alpha: a.alpha,
            live: a.live,
            bank_best: self.learn[i].best,
            noise_parts: [
                self.learn[i].power[0],
                self.learn[i].power[1],
                self.learn[i].floor,
            ],
        })
    }

    /// Re-initialises every axis from a first measurement and writes its output.
    pub(crate) fn init(&mut self, gyr: &[f64; 3], acc: &[f64; 3], out: &mut StepOutput) {
        out.flags = 0;
        self.t2_mean = [1.0; 6];
        for (t, z) in [gyr, acc].into_iter().enumerate() {
            for (i, &zi) in z.iter().enumerate() {
                let k = 3 * t + i;
                let p = &self.params[t];
                self.axes[k] = if zi.abs() <= p.max_abs {
                    self.learn[k] = Learner::start(zi, p.r0, &self.bank[t]);
                    start_axis(p, zi)
                } else {
                    out.flags |= fl::NONFINITE_INPUT;
                    Axis::EMPTY
                };
                write_axis(&self.axes[k], p, k, zi, self.period_s, out);
            }
        }
    }

    /// One step (steps 1–6 on all six axes, with the robustness rules). Each stage runs over
    /// the six axes before the next starts, so that their independent dependency chains
    /// (two divisions each) overlap in the processor.
    pub(crate) fn step(&mut self, input: &StepInput, out: &mut StepOutput) {
        let mut flags = if input.missed > 0 { fl::GAP } else { 0 };
        let n = input.missed.saturating_add(1);
        let mut dt = input.dt_s / f64::from(n);
        if !(dt.is_finite() && dt > 0.0) {
            dt = self.period_s;
        }
        let dt = dt.min(MAX_STEP_S);
        let params = &self.params;
        let axes = &mut self.axes;
        let pr = params.map(|p| Predict {
            n,
            phi: (1.0 - p.beta * dt).clamp(0.0, 1.0),
            q_scale: dt * p.rate_hz,
        });
        let z = [
            input.gyr[0],
            input.gyr[1],
            input.gyr[2],
            input.acc[0],
            input.acc[1],
            input.acc[2],
        ];
        // Steps 1–2. A value is usable when finite and not absurd (false for NaN).
        let mut ok = [false; 6];
        let mut meas = [false; 6];
        let mut v = [0.0; 6];
        let mut s = [0.0; 6];
        let mut c = [0.0; 6];
        for i in 0..6 {
            let p = &params[i / 3];
            let ax = &mut axes[i];
            ok[i] = z[i].abs() <= p.max_abs;
            ax.alpha = 1.0;
            if ax.live {
                ax.predict(&pr[i / 3]);
                meas[i] = ok[i];
            } else if ok[i] {
                *ax = start_axis(p, z[i]);
                self.learn[i] = Learner::start(z[i], p.r0, &self.bank[i / 3]);
            }
            v[i] = z[i] - ax.output() - ax.r_mean;
            s[i] = ax.hph();
            c[i] = s[i] + ax.r;
        }
        if ok != [true; 6] {
            flags |= fl::NONFINITE_INPUT;
        }
        // Steps 3–4: α and whether t ≤ c1 (equal over a triad for `triad`).
        let mut alpha = [1.0; 6];
        let mut within_c1 = [true; 6];
        if self.mode.robust || self.mode.noise == NoiseMode::Gated {
            for (t, p) in params.iter().enumerate() {
                let l = 3 * t..3 * t + 3;
                match p.statistic {
                    Statistic::Triad | Statistic::Normalised => {
                        let normalised = p.statistic == Statistic::Normalised;
                        let (mut vv, mut cc) = (0.0, 0.0);
                        for i in l.clone() {
                            if meas[i] {
                                if normalised {
                                    vv += v[i] * v[i] / c[i];
                                    cc += 1.0;
                                } else {
                                    vv += v[i] * v[i];
                                    cc += c[i];
                                }
                            }
                        }
                        let (a, w) = remembered_factor(&mut self.t2_mean[3 * t], vv, cc, p);
                        alpha[l.clone()].fill(a);
                        within_c1[l].fill(w);
                    }
                    Statistic::Axis => {
                        for i in l {
                            (alpha[i], within_c1[i]) =
                                remembered_factor(&mut self.t2_mean[i], v[i] * v[i], c[i], p);
                        }
                    }
                }
            }
            if self.mode.robust {
                for i in 0..6 {
                    if meas[i] && alpha[i] < 1.0 {
                        flags |= fl::ADAPTIVE_ACTIVE;
                    }
                    if meas[i] && !within_c1[i] {
                        flags |= fl::OUTLIER;
                    }
                }
            } else {
                alpha = [1.0; 6];
            }
        }
        // Step 5.
        if self.mode.noise != NoiseMode::Fixed {
            let gated = self.mode.noise == NoiseMode::Gated;
            for i in 0..6 {
                let p = &params[i / 3];
                if !meas[i] || (gated && !within_c1[i]) {
                    continue;
                }
                let ax = &mut axes[i];
                if self.learn_r[i / 3] {
                    continue;
                }
                let v2 = if gated {
                    (v[i] * v[i]).min(p.c1 * p.c1 * c[i])
                } else {
                    v[i] * v[i]
                };
                let d = ax.next_d(p.b);
                let raw = (1.0 - d) * ax.r + d * (v2 - s[i]);
                if !(raw >= p.r_min && raw <= p.r_max) {
                    flags |= fl::R_CLAMPED;
                }
                // max/min also map a NaN to the bound.
                ax.r = raw.max(p.r_min).min(p.r_max);
                if p.estimate_means {
                    ax.r_mean = (1.0 - d) * ax.r_mean + d * (v[i] + ax.r_mean);
                }
            }
        }
        // Step 5, msharkf: R̂ from the differences of the measurement, Q̂_aa from the bank.
        let mut scores = [BankScores::NONE; 6];
        let mut banked = [false; 6];
        for i in 0..6 {
            let t = i / 3;
            if !(self.learn_r[t] || self.learn_q[t]) {
                continue;
            }
            let l = &mut self.learn[i];
            if !meas[i] || input.missed > 0 {
                l.break_history();
                if !meas[i] {
                    continue;
                }
            }
            let p = &params[t];
            let ax = &mut axes[i];
            if self.learn_r[t]
                && let Some(r) = l.noise(z[i], p.b, p.r_min, p.r_max, &self.spectral)
            {
                ax.r = r;
            }
            // a sample beyond c1 (an outlier, or the first sample of a step, which α has
            // already followed) does not score the smoothers: one spike would otherwise make
            // every smoother but the raw one look bad for a whole window
            if self.learn_q[t] && within_c1[i] {
                scores[i] = l.score(z[i], ax.r, &self.bank[t]);
                banked[i] = true;
            }
        }
        // the six choices after the six scorings: independent chains that overlap
        for i in 0..6 {
            if banked[i] {
                let p = &params[i / 3];
                let ax = &mut axes[i];
                let gain = self.learn[i].choose(&scores[i]);
                let q = ax.r * q_over_r(gain);
                // also maps a NaN to the bound
                ax.q[0] = if q > p.q_a { q } else { p.q_a };
            }
        }
        // Step 6.
        let r = [0, 1, 2, 3, 4, 5].map(|i| axes[i].r);
        let kv = update6(axes, &meas, &alpha, &r, &v, &s);
        if self.mode.noise != NoiseMode::Fixed {
            let matching = self.mode.noise == NoiseMode::Gated;
            for i in 0..6 {
                let p = &params[i / 3];
                let matching_q = p.adapt_q && !self.learn_q[i / 3];
                if meas[i] && (matching_q || p.estimate_means) {
                    adapt_q(
                        &mut axes[i],
                        p,
                        kv[i],
                        (matching && matching_q).then_some((v[i] * v[i], c[i], within_c1[i])),
                    );
                }
            }
        }
        // Robustness: a non-finite or runaway axis restarts from its sample.
        for i in 0..6 {
            let t = i / 3;
            let ax = &mut axes[i];
            if ax.live && !(ax.healthy(self.x_bound[t], self.p_bound[t]) && ax.output().is_finite())
            {
                flags |= fl::DIVERGENCE_RESET;
                let p = &params[t];
                *ax = if ok[i] {
                    self.learn[i] = Learner::start(z[i], p.r0, &self.bank[t]);
                    Axis::start(z[i], p.p0, p.r0, [p.q_a, p.q_b], p.b, p.b_q)
                } else {
                    Axis::EMPTY
                };
            }
            write_axis(ax, &params[t], i, z[i], dt, out);
        }
        out.flags = flags;
    }
}

/// Step 6 on the six axes where `meas` is set, each stage over all six: see
/// [`Axis::update`] (the same arithmetic). Returns K v per axis (0 where not measured).
#[inline]
fn update6(
    axes: &mut [Axis; 6],
    meas: &[bool; 6],
    alpha: &[f64; 6],
    r: &[f64; 6],
    v: &[f64; 6],
    s: &[f64; 6],
) -> [[f64; 2]; 6] {
    let mut den = [1.0; 6];
    for i in 0..6 {
        if meas[i] {
            den[i] = s[i] + alpha[i] * r[i];
        }
    }
    let inv = den.map(|d| 1.0 / d);
    let mut kv = [[0.0; 2]; 6];
    for i in 0..6 {
        if meas[i] {
            kv[i] = axes[i].update_with(alpha[i], r[i], v[i], s[i], inv[i]);
        }
    }
    kv
}

/// The optional Q̂ and q̂ estimates after an update with residual `kv` = K v. `matching`
/// (msharkf only: the sample's v², its predicted c = H P⁻ Hᵀ + R̂ and whether t ≤ c1) drives
/// Q̂_aa by covariance matching: running means of v² and c (weight d_q); while mean v² exceeds
/// `q_trigger` times mean c, the signal moves more than the model says and Q̂_aa grows by
/// `q_gain` times the excess; otherwise it decays towards Q0 with (1 − d_q). Samples beyond c1
/// (outliers) do not feed it. Unlike the residual form K v vᵀ Kᵀ, for which every Q̂ is a fixed
/// point (it drifts at rest), this has one: Q0 when the model fits.
#[inline]
fn adapt_q(ax: &mut Axis, p: &TriadResolved, kv: [f64; 2], matching: Option<(f64, f64, bool)>) {
    let dq = ax.next_dq(p.b_q);
    if let Some((v2, c, within)) = matching
        && p.adapt_q
        && within
    {
        ax.v2_mean = (1.0 - dq) * ax.v2_mean + dq * v2;
        ax.c_mean = (1.0 - dq) * ax.c_mean + dq * c;
        let qa = if ax.v2_mean > p.q_trigger * ax.c_mean {
            ax.q[0] + p.q_gain * (ax.v2_mean - ax.c_mean)
        } else {
            p.q_a + (ax.q[0] - p.q_a) * (1.0 - dq)
        };
        // max/min also map a NaN to the bound
        ax.q[0] = qa.max(p.q_a).min(p.q_a_max);
    }
    if p.estimate_means {
        // q̂ ← (1 − d)q̂ + d(x̂_k − A x̂_{k−1}) with x̂_k − A x̂_{k−1} = K v + q̂.
        ax.q_mean[0] += dq * kv[0];
        ax.q_mean[1] += dq * kv[1];
    }
}

/// Starts an axis at a finite measurement `z`: x0 = [z, 0] (`first`), or [x0, 0] followed by
/// a plain (α = 1, R0) update with `z`.
fn start_axis(p: &TriadResolved, z: f64) -> Axis {
    let x0 = match p.x0 {
        InitialState::First => z,
        InitialState::Value(v) => v,
    };
    let mut ax = Axis::start(x0, p.p0, p.r0, [p.q_a, p.q_b], p.b, p.b_q);
    if let InitialState::Value(_) = p.x0 {
        let s = ax.hph();
        ax.update(1.0, p.r0, z - ax.output(), s);
    }
    ax
}

/// Writes axis `k`'s output: y = H x̂, or the raw value `z` while the axis holds no state;
/// with it what the axis learned (σ̂, and the smoothing time constant at step `dt_s`).
#[inline]
fn write_axis(a: &Axis, p: &TriadResolved, k: usize, z: f64, dt_s: f64, out: &mut StepOutput) {
    let y = if a.live { a.output() } else { z };
    if k < 3 {
        out.gyr[k] = y;
    } else {
        out.acc[k - 3] = y;
    }
    out.alpha[k] = a.alpha;
    out.r_hat[k] = if a.live { a.r } else { p.r0 };
    out.noise_std[k] = out.r_hat[k].sqrt();
    out.smoothing_tau_s[k] = if a.live && a.gain > 0.0 && a.gain < 1.0 {
        dt_s * (1.0 - a.gain) / a.gain
    } else {
        0.0
    };
}

/// Steps 3–4 from ‖v‖² = `vv` and tr C_v = `cc`: (α, t ≤ c1). Compares t² with c0², c1²
/// first, so the common case α = 1 needs no division or square root. A NaN gives α_min.
#[inline]
fn factor(vv: f64, cc: f64, p: &TriadResolved) -> (f64, bool) {
    if vv <= p.c0 * p.c0 * cc {
        (1.0, true)
    } else if vv <= p.c1 * p.c1 * cc {
        (
            three_segment((vv / cc).sqrt(), p.c0, p.c1, p.alpha_min),
            true,
        )
    } else {
        (p.alpha_min, false)
    }
}

/// Steps 3–4 with memory: a sample's t² enters a running mean (weight λ =
/// `statistic_memory` on the newest sample) and α comes from that mean, so a sustained
/// excess of the innovations (a manoeuvre) lowers α within a few samples while single noisy
/// samples seldom do. A sample beyond c1 (or with a non-finite t²) takes α_min on its own and
/// stays out of the mean, so an isolated outlier leaves no trace; whether a sample is within
/// c1 (the R̂ gate, the outlier flag) is decided per sample. λ = 1 is exactly [`factor`].
#[inline]
fn remembered_factor(mean: &mut f64, vv: f64, cc: f64, p: &TriadResolved) -> (f64, bool) {
    let (alpha_now, within) = factor(vv, cc, p);
    let t2 = vv / cc;
    if !within || !t2.is_finite() || cc <= 0.0 {
        return (alpha_now, within);
    }
    let lam = p.statistic_memory;
    *mean = (1.0 - lam) * *mean + lam * t2;
    if lam >= 1.0 {
        return (alpha_now, within);
    }
    (factor(*mean * cc, cc, p).0, within)
}

/// Step 4, Yang's three-segment factor: 1 for t ≤ c0, (c0/t)·((c1 − t)/(c1 − c0))² up to c1,
/// α_min beyond (and for a NaN t); never below α_min.
#[inline]
pub(crate) fn three_segment(t: f64, c0: f64, c1: f64, alpha_min: f64) -> f64 {
    if t <= c0 {
        1.0
    } else if t <= c1 {
        let w = (c1 - t) / (c1 - c0);
        (c0 / t * w * w).max(alpha_min)
    } else {
        alpha_min
    }
}

#[cfg(test)]
mod tests {
    use super::three_segment;

    #[test]
    fn three_segment_factor() {
        assert_eq!(three_segment(0.5, 1.2, 4.5, 1e-6), 1.0);
        assert_eq!(three_segment(1.2, 1.2, 4.5, 1e-6), 1.0);
        let a = three_segment(2.0, 1.2, 4.5, 1e-6);
        let want = 1.2 / 2.0 * ((4.5 - 2.0) / 3.3_f64).powi(2);
        assert!((a - want).abs() < 1e-15);
        assert_eq!(three_segment(4.5, 1.2, 4.5, 1e-6), 1e-6);
        assert_eq!(three_segment(1e300, 1.2, 4.5, 1e-6), 1e-6);
        assert_eq!(three_segment(f64::NAN, 1.2, 4.5, 1e-6), 1e-6);
        assert_eq!(three_segment(f64::INFINITY, 1.2, 4.5, 1e-6), 1e-6);
    }
}
