//! The command line of `mti-driver` ([`Cli`]) and what each command does ([`run`]):
//! publishing from the configured source, `decode`, `list-ports`, `simulate` and
//! `show-config` (the emulator is its own binary, `mti-emulator`). The binary parses the
//! command line and calls [`run`]; errors are typed ([`CmdError`]).

// The doc comments of the command-line types are also their `--help` text, written for a
// terminal: rustdoc reads `[driver]` as a link and `<device>` as a tag.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use crate::config::{DriverConfig, DriverOverrides, SourceKind};
use crate::device::{DeviceError, SetupRequest};
use crate::run::{Driver, RunError, open_recorder, record};
use crate::sim::SimConfig;
use crate::source::replay::{Passes, ReplaySource, Speed};
use crate::source::serial::{SerialSettings, SerialSource};
use crate::source::sim::SimSource;
use crate::source::{Source, SourceError};
use clap::{Parser, Subcommand};
use mti_config::{ConfigError, ConfigFile, TransportConfig, check_range};
use mti_recording::RecordingError;
use mti_schemas::names::{InvalidDeviceName, validate_device};
use mti_transport::{Delivery, InstanceError, TransportError, create_node, iceoryx_config};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use thiserror::Error;

/// Why a command of `mti-driver` failed.
#[derive(Debug, Error)]
pub enum CmdError {
    /// The configuration file or a value of the command line is wrong.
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
    /// A command-line option is out of its range or lacks a companion.
    #[error("{option}: {problem}")]
    BadOption {
        /// The option and its value.
        option: String,
        /// What is wrong.
        problem: String,
    },
    /// The Ctrl-C / SIGTERM handler could not be installed.
    #[error("installing the Ctrl-C / SIGTERM handler: {0}")]
    StopHandler(#[from] ctrlc::Error),
    /// The node or the device's topics could not be created.
    #[error("publishing mti/{device}/raw: {source}")]
    Publish {
        /// The device.
        device: String,
        /// What failed.
        source: TransportError,
    },
    /// The node could not be created.
    #[error(transparent)]
    Node(#[from] TransportError),
    /// The serial device could not be set up.
    #[error("setting up the device on {port}: {source}")]
    Device {
        /// The port.
        port: String,
        /// What failed.
        source: DeviceError,
    },
    /// The serial ports could not be listed.
    #[error("listing the serial ports: {0}")]
    Ports(#[source] DeviceError),
    /// The recording to replay could not be opened.
    #[error(transparent)]
    Replay(#[from] SourceError),
    /// Publishing or recording failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The recording could not be finished.
    #[error("finishing the recording: {0}")]
    Recording(#[from] RecordingError),
    /// The capture to decode could not be opened.
    #[error("opening {input}: {source}")]
    Open {
        /// The file.
        input: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The capture could not be decoded.
    #[error("decoding {input}: {source}")]
    Decode {
        /// The file (or `-`).
        input: String,
        /// What failed.
        source: crate::xbus::DecodeToJsonError,
    },
    /// The configuration could not be written as TOML.
    #[error("writing the configuration: {0}")]
    ShowConfig(#[from] toml::ser::Error),
}

impl CmdError {
    fn option(option: impl Into<String>, problem: impl Into<String>) -> Self {
        CmdError::BadOption {
            option: option.into(),
            problem: problem.into(),
        }
    }
}

/// Publishes raw Xsens MTi-10 samples (simulated, from a serial device, or replayed) on the
/// iceoryx2 topic `mti/<device>/raw`.
#[derive(Debug, Parser)]
#[command(name = "mti-driver", version, about)]
pub struct Cli {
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
    /// Options that override the `[driver]` section.
    #[command(flatten)]
    pub overrides: DriverOverrides,
    /// Stop after this many samples (default: run until Ctrl-C / SIGTERM).
    #[arg(long)]
    pub count: Option<u64>,
    /// The recording to replay with `--source replay` (MCAP, its `raw` channel).
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// Replay speed: a factor of the recorded spacing, or `max` (as fast as the consumers take
    /// the samples; nothing is lost: the driver waits for them).
    #[arg(long, default_value = "1")]
    pub speed: Speed,
    /// Replay the recording again and again, a new session each pass.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Record what is published (raw, imu, and the simulator's truth) to this MCAP file.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// A command besides publishing (none: publish from the configured source).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The commands besides publishing.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the effective configuration as TOML and exit.
    ShowConfig,
    /// Decode a captured Xbus byte stream: one JSON object per message on stdout, then a
    /// summary line (frames, bad checksums, bytes skipped) on stderr.
    Decode {
        /// The capture file, or `-` for standard input.
        input: String,
    },
    /// List the serial ports; Xsens devices (USB vendor 0x2639) are marked.
    ListPorts,
    /// Write a recording of the simulated MTi-10 as fast as the machine allows (raw, imu and
    /// truth, one session), for replays and tests; `--rate`, `--profile`, `--seed` apply.
    Simulate {
        /// The MCAP file to write.
        #[arg(long)]
        output: PathBuf,
        /// Length of the recording, s of device time.
        #[arg(long)]
        duration: f64,
    },
}

/// Runs the command line: a command, or publishing from the configured source until it ends,
/// `--count` samples went out, or Ctrl-C / SIGTERM.
pub fn run(cli: Cli) -> Result<(), CmdError> {
    match &cli.command {
        Some(Command::Decode { input }) => return decode(input),
        Some(Command::ListPorts) => return list_ports(),
        Some(Command::Simulate { output, duration }) => return simulate(&cli, output, *duration),
        _ => {}
    }
    let (driver, transport) = load(&cli)?;
    if let Some(Command::ShowConfig) = cli.command {
        println!("{}", toml::to_string(&driver)?);
        return Ok(());
    }
    let stop = install_stop()?;
    // the topics first (one publisher per topic), so that a second driver for the device is
    // refused before it touches the device
    let lossless = driver.source == SourceKind::Replay && cli.speed == Speed::Max;
    let delivery = if lossless {
        Delivery::Lossless
    } else {
        Delivery::RealTime
    };
    let config = iceoryx_config(&transport).map_err(|source| CmdError::Transport {
        origin: "the configuration".to_owned(),
        source,
    })?;
    let node = create_node(&config, "mti-driver")?;
    let mut publishing =
        Driver::new(&node, &cli.device, driver.clone(), delivery).map_err(|source| {
            CmdError::Publish {
                device: cli.device.clone(),
                source,
            }
        })?;
    let mut source = open_source(&cli, &driver)?;
    tracing::info!(session = format!("{:016x}", publishing.session()), device = %cli.device, "publishing");
    if let Some(path) = &cli.record {
        publishing.record_to(path, source.as_ref())?;
    }
    if lossless && !publishing.wait_for_subscriber(&stop) {
        return Ok(());
    }
    publishing.run(source.as_mut(), &stop, cli.count)?;
    if let Some(counts) = publishing.finish_recording()? {
        tracing::info!(raw = counts.raw, truth = counts.truth, "recording written");
    }
    Ok(())
}

/// The `[driver]` and `[transport]` sections with the command line's overrides, checked.
fn load(cli: &Cli) -> Result<(DriverConfig, TransportConfig), CmdError> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let mut driver: DriverConfig = file.get()?;
    let transport: TransportConfig = file.get()?;
    // a bad [transport] is reported with the rest of the file, before anything starts
    iceoryx_config(&transport).map_err(|source| CmdError::Transport {
        origin: file.origin(),
        source,
    })?;
    cli.overrides.apply(&mut driver);
    driver.validate("command line")?;
    validate_device(&cli.device)?;
    Ok((driver, transport))
}

/// The configured source.
fn open_source(cli: &Cli, driver: &DriverConfig) -> Result<Box<dyn Source>, CmdError> {
    Ok(match driver.source {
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
        SourceKind::Serial => {
            let rate = driver.rate.round().clamp(1.0, 2000.0) as u16;
            let outputs =
                crate::device::output::build(rate, &driver.outputs, driver.precision.precision());
            let settings = SerialSettings {
                port: driver.port.clone(),
                request: SetupRequest {
                    baud: driver.baud,
                    outputs,
                    device_id: driver.wanted_device(),
                },
            };
            let source = SerialSource::connect(settings).map_err(|source| CmdError::Device {
                port: driver.port.clone(),
                source,
            })?;
            Box::new(source)
        }
        SourceKind::Replay => {
            let Some(path) = cli.replay.as_deref() else {
                return Err(CmdError::option(
                    "--source replay",
                    "needs --replay FILE.mcap",
                ));
            };
            let passes = if cli.looping {
                Passes::Loop
            } else {
                Passes::Once
            };
            let source = ReplaySource::open(path, None, cli.speed, passes)?;
            tracing::info!(file = %path.display(), samples = source.expected(), speed = ?cli.speed, "replaying");
            Box::new(source)
        }
    })
}

/// `mti-driver decode`.
fn decode(input: &str) -> Result<(), CmdError> {
    let out = std::io::BufWriter::new(std::io::stdout().lock());
    let summary = if input == "-" {
        crate::xbus::decode_to_json(std::io::stdin().lock(), out)
    } else {
        let file = std::fs::File::open(input).map_err(|source| CmdError::Open {
            input: input.to_owned(),
            source,
        })?;
        crate::xbus::decode_to_json(std::io::BufReader::new(file), out)
    };
    let summary = summary.map_err(|source| CmdError::Decode {
        input: input.to_owned(),
        source,
    })?;
    eprintln!("{summary}");
    Ok(())
}

/// `mti-driver list-ports`.
fn list_ports() -> Result<(), CmdError> {
    let ports = crate::device::port::list().map_err(CmdError::Ports)?;
    if ports.is_empty() {
        println!("no serial ports found");
    }
    for p in ports {
        let usb = p
            .usb
            .map(|(v, d)| format!(" usb {v:04x}:{d:04x}"))
            .unwrap_or_default();
        let mark = p
            .xsens_product()
            .map(|n| format!("  <- Xsens {n}"))
            .unwrap_or_default();
        println!("{}{usb} {}{mark}", p.path, p.description);
    }
    Ok(())
}

/// A flag raised by Ctrl-C or SIGTERM.
fn install_stop() -> Result<Arc<AtomicBool>, CmdError> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))?;
    Ok(stop)
}

/// `mti-driver simulate`: the simulator's samples, stamped as a device's would be (arrival =
/// the true instant), numbered as one session, written without pacing.
fn simulate(cli: &Cli, output: &Path, duration: f64) -> Result<(), CmdError> {
    let (driver, _) = load(cli)?;
    check_range("command line", "--duration", duration, 1e-3, 1e7)?;
    let seed = driver.seed.unwrap_or_else(rand::random);
    let config = SimConfig {
        rate_hz: driver.rate,
        seed,
        profile: driver.profile,
        noise: driver.noise,
    };
    let mut source = SimSource::new(&config, driver.clock_drift_ppm);
    let mut sim = crate::sim::Simulator::new(&config);
    let mut rec = open_recorder(output, &cli.device, &driver, source.metadata())?;
    let session = crate::publisher::new_session_id();
    let n = (duration * driver.rate).round() as u64;
    let start = mti_schemas::time::monotonic_ns();
    for seq in 0..n {
        let s = sim.next_sample();
        let instant = start + (s.t_s * 1e9 / (1.0 + driver.clock_drift_ppm * 1e-6)) as u64;
        let mut raw = source.to_raw(&s, instant);
        raw.seq = seq;
        raw.session = session;
        raw.publish_ns = instant;
        record(
            &mut rec,
            &raw,
            Some(&crate::source::sim::truth_record(&s, raw.stamp_ns)),
        )?;
    }
    let counts = rec.finish()?;
    tracing::info!(raw = counts.raw, seed, output = %output.display(), "simulated recording written");
    Ok(())
}
