//! `[filter]`: which algorithm the service runs and its parameters (`docs/msharkf.md`
//! §Parameters). The noise parameters `r0`, `q_a`, `q_b`, `p0` and `beta` default to values
//! derived from the sensor's noise figures at the stream's rate (see
//! [`crate::filters::TriadResolved`]); a value written in the file overrides the derived one.

use mti_schemas::Algorithm;
use mti_schemas::config::{ConfigError, check_range};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The `[filter]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// The algorithm: `msharkf` (default), `shakf`, `arkf`, `kf` or `none`.
    pub algorithm: Algorithm,
    /// `[filter.gyr]`: parameters of the three gyroscope axes (signal unit rad/s). Keys not
    /// given keep the gyroscope defaults.
    #[serde(deserialize_with = "gyr_over_defaults")]
    pub gyr: TriadParams,
    /// `[filter.acc]`: parameters of the three accelerometer axes (signal unit m/s²). Keys
    /// not given keep the accelerometer defaults (not the gyroscope's).
    #[serde(deserialize_with = "acc_over_defaults")]
    pub acc: TriadParams,
    /// The service waits for `raw` samples by spinning on the queue instead of sleeping on
    /// the event (lowest latency; costs one busy core). Default false.
    pub busy_poll: bool,
    /// With `busy_poll`: spin this long after the last sample, then sleep on the event until
    /// the next one, µs (0–1000000). 0 (the default) spins without ever sleeping.
    pub spin_before_sleep_us: u64,
}

fn gyr_over_defaults<'de, D: serde::Deserializer<'de>>(d: D) -> Result<TriadParams, D::Error> {
    over_defaults(d, TriadParams::mti10_gyr())
}

fn acc_over_defaults<'de, D: serde::Deserializer<'de>>(d: D) -> Result<TriadParams, D::Error> {
    over_defaults(d, TriadParams::mti10_acc())
}

/// Reads a triad's table on top of `base`: the keys given replace base's values, unknown keys
/// and wrong types are errors as usual.
fn over_defaults<'de, D: serde::Deserializer<'de>>(
    d: D,
    base: TriadParams,
) -> Result<TriadParams, D::Error> {
    use serde::de::Error;
    let given = toml::Table::deserialize(d)?;
    let mut merged = toml::Table::try_from(base).map_err(D::Error::custom)?;
    merged.extend(given);
    toml::Value::Table(merged)
        .try_into()
        .map_err(D::Error::custom)
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::Msharkf,
            gyr: TriadParams::mti10_gyr(),
            acc: TriadParams::mti10_acc(),
            busy_poll: false,
            spin_before_sleep_us: 0,
        }
    }
}

impl mti_config::Section for FilterConfig {
    const NAME: &'static str = "filter";

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        FilterConfig::validate(self, origin)
    }
}

impl FilterConfig {
    /// Checks every value's range; errors name the full key (`filter.gyr.c0`) and the value.
    /// `origin` is the file name (or `command line`) the values came from.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        self.gyr.validate(origin, "filter.gyr")?;
        self.acc.validate(origin, "filter.acc")?;
        check_range(
            origin,
            "filter.spin_before_sleep_us",
            self.spin_before_sleep_us,
            0,
            1_000_000,
        )
    }
}

/// The robust statistic t of step 3 (`docs/msharkf.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Statistic {
    /// One t (and one α) per triad: t = ‖v‖ / sqrt(tr C_v) over x, y, z (the paper's).
    Triad,
    /// One t (and one α) per axis: t = |v| / sqrt(c).
    Axis,
    /// One t (and one α) per triad from the axes' own normalised innovations:
    /// t² = (1/n) Σ v_i²/c_i (n axes measured). Unlike `triad`, one axis with a large c
    /// (following a vibration) does not hide a step on another: the default.
    #[default]
    Normalised,
}

