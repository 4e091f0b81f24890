//! Picking one of several devices (issue 17): two emulated MTi-10s with different device ids
//! on two ptys; each driver gets both ports as candidates (as `--port auto` gives the USB
//! ones) and `--device-id` picks its device; the two drivers publish under two device names
//! at once.

use anyhow::{Context, Result};
use mti_tests::Instance;
use mti_tests::serial::{spawn_emulator, stop};
use std::time::{Duration, Instant};

const LEFT_ID: &str = "01600B40";
const RIGHT_ID: &str = "01600A3F";

/// The device information of `device` once it names a device id, within 20 s.
fn device_info(
    inst: &Instance,
    device: &str,
) -> Result<std::collections::BTreeMap<String, String>> {
    let client = mti_client::Client::new(device, &inst.transport)?;
    let info = client.subscribe_device_info()?;
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(i) = info.latest()? {
            let m = i.metadata()?;
            if m.contains_key("device_id") {
                return Ok(m);
            }
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "no device information of {device}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn device_id_picks_the_right_one_of_two_devices_and_both_publish() -> Result<()> {
    let inst = Instance::new("")?;
    // the second emulator's pty lives in another instance's folder (its link name is fixed)
    let other = Instance::new("")?;
    let common = ["--rate", "100", "--baud", "921600"];
    let (mut right_emu, right_link) =
        spawn_emulator(&inst, &[&common[..], &["--device-id", RIGHT_ID]].concat())?;
    let (mut left_emu, left_link) =
        spawn_emulator(&other, &[&common[..], &["--device-id", LEFT_ID]].concat())?;
    // both drivers see the same candidates, in the same order
    let candidates = format!("{},{}", right_link.display(), left_link.display());
    let driver = |device: &str, id: &str| {
        inst.spawn(
            "mti-driver",
            &[
                "--source",
                "serial",
                "--port",
                &candidates,
                "--device-id",
                id,
                "--device",
                device,
                "--baud",
                "921600",
                "--rate",
                "100",
            ],
        )
    };
    // `left` wants the device on the second port: it asks the first, which is not it
    let mut left = driver("left", LEFT_ID)?;
    let left_info = device_info(&inst, "left")?;
    assert_eq!(left_info["device_id"], LEFT_ID, "{left_info:?}");
    assert_eq!(left_info["port"], left_link.display().to_string());
    let mut right = driver("right", RIGHT_ID)?;
    let right_info = device_info(&inst, "right")?;
    assert_eq!(right_info["device_id"], RIGHT_ID, "{right_info:?}");
    assert_eq!(right_info["port"], right_link.display().to_string());

    // both publish at once, each its own device's samples
    let left_client = mti_client::Client::new("left", &inst.transport)?;
    let right_client = mti_client::Client::new("right", &inst.transport)?;
    let mut l = left_client.subscribe_raw()?;
    let mut r = right_client.subscribe_raw()?;
    let deadline = Instant::now() + Duration::from_secs(20);
    let (mut nl, mut nr) = (0, 0);
    while (nl < 200 || nr < 200) && Instant::now() < deadline {
        if l.recv_timeout(Duration::from_millis(5))?.is_some() {
            nl += 1;
        }
        if r.recv_timeout(Duration::from_millis(5))?.is_some() {
            nr += 1;
        }
    }
    assert!(nl >= 200 && nr >= 200, "left {nl}, right {nr} samples");
    assert_eq!(l.stats().missed, 0);
    assert_eq!(r.stats().missed, 0);

    // a device id that no candidate has: the driver says which ports it tried
    let out = std::process::Command::new(mti_tests::bin("mti-driver"))
        .arg("--config")
        .arg(&inst.config_path)
        .args([
            "--source",
            "serial",
            "--port",
            &candidates,
            "--device-id",
            "0160FFFF",
        ])
        .args(["--device", "nobody", "--baud", "921600", "--count", "1"])
        .output()
        .context("mti-driver")?;
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no device 0160FFFF"), "{err}");

    stop(&mut left)?;
    stop(&mut right)?;
    stop(&mut left_emu)?;
    stop(&mut right_emu)?;
    Ok(())
}
