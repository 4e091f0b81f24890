//! Allan deviation analysis of rate data (IEEE Std 952 noise terms), with no I/O.
//!
//! The overlapping Allan deviation of a static record (gyroscope rad/s or accelerometer m/s²),
//! computed by the cumulative-sum method with exactly the conventions of `allantools.oadev`; on
//! top of the curve, confidence intervals from Greenhall's equivalent degrees of freedom
//! ([`edf`]), the noise terms N, B and K ([`terms`]), unit conversions ([`units`]), how well a
//! record's length can pin K at all ([`bounds`]), and the rate ramp R, reported and optionally
//! removed first ([`trend`]). The method is described in `docs/allan.md`. What the terms feed
//! (the filter's parameters and a Kalibr IMU file) is the filter's: `mti_filter::allan::export`.
//!
//! The principal types: [`AllanOptions`] and [`TauSpec`] in, [`AxisAllan`] (the curve, its
//! confidence intervals and the [`NoiseTerms`]) out of [`analyse_axis`] / [`analyse_axes`];
//! the bare curve [`AllanCurve`] from [`oadev`]; [`Phase`] for the cumulative sums; and
//! [`AllanError`] for every bad input. Pure computation: no I/O crate and no iceoryx2
//! (`scripts/check-pure-crates.sh`).

pub mod bounds;
pub mod edf;
pub mod terms;
pub mod trend;
pub mod units;

use serde::Serialize;

pub use edf::{CiNoise, ONE_SIGMA, chi2_quantile, edf_oadev};
pub use terms::{FitRange, NoiseTerms, TermOptions, local_slopes, noise_terms};

/// Errors of the Allan analysis: every bad input is one of these, nothing panics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AllanError {
    /// No samples at all.
    #[error("no samples")]
    Empty,
    /// Too few samples for even the shortest τ (at least 3 are needed: two second differences).
    #[error("{n} samples are too few for an Allan deviation (at least {need} needed)")]
    TooShort {
        /// Number of samples given.
        n: usize,
        /// Number of samples needed.
        need: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first non-finite sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The sample rate is not a finite positive number.
    #[error("sample rate {0} Hz is not a finite positive number")]
    BadRate(f64),
    /// None of the requested τ values is computable for this record.
    #[error(
        "no valid tau: every requested averaging time is shorter than 1/fs or longer than allowed by the record ((N-1)/2 samples)"
    )]
    NoValidTaus,
    /// An option is out of its range.
    #[error("bad option {name}: {reason}")]
    BadOption {
        /// The option's name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A noise term needed for an export could not be estimated from the data.
    #[error(
        "{term} could not be estimated from the data (record too short or no region of the expected slope)"
    )]
    MissingTerm {
        /// The term's name (`noise_density`, `rate_random_walk`, …).
        term: &'static str,
    },
}

/// The smallest record: three samples give the phase four points and two second differences
/// at m = 1.
pub const MIN_SAMPLES: usize = 3;

/// The phase of a rate record: θ_0 = 0, θ_{k+1} = Σ_{i≤k} (y_i − ȳ), in units of u·sample
/// (the 1/f_s factor is applied in [`Phase::oavar`]). Computed once, reused for every τ.
#[derive(Debug, Clone)]
pub struct Phase {
    theta: Vec<f64>,
    fs: f64,
}

impl Phase {
    /// Integrates rate samples `y` (signal unit u, e.g. rad/s) taken at `fs` Hz, after removing
    /// their mean. The sums are compensated (Kahan–Babuška), so the phase carries no
    /// accumulated rounding error beyond one rounding per point.
    pub fn from_rate(y: &[f64], fs: f64) -> Result<Self, AllanError> {
        Self::from_rate_without_ramp(y, fs, 0.0)
    }

