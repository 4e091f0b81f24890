//! Replay timing on its own: `--speed 1` keeps the recorded spacing. A separate test binary,
//! so no other test of this crate loads the two cores while it measures.

use anyhow::Result;
use mti_recording::read;
use mti_tests::{Instance, record_sim};
use std::time::{Duration, Instant};

#[test]
fn a_replay_at_speed_1_keeps_the_recorded_spacing() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = inst.dir().join("sim.mcap");
    record_sim(&inst, &rec, 500, 2500, &[])?;
    let recorded = read(&rec, None)?.raw;
    let client = inst.client()?;
    let mut sub = client.subscribe_raw()?;
    let rec_s = rec.display().to_string();
    let _driver = inst.spawn(
        "mti-driver",
        &["--source", "replay", "--replay", &rec_s, "--speed", "1"],
    )?;
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while got.len() < recorded.len() {
        anyhow::ensure!(
            Instant::now() < deadline,
            "received {} of {}",
            got.len(),
            recorded.len()
        );
        if let Some(s) = sub.recv_timeout(Duration::from_millis(500))? {
            got.push(*s);
        }
    }
    let mut err: Vec<f64> = got
        .windows(2)
        .zip(recorded.windows(2))
        .map(|(g, r)| {
            let dp = g[1].publish_ns as f64 - g[0].publish_ns as f64;
            let dr = r[1].stamp_ns as f64 - r[0].stamp_ns as f64;
            (dp - dr).abs()
        })
        .collect();
    let worst: Vec<(usize, f64)> = {
        let mut v: Vec<(usize, f64)> = err.iter().copied().enumerate().collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1));
        v.into_iter().take(8).collect()
    };
    eprintln!("worst (index, ns): {worst:?}");
    err.sort_by(f64::total_cmp);
    let p99 = err[err.len() * 99 / 100];
    eprintln!("speed 1: p99 |Δpublish − Δrecorded| = {:.1} µs", p99 / 1e3);
    assert!(p99 < 1e6, "p99 {p99} ns");
    Ok(())
}