/// Where msharkf's R̂ comes from (step 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum NoiseEstimator {
    /// The paper's Sage–Husa recursion on the innovation (bounded, samples within c1): it
    /// learns motion and vibration as noise.
    Innovation,
    /// The same recursion on third differences of the measurement (two bands, the smaller
    /// wins), where motion is not: the default.
    #[default]
    Difference,
}

/// How msharkf adapts Q̂_aa when `adapt_q` is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum QEstimator {
    /// Covariance matching with a trigger (`q_trigger`, `q_gain`, `b_q`, `q_max_factor`).
    Matching,
    /// The steady-state Q of the best-scoring smoother of a bank (unbiased-risk score over
    /// `risk_window_s` and `risk_long_window_s`, admitted within `risk_margin`): the default.
    #[default]
    Risk,
}

/// The initial state of an axis (`x0`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum InitialState {
    /// `"first"` (the default): the state starts at the first measurement, a = z, b = 0.
    #[default]
    First,
    /// A number, in the signal's unit: a = value, b = 0 (the paper uses 0).
    Value(f64),
}

impl Serialize for InitialState {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            InitialState::First => s.serialize_str("first"),
            InitialState::Value(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for InitialState {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = InitialState;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("\"first\" or a number")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<InitialState, E> {
                if v == "first" {
                    Ok(InitialState::First)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<InitialState, E> {
                Ok(InitialState::Value(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<InitialState, E> {
                Ok(InitialState::Value(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<InitialState, E> {
                Ok(InitialState::Value(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}

/// `[filter.gyr]` / `[filter.acc]`: the parameters of one triad. `u` below is the signal's
/// unit: rad/s for the gyroscope, m/s² for the accelerometer. Defaults are those of
/// [`TriadParams::mti10_gyr`] and [`TriadParams::mti10_acc`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TriadParams {
    /// White-noise density N, u/√Hz. Default gyr 5.236e-4 (0.03 °/s/√Hz), acc 7.845e-4
    /// (80 µg/√Hz). Sets the default `r0` = N²·f_s.
    pub noise_density: f64,
    /// Bias instability B (the Allan deviation's flat part reads 0.664·B), u. Default gyr
    /// 8.727e-5 (18 °/h), acc 3.923e-4 (40 µg). Sets the default `q_b`.
    pub bias_instability: f64,
    /// Correlation time τ_c of the Gauss–Markov bias, s. Default 60. Sets the default
    /// `beta` = 1/τ_c.
    pub bias_corr_time_s: f64,
    /// Rate random walk K, u/√s. Default gyr 3e-6, acc 2e-5. Sets the default `q_a` = K²/f_s.
    pub rate_random_walk: f64,
    /// Largest plausible |value|, u: a sample beyond it is absurd and treated like a
    /// non-finite one (the axis only predicts; `NONFINITE_INPUT`). Default gyr 100 rad/s
    /// (MTi-10 ranges reach 35 rad/s), acc 1000 m/s² (they reach 200 m/s²).
    pub max_abs: f64,
    /// Measurement noise R0, u². Default: derived, N²·f_s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r0: Option<f64>,
    /// Process noise of the signal state `a` per sample at the stream rate, u². Default:
    /// derived, K²/f_s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_a: Option<f64>,
    /// Process noise of the bias state `b` per sample at the stream rate, u². Default: derived,
    /// σ_b²·(1 − φ²) with σ_b = 0.664·B/0.6184 (the Gauss–Markov σ whose Allan deviation
    /// peaks at 0.664·B) and φ = 1 − β/f_s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_b: Option<f64>,
    /// Correlation rate β of the bias, 1/s (φ = 1 − β·ΔT). Default: derived, 1/τ_c.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beta: Option<f64>,
    /// Initial covariance P0 = p0·I, u². Default: derived, equal to `r0`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p0: Option<f64>,
    /// Initial state: `"first"` (default: the first measurement) or a number in u (b = 0).
    pub x0: InitialState,
    /// Forgetting factor b of the Sage–Husa R̂ estimate, 0 ≤ b < 1. Default 0.999.
    pub b: f64,
    /// Lower threshold c0 of the three-segment factor (below it α = 1), dimensionless.
    /// Default 1.5 (the paper's 1.2 smooths a static signal 4× less; see EVALUATION.md).
    pub c0: f64,
    /// Upper threshold c1 (above it α = α_min and R̂ is not updated), dimensionless, ≥ c0.
    /// Default 4.5 (the paper's).
    pub c1: f64,
    /// Smallest adaptive factor α_min, dimensionless, in (0, 1]. Default 1e-6.
    pub alpha_min: f64,
    /// Lower clamp of R̂ as a multiple of R0, dimensionless. Default 0.01.
    pub r_min_factor: f64,
    /// Upper clamp of R̂ as a multiple of R0, dimensionless. Default 4: R̂ learns a unit up to
    /// twice as noisy (σ) as its figures; beyond that, what looks like noise is motion (a
    /// multirotor's rotor lines alias into a 100 Hz stream as broadband "noise" 20–80× R0),
    /// and capping R̂ errs towards less smoothing (EVALUATION.md).
    pub r_max_factor: f64,
    /// The robust statistic: `"normalised"` (default), `"triad"` or `"axis"`.
    pub statistic: Statistic,
    /// Memory of the robust statistic: the weight λ of the newest sample in a running mean of
    /// the normalised squared innovation t² of the samples within c1, from which α is computed; dimensionless, 0 < λ ≤ 1. λ = 1 is the paper's per-sample t. Default
    /// 0.15 (about a 7-sample memory): noise alone seldom lifts the mean above c0², a
    /// sustained manoeuvre lifts it within a few samples (see EVALUATION.md). Outlier gating
    /// of R̂ (t ≤ c1) stays per sample.
    pub statistic_memory: f64,
    /// Adapt Q̂ of the signal state (msharkf only) by covariance matching: when the running
    /// mean of v² exceeds `q_trigger` times that of the predicted c = H P⁻ Hᵀ + R̂, q̂_a grows
    /// by `q_gain` times the excess; otherwise it decays back towards q_a with b_q. Default
    /// false for gyr, true for acc (see EVALUATION.md: the residual form of docs/msharkf.md
    /// has every Q as a fixed point, drifts at rest, and is not used).
    pub adapt_q: bool,
    /// Forgetting factor b_q of the Q̂ estimate's running means (and of q̂), 0 ≤ b_q < 1.
    /// Default 0.999 for gyr, 0.99 (a 1 s memory at 100 Hz) for acc.
    pub b_q: f64,
    /// Upper clamp of Q̂ as a multiple of Q0 (per state), dimensionless, ≥ 1. Default 1e4
    /// for gyr, 1e10 for acc (Q0 from the rate random walk is tiny next to a vibration).
    pub q_max_factor: f64,
    /// Ratio of the running mean of v² to that of c above which Q̂ grows, dimensionless,
    /// ≥ 1. Default 1.5 (on pure noise the ratio's 1 s mean stays within about 1 ± 0.15).
    pub q_trigger: f64,
    /// Fraction of the innovation-variance excess added to q̂_a per sample, dimensionless,
    /// 0 < g ≤ 1. Default 0.1.
    pub q_gain: f64,
    /// Estimate the noise means q̂ and r̂ (shakf, msharkf only). Default false: they leak the
    /// sensor bias into r̂.
    pub estimate_means: bool,
    /// Where msharkf's R̂ comes from: `"difference"` (default: third differences of the
    /// measurement, where motion is not) or `"innovation"` (the paper's Sage–Husa form).
    pub noise_estimator: NoiseEstimator,
    /// How msharkf adapts Q̂_aa with `adapt_q`: `"risk"` (default: the bank of smoothers) or
    /// `"matching"` (covariance matching with a trigger).
    pub q_estimator: QEstimator,
    /// Short scoring memory of the bank's smoothers, s (0.001–1000). Default 5: a smoother
    /// whose score over this window exceeds the best one's by more than `risk_margin`·R̂ is
    /// not chosen (it lags the motion now).
    pub risk_window_s: f64,
    /// Long scoring memory of the bank, s (≥ `risk_window_s`, ≤ 1e4). Default 60: among the
    /// smoothers the short window admits, the best over this window is chosen (at rest the
    /// long smoothers differ by less than a short window can resolve).
    pub risk_long_window_s: f64,
    /// How far above the best short-window score a smoother may be and still be chosen, as a
    /// fraction of R̂ (0–1). Default 0.01.
    pub risk_margin: f64,
}

/// The largest forgetting factor accepted, so that d_k = (1 − b)/(1 − b^(k+1)) stays defined.
const B_MAX: f64 = 1.0 - 1e-9;

impl TriadParams {
    /// MTi-10-like gyroscope defaults: N = 0.03 °/s/√Hz, B = 18 °/h, τ_c = 60 s,
    /// K = 3e-6 rad/s/√s (the simulator's levels); Q̂ not adapted.
    pub fn mti10_gyr() -> Self {
        Self::with_figures(
            0.03_f64.to_radians(),
            (18.0_f64 / 3600.0).to_radians(),
            60.0,
            3.0e-6,
        )
    }

    /// MTi-10-like accelerometer defaults: N = 80 µg/√Hz, B = 40 µg, τ_c = 60 s,
    /// K = 2e-5 m/s²/√s (the simulator's levels); Q̂ adapted by covariance matching.
    pub fn mti10_acc() -> Self {
        const G: f64 = 9.80665;
        let mut p = Self::with_figures(80e-6 * G, 40e-6 * G, 60.0, 2.0e-5);
        p.max_abs = 1000.0;
        // rotor vibration is signal that a random-walk model cannot predict: let Q̂ follow it
        p.adapt_q = true;
        p.b_q = 0.99;
        p.q_max_factor = 1e10;
        p
    }

    /// The default parameters for given noise figures: N in u/√Hz, B in u, τ_c in s,
    /// K in u/√s; `max_abs` 100.
    pub fn with_figures(
        noise_density: f64,
        bias_instability: f64,
        bias_corr_time_s: f64,
        rate_random_walk: f64,
    ) -> Self {
        Self {
            noise_density,
            bias_instability,
            bias_corr_time_s,
            rate_random_walk,
            max_abs: 100.0,
            r0: None,
            q_a: None,
            q_b: None,
            beta: None,
            p0: None,
            x0: InitialState::First,
            b: 0.999,
            c0: 1.5,
            c1: 4.5,
            alpha_min: 1e-6,
            r_min_factor: 0.01,
            r_max_factor: 4.0,
            statistic: Statistic::Normalised,
            statistic_memory: 0.15,
            adapt_q: true,
            b_q: 0.999,
            q_max_factor: 1e4,
            q_trigger: 1.5,
            q_gain: 0.1,
            estimate_means: false,
            noise_estimator: NoiseEstimator::Difference,
            q_estimator: QEstimator::Risk,
            risk_window_s: 5.0,
            risk_long_window_s: 60.0,
            risk_margin: 0.01,
        }
    }

    /// Checks every value's range; `prefix` is the section's key path (`filter.gyr`).
    pub fn validate(&self, origin: &str, prefix: &str) -> Result<(), ConfigError> {
        let key = |k: &str| format!("{prefix}.{k}");
        let chk = |k: &str, v: f64, lo: f64, hi: f64| check_range(origin, &key(k), v, lo, hi);
        chk("noise_density", self.noise_density, 1e-15, 1e6)?;
        chk("bias_instability", self.bias_instability, 0.0, 1e6)?;
        chk("bias_corr_time_s", self.bias_corr_time_s, 1e-6, 1e12)?;
        chk("rate_random_walk", self.rate_random_walk, 0.0, 1e6)?;
        chk("max_abs", self.max_abs, 1e-9, f64::MAX)?;
        if let Some(v) = self.r0 {
            chk("r0", v, 1e-30, 1e12)?;
        }
        if let Some(v) = self.q_a {
            chk("q_a", v, 0.0, 1e12)?;
        }
        if let Some(v) = self.q_b {
            chk("q_b", v, 0.0, 1e12)?;
        }
        if let Some(v) = self.beta {
            chk("beta", v, 0.0, 1e6)?;
        }
        if let Some(v) = self.p0 {
            chk("p0", v, 1e-30, 1e12)?;
        }
        if let InitialState::Value(v) = self.x0 {
            chk("x0", v, -1e12, 1e12)?;
        }
        chk("b", self.b, 0.0, B_MAX)?;
        chk("c0", self.c0, 1e-3, 1e3)?;
        chk("c1", self.c1, self.c0, 1e3)?;
        chk("alpha_min", self.alpha_min, 1e-12, 1.0)?;
        chk("statistic_memory", self.statistic_memory, 1e-6, 1.0)?;
        chk("r_min_factor", self.r_min_factor, 1e-12, 1.0)?;
        chk("r_max_factor", self.r_max_factor, 1.0, 1e12)?;
        chk("b_q", self.b_q, 0.0, B_MAX)?;
        chk("q_max_factor", self.q_max_factor, 1.0, 1e12)?;
        chk("q_trigger", self.q_trigger, 1.0, 1e3)?;
        chk("q_gain", self.q_gain, 1e-6, 1.0)?;
        chk("risk_window_s", self.risk_window_s, 1e-3, 1e3)?;
        chk("risk_margin", self.risk_margin, 0.0, 1.0)?;
        chk(
            "risk_long_window_s",
            self.risk_long_window_s,
            self.risk_window_s,
            1e4,
        )
    }
}

impl Default for TriadParams {
    fn default() -> Self {
        Self::mti10_gyr()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        FilterConfig::default().validate("defaults").unwrap();
    }

    #[test]
    fn toml_section_parses_and_errors_name_keys() {
        let c: FilterConfig = toml::from_str(
            "algorithm = \"arkf\"\n[gyr]\nc0 = 1.5\nx0 = 0\nstatistic = \"axis\"\n[acc]\nx0 = \"first\"\nr0 = 1e-4\n",
        )
        .unwrap();
        assert_eq!(c.algorithm, Algorithm::Arkf);
        assert_eq!(c.gyr.c0, 1.5);
        assert_eq!(c.gyr.x0, InitialState::Value(0.0));
        assert_eq!(c.gyr.statistic, Statistic::Axis);
        // keys not given keep the triad's own defaults
        assert_eq!(c.acc.noise_density, TriadParams::mti10_acc().noise_density);
        assert_eq!(c.acc.max_abs, TriadParams::mti10_acc().max_abs);
        assert_eq!(c.gyr.noise_density, TriadParams::mti10_gyr().noise_density);
        assert_eq!(c.acc.x0, InitialState::First);
        assert_eq!(c.acc.r0, Some(1e-4));
        assert_eq!(c.acc.c1, 4.5);

        assert!(toml::from_str::<FilterConfig>("[gyr]\nc3 = 1.0\n").is_err());
        assert!(toml::from_str::<FilterConfig>("[gyr]\nx0 = \"last\"\n").is_err());

        let mut bad = FilterConfig::default();
        bad.gyr.c0 = -1.0;
        let e = bad.validate("x.toml").unwrap_err().to_string();
        assert!(
            e.contains("filter.gyr.c0") && e.contains("-1") && e.contains("x.toml"),
            "{e}"
        );
        let mut bad = FilterConfig::default();
        bad.acc.c1 = 1.0;
        let e = bad.validate("x.toml").unwrap_err().to_string();
        assert!(e.contains("filter.acc.c1"), "{e}");
        let mut bad = FilterConfig::default();
        bad.acc.r0 = Some(f64::NAN);
        let e = bad.validate("x.toml").unwrap_err().to_string();
        assert!(e.contains("filter.acc.r0") && e.contains("NaN"), "{e}");
    }

    #[test]
    fn serialises_back() {
        let c = FilterConfig::default();
        let text = toml::to_string(&c).unwrap();
        let back: FilterConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
    }
}
