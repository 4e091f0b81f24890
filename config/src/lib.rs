//! Loading the one TOML configuration file (`--config FILE`): [`ConfigFile`] reads it, checks
//! that only known sections appear ([`SECTIONS`]) and parses one section strictly, with errors
//! ([`ConfigError`]) that name the file, key and value.
//!
//! Each crate owns its section type (`[driver]` in mti-driver, `[filter]` in mti-filter; the
//! shared `[transport]` and `[client]` are in `mti_schemas::config`) and implements
//! [`Section`] for it: its name and its checks. [`ConfigFile::get`] parses and checks one
//! section (the one loader every binary uses); unknown keys, wrong types and out-of-range
//! values are errors.
//!
//! ```
//! use mti_config::{ConfigFile, TransportConfig};
//! use std::path::Path;
//!
//! # fn main() -> Result<(), mti_config::ConfigError> {
//! let file = ConfigFile::parse("[transport]\nprefix = \"lab_\"\n", Path::new("mti.toml"))?;
//! let transport: TransportConfig = file.get()?;
//! assert_eq!(transport.prefix, "lab_");
//! assert_eq!(transport.root_path, "/tmp/iceoryx2/"); // the default
//!
//! // An unknown key is an error naming the file and the key.
//! let typo = ConfigFile::parse("[transport]\nprefx = \"lab_\"\n", Path::new("mti.toml"))?;
//! let message = typo.get::<TransportConfig>().unwrap_err().to_string();
//! assert!(message.contains("mti.toml") && message.contains("prefx"), "{message}");
//! # Ok(())
//! # }
//! ```

pub use mti_schemas::config::{ClientConfig, ConfigError, TransportConfig, check_range};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// A section of the configuration file: its name and the checks of its values.
pub trait Section: DeserializeOwned + Default {
    /// The section's name in the file (one of [`SECTIONS`]).
    const NAME: &'static str;

    /// Checks the values (ranges, combinations); `origin` names the file or the command line
    /// for the message.
    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let _ = origin;
        Ok(())
    }
}

impl Section for ClientConfig {
    const NAME: &'static str = "client";

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        ClientConfig::validate(self, origin)
    }
}

/// `[transport]`: the prefix and root path are checked where the iceoryx2 config is built
/// (`mti_transport::iceoryx_config`), which this crate does not link.
impl Section for TransportConfig {
    const NAME: &'static str = "transport";
}

/// The sections a configuration file may have.
pub const SECTIONS: [&str; 6] = ["driver", "filter", "client", "transport", "bridge", "view"];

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

    /// Parses section `T` strictly and checks it ([`Section::validate`], the message naming
    /// this file); a missing section gives `T::default()`.
    pub fn get<T: Section>(&self) -> Result<T, ConfigError> {
        let value: T = self.section(T::NAME)?;
        value.validate(&self.origin())?;
        Ok(value)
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Default, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct Demo {
        rate: f64,
    }

    impl Section for Demo {
        const NAME: &'static str = "driver";

        fn validate(&self, origin: &str) -> Result<(), ConfigError> {
            check_range(origin, "driver.rate", self.rate, 0.0, 100.0)
        }
    }

    #[test]
    fn a_section_is_parsed_and_checked_by_its_trait() {
        let c = ConfigFile::parse("[driver]\nrate = 50.0\n", Path::new("x.toml")).unwrap();
        assert_eq!(c.get::<Demo>().unwrap(), Demo { rate: 50.0 });
        assert_eq!(c.get::<ClientConfig>().unwrap(), ClientConfig::default());
        let c = ConfigFile::parse("[driver]\nrate = 500.0\n", Path::new("x.toml")).unwrap();
        let e = c.get::<Demo>().unwrap_err().to_string();
        assert!(e.contains("driver.rate") && e.contains("x.toml"), "{e}");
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
    }
}
