//! `mti up`: runs `mti-driver` and `mti-filter` (found beside `mti`) as child processes, and
//! `mti-bridge` when `[bridge] enabled`, restarts one that dies, prints a status line, and
//! stops everything on Ctrl-C / SIGTERM.

use crate::common::{Common, stop_flag};
use anyhow::{Context, Result, bail};
use clap::Args;
use hdrhistogram::Histogram;
use mti_client::PublisherState;
use mti_driver::config::{DriverConfig, DriverOverrides};
use mti_filter::config::FilterConfig;
use mti_schemas::Algorithm;
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::names::validate_device;
use mti_schemas::time::monotonic_ns;
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Arguments of `mti up`.
#[derive(Debug, Args)]
pub(crate) struct UpArgs {
    #[command(flatten)]
    driver: DriverOverrides,
    /// Filter algorithm (overrides filter.algorithm).
    #[arg(long)]
    algorithm: Option<Algorithm>,
    /// Seconds between status lines when stderr is not a terminal (0: none).
    #[arg(long, default_value_t = 10.0)]
    status_every: f64,
}

/// Shortest wait before restarting a child that died, doubled per quick death up to 1 s: a
/// child that fails at start is retried at most once a second, and a killed one is back
/// within about a second whatever came before (the fault tests kill children at random, often
/// again before they ran long).
const MIN_BACKOFF: Duration = Duration::from_millis(100);
const MAX_BACKOFF: Duration = Duration::from_secs(1);
/// A child that ran this long started fine: its next death restarts after MIN_BACKOFF.
const HEALTHY_AFTER: Duration = Duration::from_secs(1);
/// How long the first start waits for the filter to subscribe before it starts the driver.
const FILTER_READY_WAIT: Duration = Duration::from_secs(3);
/// How long children get to exit after SIGTERM before SIGKILL.
const STOP_GRACE: Duration = Duration::from_millis(800);

struct Supervised {
    name: &'static str,
    program: PathBuf,
    args: Vec<String>,
    child: Option<Child>,
    started: Instant,
    next_start: Instant,
    backoff: Duration,
    restarts: u64,
}

