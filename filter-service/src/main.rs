//! `mti-filter`: the filter service, subscribing `raw` and publishing `filtered`.

use anyhow::{Context, Result};
use clap::Parser;
use mti_config::{ClientConfig, ConfigFile, TransportConfig};
use mti_filter::config::FilterConfig;
use mti_schemas::Algorithm;
use mti_schemas::names::validate_device;
use mti_transport::{Delivery, create_node, iceoryx_config};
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
    /// Wait for slow consumers of `filtered` instead of dropping for them (for replays at
    /// full speed; a stuck consumer then stalls the service).
    #[arg(long)]
    lossless: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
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

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-filter") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_logging::exit_code("mti-filter", run(cli))
}

fn run(cli: Cli) -> Result<()> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let mut filter: FilterConfig = file.section("filter")?;
    let client: ClientConfig = file.section("client")?;
    let transport: TransportConfig = file.section("transport")?;
    // a bad [transport] is reported with the rest of the file, before anything starts
    iceoryx_config(&transport).with_context(|| format!("config {}", file.origin()))?;
    filter.validate(&file.origin())?;
    client.validate(&file.origin())?;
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
        return offline(input, output, &cli.device, filter, *salvage);
    }

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the Ctrl-C / SIGTERM handler")?;
    }
    let config = iceoryx_config(&transport)?;
    let node = create_node(&config, "mti-filter")?;
    let delivery = if cli.lossless {
        Delivery::Lossless
    } else {
        Delivery::RealTime
    };
    mti_filter::run::serve(
        &node,
        &cli.device,
        filter,
        client.buffer_size,
        delivery,
        &stop,
    )?;
    Ok(())
}

/// `mti-filter offline`: the bank over a recording's raw stream, written next to it.
fn offline(
    input: &std::path::Path,
    output: &std::path::Path,
    device: &str,
    config: FilterConfig,
    salvage: bool,
) -> Result<()> {
    use mti_filter::bank::FilterBank;
    use mti_recording::{ImuCovariance, Recorder, read, read_salvage};
    let rec = if salvage {
        let (rec, complete) =
            read_salvage(input, None).with_context(|| format!("salvaging {}", input.display()))?;
        if !complete {
            tracing::warn!(file = %input.display(), raw = rec.raw.len(), "the file is cut: kept its complete chunks");
        }
        rec
    } else {
        read(input, None).with_context(|| format!("reading {}", input.display()))?
    };
    anyhow::ensure!(!rec.raw.is_empty(), "{}: no raw samples", input.display());
    let device = rec.device.clone().unwrap_or_else(|| device.to_owned());
    let rate = rate_of(&rec.raw);
    let cov = ImuCovariance::from_density(config.gyr.noise_density, config.acc.noise_density, rate);
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("filtered_from".to_owned(), input.display().to_string());
    meta.insert("algorithm".to_owned(), config.algorithm.name().to_owned());
    let mut out = Recorder::create(output, &device, cov, &meta)?;
    let bar = indicatif::ProgressBar::new(rec.raw.len() as u64);
    let mut bank = FilterBank::new(config);
    let mut truth = rec.truth.iter().peekable();
    for (k, raw) in rec.raw.iter().enumerate() {
        out.raw(raw)?;
        out.filtered(&bank.process(raw))?;
        while let Some(t) = truth.next_if(|t| (t.session, t.seq) == (raw.session, raw.seq)) {
            out.truth(t)?;
        }
        if k % 4096 == 0 {
            bar.set_position(k as u64);
        }
    }
    bar.finish_and_clear();
    let counts = out.finish()?;
    tracing::info!(raw = counts.raw, filtered = counts.filtered, truth = counts.truth, output = %output.display(), "filtered offline");
    Ok(())
}

/// The stream rate from the device clock (SampleTimeFine, 10 kHz), Hz; 100 if unknown.
fn rate_of(raw: &[mti_schemas::RawImuSample]) -> f64 {
    let (Some(a), Some(b)) = (raw.first(), raw.last()) else {
        return 100.0;
    };
    let ticks = b.sample_time_fine.saturating_sub(a.sample_time_fine) as f64;
    let n = (raw.len() - 1) as f64;
    if ticks > 0.0 && n > 0.0 {
        n * 1e4 / ticks
    } else {
        100.0
    }
}
