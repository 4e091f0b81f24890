//! `mti echo raw|filtered [--count N] [--json]`.

use crate::common::{Common, stop_flag};
use anyhow::Result;
use clap::Args;
use mti_client::{ImuSample, Received};
use mti_schemas::names::Topic;
use mti_schemas::{FilteredImuSample, RawImuSample};
use serde::Serialize;
use std::io::Write;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Arguments of `mti echo`.
#[derive(Debug, Args)]
pub(crate) struct EchoArgs {
    /// The topic: raw or filtered.
    topic: Topic,
    /// Stop after this many samples.
    #[arg(long)]
    count: Option<u64>,
    /// One JSON object per sample (field names as in DESIGN.md).
    #[arg(long)]
    json: bool,
}

/// Runs `mti echo`. A closed stdout (`mti echo … | head`) ends it quietly.
pub(crate) fn run(common: &Common, args: EchoArgs) -> Result<()> {
    let result = echo_topic(common, &args);
    match result {
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            Ok(())
        }
        other => other,
    }
}

fn echo_topic(common: &Common, args: &EchoArgs) -> Result<()> {
    match args.topic {
        Topic::Raw => echo::<RawImuSample>(common, args, |s| {
            format!(
                "raw seq {} acc [{:+.4} {:+.4} {:+.4}] m/s² gyr [{:+.5} {:+.5} {:+.5}] rad/s",
                s.seq, s.acc[0], s.acc[1], s.acc[2], s.gyr[0], s.gyr[1], s.gyr[2]
            )
        }),
        Topic::Filtered => echo::<FilteredImuSample>(common, args, |s| {
            let (sd, tau) = (&s.noise_std, &s.smoothing_tau_s);
            format!(
                "filtered seq {} acc [{:+.4} {:+.4} {:+.4}] m/s² gyr [{:+.5} {:+.5} {:+.5}] rad/s flags {:#x} \
                 σ̂ gyr [{:.2e} {:.2e} {:.2e}] rad/s acc [{:.2e} {:.2e} {:.2e}] m/s² \
                 τ gyr [{:.3} {:.3} {:.3}] acc [{:.3} {:.3} {:.3}] s",
                s.seq,
                s.acc[0],
                s.acc[1],
                s.acc[2],
                s.gyr[0],
                s.gyr[1],
                s.gyr[2],
                s.flags,
                sd[0],
                sd[1],
                sd[2],
                sd[3],
                sd[4],
                sd[5],
                tau[0],
                tau[1],
                tau[2],
                tau[3],
                tau[4],
                tau[5]
            )
        }),
    }
}

fn echo<T: ImuSample + Serialize>(
    common: &Common,
    args: &EchoArgs,
    line: impl Fn(&T) -> String,
) -> Result<()> {
    let client = crate::common::client(common)?;
    let mut sub = client.subscribe::<T>()?;
    let stop = stop_flag()?;
    let mut out = std::io::stdout().lock();
    let mut printed = 0u64;
    while !stop.load(Ordering::Relaxed) && args.count.is_none_or(|n| printed < n) {
        let Some(sample): Option<Received<T>> = sub.recv_timeout(Duration::from_millis(200))?
        else {
            continue;
        };
        if sample.missed_before > 0 && !args.json {
            writeln!(out, "# {} samples missed", sample.missed_before)?;
        }
        if args.json {
            serde_json::to_writer(&mut out, &*sample)?;
            writeln!(out)?;
        } else {
            writeln!(out, "{}", line(&sample))?;
        }
        printed += 1;
    }
    out.flush()?;
    Ok(())
}
