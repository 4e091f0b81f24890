//! `mti-driver`: publishes raw MTi-10 samples into shared memory.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use mti_config::{ConfigFile, TransportConfig};
use mti_driver::config::{DriverConfig, DriverOverrides, SourceKind};
use mti_driver::device::SetupRequest;
use mti_driver::run::{Driver, open_recorder, record};
use mti_driver::sim::SimConfig;
use mti_driver::source::Source;
use mti_driver::source::replay::{ReplaySource, Speed};
use mti_driver::source::serial::{SerialSettings, SerialSource};
use mti_driver::source::sim::SimSource;
use mti_schemas::names::validate_device;
use mti_transport::{Delivery, create_node, iceoryx_config};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
    /// The recording to replay with `--source replay` (MCAP, its `raw` channel).
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Replay speed: a factor of the recorded spacing, or `max` (as fast as the consumers take
    /// the samples; nothing is lost: the driver waits for them).
    #[arg(long, default_value = "1")]
    speed: Speed,
    /// Replay the recording again and again, a new session each pass.
    #[arg(long = "loop")]
    looping: bool,
    /// Record what is published (raw, imu, and the simulator's truth) to this MCAP file.
    #[arg(long)]
    record: Option<PathBuf>,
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
struct EmulateArgs {
    /// The symlink to create for the slave tty (removed on exit).
    #[arg(long)]
    pty: PathBuf,
    /// Output rate at power-up, Hz (the driver sets its own).
    #[arg(long, default_value_t = 100)]
    rate: u16,
    /// Motion of the simulated samples: static, drone or mixed.
    #[arg(long, default_value = "static")]
    profile: mti_driver::sim::Profile,
    /// Line rate at power-up, Bd.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Seed of the samples and fault draws (default: random, logged).
    #[arg(long)]
    seed: Option<u64>,
    /// Device clock error, ppm (its 10 kHz clock runs this much fast).
    #[arg(long, default_value_t = 20.0)]
    drift_ppm: f64,
    /// Probability that an MTData2 frame gets one byte changed, 0–1.
    #[arg(long, default_value_t = 0.0)]
    corrupt_rate: f64,
    /// Probability that an MTData2 frame is not sent, 0–1.
    #[arg(long, default_value_t = 0.0)]
    drop_rate: f64,
    /// Probability that an MTData2 frame has one byte deleted, 0–1.
    #[arg(long, default_value_t = 0.0)]
    drop_bytes_rate: f64,
    /// Probability that a false frame start (FA FF, a plausible MID, a length running into
    /// the real frame) is written before an MTData2 frame, 0–1.
    #[arg(long, default_value_t = 0.0)]
    false_preamble_rate: f64,
    /// Probability that 1..=--garbage-max random bytes are written before an MTData2
    /// frame, 0–1.
    #[arg(long, default_value_t = 0.0)]
    garbage_rate: f64,
    /// Most random bytes of one --garbage-rate flood, bytes.
    #[arg(long, default_value_t = 64)]
    garbage_max: usize,
    /// Write every MTData2 frame in two parts 0.2 ms apart, cut at an offset that cycles
    /// through 1..len-1 over successive frames.
    #[arg(long)]
    split_writes: bool,
    /// Deliver in bursts like a USB-serial converter with this latency timer, ms (0: off).
    #[arg(long, default_value_t = 0.0)]
    burst_ms: f64,
    /// With --burst-ms: bytes of a full USB packet, sent at once (62 as an FTDI chip; 0:
    /// timer only).
    #[arg(long, default_value_t = 62)]
    usb_packet: usize,
    /// The device id to answer ReqDID with, hex (several emulated devices side by side).
    #[arg(long, default_value = "01600A3F")]
    device_id: String,
    /// Unplug (close the pty, remove the link) this many seconds after the start.
    #[arg(long)]
    unplug_after: Option<f64>,
    /// Stay unplugged this many seconds, then link a new pty at the same path.
    #[arg(long, default_value_t = 3.0)]
    unplug_for: f64,
    /// After the first unplug, unplug again every this many seconds (each time for
    /// --unplug-for): an unplug/replug loop.
    #[arg(long, requires = "unplug_after")]
    unplug_every: Option<f64>,
    /// Log every MTData2 frame produced, once its fate is known (JSON lines: pc, stf, t_ns,
    /// the faults that hit it, see `mti_driver::emulator`).
    #[arg(long)]
    log_sent: Option<PathBuf>,
    /// Write what the emulator did (frames, faults, unplugs, replugs, resets, lateness) to
    /// this file as one JSON object when it stops (see `mti_driver::emulator::EmulatorStats`).
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Ignore this many GoToConfig while measuring (exercises the driver's Reset fallback).
    #[arg(long, default_value_t = 0)]
    ignore_goto_config: u32,
    /// PacketCounter at power-up.
    #[arg(long, default_value_t = 0)]
    counter_start: u16,
    /// SampleTimeFine at power-up, ticks (default: from the seed).
    #[arg(long)]
    stf_start: Option<u32>,
}

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-driver") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_logging::exit_code("mti-driver", run(cli))
}

fn load(cli: &Cli) -> Result<(DriverConfig, TransportConfig)> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let mut driver: DriverConfig = file.section("driver")?;
    let transport: TransportConfig = file.section("transport")?;
    // a bad [transport] is reported with the rest of the file, before anything starts
    iceoryx_config(&transport).with_context(|| format!("config {}", file.origin()))?;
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

fn list_ports() -> Result<()> {
    let ports = mti_driver::device::port::list()?;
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

fn install_stop() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C / SIGTERM handler")?;
    Ok(stop)
}

fn emulate(cli: &Cli, a: &EmulateArgs) -> Result<()> {
    let file = ConfigFile::load(cli.config.as_deref())?;
    let driver: DriverConfig = file.section("driver")?;
    for (name, p) in [
        ("--corrupt-rate", a.corrupt_rate),
        ("--drop-rate", a.drop_rate),
        ("--drop-bytes-rate", a.drop_bytes_rate),
        ("--false-preamble-rate", a.false_preamble_rate),
        ("--garbage-rate", a.garbage_rate),
    ] {
        if !(0.0..=1.0).contains(&p) {
            bail!("{name} {p}: must be between 0 and 1");
        }
    }
    use mti_schemas::config::check_range;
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
            bail!(
                "--unplug-every {s}: must be longer than --unplug-for {}",
                a.unplug_for
            );
        }
    }
    if mti_driver::xbus::BaudCode::from_bps(a.baud).is_none() {
        bail!("--baud {}: not a rate of the device", a.baud);
    }
    let seed = a.seed.unwrap_or_else(rand::random);
    tracing::info!(seed, link = %a.pty.display(), "MTi-10 emulator");
    let stop = install_stop()?;
    let stats = mti_driver::emulator::run(
        mti_driver::emulator::EmulatorConfig {
            link: a.pty.clone(),
            rate_hz: a.rate,
            profile: a.profile,
            baud: a.baud,
            seed,
            drift_ppm: a.drift_ppm,
            noise: driver.noise,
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
            device_id: mti_driver::config::parse_device_id(&a.device_id)
                .with_context(|| format!("--device-id {:?}: not 1 to 8 hex digits", a.device_id))?,
            counter_start: a.counter_start,
            stf_start: a.stf_start,
        },
        &stop,
    )?;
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
        mti_driver::emulator::write_summary(path, &stats)?;
    }
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match &cli.command {
        Some(Command::Decode { input }) => return decode(input),
        Some(Command::ListPorts) => return list_ports(),
        Some(Command::Emulate(a)) => return emulate(&cli, a),
        Some(Command::Simulate { output, duration }) => return simulate(&cli, output, *duration),
        _ => {}
    }
    let (driver, transport) = load(&cli)?;
    if let Some(Command::ShowConfig) = cli.command {
        println!(
            "{}",
            toml::to_string(&driver).context("writing the configuration")?
        );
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
    let node = create_node(&iceoryx_config(&transport)?, "mti-driver")?;
    let mut publishing = Driver::new(&node, &cli.device, driver.clone(), delivery)
        .with_context(|| format!("publishing mti/{}/raw", cli.device))?;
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
        SourceKind::Serial => {
            let rate = driver.rate.round().clamp(1.0, 2000.0) as u16;
            let outputs = mti_driver::device::output::build(
                rate,
                &driver.outputs,
                driver.precision.precision(),
            );
            let settings = SerialSettings {
                port: driver.port.clone(),
                request: SetupRequest {
                    baud: driver.baud,
                    outputs,
                    device_id: driver.wanted_device(),
                },
            };
            let source = SerialSource::connect(settings)
                .with_context(|| format!("setting up the device on {}", driver.port))?;
            Box::new(source)
        }
        SourceKind::Replay => {
            let Some(path) = cli.replay.as_deref() else {
                bail!("--source replay needs --replay FILE.mcap");
            };
            let source = ReplaySource::open(path, None, cli.speed, cli.looping)?;
            tracing::info!(file = %path.display(), samples = source.expected(), speed = ?cli.speed, "replaying");
            Box::new(source)
        }
    };
    tracing::info!(session = format!("{:016x}", publishing.session()), device = %cli.device, "publishing");
    if let Some(path) = &cli.record {
        publishing.record_to(path, source.as_ref())?;
    }
    if lossless && !publishing.wait_for_subscriber(&stop) {
        return Ok(());
    }
    publishing.run(source.as_mut(), &stop, cli.count)?;
    if let Some(counts) = publishing
        .finish_recording()
        .context("finishing the recording")?
    {
        tracing::info!(raw = counts.raw, truth = counts.truth, "recording written");
    }
    Ok(())
}