    /// [`from_rate`](Self::from_rate) of `y` minus the straight line of slope `ramp` (u/s)
    /// through zero at the record's middle ([`trend::ramp_at`]): the phase of a detrended
    /// rate. A `ramp` of 0 gives exactly [`from_rate`](Self::from_rate).
    pub fn from_rate_without_ramp(y: &[f64], fs: f64, ramp: f64) -> Result<Self, AllanError> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(AllanError::BadRate(fs));
        }
        if y.is_empty() {
            return Err(AllanError::Empty);
        }
        if let Some((index, &value)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(AllanError::NonFinite { index, value });
        }
        if y.len() < MIN_SAMPLES {
            return Err(AllanError::TooShort {
                n: y.len(),
                need: MIN_SAMPLES,
            });
        }
        let mean = compensated_sum(y.iter().copied()) / y.len() as f64;
        let mut theta = Vec::with_capacity(y.len() + 1);
        theta.push(0.0);
        let (mut s, mut c) = (0.0f64, 0.0f64);
        let n = y.len();
        for (i, &v) in y.iter().enumerate() {
            let x = v - mean - trend::ramp_at(i, n, fs, ramp);
            let t = s + x;
            if s.abs() >= x.abs() {
                c += (s - t) + x;
            } else {
                c += (x - t) + s;
            }
            s = t;
            theta.push(s + c);
        }
        Ok(Self { theta, fs })
    }

    /// Number of rate samples N (the phase has N + 1 points).
    pub fn samples(&self) -> usize {
        self.theta.len() - 1
    }

    /// The sample rate f_s, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.fs
    }

    /// The largest averaging factor m with at least two second differences, (N − 1)/2.
    pub fn max_m(&self) -> usize {
        (self.samples() - 1) / 2
    }

    /// The overlapping Allan variance at τ = m/f_s, u². `None` if m is 0 or above
    /// [`Phase::max_m`].
    pub fn oavar(&self, m: usize) -> Option<f64> {
        if m == 0 || m > self.max_m() {
            return None;
        }
        let p = &self.theta;
        let n = p.len() - 2 * m;
        let sum = second_difference_energy(&p[..n], &p[m..m + n], &p[2 * m..2 * m + n]);
        let mf = m as f64;
        Some(sum / (2.0 * n as f64 * mf * mf))
    }

    /// The overlapping Allan deviation at τ = m/f_s, u (see [`Phase::oavar`]).
    pub fn oadev(&self, m: usize) -> Option<f64> {
        self.oavar(m).map(f64::sqrt)
    }
}

/// Σ (c_i − 2 b_i + a_i)² over three equally long slices, the inner loop of every τ, in eight
/// independent lanes that the compiler keeps in SIMD registers (no bounds checks: fixed-size
/// chunks).
fn second_difference_energy(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    const L: usize = 8;
    let mut acc = [0.0f64; L];
    let (ac, ar) = a.as_chunks::<L>();
    let (bc, br) = b.as_chunks::<L>();
    let (cc, cr) = c.as_chunks::<L>();
    for ((x, y), z) in ac.iter().zip(bc).zip(cc) {
        for l in 0..L {
            let d = z[l] - 2.0 * y[l] + x[l];
            acc[l] += d * d;
        }
    }
    let mut sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    for ((x, y), z) in ar.iter().zip(br).zip(cr) {
        let d = z - 2.0 * y + x;
        sum += d * d;
    }
    sum
}

fn compensated_sum(it: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut c) = (0.0f64, 0.0f64);
    for x in it {
        let t = s + x;
        if s.abs() >= x.abs() {
            c += (s - t) + x;
        } else {
            c += (x - t) + s;
        }
        s = t;
    }
    s + c
}

/// Which averaging times to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub enum TauSpec {
    /// Log-spaced averaging factors m = round(10^(i/p)), i = 0, 1, …, from 1 up to
    /// (N − 1)/2, duplicates removed; p points per decade (≥ 1).
    PerDecade(u32),
    /// These averaging times, s: m = round(τ·f_s) (ties to even, as numpy); values giving
    /// m < 1 or m > (N − 1)/2 are dropped, duplicates removed, sorted (as `allantools`'
    /// `tau_generator`).
    Taus(Vec<f64>),
}

impl Default for TauSpec {
    /// Ten points per decade.
    fn default() -> Self {
        TauSpec::PerDecade(10)
    }
}

