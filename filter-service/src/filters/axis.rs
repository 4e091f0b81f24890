//! One axis's 2-state model x = [a, b], A = [[1, 0], [0, φ]], H = [1, 1]: prediction over one
//! or many steps, the Sage–Husa estimates and the rank-one-inflated Joseph-form update
//! (`docs/msharkf.md`, steps 1, 2, 5 and 6). Plain scalar arithmetic on a symmetric P stored
//! as (p00, p01, p11): no allocation, no matrix library.

/// One step's prediction constants, shared by the three axes of a triad.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Predict {
    /// Steps to predict (1 + missed samples).
    pub n: u32,
    /// φ = 1 − β·ΔT per step, in [0, 1].
    pub phi: f64,
    /// Q scale per step, ΔT·f_s (1 at the nominal rate).
    pub q_scale: f64,
}

/// The state of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Axis {
    /// State estimate [a, b], u.
    pub x: [f64; 2],
    /// Covariance (p00, p01, p11), u².
    pub p: [f64; 3],
    /// R̂, u².
    pub r: f64,
    /// b^(k+1) of the R̂ forgetting sequence (k updates so far, R0 counting as one).
    pub r_pow: f64,
    /// Q̂ diagonal per sample at the nominal rate, u².
    pub q: [f64; 2],
    /// b_q^(k+1) of the Q̂ / q̂ forgetting sequence.
    pub q_pow: f64,
    /// Process-noise mean q̂, u.
    pub q_mean: [f64; 2],
    /// Measurement-noise mean r̂, u.
    pub r_mean: f64,
    /// The axis holds a state (it has seen a finite measurement since the last reset).
    pub live: bool,
    /// The last α applied (1 when no update ran).
    pub alpha: f64,
    /// Running mean of v² for the covariance-matching Q̂, u².
    pub v2_mean: f64,
    /// Running mean of the predicted innovation variance c for the same, u².
    pub c_mean: f64,
    /// Gain H K from measurement to output of the last update (1 before any: the output is
    /// the measurement), dimensionless.
    pub gain: f64,
}

impl Axis {
    /// An axis without state.
    pub(crate) const EMPTY: Axis = Axis {
        x: [0.0; 2],
        p: [0.0; 3],
        r: 0.0,
        r_pow: 0.0,
        q: [0.0; 2],
        q_pow: 0.0,
        q_mean: [0.0; 2],
        r_mean: 0.0,
        live: false,
        alpha: 1.0,
        v2_mean: 0.0,
        c_mean: 0.0,
        gain: 1.0,
    };

    /// A fresh axis at state `x0` with covariance p0·I and the prior noise figures.
    pub(crate) fn start(x0: f64, p0: f64, r0: f64, q: [f64; 2], b: f64, b_q: f64) -> Axis {
        Axis {
            x: [x0, 0.0],
            p: [p0, 0.0, p0],
            r: r0,
            r_pow: b,
            q,
            q_pow: b_q,
            q_mean: [0.0; 2],
            r_mean: 0.0,
            live: true,
            alpha: 1.0,
            v2_mean: r0,
            c_mean: r0,
            gain: 1.0,
        }
    }

    /// Output y = H x̂, u.
    #[inline]
    pub(crate) fn output(&self) -> f64 {
        self.x[0] + self.x[1]
    }

    /// H P Hᵀ, u².
    #[inline]
    pub(crate) fn hph(&self) -> f64 {
        self.p[0] + 2.0 * self.p[1] + self.p[2]
    }

    /// Step 1: x⁻ = A x̂ + q̂, P⁻ = A P Aᵀ + Q̂, `pr.n` times (closed form for n > 1).
    #[inline]
    pub(crate) fn predict(&mut self, pr: &Predict) {
        let qa = self.q[0] * pr.q_scale;
        let qb = self.q[1] * pr.q_scale;
        let phi = pr.phi;
        if pr.n == 1 {
            self.x[0] += self.q_mean[0];
            self.x[1] = phi * self.x[1] + self.q_mean[1];
            self.p[0] += qa;
            self.p[1] *= phi;
            self.p[2] = phi * phi * self.p[2] + qb;
        } else {
            self.predict_many(pr);
        }
    }