impl Supervised {
    fn spawn(&mut self) -> Result<()> {
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args);
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent; it asks the
        // kernel to SIGTERM the child if `mti up` dies without stopping it.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", self.program.display()))?;
        tracing::info!(child = self.name, pid = child.id(), "started");
        self.child = Some(child);
        self.started = Instant::now();
        Ok(())
    }

    /// Notices a death and schedules the restart.
    fn check(&mut self) -> Result<()> {
        let exited = match self.child.as_mut() {
            Some(child) => child
                .try_wait()
                .with_context(|| format!("waiting for {}", self.name))?,
            None => None,
        };
        if let Some(status) = exited {
            self.child = None;
            if self.started.elapsed() >= HEALTHY_AFTER {
                self.backoff = MIN_BACKOFF;
            }
            tracing::warn!(child = self.name, %status, restart_in_ms = self.backoff.as_millis() as u64, "exited");
            self.next_start = Instant::now() + self.backoff;
            self.backoff = (self.backoff * 2).min(MAX_BACKOFF);
            self.restarts += 1;
        }
        if self.child.is_none() && Instant::now() >= self.next_start {
            self.spawn()?;
        }
        Ok(())
    }

    fn terminate(&mut self) {
        if let Some(child) = &self.child {
            // SAFETY: kill only sends a signal to our own child's pid.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
    }

    fn reap(&mut self, deadline: Instant) -> bool {
        let Some(child) = self.child.as_mut() else {
            return true;
        };
        loop {
            if let Ok(Some(_)) = child.try_wait() {
                self.child = None;
                return true;
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let _ = child.wait();
                tracing::warn!(child = self.name, "did not stop in time; killed");
                self.child = None;
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the mti executable")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let path = dir.join(name);
    if !path.exists() {
        bail!(
            "{} not found beside {} (build the workspace: cargo build --release; or install all \
             three binaries, as the README's Install section shows)",
            name,
            exe.display()
        );
    }
    Ok(path)
}

/// Runs `mti up`.
pub(crate) fn run(common: &Common, args: UpArgs) -> Result<()> {
    // Check the whole configuration before starting anything.
    let file = common.file()?;
    let origin = file.origin();
    let bridge: mti_bridge::config::BridgeConfig = file.section("bridge")?;
    bridge.validate(&origin)?;
    let view: mti_bridge::view::ViewConfig = file.section("view")?;
    view.validate(&origin)?;
    let mut driver: DriverConfig = file.get()?;
    let mut filter: FilterConfig = file.get()?;
    let _client: ClientConfig = file.get()?;
    let _transport: TransportConfig = file.get()?;
    validate_device(&common.device)?;
    args.driver.apply(&mut driver);
    if let Some(a) = args.algorithm {
        filter.algorithm = a;
    }
    driver.validate("command line")?;
    mti_schemas::config::check_range(
        "command line",
        "--status-every",
        args.status_every,
        0.0,
        1e6,
    )?;

    let mut shared = vec!["--device".to_owned(), common.device.clone()];
    if let Some(c) = &common.config {
        shared.extend(["--config".to_owned(), c.display().to_string()]);
    }
    for _ in 0..common.verbose {
        shared.push("-v".to_owned());
    }
    for _ in 0..common.quiet {
        shared.push("-q".to_owned());
    }
    let mut driver_args = shared.clone();
    driver_args.extend(args.driver.to_args());
    let bridge_args = shared.clone();
    let mut filter_args = shared;
    filter_args.extend(["--algorithm".to_owned(), filter.algorithm.name().to_owned()]);

    let now = Instant::now();
    // The filter starts first: its `raw` subscription exists before the driver publishes
    // `seq` 0, so `filtered` carries the whole session from its first sample (a filter started
    // later would silently skip the driver's first samples: clients of `filtered` cannot tell
    // them from samples published before they subscribed).
    let mut children = vec![
        Supervised {
            name: "mti-filter",
            program: sibling("mti-filter")?,
            args: filter_args,
            child: None,
            started: now,
            next_start: now,
            backoff: MIN_BACKOFF,
            restarts: 0,
        },
        Supervised {
            name: "mti-driver",
            program: sibling("mti-driver")?,
            args: driver_args,
            child: None,
            started: now,
            next_start: now,
            backoff: MIN_BACKOFF,
            restarts: 0,
        },
    ];
    if bridge.enabled {
        children.push(Supervised {
            name: "mti-bridge",
            program: sibling("mti-bridge")?,
            args: bridge_args,
            child: None,
            started: now,
            next_start: now,
            backoff: MIN_BACKOFF,
            restarts: 0,
        });
    }
    let stop = stop_flag()?;
    let result = supervise(common, &args, &mut children, &stop);
    for c in children.iter_mut() {
        c.terminate();
    }
    let deadline = Instant::now() + STOP_GRACE;
    for c in children.iter_mut() {
        c.reap(deadline);
    }
    if std::io::stderr().is_terminal() {
        eprintln!();
    }
    tracing::info!("stopped");
    result
}

fn supervise(
    common: &Common,
    args: &UpArgs,
    children: &mut [Supervised],
    stop: &std::sync::atomic::AtomicBool,
) -> Result<()> {
    // The status subscriptions exist before the children start, so no child ever meets a
    // half-created node of ours (iceoryx2 would report it as dead and try to clean it).
    let client = crate::common::client(common)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    for c in children.iter_mut() {
        c.spawn()?;
        if c.name == "mti-filter" {
            // The filter subscribes to `raw` before it creates its `filtered` publisher, whose
            // appearance our `filtered` subscription hears: only then start the driver.
            let deadline = Instant::now() + FILTER_READY_WAIT;
            while filtered.publisher_state()? != PublisherState::Up
                && Instant::now() < deadline
                && !stop.load(Ordering::Relaxed)
            {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        // Stagger the starts: a node scanned while half-created reads as dead to iceoryx2.
        std::thread::sleep(Duration::from_millis(50));
    }
    let tty = std::io::stderr().is_terminal();
    let every = if tty {
        Duration::from_secs(1)
    } else if args.status_every > 0.0 {
        Duration::from_secs_f64(args.status_every)
    } else {
        Duration::MAX
    };
    let mut latency = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
    let mut window_start = Instant::now();
    let (mut n_raw, mut n_filtered) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed) {
        for c in children.iter_mut() {
            c.check()?;
        }
        for s in raw.drain() {
            drop(s?);
            n_raw += 1;
        }
        for s in filtered.drain() {
            let s = s?;
            let _ = latency.record(monotonic_ns().saturating_sub(s.raw_publish_ns).max(1));
            n_filtered += 1;
        }
        let el = window_start.elapsed();
        if el >= every {
            let secs = el.as_secs_f64();
            let (r, f) = (raw.stats(), filtered.stats());
            let line = format!(
                "raw {:7.1} Hz  filtered {:7.1} Hz  latency p50 {:6.1} µs p99 {:6.1} µs  missed raw {} filtered {}  sessions {}  restarts driver {} filter {}",
                n_raw as f64 / secs,
                n_filtered as f64 / secs,
                latency.value_at_quantile(0.5) as f64 / 1e3,
                latency.value_at_quantile(0.99) as f64 / 1e3,
                r.missed,
                f.missed,
                r.sessions,
                children[1].restarts,
                children[0].restarts,
            );
            if tty {
                eprint!("\r\x1b[2K{line}");
            } else {
                eprintln!("{line}");
            }
            latency.reset();
            n_raw = 0;
            n_filtered = 0;
            window_start = Instant::now();
        }
        // Sleep on the topics' events (not a poll), waking at least every 20 ms to supervise.
        mti_client::wait_any(&[&raw, &filtered], Duration::from_millis(20))?;
    }
    Ok(())
}
