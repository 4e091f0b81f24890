//! `[driver]`: where samples come from and how fast.

use crate::sim::{NoiseConfig, Profile};
use mti_schemas::config::{ConfigError, check_range};
use serde::{Deserialize, Serialize};

/// Where the driver's samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    /// The simulated MTi-10 (default).
    #[default]
    Sim,
    /// A real device on a serial port.
    Serial,
    /// An MCAP recording.
    Replay,
}

/// The `[driver]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverConfig {
    /// Sample source: `sim` (default), `serial` or `replay`.
    pub source: SourceKind,
    /// Output rate, Hz (1–2000; default 100).
    pub rate: f64,
    /// Simulator motion: `static` (default), `drone` or `mixed`.
    pub profile: Profile,
    /// Simulator seed; absent: a new random seed per start (logged).
    pub seed: Option<u64>,
    /// Simulator device-clock error, parts per million (−1000–1000; default 20): the device's
    /// 10 kHz clock runs this much fast against the host's, as a real crystal does.
    pub clock_drift_ppm: f64,
    /// Simulator error levels (`[driver.noise]`, `[driver.noise.gyr]`, `[driver.noise.acc]`).
    pub noise: NoiseConfig,
}

impl Default for DriverConfig {
    fn default() -> Self {
        Self {
            source: SourceKind::Sim,
            rate: 100.0,
            profile: Profile::Static,
            seed: None,
            clock_drift_ppm: 20.0,
            noise: NoiseConfig::default(),
        }
    }
}

impl DriverConfig {
    /// Checks every value's range; `origin` names the file (or `command line`).
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        check_range(origin, "driver.rate", self.rate, 1.0, 2000.0)?;
        check_range(
            origin,
            "driver.clock_drift_ppm",
            self.clock_drift_ppm,
            -1000.0,
            1000.0,
        )?;
        for (name, t) in [("gyr", &self.noise.gyr), ("acc", &self.noise.acc)] {
            for (key, v) in [
                ("noise_density", t.noise_density),
                ("bias_instability", t.bias_instability),
                ("rate_random_walk", t.rate_random_walk),
                ("turn_on_bias", t.turn_on_bias),
            ] {
                check_range(origin, &format!("driver.noise.{name}.{key}"), v, 0.0, 1e3)?;
            }
            check_range(
                origin,
                &format!("driver.noise.{name}.bias_corr_time_s"),
                t.bias_corr_time_s,
                1e-3,
                1e7,
            )?;
        }
        check_range(
            origin,
            "driver.noise.mag_noise_density",
            self.noise.mag_noise_density,
            0.0,
            1e3,
        )?;
        check_range(
            origin,
            "driver.noise.temperature_noise",
            self.noise.temperature_noise,
            0.0,
            1e3,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_schemas::config::ConfigFile;
    use std::path::Path;

    #[test]
    fn example_keys_parse_and_bad_values_are_named() {
        let text = "[driver]\nrate = 400.0\nprofile = \"drone\"\nseed = 3\n[driver.noise.gyr]\nnoise_density = 1e-4\n";
        let c: DriverConfig = ConfigFile::parse(text, Path::new("m.toml"))
            .unwrap()
            .section("driver")
            .unwrap();
        assert_eq!(c.rate, 400.0);
        assert_eq!(c.profile, Profile::Drone);
        assert_eq!(c.noise.gyr.noise_density, 1e-4);
        assert_eq!(c.noise.acc, NoiseConfig::default().acc);

        let c = DriverConfig {
            rate: 0.0,
            ..Default::default()
        };
        let e = c.validate("m.toml").unwrap_err().to_string();
        assert!(e.contains("driver.rate") && e.contains("= 0"), "{e}");
    }
}
