//! The command line of `mti-filter` ([`Cli`]) and what it does ([`run`]): the filter service
//! ([`crate::run::serve`]) or `offline` ([`crate::offline::filter_recording`]). The binary
//! parses the command line and calls [`run`]; errors are typed ([`CmdError`]).

// The doc comments of the command-line types are also their `--help` text, written for a
// terminal: rustdoc reads `[driver]` as a link and `<device>` as a tag.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use crate::config::FilterConfig;
use crate::offline::{OfflineError, Reading, filter_recording};
use crate::run::RunError;
use clap::Parser;
use mti_config::{ClientConfig, ConfigError, ConfigFile, TransportConfig};
use mti_schemas::Algorithm;
use mti_schemas::names::{InvalidDeviceName, validate_device};
use mti_transport::{Delivery, InstanceError, TransportError, create_node, iceoryx_config};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// Why `mti-filter` failed.
#[derive(Debug, Error)]
pub enum CmdError {
    /// The configuration file is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The `[transport]` section cannot be used.
    #[error("config {origin}: {source}")]
    Transport {
        /// The file (or `defaults`).
        origin: String,
        /// What is wrong with it.
        source: InstanceError,
    },
    /// `--device` is not a valid device name.
    #[error(transparent)]
    DeviceName(#[from] InvalidDeviceName),
    /// The Ctrl-C / SIGTERM handler could not be installed.
    #[error("installing the Ctrl-C / SIGTERM handler: {0}")]
    StopHandler(#[from] ctrlc::Error),
    /// The node could not be created.
    #[error(transparent)]
    Node(#[from] TransportError),
    /// The service failed.
    #[error(transparent)]
    Service(#[from] RunError),
    /// `offline` failed.
    #[error(transparent)]
    Offline(#[from] OfflineError),
}

/// Denoises raw MTi-10 samples from `mti/<device>/raw` with the MSHARKF family and publishes
/// them on `mti/<device>/filtered`.
#[derive(Debug, Parser)]
#[command(name = "mti-filter", version, about)]
pub struct Cli {
    /// The configuration file (TOML; sections [driver], [filter], [client], [transport]).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Device name: the topics are mti/<device>/raw and mti/<device>/filtered.
    #[arg(long, default_value = mti_schemas::names::DEFAULT_DEVICE)]
    pub device: String,
    /// The algorithm (overrides filter.algorithm).
    #[arg(long)]
    pub algorithm: Option<Algorithm>,
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Less log output.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub quiet: u8,
    /// Wait for slow consumers of `filtered` instead of dropping for them (for replays at
    /// full speed; a stuck consumer then stalls the service).
    #[arg(long)]
    pub lossless: bool,
    /// A command besides the service (none: run the service).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The commands besides the service.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Filter a recording's `raw` channel as fast as the machine allows and write `raw`,
    /// `filtered` (and `truth` if present) to a new recording: the same code path as the
    /// service, so the filtered values equal what the service publishes for that stream.
    Offline {
        /// The recording to read (MCAP).
        #[arg(long)]
        input: PathBuf,
        /// The recording to write (MCAP).
        #[arg(long)]
        output: PathBuf,
        /// Read what a cut file still holds (a recorder killed before it finished): every
        /// complete chunk up to the first missing or damaged one.
        #[arg(long)]
        salvage: bool,
    },
}

/// Runs the command line: the service until Ctrl-C / SIGTERM, or `offline`.
pub fn run(cli: Cli) -> Result<(), CmdError> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let mut filter: FilterConfig = file.get()?;
    let client: ClientConfig = file.get()?;
    let transport: TransportConfig = file.get()?;
    // a bad [transport] is reported with the rest of the file, before anything starts
    let config = iceoryx_config(&transport).map_err(|source| CmdError::Transport {
        origin: file.origin(),
        source,
    })?;
    if let Some(a) = cli.algorithm {
        filter.algorithm = a;
    }
    validate_device(&cli.device)?;
    if let Some(Command::Offline {
        input,
        output,
        salvage,
    }) = &cli.command
    {
        let reading = if *salvage {
            Reading::Salvage
        } else {
            Reading::Whole
        };
        let n = filter_recording(input, output, &cli.device, filter, reading)?;
        tracing::info!(raw = n.raw, filtered = n.filtered, truth = n.truth, output = %output.display(), "filtered offline");
        return Ok(());
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))?;
    }
    let node = create_node(&config, "mti-filter")?;
    let delivery = if cli.lossless {
        Delivery::Lossless
    } else {
        Delivery::RealTime
    };
    crate::run::serve(
        &node,
        &cli.device,
        filter,
        client.buffer_size,
        delivery,
        &stop,
    )?;
    Ok(())
}
