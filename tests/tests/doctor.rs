//! `mti doctor --probe` asks the device on a port what it is: an emulated MTi-10 on a pty
//! answers with its device id; a port with nothing behind it is named with the fix.

use anyhow::{Context, Result};
use mti_tests::Instance;
use mti_tests::serial::{spawn_emulator, stop};
use serde_json::Value;
use std::process::Command;

/// Runs `mti doctor --json` with `args`; its exit status and findings.
fn doctor(args: &[&str]) -> Result<(bool, Vec<Value>)> {
    let out = Command::new(mti_tests::bin("mti"))
        .args(["doctor", "--json"])
        .args(args)
        .output()
        .context("running mti doctor")?;
    let findings = String::from_utf8(out.stdout)?
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<Vec<Value>, _>>()?;
    Ok((out.status.success(), findings))
}

#[test]
fn the_probe_names_the_device_that_answers_and_the_fix_when_none_does() -> Result<()> {
    let inst = Instance::new("")?;
    let (mut emulator, link) = spawn_emulator(&inst, &["--device-id", "01600C11"])?;
    // an empty root: no sysfs (the pty is not a USB port), no ModemManager
    let root = tempfile::tempdir()?;
    let root_s = root.path().display().to_string();
    let link_s = link.display().to_string();
    let (ok, findings) = doctor(&["--root", &root_s, "--port", &link_s, "--probe"])?;
    let answers = findings
        .iter()
        .find(|f| f["check"] == "answers")
        .context("no answers finding")?;
    assert!(answers["problem"].is_null(), "{findings:?}");
    let message = answers["message"].as_str().unwrap_or_default();
    assert!(
        message.contains("01600C11") && message.contains("MTi-10"),
        "{message}"
    );
    assert!(ok, "{findings:?}");
    stop(&mut emulator)?;

    let (ok, findings) = doctor(&[
        "--root",
        &root_s,
        "--port",
        "/nonexistent/ttyUSB9",
        "--probe",
    ])?;
    assert!(!ok);
    let answers = findings
        .iter()
        .find(|f| f["check"] == "answers")
        .context("no answers finding")?;
    assert!(!answers["problem"].is_null(), "{findings:?}");
    assert!(
        answers["fix"]
            .as_str()
            .unwrap_or_default()
            .contains("fuser -v /nonexistent/ttyUSB9"),
        "{answers}"
    );
    Ok(())
}
