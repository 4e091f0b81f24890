//! Replays a serial timing trace (`SERIAL_TRACE_DIR`, `tests/tests/serial_emulator.rs`)
//! through the stamp estimator offline: `cargo run -p mti-driver --example clock_replay --
//! TRACE.csv WIRE_US [SETTLE_S]`. Prints the replayed stamps' error against the true sample
//! instants per 10 s of the run (p50, p99, max in µs), the drift and the bottoms the line
//! rests on, and whether the replay reproduces the recorded stamps. `WIRE_US` is the frame's
//! time on the wire the driver subtracted from each arrival (µs).

use anyhow::{Context, Result};
use mti_driver::source::clock::ClockMapper;

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 - 1.0) * p).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .context("usage: clock_replay TRACE.csv WIRE_US [SETTLE_S]")?;
    let wire_ns: u64 = args
        .get(2)
        .map(|s| s.parse::<f64>().map(|v| (v * 1e3) as u64))
        .transpose()
        .context("WIRE_US")?
        .unwrap_or(0);
    let settle_s: f64 = args
        .get(3)
        .map(|s| s.parse())
        .transpose()
        .context("SETTLE_S")?
        .unwrap_or(0.0);
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let f: Vec<u64> = line
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("{path}:{}", i + 1))?;
        if let [stf, recv, stamp, truth] = f[..] {
            rows.push((stf, recv, stamp, truth));
        }
    }
    let mut mapper = ClockMapper::new();
    let t0 = rows.first().map_or(0, |r| r.1);
    let stf0 = rows.first().map_or(0, |r| r.0);
    let mut same = 0usize;
    let mut bucket: Vec<f64> = Vec::new();
    let mut all: Vec<f64> = Vec::new();
    let mut bucket_start = 0.0;
    for &(stf, recv, stamp, truth) in &rows {
        let ticks = stf - stf0;
        let s = mapper.map(ticks * 100_000, recv.saturating_sub(wire_ns));
        if s == stamp {
            same += 1;
        }
        let t = (recv - t0) as f64 / 1e9;
        if truth == 0 {
            continue;
        }
        let e = s as f64 - truth as f64;
        if t >= settle_s {
            all.push(e.abs());
        }
        if t - bucket_start >= 10.0 {
            println!(
                "t {bucket_start:5.0} s: err p50 {:8.1} p99 {:8.1} max {:8.1} µs; drift {:+.3} ppm; bottoms {}",
                percentile(&mut bucket, 0.5) / 1e3,
                percentile(&mut bucket, 0.99) / 1e3,
                percentile(&mut bucket, 1.0) / 1e3,
                mapper.drift() * 1e6,
                mapper.bottoms()
            );
            bucket.clear();
            bucket_start = t;
        }
        bucket.push(e);
    }
    println!(
        "{} rows, {same} stamps reproduced; after {settle_s} s: |err| p50 {:.1} p99 {:.1} max {:.1} µs",
        rows.len(),
        percentile(&mut all, 0.5) / 1e3,
        percentile(&mut all, 0.99) / 1e3,
        percentile(&mut all, 1.0) / 1e3
    );
    Ok(())
}
