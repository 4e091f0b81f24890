//! The shared parts of the one TOML configuration file (`--config FILE`): loading it, checking
//! that only known sections appear, strict parsing of one section with errors that name the
//! file, key and value, and the `[transport]` and `[client]` sections every process reads.
//!
//! Each crate owns its section type (`[driver]` in mti-driver, `[filter]` in mti-filter) and
//! parses it with [`ConfigFile::section`]; unknown keys, wrong types and out-of-range values
//! are errors.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The sections a configuration file may have.
pub const SECTIONS: [&str; 5] = ["driver", "filter", "client", "transport", "bridge"];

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

/// A loaded configuration file (or none: every section then takes its defaults).
#[derive(Debug, Clone, Default)]
pub struct ConfigFile {
    path: Option<PathBuf>,
    table: toml::Table,
}

impl ConfigFile {
    /// Reads and checks a file; `None` gives an empty configuration.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses TOML text as if read from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        if text.trim().is_empty() {
            // most likely a write that did not finish; a file of comments selects the defaults
            return Err(ConfigError::Syntax {
                path: path.to_owned(),
                message: "the file is empty (for the defaults, give no --config)".to_owned(),
            });
        }
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let at = e.span().map(|s| {
                let before = text.get(..s.start).unwrap_or(text);
                let line = before.matches('\n').count() + 1;
                let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
                format!("line {line}, column {column}: ")
            });
            ConfigError::Syntax {
                path: path.to_owned(),
                message: format!("{}{}", at.unwrap_or_default(), e.message().trim_end()),
            }
        })?;
        for (key, value) in &table {
            if !SECTIONS.contains(&key.as_str()) || !value.is_table() {
                return Err(ConfigError::UnknownSection {
                    path: path.to_owned(),
                    key: key.clone(),
                });
            }
        }
        Ok(Self {
            path: Some(path.to_owned()),
            table,
        })
    }

    /// Where the configuration came from, for messages: the file, or `defaults`.
    pub fn origin(&self) -> String {
        match &self.path {
            Some(p) => p.display().to_string(),
            None => "defaults".to_owned(),
        }
    }

    /// Parses one section strictly (`#[serde(deny_unknown_fields)]` on `T` makes unknown keys
    /// errors); a missing section gives `T::default()`.
    pub fn section<T: DeserializeOwned + Default>(&self, name: &str) -> Result<T, ConfigError> {
        match self.table.get(name) {
            None => Ok(T::default()),
            Some(value) => {
                value
                    .clone()
                    .try_into()
                    .map_err(|e: toml::de::Error| ConfigError::Key {
                        path: self.path.clone().unwrap_or_default(),
                        section: name.to_owned(),
                        message: e.to_string().trim_end().to_owned(),
                    })
            }
        }
    }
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
            crate::transport::MAX_BUFFER_SIZE,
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

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Demo {
        rate: f64,
    }

    #[test]
    fn sections_parse_and_unknowns_are_named() {
        let p = Path::new("x.toml");
        let c = ConfigFile::parse("[driver]\nrate = 50.0\n", p).unwrap();
        assert_eq!(c.section::<Demo>("driver").unwrap(), Demo { rate: 50.0 });
        assert_eq!(c.section::<Demo>("filter").unwrap(), Demo::default());

        let e = ConfigFile::parse("[drivers]\nrate = 1\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`drivers`") && e.contains("x.toml"), "{e}");

        let c = ConfigFile::parse("[driver]\nrat = 5.0\n", p).unwrap();
        let e = c.section::<Demo>("driver").unwrap_err().to_string();
        assert!(e.contains("rat") && e.contains("[driver]"), "{e}");

        let c = ConfigFile::parse("[driver]\nrate = \"fast\"\n", p).unwrap();
        let e = c.section::<Demo>("driver").unwrap_err().to_string();
        assert!(e.contains("fast") || e.contains("string"), "{e}");

        let e = check_range("x.toml", "driver.rate", 0.0, 1.0, 2000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("driver.rate") && e.contains('0'), "{e}");
    }
}
