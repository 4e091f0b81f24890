//! Equivalent degrees of freedom of the overlapping Allan variance (Greenhall & Riley 2004, as
//! `allantools.edf_greenhall`), and chi-squared confidence intervals (NIST SP1065 eq. 45). Noise
//! types are given by the exponent α of the rate's power spectrum S_y(f) ∝ f^α: α = 2 white
//! phase, 1 flicker phase, 0 white rate, −1 flicker rate, −2 random-walk rate (see
//! `docs/allan.md`).

use super::AllanError;

/// The 1-σ two-sided confidence level, erf(1/√2) ≈ 0.6827.
pub const ONE_SIGMA: f64 = 0.682_689_492_137_085_9;

/// Which noise type the degrees of freedom assume at each τ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CiNoise {
    /// From the curve's local log–log slope μ/2 at each τ: α = round(−2·slope − 1), clamped to
    /// −2…1 (SP1065 Table 5: σ² ∝ τ^μ, μ = −α − 1), and to −2…0 beyond m = 100 (flicker
    /// phase noise is a short-τ effect; a steep stretch at long τ is scatter, and α = 1 would
    /// claim far too many degrees of freedom there).
    #[default]
    Auto,
    /// This exponent α (2, 1, 0, −1 or −2) at every τ.
    Fixed(i32),
}

/// α for a local ADEV log–log slope (see [`CiNoise::Auto`]).
pub fn alpha_from_slope(slope: f64) -> i32 {
    if !slope.is_finite() {
        return 0;
    }
    (-2.0 * slope - 1.0).round().clamp(-2.0, 1.0) as i32
}

const J_MAX: f64 = 100.0;

/// Greenhall's equivalent degrees of freedom of the overlapping (unmodified) Allan variance
/// at averaging factor m from `n_phase` phase points (N + 1 for N rate samples), for noise
/// exponent `alpha` in −2…2. Dimensionless.
pub fn edf_oadev(alpha: i32, m: usize, n_phase: usize) -> Result<f64, AllanError> {
    if !(-2..=2).contains(&alpha) {
        return Err(AllanError::BadOption {
            name: "ci_noise",
            reason: format!("alpha {alpha} is not in -2..=2"),
        });
    }
    if m == 0 || n_phase < 2 * m + 2 {
        return Err(AllanError::BadOption {
            name: "m",
            reason: format!("m = {m} needs at least {} phase points", 2 * m + 2),
        });
    }
    let d = 2.0;
    let mf = m as f64;
    let nf = n_phase as f64;
    let (f, s) = (mf, mf); // unmodified: F = m; overlapping: S = m
    let l = mf / f + mf * d;
    let big_m = 1.0 + (s * (nf - l) / mf).floor();
    let j = big_m.min((d + 1.0) * s);
    let r = big_m / s;
    let a = alpha;
    let inv = if a <= 0 {
        if j <= J_MAX {
            let mp = if mf * (d + 1.0) <= J_MAX {
                mf
            } else {
                f64::INFINITY
            };
            basic_sum(j, big_m, s, mp, a) / (sz(0.0, mp, a).powi(2) * big_m)
        } else if r > d + 1.0 {
            let (a0, a1) = table2(a);
            (a0 - a1 / r) / r
        } else {
            let mp = J_MAX / r;
            basic_sum(J_MAX, J_MAX, mp, f64::INFINITY, a)
                / (sz(0.0, f64::INFINITY, a).powi(2) * J_MAX)
        }
    } else if a == 1 {
        let (b0, b1) = (15.23, 12.0); // Table 3, d = 2
        if j <= J_MAX {
            basic_sum(j, big_m, s, mf, 1) / (sz(0.0, mf, 1).powi(2) * big_m)
        } else if r > d + 1.0 {
            let (a0, a1) = table2(1);
            (a0 - a1 / r) / ((b0 + b1 * mf.ln()).powi(2) * r)
        } else {
            let mp = J_MAX / r;
            basic_sum(J_MAX, J_MAX, mp, mp, 1) / ((b0 + b1 * mf.ln()).powi(2) * J_MAX)
        }
    } else {
        // α = 2, case 4 (the K ≤ d branch is not defined by allantools either; use the same
        // formula, which stays positive)
        let a0 = 70.0 / 36.0; // binom(8,4)/binom(4,2)^2
        let a1 = d / 2.0;
        (a0 - a1 / r) / big_m
    };
    let edf = 1.0 / inv;
    if edf.is_finite() && edf > 0.0 {
        Ok(edf)
    } else {
        // degenerate corner: fall back to the simple count of independent differences
        Ok(((nf - 1.0) / (2.0 * mf)).max(1.0))
    }
}

