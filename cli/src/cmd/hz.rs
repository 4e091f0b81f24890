//! `mti hz raw|filtered [--duration S] [--json]`: rate, gaps, sessions and latency of a live
//! topic.

use crate::common::{Common, stop_flag};
use anyhow::Result;
use clap::Args;
use hdrhistogram::Histogram;
use mti_client::ImuSample;
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_schemas::{FilteredImuSample, RawImuSample};
use serde::Serialize;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Arguments of `mti hz`.
#[derive(Debug, Args)]
pub(crate) struct HzArgs {
    /// The topic: raw or filtered.
    topic: Topic,
    /// Measure for this long, s (default: until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// Print one JSON object at the end instead of a line per second.
    #[arg(long)]
    json: bool,
}

/// Latency percentiles, ns.
#[derive(Debug, Serialize)]
pub(crate) struct Latency {
    p50: u64,
    p99: u64,
    p999: u64,
    max: u64,
}

/// The `--json` result.
#[derive(Debug, Serialize)]
pub(crate) struct HzReport {
    topic: &'static str,
    received: u64,
    /// Rate from the samples' own stamps (device clock mapped to the host), Hz.
    rate_hz: f64,
    /// Gaps in `seq` (each a run of missed samples).
    gaps: u64,
    /// Samples missed in those gaps.
    missed: u64,
    sessions: u64,
    /// Publish (driver) to reception, ns.
    latency_ns: Latency,
}

/// Runs `mti hz`.
pub(crate) fn run(common: &Common, args: HzArgs) -> Result<()> {
    if let Some(s) = args.duration {
        mti_schemas::config::check_range("command line", "--duration", s, 1e-3, 1e9)?;
    }
    match args.topic {
        Topic::Raw => hz::<RawImuSample>(common, &args),
        Topic::Filtered => hz::<FilteredImuSample>(common, &args),
    }
}

fn hz<T: ImuSample>(common: &Common, args: &HzArgs) -> Result<()> {
    let client = crate::common::client(common)?;
    let mut sub = client.subscribe::<T>()?;
    let stop = stop_flag()?;
    let start = Instant::now();
    let until = args
        .duration
        .map(|s| start + Duration::from_secs_f64(s.max(0.0)));
    let mut latency = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)?;
    let mut gaps = 0u64;
    // Sample intervals and their total length from the samples' own stamps, within sessions.
    let mut prev_stamp: Option<u64> = None;
    let (mut span_s, mut intervals) = (0.0f64, 0u64);
    let mut last_print = Instant::now();
    let mut window = 0u64;
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        let wait = until.map_or(Duration::from_millis(200), |u| {
            u.saturating_duration_since(Instant::now())
                .min(Duration::from_millis(200))
        });
        let Some(s) = sub.recv_timeout(wait)? else {
            continue;
        };
        let now = monotonic_ns();
        let _ = latency.record(now.saturating_sub(s.origin_publish_ns()).max(1));
        if s.missed_before > 0 {
            gaps += 1;
        }
        let t = s.stamp_ns();
        if let Some(prev) = prev_stamp.filter(|_| !s.new_session) {
            span_s += t.saturating_sub(prev) as f64 * 1e-9;
            intervals += 1 + s.missed_before;
        }
        prev_stamp = Some(t);
        drop(s);
        window += 1;
        if !args.json && last_print.elapsed() >= Duration::from_secs(1) {
            let el = last_print.elapsed().as_secs_f64();
            let st = sub.stats();
            println!(
                "{}: {:.1} Hz  received {}  missed {}  sessions {}  latency p50 {:.1} µs p99 {:.1} µs",
                sub.service_name(),
                window as f64 / el,
                st.received,
                st.missed,
                st.sessions,
                latency.value_at_quantile(0.5) as f64 / 1e3,
                latency.value_at_quantile(0.99) as f64 / 1e3
            );
            window = 0;
            last_print = Instant::now();
        }
    }
    let st = sub.stats();
    let report = HzReport {
        topic: T::TOPIC.as_str(),
        received: st.received,
        rate_hz: if span_s > 0.0 {
            intervals as f64 / span_s
        } else {
            0.0
        },
        gaps,
        missed: st.missed,
        sessions: st.sessions,
        latency_ns: Latency {
            p50: latency.value_at_quantile(0.5),
            p99: latency.value_at_quantile(0.99),
            p999: latency.value_at_quantile(0.999),
            max: latency.max(),
        },
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "{}: received {} at {:.2} Hz, {} gaps ({} missed), {} sessions, latency p50 {} ns p99 {} ns p99.9 {} ns max {} ns",
            sub.service_name(),
            report.received,
            report.rate_hz,
            report.gaps,
            report.missed,
            report.sessions,
            report.latency_ns.p50,
            report.latency_ns.p99,
            report.latency_ns.p999,
            report.latency_ns.max
        );
    }
    Ok(())
}
