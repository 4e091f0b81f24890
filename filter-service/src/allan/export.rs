//! What the noise terms feed: the filter's `[filter.gyr]`/`[filter.acc]` parameters
//! ([`crate::config::TriadParams`]) and a Kalibr IMU noise file.

use crate::config::TriadParams;
use crate::filters::GM_ALLAN_PEAK;
use mti_allan::terms::FLICKER_FACTOR;
use mti_allan::{AllanError, AxisAllan};
use std::fmt::Write as _;

/// τ_B / τ_c of a first-order Gauss–Markov bias: its Allan deviation peaks near τ = 1.89·τ_c.
pub const GAUSS_MARKOV_PEAK_TAU_RATIO: f64 = 1.89;

/// The noise figures of one triad, the [`TriadParams`] fields of the same names and units
/// (u = rad/s or m/s²). A figure that no axis yielded is `None`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct TriadFigures {
    /// White-noise density N, u/√Hz: the mean over the axes.
    pub noise_density: Option<f64>,
    /// Bias instability B, u: the mean over the axes (see [`triad_params_from`]).
    pub bias_instability: Option<f64>,
    /// Gauss–Markov correlation time τ_c, s: the geometric mean over the axes of the variance model's
    /// T, or τ_B/1.89 (see [`triad_params_from`]).
    pub bias_corr_time_s: Option<f64>,
    /// Rate random walk K, u/√s: the mean over the axes.
    pub rate_random_walk: Option<f64>,
}

impl TriadFigures {
    /// Writes the figures present into `p` (the others keep their value).
    pub fn apply_to(&self, p: &mut TriadParams) {
        if let Some(v) = self.noise_density {
            p.noise_density = v;
        }
        if let Some(v) = self.bias_instability {
            p.bias_instability = v;
        }
        if let Some(v) = self.bias_corr_time_s {
            p.bias_corr_time_s = v;
        }
        if let Some(v) = self.rate_random_walk {
            p.rate_random_walk = v;
        }
    }
}