    /// [`Axis::predict`] over n > 1 steps in closed form: A^n and the geometric sums of Q.
    #[cold]
    #[inline(never)]
    fn predict_many(&mut self, pr: &Predict) {
        let qa = self.q[0] * pr.q_scale;
        let qb = self.q[1] * pr.q_scale;
        let phi = pr.phi;
        let n = f64::from(pr.n);
        let phi_n = phi.powf(n);
        let phi2 = phi * phi;
        self.x[0] += n * self.q_mean[0];
        self.x[1] = phi_n * self.x[1] + self.q_mean[1] * geometric(phi, phi_n, n);
        self.p[0] += n * qa;
        self.p[1] *= phi_n;
        self.p[2] = phi_n * phi_n * self.p[2] + qb * geometric(phi2, phi_n * phi_n, n);
    }

    /// Step 5's forgetting weight d_k = (1 − b)/(1 − b^(k+1)) for the next R̂ update.
    #[inline]
    pub(crate) fn next_d(&mut self, b: f64) -> f64 {
        forgetting(b, &mut self.r_pow)
    }

    /// The same for the Q̂ / q̂ sequence.
    #[inline]
    pub(crate) fn next_dq(&mut self, b_q: f64) -> f64 {
        forgetting(b_q, &mut self.q_pow)
    }

    /// Step 6 with factor α, noise R̂ = `r`, innovation `v` and s = H P⁻ Hᵀ: the gain of P⁻
    /// inflated by 1/α along u = P⁻Hᵀ, K = u/(s + α·r), and the Joseph form
    /// P = (I − KH) P̃ (I − KH)ᵀ + K r Kᵀ, written as the sum of three PSD terms
    /// (I − KH) P⁻ (I − KH)ᵀ + (1 − α)α r²/(s (s + α r)²)·u uᵀ + r K Kᵀ. Returns K v.
    #[inline]
    pub(crate) fn update(&mut self, alpha: f64, r: f64, v: f64, s: f64) -> [f64; 2] {
        self.update_with(alpha, r, v, s, 1.0 / (s + alpha * r))
    }

    /// [`Axis::update`] with `inv` = 1/(s + α r) computed by the caller.
    #[inline]
    pub(crate) fn update_with(&mut self, alpha: f64, r: f64, v: f64, s: f64, inv: f64) -> [f64; 2] {
        let [p00, p01, p11] = self.p;
        let u0 = p00 + p01;
        let u1 = p01 + p11;
        let k0 = u0 * inv;
        let k1 = u1 * inv;
        // M = I − K H
        let m00 = 1.0 - k0;
        let m01 = -k0;
        let m10 = -k1;
        let m11 = 1.0 - k1;
        let a00 = m00 * p00 + m01 * p01;
        let a01 = m00 * p01 + m01 * p11;
        let a10 = m10 * p00 + m11 * p01;
        let a11 = m10 * p01 + m11 * p11;
        let j00 = a00 * m00 + a01 * m01;
        let j01 = 0.5 * (a00 * m10 + a01 * m11 + a10 * m00 + a11 * m01);
        let j11 = a10 * m10 + a11 * m11;
        let g = if alpha < 1.0 && s > 0.0 {
            (1.0 - alpha) * alpha * r * r * inv * inv / s
        } else {
            0.0
        };
        self.p = [
            j00 + g * u0 * u0 + r * k0 * k0,
            j01 + g * u0 * u1 + r * k0 * k1,
            j11 + g * u1 * u1 + r * k1 * k1,
        ];
        let kv = [k0 * v, k1 * v];
        self.x[0] += kv[0];
        self.x[1] += kv[1];
        self.alpha = alpha;
        self.gain = k0 + k1;
        kv
    }

