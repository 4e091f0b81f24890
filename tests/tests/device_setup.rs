//! A real device set up in minutes (issue 17): `mti doctor` on fake sysfs/dev trees and on an
//! emulated device, `--device-id` among several candidate ports with two drivers at once, and
//! the converter-burst warning, all with the real binaries. The drivers' findings are read
//! from typed outputs (`mti doctor --json`, the device-information service), never from logs.

use anyhow::{Context, Result, ensure};
use mti_client::Client;
use mti_tests::serial::stop;
use mti_tests::{Instance, Proc, bin};
use std::collections::BTreeMap;
use std::os::unix::fs::{PermissionsExt, symlink};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// One finding of `mti doctor --json`.
#[derive(Debug, serde::Deserialize)]
struct Finding {
    check: String,
    status: String,
    port: Option<String>,
    what: String,
    fix: Option<String>,
}

/// Runs `mti doctor` with `args`; its exit code and findings.
fn doctor(args: &[&str]) -> Result<(Option<i32>, Vec<Finding>)> {
    let out = Command::new(bin("mti"))
        .arg("doctor")
        .arg("--json")
        .args(args)
        .output()
        .context("running mti doctor")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let findings = stdout
        .lines()
        .map(|l| serde_json::from_str(l).with_context(|| format!("a finding: {l}")))
        .collect::<Result<Vec<Finding>>>()?;
    Ok((out.status.code(), findings))
}

fn the<'a>(f: &'a [Finding], check: &str) -> Vec<&'a Finding> {
    f.iter().filter(|x| x.check == check).collect()
}

/// A fake root: `/etc/passwd` and `/etc/group` with user alice (in no group that owns a port).
fn fake_root() -> Result<tempfile::TempDir> {
    let dir = tempfile::tempdir()?;
    let r = dir.path();
    for d in [
        "sys/class/tty",
        "sys/bus/usb/devices",
        "sys/module",
        "dev",
        "proc/1",
        "etc",
    ] {
        std::fs::create_dir_all(r.join(d))?;
    }
    std::fs::write(r.join("proc/1/comm"), "systemd\n")?;
    std::fs::write(
        r.join("etc/passwd"),
        "root:x:0:0::/root:/bin/sh\nalice:x:1000:1000::/home/alice:/bin/sh\n",
    )?;
    std::fs::write(
        r.join("etc/group"),
        "root:x:0:\ndialout:x:20:\nalice:x:1000:\n",
    )?;
    Ok(dir)
}

/// Plugs a USB device `bus` (vendor 0x2639, `pid`) into the fake root; with `port`, the
/// kernel made it a serial port `(tty, driver, latency timer ms, node mode)`.
fn plug(r: &Path, bus: &str, pid: u16, port: Option<(&str, &str, Option<u32>, u32)>) -> Result<()> {
    let usb = r.join(format!("sys/devices/pci0/usb1/{bus}"));
    std::fs::create_dir_all(&usb)?;
    std::fs::write(usb.join("idVendor"), "2639\n")?;
    std::fs::write(usb.join("idProduct"), format!("{pid:04x}\n"))?;
    symlink(&usb, r.join(format!("sys/bus/usb/devices/{bus}")))?;
    let Some((tty, driver, latency, mode)) = port else {
        return Ok(());
    };
    let dev = usb.join(format!("{bus}:1.0/{tty}"));
    std::fs::create_dir_all(&dev)?;
    let drv = r.join(format!("sys/bus/usb-serial/drivers/{driver}"));
    std::fs::create_dir_all(&drv)?;
    symlink(&drv, dev.join("driver"))?;
    if let Some(ms) = latency {
        std::fs::write(dev.join("latency_timer"), format!("{ms}\n"))?;
    }
    let class = r.join(format!("sys/class/tty/{tty}"));
    std::fs::create_dir_all(&class)?;
    symlink(&dev, class.join("device"))?;
    let node = r.join(format!("dev/{tty}"));
    std::fs::write(&node, "")?;
    std::fs::set_permissions(&node, std::fs::Permissions::from_mode(mode))?;
    Ok(())
}

