//! `none`: output equals input.

use super::{ImuFilter, StepInput, StepOutput};
use mti_schemas::Algorithm;

/// The identity filter: publishes the raw values unchanged (α = 1, R̂ = 0).
#[derive(Debug, Clone, Copy, Default)]
pub struct Passthrough;

impl ImuFilter for Passthrough {
    fn algorithm(&self) -> Algorithm {
        Algorithm::None
    }

    fn init(&mut self, gyr: &[f64; 3], acc: &[f64; 3], out: &mut StepOutput) {
        *out = StepOutput {
            gyr: *gyr,
            acc: *acc,
            alpha: [1.0; 6],
            r_hat: [0.0; 6],
            noise_std: [0.0; 6],
            smoothing_tau_s: [0.0; 6],
            flags: 0,
        };
    }

    fn step(&mut self, input: &StepInput, out: &mut StepOutput) {
        self.init(&input.gyr, &input.acc, out);
    }
}