    /// Whether |a|, |b| ≤ `x_bound` (so finite), P is finite and tr P ≤ `p_bound`.
    #[inline]
    pub(crate) fn healthy(&self, x_bound: f64, p_bound: f64) -> bool {
        let tr = self.p[0] + self.p[2];
        self.x[0].abs() <= x_bound
            && self.x[1].abs() <= x_bound
            && self.p[1].is_finite()
            && tr <= p_bound
    }
}

/// Advances `pow` = b^k to b^(k+1) and returns d = (1 − b)/(1 − b^(k+1)). Once b^(k+1) is
/// below f64 resolution it is held at 0 (d = 1 − b): no division, and no subnormal numbers,
/// which cost ~100 cycles per multiplication.
#[inline]
fn forgetting(b: f64, pow: &mut f64) -> f64 {
    if *pow == 0.0 {
        return 1.0 - b;
    }
    *pow *= b;
    if *pow < 1e-17 {
        *pow = 0.0;
        return 1.0 - b;
    }
    (1.0 - b) / (1.0 - *pow)
}

/// Σ_{j<n} ρ^j = (1 − ρ^n)/(1 − ρ), or n when ρ = 1; `rho_n` = ρ^n.
#[inline]
fn geometric(rho: f64, rho_n: f64, n: f64) -> f64 {
    if rho < 1.0 {
        (1.0 - rho_n) / (1.0 - rho)
    } else {
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_prediction_equals_repeated_steps() {
        let mut one = Axis::start(1.0, 0.5, 0.1, [1e-3, 2e-4], 0.9, 0.9);
        one.x[1] = 0.3;
        one.p[1] = 0.1;
        one.q_mean = [1e-3, -2e-3];
        let mut many = one;
        let step = Predict {
            n: 1,
            phi: 0.97,
            q_scale: 1.3,
        };
        for _ in 0..7 {
            one.predict(&step);
        }
        many.predict(&Predict { n: 7, ..step });
        for (a, b) in one.x.iter().chain(&one.p).zip(many.x.iter().chain(&many.p)) {
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-12), "{a} vs {b}");
        }
    }

    #[test]
    fn update_equals_explicit_inflated_joseph_form() {
        for alpha in [1.0, 0.3, 1e-6] {
            let mut ax = Axis::start(0.0, 0.0, 0.0, [0.0; 2], 0.9, 0.9);
            ax.p = [0.4, 0.1, 0.2];
            let (r, v) = (0.05, 0.7);
            let s = ax.hph();
            let [p00, p01, p11] = ax.p;
            let (u0, u1) = (p00 + p01, p01 + p11);
            let c = 1.0 / alpha - 1.0;
            let pt = [
                p00 + c * u0 * u0 / s,
                p01 + c * u0 * u1 / s,
                p11 + c * u1 * u1 / s,
            ];
            let st = pt[0] + 2.0 * pt[1] + pt[2];
            let k = [(pt[0] + pt[1]) / (st + r), (pt[1] + pt[2]) / (st + r)];
            let m = [[1.0 - k[0], -k[0]], [-k[1], 1.0 - k[1]]];
            let pm = [[pt[0], pt[1]], [pt[1], pt[2]]];
            let mut j = [[0.0; 2]; 2];
            for (i, row) in j.iter_mut().enumerate() {
                for (l, e) in row.iter_mut().enumerate() {
                    for a in 0..2 {
                        for b in 0..2 {
                            *e += m[i][a] * pm[a][b] * m[l][b];
                        }
                    }
                    *e += k[i] * r * k[l];
                }
            }
            let kv = ax.update(alpha, r, v, s);
            assert!((kv[0] - k[0] * v).abs() < 1e-12 && (kv[1] - k[1] * v).abs() < 1e-12);
            let want = [j[0][0], j[0][1], j[1][1]];
            for (a, b) in ax.p.iter().zip(want) {
                assert!(
                    (a - b).abs() <= 1e-9 * b.abs().max(1e-6),
                    "α {alpha}: {a} vs {b}"
                );
            }
        }
    }
}
