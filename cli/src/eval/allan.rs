//! The static scenario's Allan table (the paper's Table 1): N, B (with τ), K and the Allan
//! deviation at τ = 1 s per axis, for the raw stream and each algorithm's output.

use mti_filter::allan::{AllanOptions, Phase, analyse_axes};
use serde::Serialize;

/// One axis' terms, SI units (gyr rad/s, acc m/s²).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub(crate) struct AxisTerms {
    /// `gyr` or `acc`.
    pub sensor: &'static str,
    /// `x`, `y` or `z`.
    pub axis: &'static str,
    /// White-noise density N, u/√Hz (`null` if not estimable).
    #[serde(rename = "N")]
    pub n: Option<f64>,
    /// Bias instability B, u.
    #[serde(rename = "B")]
    pub b: Option<f64>,
    /// τ of B, s.
    #[serde(rename = "B_tau_s")]
    pub b_tau_s: Option<f64>,
    /// Rate random walk K, u/√s.
    #[serde(rename = "K")]
    pub k: Option<f64>,
    /// Overlapping Allan deviation at τ = 1 s (m = round(f_s)), u.
    pub adev_1s: Option<f64>,
}

const AXES: [(&str, &str); 6] = [
    ("gyr", "x"),
    ("gyr", "y"),
    ("gyr", "z"),
    ("acc", "x"),
    ("acc", "y"),
    ("acc", "z"),
];

/// The terms of the six axes of `out` (per sample gyr x, y, z, acc x, y, z) at `rate_hz`.
/// An axis that cannot be analysed (too short) has every term `None`.
pub(crate) fn terms(out: &[[f64; 6]], rate_hz: f64) -> Vec<AxisTerms> {
    let cols: Vec<Vec<f64>> = (0..6).map(|j| out.iter().map(|r| r[j]).collect()).collect();
    let refs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let res = analyse_axes(&refs, rate_hz, &AllanOptions::default(), 0);
    AXES.iter()
        .zip(res)
        .zip(&refs)
        .map(|(((sensor, axis), r), y)| {
            let adev_1s = Phase::from_rate(y, rate_hz)
                .ok()
                .and_then(|p| p.oadev(rate_hz.round() as usize));
            match r {
                Ok(a) => AxisTerms {
                    sensor,
                    axis,
                    n: a.n,
                    b: a.b,
                    b_tau_s: a.b_tau_s,
                    k: a.k,
                    adev_1s,
                },
                Err(e) => {
                    tracing::warn!("Allan analysis of {sensor} {axis}: {e}");
                    AxisTerms {
                        sensor,
                        axis,
                        n: None,
                        b: None,
                        b_tau_s: None,
                        k: None,
                        adev_1s,
                    }
                }
            }
        })
        .collect()
}
