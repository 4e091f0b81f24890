//! `mti-filter`: the filter service, subscribing `raw` and publishing `filtered`.

use anyhow::{Context, Result};
use clap::Parser;
use mti_filter::config::FilterConfig;
use mti_filter::service::FilterService;
use mti_schemas::Algorithm;
use mti_schemas::config::{ClientConfig, ConfigFile, TransportConfig};
use mti_schemas::names::validate_device;
use mti_schemas::transport::{create_node, iceoryx_config};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Denoises raw MTi-10 samples from `mti/<device>/raw` with the MSHARKF family and publishes
/// them on `mti/<device>/filtered`.
#[derive(Debug, Parser)]
#[command(name = "mti-filter", version, about)]
struct Cli {
    /// The configuration file (TOML; sections [driver], [filter], [client], [transport]).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Device name: the topics are mti/<device>/raw and mti/<device>/filtered.
    #[arg(long, default_value = mti_schemas::names::DEFAULT_DEVICE)]
    device: String,
    /// The algorithm (overrides filter.algorithm).
    #[arg(long)]
    algorithm: Option<Algorithm>,
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Less log output.
    #[arg(short, long, action = clap::ArgAction::Count)]
    quiet: u8,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    mti_schemas::logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_schemas::logging::exit_code("mti-filter", run(cli))
}

fn run(cli: Cli) -> Result<()> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let mut filter: FilterConfig = file.section("filter")?;
    let client: ClientConfig = file.section("client")?;
    let transport: TransportConfig = file.section("transport")?;
    filter.validate(&file.origin())?;
    client.validate(&file.origin())?;
    if let Some(a) = cli.algorithm {
        filter.algorithm = a;
    }
    validate_device(&cli.device)?;

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the Ctrl-C / SIGTERM handler")?;
    }
    let config = iceoryx_config(&transport)?;
    let node = create_node(&config, "mti-filter")?;
    let algorithm = filter.algorithm;
    let mut service = FilterService::new(&node, &cli.device, filter, client.buffer_size)
        .with_context(|| format!("starting the filter service for device {}", cli.device))?;
    tracing::info!(%algorithm, device = %cli.device, "filtering");
    let stats = service.run(&stop)?;
    tracing::info!(
        published = stats.published,
        sessions = stats.bank.sessions,
        missed = stats.bank.missed,
        "stopped"
    );
    Ok(())
}