/// The averaging factors m for `spec` and a record of `n_samples` samples at `fs` Hz:
/// sorted, unique, each within 1..=(N − 1)/2.
pub fn averaging_factors(
    spec: &TauSpec,
    n_samples: usize,
    fs: f64,
) -> Result<Vec<usize>, AllanError> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(AllanError::BadRate(fs));
    }
    if n_samples < MIN_SAMPLES {
        return Err(AllanError::TooShort {
            n: n_samples,
            need: MIN_SAMPLES,
        });
    }
    let max_m = (n_samples - 1) / 2;
    let mut ms: Vec<usize> = match spec {
        TauSpec::PerDecade(p) => {
            if *p == 0 {
                return Err(AllanError::BadOption {
                    name: "points_per_decade",
                    reason: "must be at least 1".into(),
                });
            }
            let mut v = Vec::new();
            for i in 0.. {
                let m = 10f64.powf(i as f64 / *p as f64).round();
                if m > max_m as f64 {
                    break;
                }
                v.push(m as usize);
            }
            v
        }
        TauSpec::Taus(taus) => taus
            .iter()
            .filter(|t| t.is_finite())
            .map(|t| (t * fs).round_ties_even())
            .filter(|&m| m >= 1.0 && m <= max_m as f64)
            .map(|m| m as usize)
            .collect(),
    };
    ms.sort_unstable();
    ms.dedup();
    if ms.is_empty() {
        return Err(AllanError::NoValidTaus);
    }
    Ok(ms)
}

/// The bare curve: averaging times and overlapping Allan deviations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AllanCurve {
    /// Averaging factors m (τ = m/f_s).
    pub m: Vec<usize>,
    /// Averaging times τ, s.
    pub taus_s: Vec<f64>,
    /// Overlapping Allan deviation at each τ, in the signal's unit u.
    pub adev: Vec<f64>,
    /// Number of rate samples N.
    pub samples: usize,
    /// Sample rate f_s, Hz.
    pub rate_hz: f64,
}

/// The overlapping Allan deviation of rate samples `y` (unit u) at `fs` Hz for the averaging
/// times of `spec`, matching `allantools.oadev(y, fs, data_type="freq", taus)`.
pub fn oadev(y: &[f64], fs: f64, spec: &TauSpec) -> Result<AllanCurve, AllanError> {
    let phase = Phase::from_rate(y, fs)?;
    let m = averaging_factors(spec, y.len(), fs)?;
    Ok(curve_of(&phase, m))
}

fn curve_of(phase: &Phase, m: Vec<usize>) -> AllanCurve {
    let adev = m
        .iter()
        .map(|&mj| phase.oadev(mj).unwrap_or(f64::NAN))
        .collect();
    AllanCurve {
        taus_s: m.iter().map(|&mj| mj as f64 / phase.fs).collect(),
        m,
        adev,
        samples: phase.samples(),
        rate_hz: phase.fs,
    }
}

/// Everything [`analyse_axis`] can be told.
#[derive(Debug, Clone, PartialEq)]
pub struct AllanOptions {
    /// The averaging times. Default 10 per decade.
    pub taus: TauSpec,
    /// Two-sided confidence level of `ci_low`/`ci_high`, in (0, 1). Default [`ONE_SIGMA`]
    /// (0.6827, the 1-σ interval, as `allantools`).
    pub confidence: f64,
    /// The noise type assumed for the degrees of freedom. Default [`CiNoise::Auto`].
    pub ci_noise: CiNoise,
    /// How the noise terms are read from the curve.
    pub terms: TermOptions,
    /// Remove the rate's straight-line fit (the rate ramp R, [`trend`]) before the analysis.
    /// Default false: it also removes the straight-line part of a rate random walk, which
    /// lowers K (see [`trend`]; by how much is in `EVALUATION.md`).
    pub detrend: bool,
}