/// Greenhall's Table 2, d = 2 (a0, a1) for α = 2…−2.
fn table2(alpha: i32) -> (f64, f64) {
    match alpha {
        2 => (35.0 / 18.0, 1.0),
        1 => (790.0, 410.0),
        0 => (2.0 / 3.0, 1.0 / 3.0),
        -1 => (0.852, 0.375),
        _ => (1.079, 0.368),
    }
}

/// Eq. (10).
fn basic_sum(j: f64, big_m: f64, s: f64, f: f64, alpha: i32) -> f64 {
    let first = sz(0.0, f, alpha).powi(2);
    let second = (1.0 - j / big_m) * sz(j / s, f, alpha).powi(2);
    let mut third = 0.0;
    for jj in 1..(j as i64) {
        let jj = jj as f64;
        third += 2.0 * (1.0 - jj / big_m) * sz(jj / s, f, alpha).powi(2);
    }
    first + second + third
}

/// Eq. (9), d = 2.
fn sz(t: f64, f: f64, alpha: i32) -> f64 {
    6.0 * sx(t, f, alpha) - 4.0 * sx(t - 1.0, f, alpha) - 4.0 * sx(t + 1.0, f, alpha)
        + sx(t - 2.0, f, alpha)
        + sx(t + 2.0, f, alpha)
}

/// Eq. (8).
fn sx(t: f64, f: f64, alpha: i32) -> f64 {
    if f.is_infinite() {
        return sw(t, alpha + 2);
    }
    f * f * (2.0 * sw(t, alpha) - sw(t - 1.0 / f, alpha) - sw(t + 1.0 / f, alpha))
}

/// Eq. (7).
fn sw(t: f64, alpha: i32) -> f64 {
    let lg = |p: i32| {
        if t == 0.0 {
            0.0
        } else {
            t.powi(p) * t.abs().ln()
        }
    };
    match alpha {
        2 => -t.abs(),
        1 => lg(2),
        0 => t.abs().powi(3),
        -1 => lg(4),
        -2 => t.abs().powi(5),
        -3 => lg(6),
        _ => t.abs().powi(7),
    }
}

/// The confidence interval (low, high) of a deviation `dev` estimated with `edf` degrees of
/// freedom at two-sided level `confidence`: σ·√(edf/χ²_{1−p}) … σ·√(edf/χ²_p),
/// p = (1 − confidence)/2 (SP1065 eq. 45). Same unit as `dev`.
pub fn confidence_interval(dev: f64, edf: f64, confidence: f64) -> (f64, f64) {
    let p = (1.0 - confidence) / 2.0;
    let lo = chi2_quantile(1.0 - p, edf);
    let hi = chi2_quantile(p, edf);
    (dev * (edf / lo).sqrt(), dev * (edf / hi).sqrt())
}

/// The p-quantile of the chi-squared distribution with `k` (> 0, not necessarily integer)
/// degrees of freedom: x with P(k/2, x/2) = p. NaN for p outside (0, 1) or k ≤ 0.
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && k > 0.0 && k.is_finite()) {
        return f64::NAN;
    }
    let a = k / 2.0;
    // Wilson–Hilferty start
    let z = normal_quantile(p);
    let h = 2.0 / (9.0 * k);
    let mut x = (k * (1.0 - h + z * h.sqrt()).powi(3)).max(1e-300);
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for _ in 0..200 {
        let g = gamma_p(a, x / 2.0) - p;
        if g < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        // pdf of chi2(k) at x
        let ln_pdf = (a - 1.0) * (x / 2.0).ln() - x / 2.0 - ln_gamma(a) - std::f64::consts::LN_2;
        let pdf = ln_pdf.exp();
        let mut next = x - g / pdf;
        if !(next.is_finite() && next > lo && next < hi) || pdf == 0.0 {
            next = if hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                2.0 * x.max(lo) + 1.0
            };
        }
        if (next - x).abs() <= 1e-14 * x.abs() {
            return next;
        }
        x = next;
    }
    x
}

