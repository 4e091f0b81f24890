//! The sections of the one TOML configuration file (`--config FILE`) that every process reads,
//! `[transport]` ([`TransportConfig`]) and `[client]` ([`ClientConfig`]), the range check
//! ([`check_range`]) every section uses, and [`ConfigError`]. Loading the file is the job of
//! the `mti-config` crate (`mti_config::ConfigFile`), so that what a client links has no TOML
//! parser.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use thiserror::Error;

/// Why a configuration could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("config file {path} is not valid TOML: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// What the TOML parser said, with line and column.
        message: String,
    },
    /// A top-level key is not one of the known sections, or is not a table.
    #[error(
        "config file {path}: unknown section `{key}` (known: driver, filter, client, transport, bridge)"
    )]
    UnknownSection {
        /// The file.
        path: PathBuf,
        /// The unknown key.
        key: String,
    },
    /// A key inside a section is unknown or has the wrong type.
    #[error("config file {path}: in [{section}]: {message}")]
    Key {
        /// The file.
        path: PathBuf,
        /// The section.
        section: String,
        /// What serde said (names the key, the value and the expected type).
        message: String,
    },
    /// A value is of the right type but out of range.
    #[error("config {origin}: `{key}` = {value}: {reason}")]
    Range {
        /// The file, or `command line`.
        origin: String,
        /// The full key, such as `driver.rate`.
        key: String,
        /// The offending value as written.
        value: String,
        /// What is allowed.
        reason: String,
    },
}

/// Checks `lo <= value <= hi`, naming `key` in the error.
pub fn check_range<T: PartialOrd + std::fmt::Display>(
    origin: &str,
    key: &str,
    value: T,
    lo: T,
    hi: T,
) -> Result<(), ConfigError> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::Range {
            origin: origin.to_owned(),
            key: key.to_owned(),
            value: value.to_string(),
            reason: format!("must be between {lo} and {hi}"),
        })
    }
}

/// `[transport]`: which iceoryx2 instance the processes meet in. Processes with a different
/// prefix or root path never see each other, so tests and users can run isolated instances
/// side by side.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    /// Prefix of every file iceoryx2 creates (in `/dev/shm` and under `root_path`).
    pub prefix: String,
    /// Directory for iceoryx2's node and service files.
    pub root_path: String,
}

impl Default for TransportConfig {
    fn default() -> Self {
        Self {
            prefix: "iox2_".to_owned(),
            root_path: "/tmp/iceoryx2/".to_owned(),
        }
    }
}

/// Largest queue a subscriber may ask for, samples (`client.buffer_size`; the iceoryx2
/// services are created with room for it).
pub const MAX_BUFFER_SIZE: usize = 4096;

/// `[client]`: how `mti-client` subscriptions (and the `mti` tools) receive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClientConfig {
    /// Samples a subscriber can queue before the publisher drops for it (1–4096).
    pub buffer_size: usize,
    /// A subscription with no sample for this long reports itself stale, ms (1–600000).
    pub stale_after_ms: u64,
    /// Receive by spinning instead of sleeping on the event (lowest latency, one busy core).
    pub busy_poll: bool,
    /// With `busy_poll`: each receive spins at most this long, then sleeps on the event, µs
    /// (0–1000000). 0 (the default) spins until a sample arrives or the timeout ends.
    pub spin_before_sleep_us: u64,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            buffer_size: 256,
            stale_after_ms: 500,
            busy_poll: false,
            spin_before_sleep_us: 0,
        }
    }
}

impl ClientConfig {
    /// Checks every value's range.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        check_range(
            origin,
            "client.buffer_size",
            self.buffer_size,
            1,
            MAX_BUFFER_SIZE,
        )?;
        check_range(
            origin,
            "client.stale_after_ms",
            self.stale_after_ms,
            1,
            600_000,
        )?;
        check_range(
            origin,
            "client.spin_before_sleep_us",
            self.spin_before_sleep_us,
            0,
            1_000_000,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_name_the_key_and_client_values_are_checked() {
        let e = check_range("x.toml", "driver.rate", 0.0, 1.0, 2000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("driver.rate") && e.contains('0'), "{e}");
        assert!(ClientConfig::default().validate("defaults").is_ok());
        let c = ClientConfig {
            buffer_size: MAX_BUFFER_SIZE + 1,
            ..ClientConfig::default()
        };
        let e = c.validate("x.toml").unwrap_err().to_string();
        assert!(
            e.contains("client.buffer_size") && e.contains("4097"),
            "{e}"
        );
    }
}
