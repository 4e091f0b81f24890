//! `mti-dev soak`: the whole serial pipeline at a high rate for a long time, with faults on the
//! line, and what it lost, restarted, took in latency and held in memory over time.
//!
//! In an isolated iceoryx2 instance (its own prefix and root path, removed at the end):
//! `mti-emulator` (the MTi-10 emulator on a pseudo-terminal, with fault options and
//! `--log-sent`), `mti-filter`, and `mti-driver --source serial` on the emulator's tty, the
//! last two restarted with backoff when they die; two consumers in this process
//! ([`consumers`]): a fast one (every `raw` and `filtered` sample, event-driven) and a slow
//! one (bursts and pauses, so its queue overflows now and then). The [`ledger`] matches every
//! frame the emulator produced against what the driver published, so each lost frame is
//! explained by a fault or counted as unexplained.
//!
//! Every `--interval` a line ([`report::Interval`]; with `--json` one JSON object), at the end
//! a [`report::Summary`]; the exit status is non-zero when any loss is unexplained or the
//! resident memory of the driver or the filter grew by `--rss-limit-mib` or more after the
//! warm-up (the emulator's and this process's growth are reported beside them).

mod consumers;
mod counters;
mod ledger;
mod memory;
mod report;
mod supervise;

pub use consumers::{ConsumerError, ConsumersError};
pub use ledger::LedgerError;

use crate::bench::iso::{Instance, InstanceError, ProcessError, SiblingError, SpawnError, sibling};
use clap::Args;
use consumers::{Consumers, Tallies};
use counters::{Counters, DriverCounters, driver_counters, final_sum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use ledger::{Ledger, Published};
use memory::Mem;
use mti_client::ClientError;
use mti_logging::{Common, StopHandlerError, stop_flag};
use mti_schemas::config::ConfigError;
use mti_schemas::names::InvalidDeviceName;
use mti_transport::ReceiveError;
use report::{Checks, ConsumerCounts, Interval, Latency, Restarts, Rss, RssGrowth, Summary};
use std::io::{IsTerminal, Read};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};
use supervise::Supervised;
use thiserror::Error;