/// Standard normal quantile (Acklam's rational approximation, ~1e-9), used as a start value.
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let pl = 0.02425;
    if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -normal_quantile(1.0 - p)
    }
}

/// ln Γ(x), x > 0 (Lanczos, g = 7, 9 terms; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut s = G[0];
    for (i, g) in G.iter().enumerate().skip(1) {
        s += g / (x + i as f64);
    }
    let t = x + 7.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// The regularised lower incomplete gamma function P(a, x), a > 0, x ≥ 0.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    // ln of x^a e^-x / Γ(a), written to limit cancellation for large a
    let ln_front = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        // series
        let mut ap = a;
        let mut del = 1.0 / a;
        let mut sum = del;
        for _ in 0..1_000_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_front).exp().min(1.0)
    } else {
        // continued fraction (modified Lentz) for Q
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1_000_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (ln_front + h.ln()).exp()).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_tables() {
        // scipy.stats.chi2.ppf
        let cases = [
            (0.025, 10.0, 3.246_972_780_236_841_3),
            (0.975, 10.0, 20.483_177_350_807_388),
            (0.158_655_253_931_457, 1.0, 0.040_069_504_633_640_916),
            (0.5, 3.5, 2.860_589_403_066_55),
            (0.841_344_746_068_543, 1000.0, 1_044.706_481_300_647_3),
            (0.841_344_746_068_543, 2.5e6, 2_502_236.067_679_369_4),
        ];
        for (p, k, want) in cases {
            let got = chi2_quantile(p, k);
            assert!(
                ((got - want) / want).abs() < 1e-7,
                "p {p} k {k}: {got} vs {want}"
            );
        }
        assert!(chi2_quantile(0.0, 3.0).is_nan());
        assert!(chi2_quantile(0.5, -1.0).is_nan());
    }

    #[test]
    fn edf_is_positive_and_grows_with_length() {
        for a in -2..=2 {
            let e1 = edf_oadev(a, 10, 1_000).unwrap();
            let e2 = edf_oadev(a, 10, 10_000).unwrap();
            assert!(e1 > 0.0 && e2 > e1, "alpha {a}: {e1} {e2}");
        }
        assert!(edf_oadev(3, 10, 1000).is_err());
        // allantools.ci.edf_greenhall(alpha, 2, m, 360001, overlapping=True)
        let want = [
            (
                -2,
                [
                    274_633.393_775_012_8,
                    66_110.207_586_497_33,
                    8_339.542_233_050_555,
                    332.106_007_189_732_05,
                    1.885_270_841_556_217,
                ],
            ),
            (
                -1,
                [
                    322_542.917_586_132_36,
                    82_485.764_186_147_51,
                    10_561.578_829_079_499,
                    420.706_200_279_402_2,
                    2.552_421_271_637_716_6,
                ],
            ),
            (
                0,
                [
                    281_738.551_985_025_06,
                    91_520.572_890_340_35,
                    13_497.787_541_678_13,
                    537.752_548_948_114_7,
                    3.484_806_543_099_973,
                ],
            ),
            (
                1,
                [
                    228_912.639_737_360_85,
                    126_932.251_603_277_1,
                    40_320.765_703_147_5,
                    4_369.476_321_223_804,
                    71.097_549_674_411_65,
                ],
            ),
        ];
        for (a, vals) in want {
            for (m, w) in [1, 5, 40, 1000, 100_000].into_iter().zip(vals) {
                let e = edf_oadev(a, m, 360_001).unwrap();
                assert!(((e - w) / w).abs() < 1e-9, "alpha {a} m {m}: {e} vs {w}");
            }
        }
        assert!(edf_oadev(0, 10, 20).is_err());
    }
}