/// `mti-driver simulate`: the simulator's samples, stamped as a device's would be (arrival =
/// the true instant), numbered as one session, written without pacing.
fn simulate(cli: &Cli, output: &std::path::Path, duration: f64) -> Result<()> {
    let (driver, _) = load(cli)?;
    mti_schemas::config::check_range("command line", "--duration", duration, 1e-3, 1e7)?;
    let seed = driver.seed.unwrap_or_else(rand::random);
    let config = SimConfig {
        rate_hz: driver.rate,
        seed,
        profile: driver.profile,
        noise: driver.noise,
    };
    let mut source = SimSource::new(&config, driver.clock_drift_ppm);
    let mut sim = mti_driver::sim::Simulator::new(&config);
    let mut rec = open_recorder(output, &cli.device, &driver, source.metadata())?;
    let session = mti_driver::publisher::new_session_id();
    let n = (duration * driver.rate).round() as u64;
    let start = mti_schemas::time::monotonic_ns();
    for seq in 0..n {
        let s = sim.next_sample();
        let instant = start + (s.t_s * 1e9 / (1.0 + driver.clock_drift_ppm * 1e-6)) as u64;
        let mut raw = source.to_raw(&s, instant);
        raw.seq = seq;
        raw.session = session;
        raw.publish_ns = instant;
        record(&mut rec, &raw, Some(&s.truth_record(raw.stamp_ns)))?;
    }
    let counts = rec.finish().context("finishing the recording")?;
    tracing::info!(raw = counts.raw, seed, output = %output.display(), "simulated recording written");
    Ok(())
}
