//! `[driver]`: where samples come from and how fast.

use crate::device::output::{Output, PrecisionName};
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
    /// Serial source: the port path, `auto` (default) for the Xsens USB ports, or several
    /// paths separated by commas; with `device_id` the driver takes the candidate that has it.
    pub port: String,
    /// Serial source: only the device with this device id (8 hex digits as the device and
    /// `mti doctor` print it, e.g. `037003F2`); absent (default): the first that answers.
    pub device_id: Option<String>,
    /// Serial source: line rate, Bd; tried first and set on the device if it answers at
    /// another rate. Absent (default): probe the usual rates and keep the device's.
    pub baud: Option<u32>,
    /// Serial source: the outputs to request (default: all of `packet_counter`,
    /// `sample_time_fine`, `acc`, `gyr`, `mag`, `temperature`, `status_word`).
    pub outputs: Vec<Output>,
    /// Serial source: float precision of the outputs: `float32` (default), `fp1220`,
    /// `fp1632` or `float64`.
    pub precision: PrecisionName,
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
            port: "auto".to_owned(),
            device_id: None,
            baud: None,
            outputs: Output::ALL.to_vec(),
            precision: PrecisionName::Float32,
        }
    }
}

/// A device id as the device prints it: 1–8 hex digits, optionally after `0x`.
pub fn parse_device_id(s: &str) -> Option<crate::xbus::DeviceId> {
    let hex = s.trim();
    let hex = hex
        .strip_prefix("0x")
        .or_else(|| hex.strip_prefix("0X"))
        .unwrap_or(hex);
    if hex.is_empty() || hex.len() > 8 {
        return None;
    }
    u32::from_str_radix(hex, 16).ok().map(crate::xbus::DeviceId)
}

impl mti_config::Section for DriverConfig {
    const NAME: &'static str = "driver";

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        DriverConfig::validate(self, origin)
    }
}

impl DriverConfig {
    /// The device asked for (`device_id`), once validated.
    pub fn wanted_device(&self) -> Option<crate::xbus::DeviceId> {
        self.device_id.as_deref().and_then(parse_device_id)
    }

    /// Checks every value's range; `origin` names the file (or `command line`).
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        check_range(origin, "driver.rate", self.rate, 1.0, 2000.0)?;
        if let Some(b) = self.baud
            && crate::xbus::BaudCode::from_bps(b).is_none()
        {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "driver.baud".to_owned(),
                value: b.to_string(),
                reason: "must be one of 9600, 19200, 38400, 57600, 115200, 230400, 460800, \
                         921600, 2000000, 4000000"
                    .to_owned(),
            });
        }
        if self.outputs.is_empty() {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "driver.outputs".to_owned(),
                value: "[]".to_owned(),
                reason: "must list at least one output".to_owned(),
            });
        }
        let mut seen = std::collections::HashSet::new();
        if let Some((i, o)) = self
            .outputs
            .iter()
            .enumerate()
            .find(|(_, o)| !seen.insert(*o))
        {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "driver.outputs".to_owned(),
                value: format!("{o:?} (entry {})", i + 1),
                reason: "lists an output twice".to_owned(),
            });
        }
        if self.port.is_empty() || self.port.split(',').any(|p| p.trim().is_empty()) {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "driver.port".to_owned(),
                value: format!("{:?}", self.port),
                reason: "must be a serial port path, \"auto\", or paths separated by commas"
                    .to_owned(),
            });
        }
        if let Some(d) = &self.device_id
            && parse_device_id(d).is_none()
        {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "driver.device_id".to_owned(),
                value: format!("{d:?}"),
                reason: "must be a device id of 1 to 8 hex digits, e.g. \"037003F2\"".to_owned(),
            });
        }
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

/// Command-line overrides of `[driver]`, shared by `mti-driver` and `mti up` (which forwards
/// them to the driver it starts).
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct DriverOverrides {
    /// Sample source (overrides driver.source).
    #[arg(long, value_enum)]
    pub source: Option<SourceKind>,
    /// Output rate in Hz, 1–2000 (overrides driver.rate).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Simulator motion: static, drone or mixed (overrides driver.profile).
    #[arg(long)]
    pub profile: Option<Profile>,
    /// Simulator seed (overrides driver.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Serial port path, `auto`, or comma-separated candidates (overrides driver.port).
    #[arg(long)]
    pub port: Option<String>,
    /// Only the device with this device id, 8 hex digits (overrides driver.device_id).
    #[arg(long)]
    pub device_id: Option<String>,
    /// Serial line rate in Bd (overrides driver.baud).
    #[arg(long)]
    pub baud: Option<u32>,
}

impl DriverOverrides {
    /// Applies the overrides that were given.
    pub fn apply(&self, config: &mut DriverConfig) {
        if let Some(s) = self.source {
            config.source = s;
        }
        if let Some(r) = self.rate {
            config.rate = r;
        }
        if let Some(p) = self.profile {
            config.profile = p;
        }
        if self.seed.is_some() {
            config.seed = self.seed;
        }
        if let Some(p) = &self.port {
            config.port = p.clone();
        }
        if self.device_id.is_some() {
            config.device_id.clone_from(&self.device_id);
        }
        if self.baud.is_some() {
            config.baud = self.baud;
        }
    }

    /// The same overrides as `mti-driver` arguments.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(s) = self.source {
            args.extend(["--source".to_owned(), format!("{s:?}").to_lowercase()]);
        }
        if let Some(r) = self.rate {
            args.extend(["--rate".to_owned(), r.to_string()]);
        }
        if let Some(p) = self.profile {
            args.extend(["--profile".to_owned(), format!("{p:?}").to_lowercase()]);
        }
        if let Some(s) = self.seed {
            args.extend(["--seed".to_owned(), s.to_string()]);
        }
        if let Some(p) = &self.port {
            args.extend(["--port".to_owned(), p.clone()]);
        }
        if let Some(d) = &self.device_id {
            args.extend(["--device-id".to_owned(), d.clone()]);
        }
        if let Some(b) = self.baud {
            args.extend(["--baud".to_owned(), b.to_string()]);
        }
        args
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_config::ConfigFile;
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