/// Why `mti-dev soak` stopped with an error, or failed.
#[derive(Debug, Error)]
pub enum SoakError {
    /// `--rate` or `--rss-limit-mib` is out of range.
    #[error(transparent)]
    Range(#[from] ConfigError),
    /// `--device` is not a usable device name.
    #[error(transparent)]
    Device(#[from] InvalidDeviceName),
    /// A binary beside `mti-dev` is missing.
    #[error(transparent)]
    Sibling(#[from] SiblingError),
    /// The `--out` folder could not be created.
    #[error("creating {path}: {source}")]
    CreateOut {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The soak's instance could not be made.
    #[error(transparent)]
    Instance(#[from] InstanceError),
    /// The consumers could not be started, or one failed.
    #[error(transparent)]
    Consumers(#[from] ConsumersError),
    /// The counters' client or subscriptions could not be created.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// The children's counters could not be read.
    #[error(transparent)]
    Counters(#[from] ReceiveError),
    /// A child could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// The emulator failed.
    #[error("the emulator: {0}")]
    Emulator(#[source] ProcessError),
    /// The emulator made no pty link within 5 s.
    #[error("the emulator made no link at {link}")]
    NoLink {
        /// The link it was asked for.
        link: PathBuf,
    },
    /// The emulator exited (cleanly) during the soak.
    #[error("the emulator exited: {log}")]
    EmulatorExited {
        /// The end of its log.
        log: String,
    },
    /// The emulator's sent-frames log could not be read.
    #[error("reading {path}: {source}")]
    ReadSent {
        /// The log.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A line of the emulator's sent-frames log is not a frame.
    #[error("{path}: {source}")]
    Ledger {
        /// The log.
        path: PathBuf,
        /// Why.
        source: LedgerError,
    },
    /// The Ctrl-C / SIGTERM handler could not be installed.
    #[error(transparent)]
    StopHandler(#[from] StopHandlerError),
    /// A consumer thread ended before the run did, without an error.
    #[error("a consumer ended early")]
    ConsumerEndedEarly,
    /// An interval or the summary did not encode as JSON.
    #[error("encoding a report as JSON: {0}")]
    Json(#[source] serde_json::Error),
    /// A report file could not be written to `--out`.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The soak ran and failed its checks.
    #[error("soak failed: unexplained loss {unexplained_loss}, resident memory flat: {rss_flat}")]
    Failed {
        /// Frames and samples lost without explanation.
        unexplained_loss: u64,
        /// Whether the driver's and the filter's memory stayed flat.
        rss_flat: bool,
    },
}

type Result<T, E = SoakError> = std::result::Result<T, E>;

/// `mti-dev soak` options.
#[derive(Debug, Args)]
pub struct SoakArgs {
    /// How long the driver runs: seconds, or with a unit (`90s`, `30m`, `2h`).
    #[arg(long, default_value = "30m", value_parser = parse_duration)]
    pub duration: Duration,
    /// Output rate of the device, Hz (1–2000).
    #[arg(long, default_value_t = 2000.0)]
    pub rate: f64,
    /// Line rate, Bd. 2000 Hz with the default outputs (76-byte frames) needs 1.52 Mbit/s,
    /// more than 921600 Bd carry.
    #[arg(long, default_value_t = 2_000_000)]
    pub baud: u32,
    /// Time between report lines (seconds or with a unit).
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub interval: Duration,
    /// Memory growth is measured from this time on (seconds or with a unit; at most half the
    /// duration).
    #[arg(long, default_value = "60s", value_parser = parse_duration)]
    pub warmup: Duration,
    /// Growth of the driver's or the filter's resident memory after the warm-up that fails
    /// the soak, MiB.
    #[arg(long, default_value_t = 1.0)]
    pub rss_limit_mib: f64,
    /// One JSON object per line on stdout (intervals, then the summary).
    #[arg(long)]
    pub json: bool,
    /// Write intervals.jsonl, summary.json, summary.txt and the processes' logs here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No fault options for the emulator (only those given with --emulator-arg).
    #[arg(long)]
    pub no_faults: bool,
    /// Seed of the emulator's samples and faults and of the slow consumer's pauses
    /// (default: from the clock, printed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// An extra option for `mti-emulator` (repeat; `--emulator-arg=--drop-rate=0.01`);
    /// it replaces a default of the same name.
    #[arg(long, allow_hyphen_values = true)]
    pub emulator_arg: Vec<String>,
}

/// Parses `20`, `20s`, `1.5m`, `30m`, `2h`.
fn parse_duration(s: &str) -> Result<Duration, String> {
    let t = s.trim();
    let (num, unit) = match t.find(|c: char| c.is_ascii_alphabetic()) {
        Some(i) => t.split_at(i),
        None => (t, "s"),
    };
    let factor = match unit {
        "ms" => 1e-3,
        "s" => 1.0,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        _ => return Err(format!("unknown unit {unit:?} in {s:?} (ms, s, m, h)")),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("not a duration: {s:?}"))?;
    let secs = v * factor;
    if !secs.is_finite() || secs <= 0.0 || secs > 1e7 {
        return Err(format!("duration out of range (0–1e7 s]: {s:?}"));
    }
    Ok(Duration::from_secs_f64(secs))
}

/// `RUST_LOG` of the children unless one is set.
const CHILD_LOG: &str = "info";

/// The emulator's gap between the two halves of a split write, s.
const SPLIT_GAP_S: f64 = 200e-6;
/// Bytes of one MTData2 frame with the driver's default outputs in float32.
const FRAME_BYTES: f64 = 76.0;

/// Whether split writes leave the emulated line time to spare at `rate` and `baud`.
fn split_fits(rate: f64, baud: u32) -> bool {
    SPLIT_GAP_S + FRAME_BYTES * 10.0 / f64::from(baud.max(1)) < 0.8 / rate
}

/// One fault option of the emulator.
struct Opt {
    flag: &'static str,
    value: Option<String>,
}

/// The default fault set (options of the emulator of this build).
fn default_faults(duration: Duration, rate: f64, baud: u32) -> Vec<Opt> {
    let o = |flag: &'static str, value: &str| Opt {
        flag,
        value: Some(value.to_owned()),
    };
    // the first unplug after 2 minutes (in a short run at 40 % of it), then every 5 minutes
    let first = format!("{:.1}", (duration.as_secs_f64() * 0.4).clamp(3.0, 120.0));
    let mut v = vec![
        o("--burst-ms", "16"),
        o("--corrupt-rate", "0.0005"),
        o("--drop-rate", "0.0005"),
        o("--unplug-after", &first),
        o("--unplug-for", "3"),
        o("--unplug-every", "300"),
        o("--false-preamble-rate", "0.001"),
        o("--garbage-rate", "0.0005"),
        o("--garbage-max", "64"),
    ];
    // Split writes put SPLIT_GAP (0.2 ms) between the halves of each frame on the emulated
    // line: only where that and the frame's time on the line fit in 80 % of the period (not
    // at 2000 Hz: 0.2 ms + 76 bytes at 2 MBd = 0.58 ms > 0.5 ms, and the line falls behind).
    if split_fits(rate, baud) {
        v.push(Opt {
            flag: "--split-writes",
            value: None,
        });
    }
    v.push(o("--drop-bytes-rate", "0.0002"));
    v
}

/// The emulator's fault options: the defaults (unless `--no-faults`) less those the user
/// gave, then the user's.
fn emulator_args(args: &SoakArgs) -> Vec<String> {
    let given: Vec<&str> = args
        .emulator_arg
        .iter()
        .filter(|a| a.starts_with("--"))
        .map(|a| a.split('=').next().unwrap_or(a))
        .collect();
    let mut out = Vec::new();
    if !args.no_faults {
        for o in default_faults(args.duration, args.rate, args.baud) {
            if given.contains(&o.flag) {
                continue;
            }
            out.push(o.flag.to_owned());
            out.extend(o.value);
        }
    }
    out.extend(args.emulator_arg.iter().cloned());
    out
}

/// Resident memory of one process over the run.
#[derive(Debug, Default)]
struct RssTrack {
    warm: Option<Mem>,
    last: Option<Mem>,
    max: Option<f64>,
    restarts_at_warm: Option<u64>,
}

impl RssTrack {
    fn sample(&mut self, m: Option<Mem>) {
        self.last = m;
        if let Some(m) = m {
            self.max = Some(self.max.map_or(m.rss, |x| x.max(m.rss)));
        }
    }

    fn growth(&self, process: &str, restarts: u64) -> RssGrowth {
        let d = |f: fn(&Mem) -> f64| self.warm.zip(self.last).map(|(w, e)| f(&e) - f(&w));
        RssGrowth {
            process: process.to_owned(),
            warm_mib: self.warm.map(|m| m.rss),
            end_mib: self.last.map(|m| m.rss),
            growth_mib: d(|m| m.rss),
            anon_growth_mib: d(|m| m.anon),
            file_growth_mib: d(|m| m.file),
            shmem_growth_mib: d(|m| m.shmem),
            warm: self.warm,
            end: self.last,
            max_mib: self.max,
            restarted: self.restarts_at_warm.is_some_and(|r| r != restarts),
        }
    }
}

/// The running soak.
struct Soak {
    inst: Instance,
    emulator: usize,
    emulator_log: PathBuf,
    driver: Supervised,
    filter: Supervised,
    consumers: Consumers,
    ledger: Ledger,
    published_rx: Receiver<Published>,
    sent: Option<std::fs::File>,
    sent_path: PathBuf,
    counters: Counters,
    rss: [RssTrack; 4],
}

const PROCESSES: [&str; 4] = ["driver", "filter", "emulator", "mti"];

impl Soak {
    fn mem_now(&mut self) -> [Option<Mem>; 4] {
        let driver = self.driver.pid(&mut self.inst);
        let filter = self.filter.pid(&mut self.inst);
        let emulator = Some(self.inst.proc(self.emulator).pid()).filter(|&p| p != 0);
        [driver, filter, emulator, Some(std::process::id())].map(|p| p.and_then(Mem::of))
    }

    /// Samples every process's memory; returns `VmRSS` and `RssAnon`.
    fn sample_rss(&mut self) -> (Rss, Rss) {
        let m = self.mem_now();
        for (t, v) in self.rss.iter_mut().zip(m) {
            t.sample(v);
        }
        let pick = |f: fn(&Mem) -> f64| Rss {
            driver: m[0].as_ref().map(f),
            filter: m[1].as_ref().map(f),
            emulator: m[2].as_ref().map(f),
            mti: m[3].as_ref().map(f),
        };
        (pick(|x| x.rss), pick(|x| x.anon))
    }

    fn take_warm_rss(&mut self) {
        let m = self.mem_now();
        let restarts = [self.driver.restarts, self.filter.restarts, 0, 0];
        for ((t, v), n) in self.rss.iter_mut().zip(m).zip(restarts) {
            t.sample(v);
            t.warm = v;
            t.restarts_at_warm = Some(n);
        }
    }

    /// Reads what the emulator logged and the fast consumer received since the last call.
    fn pump_ledger(&mut self, last: bool) -> Result<()> {
        if self.sent.is_none() {
            self.sent = std::fs::File::open(&self.sent_path).ok();
        }
        if let Some(f) = self.sent.as_mut() {
            let mut buf = vec![0u8; 1 << 20];
            loop {
                let n = f.read(&mut buf).map_err(|source| SoakError::ReadSent {
                    path: self.sent_path.clone(),
                    source,
                })?;
                if n == 0 {
                    break;
                }
                self.ledger
                    .feed_bytes(buf.get(..n).unwrap_or_default())
                    .map_err(|source| SoakError::Ledger {
                        path: self.sent_path.clone(),
                        source,
                    })?;
            }
        }
        while let Ok(p) = self.published_rx.try_recv() {
            self.ledger.feed_published(p);
        }
        self.ledger.step(last);
        Ok(())
    }

    /// Notices deaths and restarts children; keeps their counters per start (a dead one's
    /// last values are read before its successor starts).
    fn check_children(&mut self) -> Result<()> {
        self.counters.poll()?;
        let restarts = (self.driver.restarts, self.filter.restarts);
        let running = (
            self.driver.pid(&mut self.inst),
            self.filter.pid(&mut self.inst),
        );
        self.driver.check(&mut self.inst)?;
        self.filter.check(&mut self.inst)?;
        if (self.driver.restarts, self.filter.restarts) != restarts {
            self.counters.poll()?;
        }
        if self.driver.restarts != restarts.0 {
            self.counters.driver.ended();
        }
        if self.filter.restarts != restarts.1 {
            self.counters.filter.ended();
        }
        if running.0.is_none() && self.driver.pid(&mut self.inst).is_some() {
            self.counters.driver.started();
        }
        if running.1.is_none() && self.filter.pid(&mut self.inst).is_some() {
            self.counters.filter.started();
        }
        let emu = self.inst.proc(self.emulator);
        emu.ensure_running().map_err(SoakError::Emulator)?;
        if emu.pid() == 0 {
            return Err(SoakError::EmulatorExited {
                log: emu.log_tail(),
            });
        }
        Ok(())
    }

    fn interval(&mut self, elapsed: Duration, published_before: u64, since: Duration) -> Interval {
        let (rss, anon) = self.sample_rss();
        let driver = driver_counters(&self.counters.driver);
        let l = self.ledger.counts().clone();
        let mut t = self.consumers.tallies();
        let published = published(&t);
        let latency = Latency::from(&t.latency);
        t.latency.reset();
        let row = Interval {
            kind: "interval",
            elapsed_s: elapsed.as_secs_f64(),
            published,
            rate_hz: (published.saturating_sub(published_before)) as f64
                / since.as_secs_f64().max(1e-9),
            sessions: t.fast_raw.sessions.len() as u64,
            fast: ConsumerCounts {
                raw: (&t.fast_raw).into(),
                filtered: (&t.fast_filtered).into(),
            },
            slow: ConsumerCounts {
                raw: (&t.slow_raw).into(),
                filtered: (&t.slow_filtered).into(),
            },
            lost_frames: t.counter_gaps,
            unexplained_frames: l.unexplained + l.unmatched_published + l.counter_mismatch,
            driver,
            emulator_faults: l.faulted,
            unplugs: l.unplugs,
            ledger_pending: self.ledger.pending(),
            restarts: Restarts {
                driver: self.driver.restarts,
                filter: self.filter.restarts,
            },
            latency_us: latency,
            rss_mib: rss,
            anon_mib: anon,
        };
        drop(t);
        row
    }
}

/// Raw samples published so far, as the fast consumer saw them: received + missed over all
/// sessions.
fn published(t: &Tallies) -> u64 {
    t.fast_raw.received() + t.fast_raw.missed()
}

/// Runs `mti-dev soak`.
pub fn run(common: &Common, args: SoakArgs) -> Result<()> {
    mti_schemas::config::check_range("command line", "--rate", args.rate, 1.0, 2000.0)?;
    mti_schemas::config::check_range(
        "command line",
        "--rss-limit-mib",
        args.rss_limit_mib,
        0.0,
        1e6,
    )?;
    mti_schemas::names::validate_device(&common.device)?;
    let seed = args
        .seed
        .unwrap_or_else(|| mti_schemas::time::wall_ns() ^ (u64::from(std::process::id()) << 32));
    let driver_prog = sibling("mti-driver")?;
    let filter_prog = sibling("mti-filter")?;
    let emu_faults = emulator_args(&args);
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).map_err(|source| SoakError::CreateOut {
            path: out.clone(),
            source,
        })?;
    }
    let warmup = args.warmup.min(args.duration / 2);
    if std::env::var_os("RUST_LOG").is_none() {
        // The children inherit it: the driver's serial counters every 10 s (its `serial
        // status` line is at debug), everything else at info. `-v` would also turn on
        // iceoryx2's debug lines, hundreds a second at 2000 Hz.
        // SAFETY: no other thread of this process exists yet (the consumers and the Ctrl-C
        // handler start below), so nothing reads the environment concurrently.
        unsafe {
            std::env::set_var("RUST_LOG", CHILD_LOG);
        }
    }
    tracing::info!(seed, duration_s = args.duration.as_secs_f64(), rate_hz = args.rate, emulator = %emu_faults.join(" "), "soak");

    let mut inst = Instance::new("")?;
    let link = inst.dir().join("tty");
    let sent_path = inst.dir().join("sent.jsonl");
    let (tx, published_rx) = std::sync::mpsc::channel();
    let consumers = Consumers::start(&common.device, &inst.transport, seed, tx)?;
    let client = mti_client::Client::new(&common.device, &inst.transport)?;
    let counters = Counters::subscribe(&client)?;
    let mut emu_cmd = vec![
        "--pty".to_owned(),
        link.display().to_string(),
        "--log-sent".to_owned(),
        sent_path.display().to_string(),
        "--seed".to_owned(),
        seed.to_string(),
    ];
    emu_cmd.extend(emu_faults.iter().cloned());
    let emu_refs: Vec<&str> = emu_cmd.iter().map(String::as_str).collect();
    let emulator = inst.spawn(&sibling("mti-emulator")?, &emu_refs)?;
    let emulator_log = inst.dir().join(format!("mti-emulator-{emulator}.log"));
    let deadline = Instant::now() + Duration::from_secs(5);
    while std::fs::symlink_metadata(&link).is_err() {
        inst.proc(emulator)
            .ensure_running()
            .map_err(SoakError::Emulator)?;
        if Instant::now() >= deadline {
            return Err(SoakError::NoLink { link });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let device = common.device.clone();
    let filter = Supervised::new(
        "filter",
        filter_prog,
        vec!["--device".to_owned(), device.clone()],
    );
    let driver = Supervised::new(
        "driver",
        driver_prog,
        [
            "--device",
            &device,
            "--source",
            "serial",
            "--port",
            &link.display().to_string(),
            "--baud",
            &args.baud.to_string(),
            "--rate",
            &args.rate.to_string(),
        ]
        .map(str::to_owned)
        .to_vec(),
    );
    let mut soak = Soak {
        inst,
        emulator,
        emulator_log,
        driver,
        filter,
        consumers,
        ledger: Ledger::new(),
        published_rx,
        sent: None,
        sent_path,
        counters,
        rss: Default::default(),
    };
    let result = drive(&mut soak, &args, warmup, seed, &emu_faults);
    // Stop in order: the driver (so the consumers can read to its last sample), then the
    // consumers, the emulator (which flushes its log) and the filter.
    soak.driver.stop(&mut soak.inst);
    let joined = soak.consumers.join();
    soak.inst.proc(soak.emulator).stop();
    soak.filter.stop(&mut soak.inst);
    // their final counters, sent as they stopped
    let polled = soak.counters.poll();
    soak.counters.driver.ended();
    soak.counters.filter.ended();
    let summary = match result {
        Ok(intervals) => {
            joined?;
            polled?;
            finish(&mut soak, &args, warmup, seed, emu_faults, intervals)?
        }
        Err(e) => {
            copy_logs(&soak, args.out.as_deref());
            return Err(e);
        }
    };
    drop(soak);
    if !summary.pass {
        return Err(SoakError::Failed {
            unexplained_loss: summary.unexplained_loss,
            rss_flat: summary.rss_flat,
        });
    }
    Ok(())
}

/// Starts filter and driver and reports every interval until the duration is over (or
/// Ctrl-C); returns the interval rows and how long the driver ran.
fn drive(
    soak: &mut Soak,
    args: &SoakArgs,
    warmup: Duration,
    seed: u64,
    faults: &[String],
) -> Result<(Vec<Interval>, Duration)> {
    let stop = stop_flag()?;
    soak.filter.start(&mut soak.inst)?;
    soak.counters.filter.started();
    // The filter subscribes to `raw` before it creates `filtered`: once that is up, the
    // driver's first sample reaches it.
    let deadline = Instant::now() + Duration::from_secs(3);
    while !soak.consumers.filtered_up() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    soak.driver.start(&mut soak.inst)?;
    soak.counters.driver.started();
    let start = Instant::now();
    let tty = std::io::stderr().is_terminal();
    let bar = if tty {
        ProgressBar::with_draw_target(Some(args.duration.as_secs()), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} soak [{bar:30}] {elapsed}/{duration} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    if !args.json {
        println!(
            "soak {:.0} s at {} Hz, seed {seed}, emulator {}",
            args.duration.as_secs_f64(),
            args.rate,
            faults.join(" ")
        );
    }
    let mut rows: Vec<Interval> = Vec::new();
    let mut next = start + args.interval;
    let mut last_row = (start, 0u64);
    let mut warm_taken = false;
    let write_row = |row: &Interval| -> Result<()> {
        let line = if args.json {
            serde_json::to_string(row).map_err(SoakError::Json)?
        } else {
            row.text()
        };
        bar.suspend(|| println!("{line}"));
        Ok(())
    };
    loop {
        let elapsed = start.elapsed();
        if stop.load(Ordering::Relaxed) {
            tracing::warn!("interrupted: stopping early");
            break;
        }
        if elapsed >= args.duration {
            break;
        }
        soak.check_children()?;
        if soak.consumers.any_ended() {
            soak.consumers.join()?;
            return Err(SoakError::ConsumerEndedEarly);
        }
        soak.pump_ledger(false)?;
        if !warm_taken && elapsed >= warmup {
            soak.take_warm_rss();
            warm_taken = true;
        }
        let now = Instant::now();
        if now >= next {
            let row = soak.interval(elapsed, last_row.1, now - last_row.0);
            last_row = (now, row.published);
            write_row(&row)?;
            bar.set_message(format!(
                "published {} unexplained {}",
                row.published, row.unexplained_frames
            ));
            rows.push(row);
            next += args.interval;
        }
        bar.set_position(elapsed.as_secs());
        std::thread::sleep(Duration::from_millis(100));
    }
    let ran = start.elapsed();
    if !warm_taken {
        soak.take_warm_rss();
    }
    // the end row (memory at the end, before anything stops)
    let now = Instant::now();
    if rows
        .last()
        .is_none_or(|r| ran.as_secs_f64() - r.elapsed_s > 0.5)
    {
        soak.pump_ledger(false)?;
        let row = soak.interval(ran, last_row.1, now - last_row.0);
        write_row(&row)?;
        rows.push(row);
    } else {
        soak.sample_rss();
    }
    bar.finish_and_clear();
    Ok((rows, ran))
}

/// The summary, printed and written to `--out`.
fn finish(
    soak: &mut Soak,
    args: &SoakArgs,
    warmup: Duration,
    seed: u64,
    emulator_args: Vec<String>,
    (rows, ran): (Vec<Interval>, Duration),
) -> Result<Summary> {
    soak.pump_ledger(true)?;
    let t = soak.consumers.tallies();
    let consumers = Checks::new(&t);
    let published = published(&t);
    let sessions = t.fast_raw.sessions.len() as u64;
    let latency = Latency::from(&t.latency_all);
    let slow_long_pauses = t.slow_long_pauses;
    drop(t);
    let driver: DriverCounters = driver_counters(&soak.counters.driver);
    let c = &soak.counters;
    let driver_published = final_sum(&c.driver, |s| s.stopped == 1, |s| s.published);
    let filter_published = final_sum(&c.filter, |s| s.stopped == 1, |s| s.published);
    let filter_missed = final_sum(&c.filter, |s| s.stopped == 1, |s| s.missed);
    let l = soak.ledger.counts().clone();
    let c = &consumers;
    let unexplained = report::Unexplained {
        frames: l.unexplained,
        unmatched_published: l.unmatched_published,
        counter_mismatch: l.counter_mismatch,
        overflow: l.overflow,
        // gaps in `filtered` of raw samples the filter itself missed (its `raw` queue
        // overflowed; it counts and logs them) are the filter's, not the consumer's
        fast_missed: c.fast_raw.reported_missed
            + c.fast_filtered
                .reported_missed
                .saturating_sub(filter_missed.unwrap_or(0)),
        accounting: c.fast_raw.mismatch
            + c.fast_filtered.mismatch
            + c.slow_raw.mismatch
            + c.slow_filtered.mismatch
            + driver_published.map_or(0, |d| d.abs_diff(published))
            + filter_published.map_or(0, |f| f.abs_diff(c.fast_filtered.received)),
    };
    let restarts = [soak.driver.restarts, soak.filter.restarts, 0, 0];
    let rss: Vec<RssGrowth> = soak
        .rss
        .iter()
        .zip(PROCESSES)
        .zip(restarts)
        .map(|((t, name), n)| t.growth(name, n))
        .collect();
    let flat = |name: &str| {
        rss.iter()
            .filter(|r| r.process == name)
            .all(|r| r.growth_mib.is_some_and(|g| g < args.rss_limit_mib))
    };
    let rss_flat = flat("driver") && flat("filter");
    let emulator_rss_flat = flat("emulator");
    let unexplained_loss = unexplained.total();
    let summary = Summary {
        kind: "summary",
        duration_s: ran.as_secs_f64(),
        rate_hz: args.rate,
        baud: args.baud,
        seed,
        emulator_args,
        published,
        driver_published,
        filter_published,
        filter_missed,
        sessions,
        restarts: Restarts {
            driver: soak.driver.restarts,
            filter: soak.filter.restarts,
        },
        ledger: l,
        driver,
        consumers,
        slow_long_pauses,
        latency_us: latency,
        warmup_s: warmup.as_secs_f64(),
        rss,
        rss_limit_mib: args.rss_limit_mib,
        rss_flat,
        emulator_rss_flat,
        unexplained,
        unexplained_loss,
        pass: unexplained_loss == 0 && rss_flat,
    };
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&summary).map_err(SoakError::Json)?
        );
    } else {
        println!("{}", summary.text());
    }
    if let Some(out) = &args.out {
        let mut jsonl = String::new();
        for r in &rows {
            jsonl.push_str(&serde_json::to_string(r).map_err(SoakError::Json)?);
            jsonl.push('\n');
        }
        let write = |name: &str, text: &str| -> Result<()> {
            let p = out.join(name);
            std::fs::write(&p, text).map_err(|source| SoakError::Write { path: p, source })
        };
        write("intervals.jsonl", &jsonl)?;
        write(
            "summary.json",
            &serde_json::to_string_pretty(&summary).map_err(SoakError::Json)?,
        )?;
        let table: String = rows.iter().map(|r| r.text() + "\n").collect();
        write("summary.txt", &format!("{table}{}\n", summary.text()))?;
        copy_logs(soak, Some(out));
    }
    Ok(summary)
}

/// Copies the children's logs to `out` (best effort: a failure is logged).
fn copy_logs(soak: &Soak, out: Option<&Path>) {
    let Some(out) = out else {
        return;
    };
    let mut logs = vec![("emulator.log".to_owned(), soak.emulator_log.clone())];
    for (name, s) in [("driver", &soak.driver), ("filter", &soak.filter)] {
        for (i, p) in s.logs.iter().enumerate() {
            logs.push((format!("{name}-{i}.log"), p.clone()));
        }
    }
    for (name, from) in logs {
        if let Err(e) = std::fs::copy(&from, out.join(&name)) {
            tracing::warn!(from = %from.display(), error = %e, "could not copy a log");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_take_units() {
        assert_eq!(parse_duration("20"), Ok(Duration::from_secs(20)));
        assert_eq!(parse_duration("30m"), Ok(Duration::from_secs(1800)));
        assert_eq!(parse_duration("1.5h"), Ok(Duration::from_secs(5400)));
        assert_eq!(parse_duration("250ms"), Ok(Duration::from_millis(250)));
        for bad in ["", "0", "-3", "nan", "5x", "inf", "m"] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn given_emulator_options_replace_the_defaults() {
        let args = SoakArgs {
            duration: Duration::from_secs(20),
            rate: 2000.0,
            baud: 2_000_000,
            interval: Duration::from_secs(10),
            warmup: Duration::from_secs(60),
            rss_limit_mib: 1.0,
            json: false,
            out: None,
            no_faults: false,
            seed: None,
            emulator_arg: vec!["--drop-rate=0.01".to_owned()],
        };
        assert!(!split_fits(2000.0, 2_000_000));
        assert!(split_fits(1000.0, 2_000_000));
        let a = emulator_args(&args);
        assert!(!a.contains(&"--split-writes".to_owned()));
        assert!(a.contains(&"--drop-rate=0.01".to_owned()));
        assert!(!a.contains(&"--drop-rate".to_owned()));
        assert!(a.windows(2).any(|w| w == ["--unplug-after", "8.0"]));
        assert!(a.windows(2).any(|w| w == ["--unplug-every", "300"]));
        assert!(a.windows(2).any(|w| w == ["--garbage-max", "64"]));
        let none = emulator_args(&SoakArgs {
            no_faults: true,
            ..args
        });
        assert_eq!(none, ["--drop-rate=0.01"]);
    }
}
