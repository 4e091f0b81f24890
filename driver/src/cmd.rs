//! The command line of `mti-driver` ([`Cli`]) and what each command does ([`run`]):
//! publishing from the configured source, `decode`, `list-ports`, `emulate`, `simulate` and
//! `show-config`. The binary parses the command line and calls [`run`]; errors are typed
//! ([`CmdError`]).

// The doc comments of the command-line types are also their `--help` text, written for a
// terminal: rustdoc reads `[driver]` as a link and `<device>` as a tag.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use crate::config::{DriverConfig, DriverOverrides, SourceKind};
use crate::device::{DeviceError, SetupRequest};
use crate::emulator::{EmulatorConfig, EmulatorError, SentLogError};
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
    /// The emulator failed.
    #[error(transparent)]
    Emulator(#[from] EmulatorError),
    /// The emulator's summary could not be written.
    #[error(transparent)]
    Summary(#[from] SentLogError),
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
    /// Emulate an MTi-10 on a pseudo-terminal whose slave LINK points to.
    Emulate(Box<EmulateArgs>),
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

/// `mti-driver emulate` options.
#[derive(Debug, clap::Args)]
pub struct EmulateArgs {
    /// The symlink to create for the slave tty (removed on exit).
    #[arg(long)]
    pub pty: PathBuf,
    /// Output rate at power-up, Hz (the driver sets its own).
    #[arg(long, default_value_t = 100)]
    pub rate: u16,
    /// Motion of the simulated samples: static, drone or mixed.
    #[arg(long, default_value = "static")]
    pub profile: crate::sim::Profile,
    /// Line rate at power-up, Bd.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Seed of the samples and fault draws (default: random, logged).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Device clock error, ppm (its 10 kHz clock runs this much fast).
    #[arg(long, default_value_t = 20.0)]
    pub drift_ppm: f64,
    /// Probability that an MTData2 frame gets one byte changed, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub corrupt_rate: f64,
    /// Probability that an MTData2 frame is not sent, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub drop_rate: f64,
    /// Probability that an MTData2 frame has one byte deleted, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub drop_bytes_rate: f64,
    /// Probability that a false frame start (FA FF, a plausible MID, a length running into
    /// the real frame) is written before an MTData2 frame, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub false_preamble_rate: f64,
    /// Probability that 1..=--garbage-max random bytes are written before an MTData2
    /// frame, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub garbage_rate: f64,
    /// Most random bytes of one --garbage-rate flood, bytes.
    #[arg(long, default_value_t = 64)]
    pub garbage_max: usize,
    /// Write every MTData2 frame in two parts 0.2 ms apart, cut at an offset that cycles
    /// through 1..len-1 over successive frames.
    #[arg(long)]
    pub split_writes: bool,
    /// Deliver in bursts like a USB-serial converter with this latency timer, ms (0: off).
    #[arg(long, default_value_t = 0.0)]
    pub burst_ms: f64,
    /// With --burst-ms: bytes of a full USB packet, sent at once (62 as an FTDI chip; 0:
    /// timer only).
    #[arg(long, default_value_t = 62)]
    pub usb_packet: usize,
    /// The device id to answer ReqDID with, hex (several emulated devices side by side).
    #[arg(long, default_value = "01600A3F")]
    pub device_id: String,
    /// Unplug (close the pty, remove the link) this many seconds after the start.
    #[arg(long)]
    pub unplug_after: Option<f64>,
    /// Stay unplugged this many seconds, then link a new pty at the same path.
    #[arg(long, default_value_t = 3.0)]
    pub unplug_for: f64,
    /// After the first unplug, unplug again every this many seconds (each time for
    /// --unplug-for): an unplug/replug loop.
    #[arg(long, requires = "unplug_after")]
    pub unplug_every: Option<f64>,
    /// Log every MTData2 frame produced, once its fate is known (JSON lines: pc, stf, t_ns,
    /// the faults that hit it, see `mti_driver::emulator`).
    #[arg(long)]
    pub log_sent: Option<PathBuf>,
    /// Write what the emulator did (frames, faults, unplugs, replugs, resets, lateness) to
    /// this file as one JSON object when it stops (see `mti_driver::emulator::EmulatorStats`).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Ignore this many GoToConfig while measuring (exercises the driver's Reset fallback).
    #[arg(long, default_value_t = 0)]
    pub ignore_goto_config: u32,
    /// PacketCounter at power-up.
    #[arg(long, default_value_t = 0)]
    pub counter_start: u16,
    /// SampleTimeFine at power-up, ticks (default: from the seed).
    #[arg(long)]
    pub stf_start: Option<u32>,
}

/// Runs the command line: a command, or publishing from the configured source until it ends,
/// `--count` samples went out, or Ctrl-C / SIGTERM.
pub fn run(cli: Cli) -> Result<(), CmdError> {
    match &cli.command {
        Some(Command::Decode { input }) => return decode(input),
        Some(Command::ListPorts) => return list_ports(),
        Some(Command::Emulate(a)) => return emulate(&cli, a),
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

impl EmulateArgs {
    /// The emulator's configuration from these options (checked) and the `[driver]` noise.
    pub fn to_config(
        &self,
        noise: crate::sim::NoiseConfig,
        seed: u64,
    ) -> Result<EmulatorConfig, CmdError> {
        let a = self;
        for (name, p) in [
            ("--corrupt-rate", a.corrupt_rate),
            ("--drop-rate", a.drop_rate),
            ("--drop-bytes-rate", a.drop_bytes_rate),
            ("--false-preamble-rate", a.false_preamble_rate),
            ("--garbage-rate", a.garbage_rate),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(CmdError::option(
                    format!("{name} {p}"),
                    "must be between 0 and 1",
                ));
            }
        }
        check_range("command line", "--rate", a.rate, 1, 2000)?;
        check_range("command line", "--drift-ppm", a.drift_ppm, -1000.0, 1000.0)?;
        check_range("command line", "--burst-ms", a.burst_ms, 0.0, 1000.0)?;
        check_range("command line", "--unplug-for", a.unplug_for, 0.0, 1e6)?;
        if let Some(s) = a.unplug_after {
            check_range("command line", "--unplug-after", s, 0.0, 1e6)?;
        }
        check_range("command line", "--garbage-max", a.garbage_max, 1, 65_536)?;
        if let Some(s) = a.unplug_every {
            check_range("command line", "--unplug-every", s, 0.0, 1e6)?;
            if s <= a.unplug_for {
                return Err(CmdError::option(
                    format!("--unplug-every {s}"),
                    format!("must be longer than --unplug-for {}", a.unplug_for),
                ));
            }
        }
        if crate::xbus::BaudCode::from_bps(a.baud).is_none() {
            return Err(CmdError::option(
                format!("--baud {}", a.baud),
                "not a rate of the device",
            ));
        }
        let device_id = crate::config::parse_device_id(&a.device_id).ok_or_else(|| {
            CmdError::option(
                format!("--device-id {:?}", a.device_id),
                "not 1 to 8 hex digits",
            )
        })?;
        Ok(EmulatorConfig {
            link: a.pty.clone(),
            rate_hz: a.rate,
            profile: a.profile,
            baud: a.baud,
            seed,
            drift_ppm: a.drift_ppm,
            noise,
            corrupt_rate: a.corrupt_rate,
            drop_rate: a.drop_rate,
            drop_bytes_rate: a.drop_bytes_rate,
            false_preamble_rate: a.false_preamble_rate,
            garbage_rate: a.garbage_rate,
            garbage_max: a.garbage_max,
            split_writes: a.split_writes,
            burst_ms: a.burst_ms,
            usb_packet: a.usb_packet,
            unplug_after: a.unplug_after,
            unplug_for: a.unplug_for,
            unplug_every: a.unplug_every,
            log_sent: a.log_sent.clone(),
            ignore_goto_config: a.ignore_goto_config,
            device_id,
            counter_start: a.counter_start,
            stf_start: a.stf_start,
        })
    }
}

/// `mti-driver emulate`.
fn emulate(cli: &Cli, a: &EmulateArgs) -> Result<(), CmdError> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let driver: DriverConfig = file.section("driver")?;
    let seed = a.seed.unwrap_or_else(rand::random);
    let config = a.to_config(driver.noise, seed)?;
    tracing::info!(seed, link = %a.pty.display(), "MTi-10 emulator");
    let stop = install_stop()?;
    let stats = crate::emulator::run(config, &stop)?;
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
    if let Some(path) = &a.summary {
        crate::emulator::write_summary(path, &stats)?;
    }
    Ok(())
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
