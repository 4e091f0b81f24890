//! The serial path under test: the device emulator (`mti-emulator`) on a
//! pseudo-terminal, the serial driver (`mti-driver --source serial`) on its slave, and a
//! client of `mti/imu0/raw` in the test process; the emulator's `--log-sent` record of every
//! frame it produced ([`Sent`]), the driver's counters from `mti/imu0/stats`, and the
//! emulator's summary (`--summary`, [`EmulatorStats`]). No log text is read for a value: the
//! logs are kept for the messages of failed assertions only.

use crate::{Instance, InstanceError, Proc, SpawnError, WaitError};
use mti_client::ClientError;
use mti_emulator::SentLogError;
use mti_schemas::RawImuSample;
use mti_schemas::device_info::DeviceInfoError;
use mti_schemas::stats::DriverStats;
use mti_transport::ReceiveError;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How long the emulator may take to create its pty link, and a stopped process to exit.
const START_STOP_TIMEOUT: Duration = Duration::from_secs(5);

/// What the emulator did (its `--summary` file): the emulator's own type.
pub use mti_emulator::EmulatorStats;
/// One frame the emulator produced (a line of its `--log-sent` file), with the frame's fate:
/// the emulator's own type.
pub use mti_emulator::SentFrame as Sent;

/// Why [`spawn_emulator`] has no emulator with its pty link.
#[derive(Debug, Error)]
pub enum EmulatorStartError {
    /// `mti-emulator` could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// The link did not appear within 5 s.
    #[error("the emulator made no link at {link}: {log}")]
    NoLink {
        /// The link it was asked for.
        link: PathBuf,
        /// Its log so far.
        log: String,
    },
}

