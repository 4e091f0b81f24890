//! Options every `mti` command takes, and loading the configuration they name.

use anyhow::{Context, Result};
use clap::Args;
use mti_client::Client;
use mti_config::{ClientConfig, ConfigFile, TransportConfig};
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

    /// The loaded configuration file.
    pub fn file(&self) -> Result<ConfigFile> {
        Ok(ConfigFile::load(self.config.as_deref())?)
    }

    /// A client of the configured instance and device.
    pub fn client(&self) -> Result<Client> {
        let file = self.file()?;
        let transport: TransportConfig = file.get()?;
        let client: ClientConfig = file.get()?;
        Client::with_config(&self.device, &transport, &client)
            .with_context(|| format!("connecting to device {}", self.device))
    }
}

/// A flag raised by Ctrl-C / SIGTERM / SIGHUP.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C handler")?;
    Ok(stop)
}