impl Default for AllanOptions {
    fn default() -> Self {
        Self {
            taus: TauSpec::default(),
            confidence: ONE_SIGMA,
            ci_noise: CiNoise::Auto,
            terms: TermOptions::default(),
            detrend: false,
        }
    }
}

/// The Allan analysis of one axis. Serialises with the field names of `mti allan --json`
/// (`taus_s`, `adev`, `ci_low`, `ci_high`, `N`, `B`, `B_tau_s`, `K`, `R`, `R_removed`), SI
/// units; a term that could not be estimated is `null`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisAllan {
    /// Averaging times τ, s.
    pub taus_s: Vec<f64>,
    /// Overlapping Allan deviation, u (rad/s or m/s²).
    pub adev: Vec<f64>,
    /// Lower end of the confidence interval of `adev`, u.
    pub ci_low: Vec<f64>,
    /// Upper end of the confidence interval of `adev`, u.
    pub ci_high: Vec<f64>,
    /// White-noise density N (angle/velocity random walk), u/√Hz: the slope −½ line at τ = 1 s.
    #[serde(rename = "N")]
    pub n: Option<f64>,
    /// Bias instability B, u: the flat part's σ / 0.664.
    #[serde(rename = "B")]
    pub b: Option<f64>,
    /// The τ at which B was read, s.
    #[serde(rename = "B_tau_s")]
    pub b_tau_s: Option<f64>,
    /// Rate random walk K, u/√s: the slope +½ line at τ = 3 s.
    #[serde(rename = "K")]
    pub k: Option<f64>,
    /// Rate ramp R, u/s: the least-squares slope of the rate against time ([`trend`]).
    #[serde(rename = "R")]
    pub r: Option<f64>,
    /// Whether R's straight line was removed before the curve was computed
    /// ([`AllanOptions::detrend`]).
    #[serde(rename = "R_removed")]
    pub r_removed: bool,
    /// Averaging factors m (τ = m/f_s). Not serialised.
    #[serde(skip)]
    pub m: Vec<usize>,
    /// Equivalent degrees of freedom at each τ. Not serialised.
    #[serde(skip)]
    pub edf: Vec<f64>,
    /// The noise exponent α assumed for each τ's degrees of freedom. Not serialised.
    #[serde(skip)]
    pub alpha: Vec<i32>,
    /// Details of the term fits (τ ranges used), for plotting. Not serialised.
    #[serde(skip)]
    pub terms: NoiseTerms,
    /// Number of rate samples. Not serialised.
    #[serde(skip)]
    pub samples: usize,
    /// Sample rate, Hz. Not serialised.
    #[serde(skip)]
    pub rate_hz: f64,
}

/// The full analysis of one axis' static record: rate samples `samples` (unit u) at `fs` Hz.
/// Curve, confidence intervals and IEEE Std 952 terms; see [`AllanOptions`].
pub fn analyse_axis(
    samples: &[f64],
    fs: f64,
    options: &AllanOptions,
) -> Result<AxisAllan, AllanError> {
    if !(options.confidence > 0.0 && options.confidence < 1.0) {
        return Err(AllanError::BadOption {
            name: "confidence",
            reason: format!("{} is not in (0, 1)", options.confidence),
        });
    }
    options.terms.validate()?;
    let ramp = trend::rate_ramp(samples, fs);
    let phase = match ramp {
        Some(r) if options.detrend => Phase::from_rate_without_ramp(samples, fs, r)?,
        _ => Phase::from_rate(samples, fs)?,
    };
    let m = averaging_factors(&options.taus, samples.len(), fs)?;
    let curve = curve_of(&phase, m);
    let mut a = analyse_curve(curve, options)?;
    a.r = ramp;
    a.r_removed = options.detrend && ramp.is_some();
    Ok(a)
}