#[test]
fn doctor_on_fake_trees_names_each_problem_and_its_fix() -> Result<()> {
    // Nothing plugged in.
    let empty = fake_root()?;
    let root = empty.path().display().to_string();
    let (code, f) = doctor(&["--root", &root, "--user", "alice", "--no-probe"])?;
    ensure!(
        code == Some(1),
        "a problem makes the exit status 1: {code:?}"
    );
    let d = the(&f, "device");
    ensure!(d.len() == 1 && d[0].status == "problem", "{d:?}");
    ensure!(d[0].fix.as_deref().unwrap_or("").contains("lsusb"), "{d:?}");

    // A converter cable with a 16 ms latency timer on a node alice may not open, an MTi whose
    // module is not loaded, and ModemManager running.
    let tree = fake_root()?;
    let r = tree.path();
    plug(
        r,
        "1-1",
        0xD00D,
        Some(("ttyUSB0", "ftdi_sio", Some(16), 0o660)),
    )?;
    std::fs::create_dir_all(r.join("sys/module/ftdi_sio"))?;
    plug(r, "1-2", 0x0001, None)?;
    std::fs::create_dir_all(r.join("proc/812"))?;
    std::fs::write(r.join("proc/812/comm"), "ModemManager\n")?;
    let root = r.display().to_string();
    let (code, f) = doctor(&["--root", &root, "--user", "alice", "--no-probe"])?;
    ensure!(code == Some(1), "exit {code:?}");
    let expect = |check: &str, status: &str, fix: &str| -> Result<()> {
        let hits = the(&f, check);
        let hit = hits
            .iter()
            .find(|x| x.status == status && x.fix.as_deref().unwrap_or("").contains(fix));
        ensure!(
            hit.is_some(),
            "no {status} `{check}` with fix `{fix}`: {hits:?}"
        );
        Ok(())
    };
    expect("permission", "problem", "usermod -aG root")?;
    expect("module", "problem", "sudo modprobe xsens_mt")?;
    expect(
        "latency_timer",
        "warn",
        "echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer",
    )?;
    expect("modem_manager", "warn", "99-mti-shm.rules")?;
    expect("udev_rule", "warn", "/etc/udev/rules.d/")?;
    let perm = the(&f, "permission");
    ensure!(
        perm[0].port.as_deref() == Some("/dev/ttyUSB0") && perm[0].what.contains("660"),
        "{perm:?}"
    );

    // Fixed: alice in the node's group, the timer at 1 ms, the module loaded, the rule in.
    std::fs::write(r.join("etc/group"), "root:x:0:alice\nalice:x:1000:\n")?;
    let dev = r.join("sys/devices/pci0/usb1/1-1/1-1:1.0/ttyUSB0");
    std::fs::write(dev.join("latency_timer"), "1\n")?;
    std::fs::create_dir_all(r.join("sys/module/xsens_mt"))?;
    plug(r, "1-3", 0x0001, Some(("ttyUSB1", "xsens_mt", None, 0o660)))?;
    std::fs::create_dir_all(r.join("etc/udev/rules.d"))?;
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../packaging/udev/99-mti-shm.rules"),
        r.join("etc/udev/rules.d/99-mti-shm.rules"),
    )?;
    // 1-2 still has no port of its own: unplug it.
    std::fs::remove_file(r.join("sys/bus/usb/devices/1-2"))?;
    let (code, f) = doctor(&["--root", &root, "--user", "alice", "--no-probe"])?;
    let problems: Vec<_> = f.iter().filter(|x| x.status == "problem").collect();
    ensure!(
        code == Some(0) && problems.is_empty(),
        "{code:?} {problems:?}"
    );
    for check in [
        "permission",
        "latency_timer",
        "modem_manager",
        "udev_rule",
        "module",
    ] {
        ensure!(
            the(&f, check).iter().all(|x| x.status == "ok"),
            "{check}: {:?}",
            the(&f, check)
        );
    }
    Ok(())
}

