//! The four public Kalman filters of the family, each a thin type over the shared engine.

use super::engine::{AxisSnapshot, Core, Mode, NoiseMode};
use super::params::TriadResolved;
use super::{BuildError, ImuFilter, StepInput, StepOutput};
use crate::config::FilterConfig;
use mti_schemas::Algorithm;

macro_rules! family_member {
    ($(#[$doc:meta])* $name:ident, $alg:expr, robust: $robust:expr, noise: $noise:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone)]
        pub struct $name(Core);

        impl $name {
            /// Builds the filter for a stream at `rate_hz` Hz; checks `config` first (an error
            /// names the key and value).
            pub fn new(config: &FilterConfig, rate_hz: f64) -> Result<Self, BuildError> {
                let mode = Mode { robust: $robust, noise: $noise };
                Ok(Self(Core::new(config, rate_hz, mode)?))
            }

            /// The resolved parameters of gyr (`[0]`) and acc (`[1]`).
            pub fn params(&self) -> &[TriadResolved; 2] {
                self.0.params()
            }

            /// The internal state of axis `i` (0–2 gyr x, y, z; 3–5 acc x, y, z), `None` for
            /// `i` > 5. For tests and diagnostics.
            pub fn axis_state(&self, i: usize) -> Option<AxisSnapshot> {
                self.0.axis_state(i)
            }
        }

        impl ImuFilter for $name {
            fn algorithm(&self) -> Algorithm {
                $alg
            }

            fn init(&mut self, gyr: &[f64; 3], acc: &[f64; 3], out: &mut StepOutput) {
                self.0.init(gyr, acc, out);
            }

            fn step(&mut self, input: &StepInput, out: &mut StepOutput) {
                self.0.step(input, out);
            }

            fn axis_state(&self, i: usize) -> Option<AxisSnapshot> {
                self.0.axis_state(i)
            }
        }
    };
}

family_member!(
    /// `kf`: the fixed-gain Kalman filter (α = 1, R = R0).
    Kf, Algorithm::Kf, robust: false, noise: NoiseMode::Fixed
);
family_member!(
    /// `shakf`: Sage–Husa adaptive Kalman filter (α = 1, R̂ from every sample, clamped).
    Shakf, Algorithm::Shakf, robust: false, noise: NoiseMode::Every
);
family_member!(
    /// `arkf`: adaptive robust Kalman filter (three-segment α, R = R0).
    Arkf, Algorithm::Arkf, robust: true, noise: NoiseMode::Fixed
);
family_member!(
    /// `msharkf`: the improved Sage–Husa adaptive robust Kalman filter (three-segment α,
    /// bounded R̂ from samples with t ≤ c1, clamped). The default.
    Msharkf, Algorithm::Msharkf, robust: true, noise: NoiseMode::Gated
);
