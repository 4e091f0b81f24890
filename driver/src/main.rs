//! `mti-driver`: publishes raw MTi-10 samples into shared memory.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use mti_driver::config::{DriverConfig, DriverOverrides, SourceKind};
use mti_driver::publisher::RawPublisher;
use mti_driver::sim::SimConfig;
use mti_driver::source::Source;
use mti_driver::source::sim::SimSource;
use mti_schemas::config::{ConfigFile, TransportConfig};
use mti_schemas::names::validate_device;
use mti_schemas::transport::{Delivery, create_node, iceoryx_config};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Publishes raw Xsens MTi-10 samples (simulated, from a serial device, or replayed) on the
/// iceoryx2 topic `mti/<device>/raw`.
#[derive(Debug, Parser)]
#[command(name = "mti-driver", version, about)]
struct Cli {
    /// The configuration file (TOML; sections [driver], [filter], [client], [transport]).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    /// Device name: the topics are mti/<device>/raw and mti/<device>/filtered.
    #[arg(long, global = true, default_value = mti_schemas::names::DEFAULT_DEVICE)]
    device: String,
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Less log output.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    quiet: u8,
    #[command(flatten)]
    overrides: DriverOverrides,
    /// Stop after this many samples (default: run until Ctrl-C / SIGTERM).
    #[arg(long)]
    count: Option<u64>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the effective configuration as TOML and exit.
    ShowConfig,
    /// Decode a captured Xbus byte stream: one JSON object per message on stdout, then a
    /// summary line (frames, bad checksums, bytes skipped) on stderr.
    Decode {
        /// The capture file, or `-` for standard input.
        input: String,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    mti_schemas::logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_schemas::logging::exit_code("mti-driver", run(cli))
}

fn load(cli: &Cli) -> Result<(DriverConfig, TransportConfig)> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let mut driver: DriverConfig = file.section("driver")?;
    let transport: TransportConfig = file.section("transport")?;
    driver.validate(&file.origin())?;
    cli.overrides.apply(&mut driver);
    driver.validate("command line")?;
    validate_device(&cli.device)?;
    Ok((driver, transport))
}

fn decode(input: &str) -> Result<()> {
    let out = std::io::BufWriter::new(std::io::stdout().lock());
    let summary = if input == "-" {
        mti_driver::xbus::decode_to_json(std::io::stdin().lock(), out)
    } else {
        let file = std::fs::File::open(input).with_context(|| format!("opening {input}"))?;
        mti_driver::xbus::decode_to_json(std::io::BufReader::new(file), out)
    };
    let summary = summary.with_context(|| format!("decoding {input}"))?;
    eprintln!("{summary}");
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    if let Some(Command::Decode { input }) = &cli.command {
        return decode(input);
    }
    let (driver, transport) = load(&cli)?;
    if let Some(Command::ShowConfig) = cli.command {
        println!(
            "{}",
            toml::to_string(&driver).context("writing the configuration")?
        );
        return Ok(());
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the Ctrl-C / SIGTERM handler")?;
    }
    let mut source: Box<dyn Source> = match driver.source {
        SourceKind::Sim => {
            let seed = driver.seed.unwrap_or_else(rand::random);
            tracing::info!(seed, rate_hz = driver.rate, profile = ?driver.profile, "simulated MTi-10");
            Box::new(SimSource::new(
                &SimConfig {
                    rate_hz: driver.rate,
                    seed,
                    profile: driver.profile,
                    noise: driver.noise,
                },
                driver.clock_drift_ppm,
            ))
        }
        other => bail!("driver.source = {other:?} is not available in this version; use sim"),
    };

    let config = iceoryx_config(&transport)?;
    let node = create_node(&config, "mti-driver")?;
    let mut publisher = RawPublisher::new(&node, &cli.device, Delivery::RealTime)
        .with_context(|| format!("publishing mti/{}/raw", cli.device))?;
    tracing::info!(session = format!("{:016x}", publisher.session()), device = %cli.device, "publishing");

    let mut last_report = Instant::now();
    let mut since_report = 0u64;
    while let Some(sample) = source.next_sample(&stop)? {
        publisher.publish(sample.raw)?;
        since_report += 1;
        if cli.count.is_some_and(|n| publisher.published() >= n) {
            break;
        }
        if last_report.elapsed() >= Duration::from_secs(10) {
            let rate = since_report as f64 / last_report.elapsed().as_secs_f64();
            tracing::debug!(
                published = publisher.published(),
                rate_hz = format!("{rate:.1}"),
                "status"
            );
            last_report = Instant::now();
            since_report = 0;
        }
    }
    tracing::info!(published = publisher.published(), "stopped");
    Ok(())
}
