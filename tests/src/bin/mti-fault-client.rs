//! `mti-fault-client`: a client process for the fault tests. It subscribes to `raw` and
//! `filtered` of `imu0` and writes one line per sample it receives, as the client library
//! reported it, so a test can check the accounting of a client that may be killed at any
//! moment (each line is flushed before the next receive):
//!
//! ```text
//! ready <monotonic ns after both subscriptions exist>
//! s <r|f> <session> <seq> <missed_before> <new_session 0|1> <stamp_ns> <origin_publish_ns> <recv_ns>
//! stats <r|f> <received> <missed> <sessions> <backwards>      (every 100 samples and at exit)
//! stall <start|end> <monotonic ns> <held samples>
//! ```
//!
//! `--stall-after-ms A --stall-for-ms B`: A ms after the first sample, take up to `--hold N`
//! samples of each topic and keep them borrowed, then read nothing for B ms; then release them
//! and read on. Ends on SIGINT / SIGTERM (writing the final `stats`) or after `--run-ms`.

use anyhow::{Context, Result, bail};
use mti_client::{Client, ImuSample, Received, Subscription, wait_any};
use mti_config::{ClientConfig, ConfigFile, TransportConfig};
use mti_schemas::time::monotonic_ns;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Default)]
struct Args {
    config: Option<std::path::PathBuf>,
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
            "--stall-after-ms" => a.stall_after_ms = Some(v()?.parse()?),
            "--stall-for-ms" => a.stall_for_ms = v()?.parse()?,
            "--hold" => a.hold = v()?.parse()?,
            "--run-ms" => a.run_ms = Some(v()?.parse()?),
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(a)
}

fn line<T: ImuSample>(out: &mut impl Write, tag: char, s: &Received<T>) -> Result<()> {
    writeln!(
        out,
        "s {tag} {} {} {} {} {} {} {}",
        s.session(),
        s.seq(),
        s.missed_before,
        u8::from(s.new_session),
        s.stamp_ns(),
        s.origin_publish_ns(),
        monotonic_ns()
    )?;
    Ok(())
}

fn stats<T: ImuSample>(out: &mut impl Write, tag: char, sub: &Subscription<T>) -> Result<()> {
    let st = sub.stats();
    writeln!(
        out,
        "stats {tag} {} {} {} {}",
        st.received, st.missed, st.sessions, st.backwards
    )?;
    Ok(())
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Takes up to `n` samples, waiting for them up to `limit` in all.
fn take<T: ImuSample>(
    sub: &mut Subscription<T>,
    tag: char,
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
            line(out, tag, &s)?;
            held.push(s);
        }
    }
    Ok(held)
}

/// Receives what is queued, logging each sample and the stats every 100.
fn drain<T: ImuSample>(
    sub: &mut Subscription<T>,
    tag: char,
    count: &mut u64,
    out: &mut impl Write,
) -> Result<()> {
    while let Some(s) = sub.try_recv()? {
        line(out, tag, &s)?;
        drop(s);
        *count += 1;
        if count.is_multiple_of(100) {
            stats(out, tag, sub)?;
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
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready {}", monotonic_ns())?;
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
            let held_raw = take(&mut raw, 'r', args.hold, limit, &mut out)?;
            let held_filtered = take(&mut filtered, 'f', args.hold, limit, &mut out)?;
            let held = held_raw.len() + held_filtered.len();
            writeln!(out, "stall start {} {held}", monotonic_ns())?;
            out.flush()?;
            let until = Instant::now() + Duration::from_millis(args.stall_for_ms);
            while Instant::now() < until && !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(10));
            }
            drop(held_raw);
            drop(held_filtered);
            writeln!(out, "stall end {} {held}", monotonic_ns())?;
        }
        drain(&mut raw, 'r', &mut n_raw, &mut out)?;
        drain(&mut filtered, 'f', &mut n_filtered, &mut out)?;
        if first_sample.is_none() && n_raw + n_filtered > 0 {
            first_sample = Some(Instant::now());
        }
        out.flush()?;
        wait_any(&[&raw, &filtered], Duration::from_millis(50))?;
    }
    // What is still queued was published before the stop: take it too.
    drain(&mut raw, 'r', &mut n_raw, &mut out)?;
    drain(&mut filtered, 'f', &mut n_filtered, &mut out)?;
    stats(&mut out, 'r', &raw)?;
    stats(&mut out, 'f', &filtered)?;
    writeln!(out, "end {}", monotonic_ns())?;
    out.flush()?;
    Ok(())
}
