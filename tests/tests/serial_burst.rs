//! The driver recognises the converter's latency timer (issue 17): with the emulator's
//! `--burst-ms 16` (and the timer delivering, `--usb-packet 0`) it warns once, naming the
//! measured period and the fix, and says so in the device information
//! (`converter_burst_ms`); without bursts it says nothing.

use anyhow::Result;
use mti_tests::Instance;
use mti_tests::serial::{spawn_driver, spawn_emulator, stop};
use std::time::{Duration, Instant};

const WARNING: &str = "samples arrive in bursts every";

/// Runs emulator + serial driver for `secs` of samples; returns the latest device information
/// and the driver's log.
fn run(
    emulator_args: &[&str],
    secs: f64,
) -> Result<(std::collections::BTreeMap<String, String>, String)> {
    let inst = Instance::new("")?;
    let client = inst.client()?;
    let info = client.subscribe_device_info()?;
    let mut raw = client.subscribe_raw()?;
    let (mut emulator, link) = spawn_emulator(&inst, emulator_args)?;
    let mut driver = spawn_driver(&inst, &link, &["--rate", "200", "--baud", "921600"])?;
    // from the first sample on, `secs` of samples
    let first = raw
        .recv_timeout(Duration::from_secs(20))?
        .map(|s| s.stamp_ns)
        .ok_or_else(|| anyhow::anyhow!("no sample within 20 s: {}", driver.log_text()))?;
    let mut latest = Default::default();
    let deadline = Instant::now() + Duration::from_secs_f64(secs + 20.0);
    loop {
        if let Some(s) = raw.recv_timeout(Duration::from_millis(100))?
            && (s.stamp_ns - first) as f64 > secs * 1e9
        {
            break;
        }
        anyhow::ensure!(Instant::now() < deadline, "the samples stopped");
        if let Some(i) = info.latest()? {
            latest = i.metadata()?;
        }
    }
    // the device information is sent once a second: take the newest
    let until = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < until {
        if let Some(i) = info.latest()? {
            latest = i.metadata()?;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    stop(&mut driver)?;
    stop(&mut emulator)?;
    Ok((latest, driver.log_text()))
}

#[test]
fn a_16_ms_converter_timer_is_named_once_with_its_period() -> Result<()> {
    // 200 Hz for 8 s: three windows of 512 samples. `--usb-packet 0`: the timer alone
    // delivers, as with frames too small to fill a 62-byte USB packet within 16 ms (at 200 Hz
    // the default 76-byte frames fill packets every 4 ms, which flush before the timer)
    let (info, log) = run(
        &[
            "--rate",
            "200",
            "--baud",
            "921600",
            "--burst-ms",
            "16",
            "--usb-packet",
            "0",
        ],
        8.0,
    )?;
    let ms: f64 = info
        .get("converter_burst_ms")
        .ok_or_else(|| anyhow::anyhow!("no converter_burst_ms in {info:?}"))?
        .parse()?;
    assert!((ms - 16.0).abs() < 0.5, "measured {ms} ms");
    let warnings: Vec<&str> = log.lines().filter(|l| l.contains(WARNING)).collect();
    assert_eq!(warnings.len(), 1, "{log}");
    assert!(warnings[0].contains("latency_timer"), "{}", warnings[0]);
    assert!(
        warnings[0].contains(&format!("{ms:.1} ms")),
        "{}",
        warnings[0]
    );
    Ok(())
}

#[test]
fn without_a_converter_nothing_is_said() -> Result<()> {
    let (info, log) = run(&["--rate", "200", "--baud", "921600"], 6.0)?;
    assert!(info.contains_key("device_id"), "{info:?}");
    assert!(!info.contains_key("converter_burst_ms"), "{info:?}");
    assert!(!log.contains(WARNING), "{log}");
    Ok(())
}