/// The analysis of an already computed curve (see [`analyse_axis`]).
pub fn analyse_curve(curve: AllanCurve, options: &AllanOptions) -> Result<AxisAllan, AllanError> {
    let slopes = local_slopes(
        &curve.taus_s,
        &curve.adev,
        options.terms.slope_window_decades,
    );
    let n_phase = curve.samples + 1;
    let alpha: Vec<i32> = match options.ci_noise {
        CiNoise::Fixed(a) => vec![a; curve.m.len()],
        CiNoise::Auto => slopes
            .iter()
            .zip(&curve.m)
            .map(|(&s, &m)| edf::alpha_from_slope(s).min(if m <= 100 { 1 } else { 0 }))
            .collect(),
    };
    let edf: Vec<f64> = curve
        .m
        .iter()
        .zip(&alpha)
        .map(|(&m, &a)| edf_oadev(a, m, n_phase))
        .collect::<Result<_, _>>()?;
    let mut ci_low = Vec::with_capacity(edf.len());
    let mut ci_high = Vec::with_capacity(edf.len());
    for (&dev, &df) in curve.adev.iter().zip(&edf) {
        let (lo, hi) = edf::confidence_interval(dev, df, options.confidence);
        ci_low.push(lo);
        ci_high.push(hi);
    }
    let record_s = curve.samples as f64 / curve.rate_hz;
    let terms = noise_terms(
        &curve.taus_s,
        &curve.adev,
        &curve.m,
        &slopes,
        record_s,
        &options.terms,
    );
    Ok(AxisAllan {
        n: terms.n,
        b: terms.b,
        b_tau_s: terms.b_tau_s,
        k: terms.k,
        r: None,
        r_removed: false,
        taus_s: curve.taus_s,
        adev: curve.adev,
        ci_low,
        ci_high,
        m: curve.m,
        edf,
        alpha,
        terms,
        samples: curve.samples,
        rate_hz: curve.rate_hz,
    })
}

/// [`analyse_axis`] of several axes sampled at the same `fs` Hz (e.g. gyr x, y, z, acc x, y,
/// z), the axes spread over up to `threads` threads (0: the machine's cores). Results in
/// the order of `axes`.
pub fn analyse_axes(
    axes: &[&[f64]],
    fs: f64,
    options: &AllanOptions,
    threads: usize,
) -> Vec<Result<AxisAllan, AllanError>> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
    .clamp(1, axes.len().max(1));
    if threads == 1 {
        return axes.iter().map(|y| analyse_axis(y, fs, options)).collect();
    }
    let mut out: Vec<Option<Result<AxisAllan, AllanError>>> = vec![None; axes.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || {
                    (t..axes.len())
                        .step_by(threads)
                        .map(|i| (i, analyse_axis(axes[i], fs, options)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            // a panic in a worker is a bug: re-raise it here
            match h.join() {
                Ok(v) => {
                    for (i, r) in v {
                        out[i] = Some(r);
                    }
                }
                Err(e) => std::panic::resume_unwind(e),
            }
        }
    });
    out.into_iter()
        .map(|r| r.unwrap_or(Err(AllanError::Empty)))
        .collect()
}

/// The naive O(N·m) overlapping Allan deviation (averages of m samples, differences of
/// adjacent overlapping averages): the definition, for tests and the benchmark's baseline.
/// `None` if m is 0 or above (N − 1)/2.
pub fn oadev_naive(y: &[f64], fs: f64, m: usize) -> Option<f64> {
    let n = y.len();
    if m == 0 || n < MIN_SAMPLES || m > (n - 1) / 2 {
        return None;
    }
    let _ = fs; // the deviation of rate data does not depend on fs, only τ = m/fs does
    let mean = y.iter().sum::<f64>() / n as f64;
    // allantools' phase has N+1 points, so there are N+1−2m second differences; the last one
    // uses the window of samples [N−2m+1 .. N] — identical to averages of windows starting
    // at k and k+m for k = 0..=N−2m.
    let count = n + 1 - 2 * m;
    let mut s = 0.0;
    for k in 0..count {
        let a: f64 = y[k..k + m].iter().map(|v| v - mean).sum::<f64>() / m as f64;
        let b: f64 = y[k + m..k + 2 * m].iter().map(|v| v - mean).sum::<f64>() / m as f64;
        s += (b - a) * (b - a);
    }
    Some((s / (2.0 * count as f64)).sqrt())
}
