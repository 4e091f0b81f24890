//! The options every `mti` and `mti-dev` command takes ([`Common`]), and the stop flag their
//! long-running commands watch ([`stop_flag`]).

use clap::Args;
use mti_config::{ConfigError, ConfigFile};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Options of every command.
#[derive(Debug, Args)]
pub struct Common {
    /// The configuration file (TOML; sections [driver], [filter], [client], [transport]).
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    /// Device name: the topics are mti/<device>/raw and mti/<device>/filtered.
    #[arg(long, global = true, default_value = mti_schemas::names::DEFAULT_DEVICE)]
    pub device: String,
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Less log output.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub quiet: u8,
}

impl Common {
    /// The log verbosity: -v minus -q.
    pub fn verbosity(&self) -> i8 {
        self.verbose as i8 - self.quiet as i8
    }

    /// The loaded configuration file (`--config`, or the defaults without one).
    pub fn file(&self) -> Result<ConfigFile, ConfigError> {
        ConfigFile::load(self.config.as_deref())
    }
}

/// The Ctrl-C handler could not be installed (one per process: a second one is refused).
#[derive(Debug, thiserror::Error)]
#[error("installing the Ctrl-C handler")]
pub struct StopHandlerError(#[from] ctrlc::Error);

/// A flag raised by Ctrl-C / SIGTERM / SIGHUP.
pub fn stop_flag() -> Result<Arc<AtomicBool>, StopHandlerError> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))?;
    Ok(stop)
}
