//! Loading the one TOML configuration file (`--config FILE`): [`ConfigFile`] reads it, checks
//! that only known sections appear ([`SECTIONS`]) and parses one section strictly, with errors
//! ([`ConfigError`]) that name the file, key and value.
//!
//! Each crate owns its section type (`[driver]` in mti-driver, `[filter]` in mti-filter; the
//! shared `[transport]` and `[client]` are in `mti_schemas::config`) and parses it with
//! [`ConfigFile::section`]; unknown keys, wrong types and out-of-range values are errors.

pub use mti_schemas::config::{ClientConfig, ConfigError, TransportConfig, check_range};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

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