fn mean(vals: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = vals.flatten().filter(|x| x.is_finite()).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The geometric mean of the positive finite values, if any: the mean of a scale such as a
/// correlation time, whose estimates scatter evenly in ln (one axis at 2× is as wrong as one
/// at ½×).
fn geometric_mean(vals: impl Iterator<Item = f64>) -> Option<f64> {
    let logs: Vec<f64> = vals
        .filter(|x| x.is_finite() && *x > 0.0)
        .map(f64::ln)
        .collect();
    (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

/// The triad's figures from the analyses of its axes (x, y, z, or any number of axes): each
/// the mean of the axes that yielded it. The bias figures are those of the filter's
/// Gauss–Markov bias: where the axes' variance models have a Gauss–Markov term (see
/// [`mti_allan::terms::fit_variance_model_terms`]), the mean over those axes of its level
/// (B = σ_GM·0.6184/0.664, which the filter's default `q_b` inverts to σ_GM) and the geometric
/// mean of its correlation time T (closer to the truth than the arithmetic mean or one axis,
/// and than the curve's reading; figures in `EVALUATION.md`, from
/// `filter-service/examples/allan_kstudy.rs` with `SIM_GM=1 PRINT_T=1`). Where no axis has
/// one, B and τ_B/1.89 as read from the curves.
pub fn triad_params_from(axes: &[AxisAllan]) -> TriadFigures {
    let gm: Vec<(f64, f64)> = axes
        .iter()
        .filter_map(|a| a.terms.model.and_then(|m| m.gauss_markov))
        .collect();
    let (bias_instability, bias_corr_time_s) = if gm.is_empty() {
        let tau_b = mean(axes.iter().map(|a| a.b_tau_s));
        (
            mean(axes.iter().map(|a| a.b)),
            tau_b.map(|t| t / GAUSS_MARKOV_PEAK_TAU_RATIO),
        )
    } else {
        (
            mean(
                gm.iter()
                    .map(|&(var, _)| Some(var.sqrt() * GM_ALLAN_PEAK / FLICKER_FACTOR)),
            ),
            geometric_mean(gm.iter().map(|&(_, t)| t)),
        )
    };
    TriadFigures {
        noise_density: mean(axes.iter().map(|a| a.n)),
        bias_instability,
        bias_corr_time_s,
        rate_random_walk: mean(axes.iter().map(|a| a.k)),
    }
}

fn write_triad(out: &mut String, name: &str, unit: &str, f: &TriadFigures) {
    let _ = writeln!(out, "[filter.{name}]");
    let mut any = false;
    let mut line = |key: &str, v: Option<f64>, u: String| {
        if let Some(v) = v {
            let _ = writeln!(out, "{key} = {v:e} # {u}");
            any = true;
        }
    };
    line("noise_density", f.noise_density, format!("{unit}/√Hz"));
    line("bias_instability", f.bias_instability, unit.to_string());
    line("bias_corr_time_s", f.bias_corr_time_s, "s".to_string());
    line("rate_random_walk", f.rate_random_walk, format!("{unit}/√s"));
    if !any {
        let _ = writeln!(out, "# no figure could be estimated: the defaults apply");
    }
}

/// The `[filter.gyr]` and `[filter.acc]` tables (TOML) with the figures present; a figure
/// missing is left out, so the filter's default for that triad applies. `source` goes into a
/// header comment (e.g. the recording's name).
pub fn emit_config(gyr: &TriadFigures, acc: &TriadFigures, source: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Noise figures from the Allan deviation of {source} (IEEE Std 952; `mti allan`).\n\
         # The filter derives r0, q_a, q_b and beta from them at the stream's rate."
    );
    write_triad(&mut out, "gyr", "rad/s", gyr);
    out.push('\n');
    write_triad(&mut out, "acc", "m/s²", acc);
    out
}

/// A Kalibr IMU noise file (YAML): `gyroscope_noise_density` (rad/s/√Hz),
/// `gyroscope_random_walk` (rad/s²/√Hz), `accelerometer_noise_density` (m/s²/√Hz),
/// `accelerometer_random_walk` (m/s³/√Hz), continuous-time values (Kalibr's random walk is
/// the rate random walk K), plus `rostopic` and `update_rate` (Hz). Errors if N or K is
/// missing on either triad.
pub fn kalibr_yaml(
    gyr: &TriadFigures,
    acc: &TriadFigures,
    rate_hz: f64,
    rostopic: &str,
) -> Result<String, AllanError> {
    let need = |v: Option<f64>, term| v.ok_or(AllanError::MissingTerm { term });
    let gn = need(gyr.noise_density, "gyroscope noise_density")?;
    let gk = need(gyr.rate_random_walk, "gyroscope rate_random_walk")?;
    let an = need(acc.noise_density, "accelerometer noise_density")?;
    let ak = need(acc.rate_random_walk, "accelerometer rate_random_walk")?;
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(AllanError::BadRate(rate_hz));
    }
    Ok(format!(
        "# IMU noise model from the Allan deviation (IEEE Std 952; `mti allan`)\n\
         # Continuous-time values; Kalibr users often inflate them (e.g. x10) for unmodelled effects.\n\
         # Accelerometers\n\
         accelerometer_noise_density: {an:e}   # m/s^2/sqrt(Hz) (white noise)\n\
         accelerometer_random_walk: {ak:e}     # m/s^3/sqrt(Hz) (bias random walk)\n\
         # Gyroscopes\n\
         gyroscope_noise_density: {gn:e}       # rad/s/sqrt(Hz) (white noise)\n\
         gyroscope_random_walk: {gk:e}         # rad/s^2/sqrt(Hz) (bias random walk)\n\
         rostopic: {rostopic}\n\
         update_rate: {rate_hz}               # Hz\n"
    ))
}
