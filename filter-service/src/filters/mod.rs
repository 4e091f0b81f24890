//! The filter algorithms behind one trait, [`ImuFilter`], used by the service and by offline
//! filtering alike. Each filters the six inertial axes (gyr x, y, z, acc x, y, z) of one
//! stream, each axis on its own 2-state model (see `docs/msharkf.md`).
//!
//! [`Kf`], [`Shakf`], [`Arkf`] and [`Msharkf`] share one engine and differ only in the
//! adaptive factor α and the R̂ estimator; [`Passthrough`] is `none`.

mod axis;
mod engine;
mod family;
mod learn;
mod none;
mod params;

pub use engine::AxisSnapshot;
pub use family::{Arkf, Kf, Msharkf, Shakf};
pub use learn::{BANK, BANK_TAU_S, RAW_Q_OVER_R};
pub use none::Passthrough;
pub use params::{BI_ALLAN_FACTOR, GM_ALLAN_PEAK, TriadResolved};

use crate::config::FilterConfig;
use mti_schemas::Algorithm;
use mti_schemas::config::ConfigError;
use thiserror::Error;

/// One measurement step's input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInput {
    /// Time since the previous sample, s (from the device clock). A non-positive or
    /// non-finite value means the nominal period 1/f_s.
    pub dt_s: f64,
    /// Samples missing before this one: the filter predicts over them before the update
    /// (each predicted step lasting `dt_s / (missed + 1)`).
    pub missed: u32,
    /// Measured rate of turn, rad/s (may hold non-finite values).
    pub gyr: [f64; 3],
    /// Measured acceleration, m/s² (may hold non-finite values).
    pub acc: [f64; 3],
}

/// One step's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutput {
    /// Filtered rate of turn, rad/s.
    pub gyr: [f64; 3],
    /// Filtered acceleration, m/s².
    pub acc: [f64; 3],
    /// Adaptive factor α per axis (gyr x, y, z, acc x, y, z), 1 when not adaptive.
    pub alpha: [f64; 6],
    /// Measurement-noise estimate R̂ per axis, (rad/s)² for gyr, (m/s²)² for acc.
    pub r_hat: [f64; 6],
    /// Measurement noise learned from the data, standard deviation per axis, rad/s or m/s²
    /// (0 for `none`).
    pub noise_std: [f64; 6],
    /// Effective smoothing time constant per axis, s: ΔT·(1 − K)/K for the last update's
    /// gain K from measurement to output (0 when the output is the measurement).
    pub smoothing_tau_s: [f64; 6],
    /// Bits of [`mti_schemas::flags::filter`] for what happened in this step.
    pub flags: u32,
}

/// A 6-axis IMU filter.
pub trait ImuFilter: Send {
    /// Which algorithm this is.
    fn algorithm(&self) -> Algorithm;

    /// (Re-)starts the filter at a first measurement, as after a new session; writes the
    /// output for that sample.
    fn init(&mut self, gyr: &[f64; 3], acc: &[f64; 3], out: &mut StepOutput);

    /// Filters one sample `dt_s` after the previous one.
    fn step(&mut self, input: &StepInput, out: &mut StepOutput);

    /// The internal state of axis `i` (0–2 gyr x, y, z; 3–5 acc x, y, z), for tests and
    /// diagnostics; `None` when the filter keeps none (`none`) or `i` > 5.
    fn axis_state(&self, _i: usize) -> Option<AxisSnapshot> {
        None
    }
}

/// Why a filter could not be built.
#[derive(Debug, Error)]
pub enum BuildError {
    /// The stream rate is not a positive finite number.
    #[error("stream rate {0} Hz is not usable")]
    Rate(f64),
    /// A parameter is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// Builds the configured algorithm for a stream at `rate_hz` (the rate sets the default noise
/// parameters). Checks the configuration's ranges (errors name the key and value).
pub fn build(config: &FilterConfig, rate_hz: f64) -> Result<Box<dyn ImuFilter>, BuildError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(BuildError::Rate(rate_hz));
    }
    Ok(match config.algorithm {
        Algorithm::None => Box::new(Passthrough),
        Algorithm::Kf => Box::new(Kf::new(config, rate_hz)?),
        Algorithm::Shakf => Box::new(Shakf::new(config, rate_hz)?),
        Algorithm::Arkf => Box::new(Arkf::new(config, rate_hz)?),
        Algorithm::Msharkf => Box::new(Msharkf::new(config, rate_hz)?),
    })
}
