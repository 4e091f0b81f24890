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

use anyhow::{Context, Result, bail};
use mti_client::{Client, ImuSample, Received, Subscription, wait_any};
use mti_config::{ClientConfig, ConfigFile, TransportConfig};
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_tests::fault_client::{FaultRecord, StallPhase, to_line};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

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
        let mut v = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--config" => a.config = Some(v()?.into()),
            "--records" => a.records = Some(v()?.into()),
            "--stall-after-ms" => a.stall_after_ms = Some(v()?.parse()?),
            "--stall-for-ms" => a.stall_for_ms = v()?.parse()?,
            "--hold" => a.hold = v()?.parse()?,
            "--run-ms" => a.run_ms = Some(v()?.parse()?),
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(a)
}

fn record(out: &mut impl Write, r: &FaultRecord) -> Result<()> {
    writeln!(out, "{}", to_line(r)?)?;
    Ok(())
}

fn line<T: ImuSample>(out: &mut impl Write, topic: Topic, s: &Received<T>) -> Result<()> {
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

fn stats<T: ImuSample>(out: &mut impl Write, topic: Topic, sub: &Subscription<T>) -> Result<()> {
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
    out: &mut impl Write,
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
    out: &mut impl Write,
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

fn main() -> Result<()> {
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
    let path = args.records.context("--records FILE is required")?;
    let file = std::fs::File::create(&path)
        .with_context(|| format!("creating the records file {}", path.display()))?;
    let mut out = std::io::BufWriter::new(file);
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