/// Starts an emulated device on `<instance>/<name>` with `args`; waits for its link.
fn emulator(inst: &Instance, name: &str, args: &[&str]) -> Result<(Proc, PathBuf)> {
    let link = inst.dir().join(name);
    // the command line from the emulator's options type: `--pty=LINK`
    let options = mti_emulator::EmulatorOptions {
        pty: link.clone(),
        ..Default::default()
    }
    .to_args();
    let mut all: Vec<&str> = options.iter().map(String::as_str).collect();
    all.extend_from_slice(args);
    let p = inst.spawn("mti-emulator", &all)?;
    let deadline = Instant::now() + Duration::from_secs(5);
    while std::fs::symlink_metadata(&link).is_err() {
        ensure!(Instant::now() < deadline, "no link: {}", p.log_text());
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok((p, link))
}

#[test]
fn doctor_asks_the_emulated_device_who_it_is() -> Result<()> {
    let inst = Instance::new("")?;
    let (mut emu, link) = emulator(&inst, "tty", &["--device-id", "01600A77"])?;
    let link_s = link.display().to_string();
    let (code, f) = doctor(&["--port", &link_s])?;
    let answer = the(&f, "answer");
    ensure!(answer.len() == 1, "{f:?}");
    ensure!(
        answer[0].status == "ok" && answer[0].what.contains("01600A77"),
        "{answer:?}"
    );
    ensure!(code == Some(0), "exit {code:?}: {f:?}");
    // Left measuring: a driver then sets it up as usual.
    stop(&mut emu)?;
    Ok(())
}

/// Waits up to `timeout` for device `device`'s information to satisfy `ok`; the metadata.
fn device_info(
    inst: &Instance,
    device: &str,
    timeout: Duration,
    ok: impl Fn(&BTreeMap<String, String>) -> bool,
) -> Result<BTreeMap<String, String>> {
    let client = Client::new(device, &inst.transport)?;
    let sub = client.subscribe_device_info()?;
    let deadline = Instant::now() + timeout;
    let mut last = BTreeMap::new();
    while Instant::now() < deadline {
        if let Some(info) = sub.latest()? {
            last = info.metadata()?;
            if ok(&last) {
                return Ok(last);
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    anyhow::bail!("device {device}: information never matched; last {last:?}")
}

/// Receives `n` raw samples of `device` within `timeout`.
fn receives(inst: &Instance, device: &str, n: usize, timeout: Duration) -> Result<()> {
    let client = Client::new(device, &inst.transport)?;
    let mut sub = client.subscribe_raw()?;
    let deadline = Instant::now() + timeout;
    let mut got = 0;
    while got < n {
        let left = deadline.saturating_duration_since(Instant::now());
        ensure!(!left.is_zero(), "device {device}: {got} of {n} samples");
        if sub.recv_timeout(left)?.is_some() {
            got += 1;
        }
    }
    Ok(())
}

#[test]
fn device_id_picks_the_right_one_of_two_ports_and_two_drivers_run_at_once() -> Result<()> {
    let inst = Instance::new("")?;
    let (mut emu_a, link_a) = emulator(&inst, "tty-a", &["--device-id", "01600A01"])?;
    let (mut emu_b, link_b) = emulator(&inst, "tty-b", &["--device-id", "01600A02"])?;
    let ports = format!("{},{}", link_a.display(), link_b.display());
    // Each driver is given both ports, the one it wants second for one of them.
    let mut drv_b = inst.spawn(
        "mti-driver",
        &[
            "--source",
            "serial",
            "--port",
            &ports,
            "--device-id",
            "01600A02",
            "--device",
            "imu_b",
        ],
    )?;
    let mut drv_a = inst.spawn(
        "mti-driver",
        &[
            "--source",
            "serial",
            "--port",
            &ports,
            "--device-id",
            "01600a01",
            "--device",
            "imu_a",
        ],
    )?;
    let t = Duration::from_secs(40);
    let a = device_info(&inst, "imu_a", t, |m| m.contains_key("device_id"))?;
    let b = device_info(&inst, "imu_b", t, |m| m.contains_key("device_id"))?;
    ensure!(
        a.get("device_id").map(String::as_str) == Some("01600A01"),
        "{a:?}"
    );
    ensure!(
        a.get("port") == Some(&link_a.display().to_string()),
        "{a:?}"
    );
    ensure!(
        b.get("device_id").map(String::as_str) == Some("01600A02"),
        "{b:?}"
    );
    ensure!(
        b.get("port") == Some(&link_b.display().to_string()),
        "{b:?}"
    );
    receives(&inst, "imu_a", 200, t)?;
    receives(&inst, "imu_b", 200, t)?;
    stop(&mut drv_a)?;
    stop(&mut drv_b)?;

    // A device id that no candidate has: the driver gives up with an error.
    let mut none = inst.spawn(
        "mti-driver",
        &[
            "--source",
            "serial",
            "--port",
            &ports,
            "--device-id",
            "01600AFF",
            "--device",
            "imu_c",
        ],
    )?;
    let code = none.wait_exit(Duration::from_secs(30))?;
    ensure!(
        code.is_some_and(|c| c != 0),
        "exit {code:?}: {}",
        none.log_text()
    );
    stop(&mut emu_a)?;
    stop(&mut emu_b)?;
    Ok(())
}

#[test]
fn converter_bursts_are_measured_and_published_with_the_device_information() -> Result<()> {
    let inst = Instance::new("")?;
    let (mut emu, link) = emulator(&inst, "tty", &["--burst-ms", "16", "--usb-packet", "0"])?;
    let link_s = link.display().to_string();
    let mut drv = inst.spawn("mti-driver", &["--source", "serial", "--port", &link_s])?;
    let m = device_info(&inst, "imu0", Duration::from_secs(20), |m| {
        m.contains_key("burst_period_ms")
    })?;
    let ms: f64 = m
        .get("burst_period_ms")
        .and_then(|v| v.parse().ok())
        .context("burst_period_ms is a number")?;
    ensure!(
        (ms - 16.0).abs() < 1.0,
        "measured {ms} ms for a 16 ms timer"
    );
    stop(&mut drv)?;
    stop(&mut emu)?;

    // A direct line: after more than two windows, still no bursts.
    let inst = Instance::new("")?;
    let (mut emu, link) = emulator(&inst, "tty", &[])?;
    let link_s = link.display().to_string();
    let mut drv = inst.spawn("mti-driver", &["--source", "serial", "--port", &link_s])?;
    receives(&inst, "imu0", 700, Duration::from_secs(20))?;
    let m = device_info(&inst, "imu0", Duration::from_secs(5), |m| {
        m.contains_key("device_id")
    })?;
    ensure!(!m.contains_key("burst_period_ms"), "{m:?}");
    stop(&mut drv)?;
    stop(&mut emu)?;
    Ok(())
}
