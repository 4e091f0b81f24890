//! The command line of `mti-emulator` ([`Cli`]) and what it does ([`run`]): the emulator on
//! `--pty LINK` until Ctrl-C / SIGTERM, then its final log line and `--summary`. The binary
//! parses the command line and calls [`run`]; errors are typed ([`CmdError`]).

// The doc comments of the command-line types are also their `--help` text, written for a
// terminal: rustdoc reads `[driver]` as a link.
#![allow(rustdoc::broken_intra_doc_links)]

use crate::{
    DriverNoise, EmulatorConfig, EmulatorError, EmulatorOptions, EmulatorStats, OptionError,
    SentLogError,
};
use clap::Parser;
use mti_config::{ConfigError, ConfigFile};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// Why `mti-emulator` failed.
#[derive(Debug, Error)]
pub enum CmdError {
    /// The configuration file is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// An option is out of its range or lacks a companion.
    #[error(transparent)]
    Option(#[from] OptionError),
    /// The Ctrl-C / SIGTERM handler could not be installed.
    #[error("installing the Ctrl-C / SIGTERM handler: {0}")]
    StopHandler(#[from] ctrlc::Error),
    /// The emulator failed.
    #[error(transparent)]
    Emulator(#[from] EmulatorError),
    /// The emulator's summary could not be written.
    #[error(transparent)]
    Summary(#[from] SentLogError),
}

/// Emulates an Xsens MTi-10 on a pseudo-terminal whose slave LINK (`--pty`) points to, at the
/// byte level: line rate, configuration messages, MTData2 of simulated samples, line faults
/// and unplugs.
#[derive(Debug, Parser)]
#[command(name = "mti-emulator", version, about)]
pub struct Cli {
    /// The configuration file (TOML); the emulator uses the simulator's error levels of
    /// [driver.noise].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Less log output.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub quiet: u8,
    /// The emulator's options.
    #[command(flatten)]
    pub options: EmulatorOptions,
}

/// Runs the emulator as the command line says until Ctrl-C / SIGTERM; logs what it did and
/// writes the `--summary`.
pub fn run(cli: Cli) -> Result<(), CmdError> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let driver: DriverNoise = file.get()?;
    let summary = cli.options.summary.clone();
    let config = EmulatorConfig::new(cli.options, driver.noise, rand::random())?;
    tracing::info!(seed = config.seed, link = %config.options.pty.display(), "MTi-10 emulator");
    let stop = install_stop()?;
    let stats = crate::run(config, &stop)?;
    log_stats(&stats);
    if let Some(path) = &summary {
        crate::write_summary(path, &stats)?;
    }
    Ok(())
}

/// The final log line: what the emulator did.
fn log_stats(stats: &EmulatorStats) {
    tracing::info!(
        frames = stats.frames,
        corrupted = stats.corrupted,
        dropped = stats.dropped,
        byte_dropped = stats.byte_dropped,
        unplugged = stats.unplugged,
        line_dropped = stats.line_dropped,
        false_preambles = stats.false_preambles,
        garbage_bytes = stats.garbage_bytes,
        split = stats.split,
        unplugs = stats.unplugs,
        replugs = stats.replugs,
        resets = stats.resets,
        redraws = stats.redraws,
        unsettled = stats.unsettled,
        withdrawn = stats.withdrawn,
        overflow_bytes = stats.overflow_bytes,
        mismatched_bytes = stats.mismatched_bytes,
        unread_at_unplug = stats.unread_at_unplug,
        waits = stats.lateness.waits,
        late_waits = stats.lateness.late,
        late_p50_us = stats.lateness.p50_ns / 1_000,
        late_p99_us = stats.lateness.p99_ns / 1_000,
        late_max_us = stats.lateness.max_ns / 1_000,
        "emulator stopped"
    );
}

/// A flag raised by Ctrl-C or SIGTERM.
fn install_stop() -> Result<Arc<AtomicBool>, CmdError> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))?;
    Ok(stop)
}
