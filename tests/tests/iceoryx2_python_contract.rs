//! The contract in `docs/consumers.md` is complete: `tests/python/iox2_raw_reader.py`, which
//! uses only the PyPI `iceoryx2` 0.10.0 package (none of this project's code), opens a live
//! driver's `raw` topic and receives samples whose every field equals what a Rust client
//! received, contiguous, with the loss accounting the contract describes.
//!
//! The interpreter is `$MTI_IOX2_PYTHON`, or `python3` with `iceoryx2==0.10.0` from
//! `tests/requirements.txt`, or else a venv under `target/` where the test installs it.

use anyhow::{Context, Result, ensure};
use mti_client::SubscriptionThread;
use mti_schemas::RawImuSample;
use mti_schemas::config::ClientConfig;
use mti_tests::Instance;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const COUNT: usize = 1000;

/// An interpreter with the PyPI `iceoryx2` 0.10.0: `$MTI_IOX2_PYTHON`, else `python3` when
/// it has it (`tests/requirements.txt`), else a venv under `target/` where it is installed.
fn python() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("MTI_IOX2_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let has_it = |py: &Path| {
        Command::new(py)
            .args([
                "-c",
                "import importlib.metadata as m; assert m.version('iceoryx2') == '0.10.0'",
            ])
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    if has_it(Path::new("python3")) {
        return Ok(PathBuf::from("python3"));
    }
    let venv = mti_tests::bin("").join("../iox2-py-venv");
    let py = venv.join("bin/python");
    if !has_it(&py) {
        let ok = |c: &mut Command| c.status().map(|s| s.success()).unwrap_or(false);
        ensure!(
            ok(Command::new("python3").arg("-m").arg("venv").arg(&venv)),
            "python3 -m venv {} failed",
            venv.display()
        );
        ensure!(
            ok(Command::new(&py).args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "iceoryx2==0.10.0"
            ])),
            "pip install iceoryx2==0.10.0 failed"
        );
    }
    Ok(py)
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or(u64::MAX)
}

#[test]
fn a_pypi_iceoryx2_script_reads_raw_samples_by_the_documented_contract() -> Result<()> {
    let py = python()?;
    let inst = Instance::new("")?;
    let config = ClientConfig {
        buffer_size: 4096,
        ..ClientConfig::default()
    };
    let mut rust =
        SubscriptionThread::<RawImuSample>::spawn("imu0", &inst.transport, &config, 1 << 16)?;
    let _driver = inst.spawn("mti-driver", &["--rate", "500", "--seed", "13"])?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/iox2_raw_reader.py");
    let out = inst.dir().join("iox2.jsonl");
    let mut child = Command::new(&py)
        .arg(&script)
        .args([&inst.transport.prefix, &inst.transport.root_path])
        .arg(COUNT.to_string())
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out)?)
        .stderr(std::fs::File::create(out.with_extension("err"))?)
        .spawn()?;
    let mut seen: BTreeMap<u64, RawImuSample> = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = child.try_wait()? {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            anyhow::bail!("the iceoryx2 script did not finish within 60 s");
        }
        if let Some(d) = rust.recv_timeout(Duration::from_millis(10))? {
            seen.insert(d.sample.seq, d.sample);
        }
    };
    ensure!(
        status.success(),
        "iox2_raw_reader.py exited with {status}: {}",
        std::fs::read_to_string(out.with_extension("err")).unwrap_or_default()
    );
    let text = std::fs::read_to_string(&out)?;
    let lines: Vec<Value> = text
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()?;
    let (summary, samples) = lines.split_last().context("no output")?;
    assert_eq!(samples.len(), COUNT);
    let last = u(&samples[COUNT - 1]["seq"]);
    let until = Instant::now() + Duration::from_secs(10);
    while seen.keys().next_back().is_none_or(|&s| s < last) && Instant::now() < until {
        if let Some(d) = rust.recv_timeout(Duration::from_millis(50))? {
            seen.insert(d.sample.seq, d.sample);
        }
    }
    for (i, s) in samples.iter().enumerate() {
        let seq = u(&s["seq"]);
        if i > 0 {
            assert_eq!(seq, u(&samples[i - 1]["seq"]) + 1);
        }
        assert_eq!(u(&s["missed_before"]), 0);
        let r = seen
            .get(&seq)
            .with_context(|| format!("the Rust client has no seq {seq}"))?;
        assert_eq!(u(&s["session"]), r.session);
        assert_eq!(u(&s["packet_counter"]), r.packet_counter);
        assert_eq!(u(&s["sample_time_fine"]), r.sample_time_fine);
        assert_eq!(u(&s["stamp_ns"]), r.stamp_ns);
        assert_eq!(u(&s["recv_ns"]), r.recv_ns);
        assert_eq!(u(&s["publish_ns"]), r.publish_ns);
        assert_eq!(u(&s["present"]), u64::from(r.present));
        assert_eq!(u(&s["status_word"]), u64::from(r.status_word));
        assert_eq!(f64s(&s["acc"]), r.acc, "seq {seq}");
        assert_eq!(f64s(&s["gyr"]), r.gyr, "seq {seq}");
        assert_eq!(f64s(&s["mag"]), r.mag, "seq {seq}");
        assert_eq!(f64s(&s["quat"]), r.quat, "seq {seq}");
        assert_eq!(s["temperature"].as_f64(), Some(r.temperature));
    }
    let summary = &summary["summary"];
    assert_eq!(u(&summary["received"]), COUNT as u64);
    assert_eq!(u(&summary["missed"]), 0);
    assert_eq!(rust.stats().missed, 0);
    Ok(())
}

#[test]
fn a_consumer_that_creates_the_service_with_defaults_stops_the_driver() -> Result<()> {
    use std::io::BufRead;
    let py = python()?;
    let inst = Instance::new("")?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/iox2_create_with_defaults.py");
    let mut creator = Command::new(&py)
        .arg(&script)
        .args([&inst.transport.prefix, &inst.transport.root_path])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let mut line = String::new();
    std::io::BufReader::new(creator.stdout.take().context("stdout")?).read_line(&mut line)?;
    ensure!(line.trim() == "created", "the script said {line:?}");
    let out = Command::new(mti_tests::bin("mti-driver"))
        .arg("--config")
        .arg(&inst.config_path)
        .args(["--rate", "100", "--count", "10"])
        .output()?;
    drop(creator.stdin.take()); // the script ends
    let _ = creator.wait();
    assert!(
        !out.status.success(),
        "the driver published into a service made with other settings"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    // iceoryx2 refuses to open it: the existing service has fewer subscribers (or another
    // limit) than the driver's settings ask for
    assert!(
        err.contains("`mti/imu0/raw`") && err.contains("OpenError(DoesNotSupport"),
        "{err}"
    );
    Ok(())
}