/// Why [`stop`] did not see a clean exit.
#[derive(Debug, Error)]
pub enum StopError {
    /// It did not exit in time (or its status could not be read).
    #[error(transparent)]
    Wait(#[from] WaitError),
    /// It exited with another code than 0 (`None`: killed by a signal).
    #[error("exit {code:?}: {log}")]
    Exit {
        /// Its exit code.
        code: Option<i32>,
        /// Its log.
        log: String,
    },
}

/// Why a serial [`run`] failed.
#[derive(Debug, Error)]
pub enum RunError {
    /// The instance could not be made.
    #[error(transparent)]
    Instance(#[from] InstanceError),
    /// The emulator did not start.
    #[error(transparent)]
    Emulator(#[from] EmulatorStartError),
    /// The driver did not start.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// The client or a subscription failed.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// Reading `mti/imu0/device` or `mti/imu0/stats` failed.
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    /// The device information did not decode.
    #[error("the driver's device information: {0}")]
    DeviceInfo(#[source] DeviceInfoError),
    /// The driver or the emulator did not stop cleanly.
    #[error("stopping {process}: {source}")]
    Stop {
        /// `mti-driver` or `mti-emulator`.
        process: &'static str,
        /// Why.
        source: StopError,
    },
    /// The driver sent nothing on `mti/imu0/stats`.
    #[error("the driver sent no counters on mti/imu0/stats")]
    NoCounters,
    /// The driver's last counters are not those of its exit.
    #[error("the driver's last counters are not its final ones: {0:?}")]
    NotFinal(Box<DriverStats>),
    /// The emulator's `--log-sent` or `--summary` file could not be read.
    #[error(transparent)]
    SentLog(#[from] SentLogError),
}

/// Reads the emulator's `--log-sent` file; a line that is not a whole [`Sent`] is an error
/// naming the line.
pub fn read_sent(path: &Path) -> Result<Vec<Sent>, SentLogError> {
    mti_emulator::read_sent_log(path)
}

/// Starts `mti-emulator --pty <instance dir>/tty` plus `args` in `inst`, and waits up
/// to 5 s for the pty link to appear. Returns the emulator and the link's path.
pub fn spawn_emulator(
    inst: &Instance,
    args: &[&str],
) -> Result<(Proc, PathBuf), EmulatorStartError> {
    let link = inst.dir().join("tty");
    // the command line from the emulator's options type: `--pty=LINK`
    let options = mti_emulator::EmulatorOptions {
        pty: link.clone(),
        ..Default::default()
    }
    .to_args();
    let mut all: Vec<&str> = options.iter().map(String::as_str).collect();
    all.extend_from_slice(args);
    let emulator = inst.spawn("mti-emulator", &all)?;
    let deadline = Instant::now() + START_STOP_TIMEOUT;
    while std::fs::symlink_metadata(&link).is_err() {
        if Instant::now() >= deadline {
            return Err(EmulatorStartError::NoLink {
                link,
                log: emulator.log_text(),
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok((emulator, link))
}

/// Starts `mti-driver --source serial --port <link>` plus `args` in `inst`.
pub fn spawn_driver(inst: &Instance, link: &Path, args: &[&str]) -> Result<Proc, SpawnError> {
    let link_s = link.display().to_string();
    let mut all = vec!["--source", "serial", "--port", &link_s];
    all.extend_from_slice(args);
    inst.spawn("mti-driver", &all)
}

/// Stops a process with SIGTERM; an error unless it exits with code 0 within 5 s.
pub fn stop(p: &mut Proc) -> Result<(), StopError> {
    p.signal(libc::SIGTERM);
    let code = p.wait_exit(START_STOP_TIMEOUT)?;
    if code != Some(0) {
        return Err(StopError::Exit {
            code,
            log: p.log_text(),
        });
    }
    Ok(())
}

/// One emulator + driver run for [`run`].
#[derive(Debug, Clone, Copy)]
pub struct Setup<'a> {
    /// The emulator's `--seed`: the same seed gives the same faults.
    pub seed: u64,
    /// Further `mti-emulator` options (baud rate, output rate, faults).
    pub emulator: &'a [&'a str],
    /// Further `mti-driver --source serial` options (baud rate, rate).
    pub driver: &'a [&'a str],
    /// How long to record once the driver is started, s.
    pub secs: f64,
    /// Record every sample published: also those the client would reject as invalid
    /// (non-finite values), and those still queued when the driver stopped. Otherwise only
    /// the valid samples received within `secs`.
    pub every_published: bool,
    /// Holds the driver off the CPU (SIGSTOP, then SIGCONT) for `.1` s at `.0` s into the
    /// recording: a starved host, whose pty fills up and loses bytes on the line.
    pub stall: Option<(f64, f64)>,
}

/// What a [`run`] recorded.
#[derive(Debug, Clone)]
pub struct Run {
    /// The raw samples received, in order.
    pub samples: Vec<RawImuSample>,
    /// Every frame the emulator produced, in order (its `--log-sent`).
    pub sent: Vec<Sent>,
    /// What the emulator did, from its `--summary` file (written as it stopped).
    pub emulator: EmulatorStats,
    /// The driver's stdout and stderr (for the messages of failed assertions).
    pub driver_log: String,
    /// The emulator's stdout and stderr (for the messages of failed assertions).
    pub emulator_log: String,
    /// The last device information the driver published on `mti/imu0/device`, as a map.
    pub device_info: Option<std::collections::BTreeMap<String, String>>,
    /// The driver's final counters, from `mti/imu0/stats` (the sample it sent as it stopped).
    pub stats: DriverStats,
}

/// In a fresh [`Instance`]: starts the emulator (`--log-sent`, `--seed`, then
/// `setup.emulator`), subscribes to the raw samples, starts the driver on its pty, records
/// for `setup.secs`, then stops the driver and the emulator (each must exit 0).
pub fn run(setup: &Setup) -> Result<Run, RunError> {
    let inst = Instance::new("")?;
    let sent = inst.dir().join("sent.jsonl");
    let summary = inst.dir().join("emulator.json");
    let (sent_s, seed_s) = (sent.display().to_string(), setup.seed.to_string());
    let summary_s = summary.display().to_string();
    let mut args = vec![
        "--log-sent",
        &sent_s,
        "--summary",
        &summary_s,
        "--seed",
        &seed_s,
    ];
    args.extend_from_slice(setup.emulator);
    let (mut emulator, link) = spawn_emulator(&inst, &args)?;
    let client = inst.client()?;
    let mut sub = client.subscribe_raw()?;
    let device = client.subscribe_device_info()?;
    let stats = client.subscribe_stats()?;
    let mut last_stats = None;
    let mut device_info = None;
    if setup.every_published {
        // Record what was published, even a sample with a non-finite value.
        sub.set_reject_invalid(false);
    }
    let mut drv = spawn_driver(&inst, &link, setup.driver)?;
    let mut samples = Vec::new();
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs_f64(setup.secs);
    let mut stall = setup.stall;
    while Instant::now() < end {
        if let Some(s) = sub.recv_timeout(Duration::from_millis(100))? {
            samples.push(*s);
        }
        if let Some(info) = device.latest()? {
            device_info = Some(info.metadata().map_err(RunError::DeviceInfo)?);
        }
        // (a subscriber connects to the publisher as it receives)
        if let Some(s) = stats.latest()? {
            last_stats = Some(s);
        }
        if let Some((at, len)) = stall
            && t0.elapsed().as_secs_f64() >= at
        {
            drv.signal(libc::SIGSTOP);
            std::thread::sleep(Duration::from_secs_f64(len));
            drv.signal(libc::SIGCONT);
            stall = None;
        }
    }
    stop(&mut drv).map_err(|source| RunError::Stop {
        process: "mti-driver",
        source,
    })?;
    // the last counters the driver sent: those of its exit
    if let Some(s) = stats.latest()? {
        last_stats = Some(s);
    }
    let stats = last_stats.ok_or(RunError::NoCounters)?;
    if stats.stopped != 1 {
        return Err(RunError::NotFinal(Box::new(stats)));
    }
    if setup.every_published {
        while let Some(s) = sub.try_recv()? {
            samples.push(*s);
        }
    }
    stop(&mut emulator).map_err(|source| RunError::Stop {
        process: "mti-emulator",
        source,
    })?;
    Ok(Run {
        samples,
        sent: read_sent(&sent)?,
        emulator: mti_emulator::read_summary(&summary)?,
        driver_log: drv.log_text(),
        emulator_log: emulator.log_text(),
        device_info,
        stats,
    })
}
