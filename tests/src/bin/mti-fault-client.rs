//! `mti-fault-client`: a client process for the fault tests. It subscribes to `raw` and
//! `filtered` of `imu0` and writes one typed record per sample it receives, as the client
//! library reported it, to the file given by `--records` (JSON lines of
//! [`mti_tests::fault_client::FaultRecord`]: `ready` once both subscriptions exist, `sample`,
//! `stats` every 100 samples and at exit, `stall` start and end, `end`), so a test can check
//! the accounting of a client that may be killed at any moment (each line is flushed before
//! the next receive).
//!
//! `--stall-after-ms A --stall-for-ms B`: A ms after the first sample, take up to `--hold N`
//! samples of each topic and keep them borrowed, then read nothing for B ms; then release them
//! and read on. Ends on SIGINT / SIGTERM (writing the final `stats`) or after `--run-ms`.

use mti_client::{Client, ClientError, ImuSample, Received, Subscription, wait_any};
use mti_config::{ClientConfig, ConfigError, ConfigFile, TransportConfig};
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_tests::fault_client::{FaultRecord, RecordError, StallPhase, to_line};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why the fault client stopped with an error.
#[derive(Debug, Error)]
enum FaultClientError {
    /// A flag was given without its value.
    #[error("{flag} needs a value")]
    MissingValue {
        /// The flag.
        flag: String,
    },
    /// A flag's value is not a number.
    #[error("{flag} `{value}`: {source}")]
    BadValue {
        /// The flag.
        flag: String,
        /// The value given.
        value: String,
        /// Why it does not parse.
        source: std::num::ParseIntError,
    },
    /// An argument that is not a flag of the fault client.
    #[error("unknown argument `{0}`")]
    UnknownArgument(String),
    /// `--records` was not given.
    #[error("--records FILE is required")]
    NoRecordsFile,
    /// The config file or one of its sections is unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The client, a subscription or a receive failed.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// A record did not encode.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The records file could not be created.
    #[error("creating the records file {path}: {source}")]
    Create {
        /// The records file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The records file could not be written.
    #[error("writing the records file {path}: {source}")]
    Write {
        /// The records file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

type Result<T, E = FaultClientError> = std::result::Result<T, E>;

#[derive(Default)]
struct Args {
    config: Option<std::path::PathBuf>,
    records: Option<std::path::PathBuf>,
    stall_after_ms: Option<u64>,
    stall_for_ms: u64,
    hold: usize,
    run_ms: Option<u64>,
}

fn parse() -> Result<Args> {
    let mut a = Args::default();
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || {
            it.next()
                .ok_or_else(|| FaultClientError::MissingValue { flag: k.clone() })
        };
        match k.as_str() {
            "--config" => a.config = Some(v()?.into()),
            "--records" => a.records = Some(v()?.into()),
            "--stall-after-ms" => a.stall_after_ms = Some(number(&k, v()?)?),
            "--stall-for-ms" => a.stall_for_ms = number(&k, v()?)?,
            "--hold" => a.hold = number(&k, v()?)?,
            "--run-ms" => a.run_ms = Some(number(&k, v()?)?),
            other => return Err(FaultClientError::UnknownArgument(other.to_owned())),
        }
    }
    Ok(a)
}

/// The value of `flag` as a number.
fn number<T: std::str::FromStr<Err = std::num::ParseIntError>>(
    flag: &str,
    value: String,
) -> Result<T> {
    value.parse().map_err(|source| FaultClientError::BadValue {
        flag: flag.to_owned(),
        value,
        source,
    })
}

/// The records file, written through a buffer flushed before each receive.
struct Records {
    out: std::io::BufWriter<std::fs::File>,
    path: PathBuf,
}

impl Records {
    fn create(path: PathBuf) -> Result<Self> {
        let file = std::fs::File::create(&path).map_err(|source| FaultClientError::Create {
            path: path.clone(),
            source,
        })?;
        Ok(Self {
            out: std::io::BufWriter::new(file),
            path,
        })
    }

    fn write_error(&self, source: std::io::Error) -> FaultClientError {
        FaultClientError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| self.write_error(e))
    }
}

fn record(out: &mut Records, r: &FaultRecord) -> Result<()> {
    let line = to_line(r)?;
    writeln!(out.out, "{line}").map_err(|e| out.write_error(e))
}

fn line<T: ImuSample>(out: &mut Records, topic: Topic, s: &Received<T>) -> Result<()> {
    record(
        out,
        &FaultRecord::Sample {
            topic,
            session: s.session(),
            seq: s.seq(),
            missed_before: s.missed_before,
            new_session: s.new_session,
            stamp_ns: s.stamp_ns(),
            origin_publish_ns: s.origin_publish_ns(),
            recv_ns: monotonic_ns(),
        },
    )
}

fn stats<T: ImuSample>(out: &mut Records, topic: Topic, sub: &Subscription<T>) -> Result<()> {
    let st = sub.stats();
    record(
        out,
        &FaultRecord::Stats {
            topic,
            received: st.received,
            missed: st.missed,
            sessions: st.sessions,
            backwards: st.backwards,
        },
    )
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Takes up to `n` samples, waiting for them up to `limit` in all.
fn take<T: ImuSample>(
    sub: &mut Subscription<T>,
    topic: Topic,
    n: usize,
    limit: Duration,
    out: &mut Records,
) -> Result<Vec<Received<T>>> {
    let deadline = Instant::now() + limit;
    let mut held = Vec::new();
    while held.len() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        if let Some(s) = sub.recv_timeout(left)? {
            line(out, topic, &s)?;
            held.push(s);
        }
    }
    Ok(held)
}

/// Receives what is queued, logging each sample and the stats every 100.
fn drain<T: ImuSample>(
    sub: &mut Subscription<T>,
    topic: Topic,
    count: &mut u64,
    out: &mut Records,
) -> Result<()> {
    while let Some(s) = sub.try_recv()? {
        line(out, topic, &s)?;
        drop(s);
        *count += 1;
        if count.is_multiple_of(100) {
            stats(out, topic, sub)?;
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let result = run().map_err(Box::<dyn std::error::Error + Send + Sync>::from);
    mti_logging::exit_code("mti-fault-client", result)
}

fn run() -> Result<()> {
    let args = parse()?;
    mti_logging::init(0);
    let file = ConfigFile::load(args.config.as_deref())?;
    let transport: TransportConfig = file.section("transport")?;
    let config: ClientConfig = file.section("client")?;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let stop = &STOP;
    let client = Client::with_config("imu0", &transport, &config)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let path = args.records.ok_or(FaultClientError::NoRecordsFile)?;
    let mut out = Records::create(path)?;
    record(&mut out, &FaultRecord::Ready { ns: monotonic_ns() })?;
    out.flush()?;
    let started = Instant::now();
    let mut first_sample: Option<Instant> = None;
    let mut stalled = false;
    let (mut n_raw, mut n_filtered) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed)
        && args
            .run_ms
            .is_none_or(|ms| started.elapsed() < Duration::from_millis(ms))
    {
        if let (Some(after), Some(t0), false) = (args.stall_after_ms, first_sample, stalled)
            && t0.elapsed() >= Duration::from_millis(after)
        {
            stalled = true;
            // Hold as many samples of each topic as we may borrow (each logged as received
            // when taken), then read nothing.
            let limit = Duration::from_secs(1);
            let held_raw = take(&mut raw, Topic::Raw, args.hold, limit, &mut out)?;
            let held_filtered = take(&mut filtered, Topic::Filtered, args.hold, limit, &mut out)?;
            let held = held_raw.len() + held_filtered.len();
            let held = held as u64;
            record(
                &mut out,
                &FaultRecord::Stall {
                    phase: StallPhase::Start,
                    ns: monotonic_ns(),
                    held,
                },
            )?;
            out.flush()?;
            let until = Instant::now() + Duration::from_millis(args.stall_for_ms);
            while Instant::now() < until && !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(10));
            }
            drop(held_raw);
            drop(held_filtered);
            record(
                &mut out,
                &FaultRecord::Stall {
                    phase: StallPhase::End,
                    ns: monotonic_ns(),
                    held,
                },
            )?;
        }
        drain(&mut raw, Topic::Raw, &mut n_raw, &mut out)?;
        drain(&mut filtered, Topic::Filtered, &mut n_filtered, &mut out)?;
        if first_sample.is_none() && n_raw + n_filtered > 0 {
            first_sample = Some(Instant::now());
        }
        out.flush()?;
        wait_any(&[&raw, &filtered], Duration::from_millis(50))?;
    }
    // What is still queued was published before the stop: take it too.
    drain(&mut raw, Topic::Raw, &mut n_raw, &mut out)?;
    drain(&mut filtered, Topic::Filtered, &mut n_filtered, &mut out)?;
    stats(&mut out, Topic::Raw, &raw)?;
    stats(&mut out, Topic::Filtered, &filtered)?;
    record(&mut out, &FaultRecord::End { ns: monotonic_ns() })?;
    out.flush()?;
    Ok(())
}
