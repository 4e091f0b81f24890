//! The Python module (`pip install ./python` in a fresh virtual environment) against a live
//! driver and filter: a Python consumer's 1000 filtered samples and its `drain()` numpy array
//! equal what a Rust client received, and its loss accounting (none on a fast subscription,
//! the gaps of a subscription left to overflow) is the accounting of the seqs it saw.
//!
//! The interpreter is `$MTI_PYTHON` when set (a venv where `./python` is installed);
//! otherwise the test makes a fresh venv and runs `pip install ./python` in it.

use anyhow::{Context, Result, ensure};
use mti_client::SubscriptionThread;
use mti_schemas::FilteredImuSample;
use mti_schemas::config::ClientConfig;
use mti_tests::Instance;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const COUNT: u64 = 1000;

fn workspace() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn run(cmd: &mut Command) -> Result<()> {
    let out = cmd.output().with_context(|| format!("running {cmd:?}"))?;
    ensure!(
        out.status.success(),
        "{cmd:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(())
}

/// An interpreter that imports `mti_shm`: `$MTI_PYTHON`, or a fresh venv in `dir` with
/// `pip install ./python` (maturin builds the module with cargo, into the workspace's
/// `target/`, which this test's cargo does not lock while tests run).
fn python(dir: &Path) -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("MTI_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let venv = dir.join("venv");
    let py = venv.join("bin/python");
    run(Command::new("python3").arg("-m").arg("venv").arg(&venv))?;
    run(Command::new(&py)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .arg(workspace().join("python")))?;
    Ok(py)
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn u64_of(v: &Value) -> u64 {
    v.as_u64().unwrap_or(u64::MAX)
}

#[test]
fn a_python_consumer_gets_what_a_rust_client_gets_with_the_same_accounting() -> Result<()> {
    let inst = Instance::new("")?;
    let py = python(inst.dir())?;
    let config = ClientConfig {
        buffer_size: 4096,
        ..ClientConfig::default()
    };
    let mut rust =
        SubscriptionThread::<FilteredImuSample>::spawn("imu0", &inst.transport, &config, 1 << 16)?;
    let _driver = inst.spawn("mti-driver", &["--rate", "500", "--seed", "9"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    let mut seen: BTreeMap<u64, FilteredImuSample> = BTreeMap::new();
    let first = rust
        .recv_timeout(Duration::from_secs(20))?
        .context("no filtered sample within 20 s")?;
    seen.insert(first.sample.seq, first.sample);

    let out = inst.dir().join("python.json");
    let mut child = Command::new(&py)
        .arg(workspace().join("python/tests/consume.py"))
        .args([&inst.transport.prefix, &inst.transport.root_path])
        .arg(COUNT.to_string())
        .arg(&out)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()?;
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = child.try_wait()? {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            anyhow::bail!("the Python consumer did not finish within 60 s");
        }
        if let Some(d) = rust.recv_timeout(Duration::from_millis(10))? {
            seen.insert(d.sample.seq, d.sample);
        }
    };
    let stderr = child
        .stderr
        .take()
        .map(|mut e| {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut e, &mut s);
            s
        })
        .unwrap_or_default();
    ensure!(
        status.success(),
        "consume.py exited with {status}: {stderr}"
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out)?)?;

    let samples = v["samples"].as_array().context("samples")?;
    assert_eq!(samples.len() as u64, COUNT);
    let drained: Vec<u64> = v["drained"]["seq"]
        .as_array()
        .context("drained")?
        .iter()
        .map(u64_of)
        .collect();
    let last = drained
        .last()
        .copied()
        .unwrap_or_else(|| u64_of(&samples[samples.len() - 1]["seq"]));
    let until = Instant::now() + Duration::from_secs(10);
    while seen.keys().next_back().is_none_or(|&s| s < last) && Instant::now() < until {
        if let Some(d) = rust.recv_timeout(Duration::from_millis(50))? {
            seen.insert(d.sample.seq, d.sample);
        }
    }

    // every sample the Python consumer got, contiguous and equal to the Rust client's
    let mut prev: Option<u64> = None;
    for s in samples {
        let seq = u64_of(&s["seq"]);
        if let Some(p) = prev {
            assert_eq!(seq, p + 1, "seq jumps from {p} to {seq}");
        }
        prev = Some(seq);
        assert_eq!(u64_of(&s["missed_before"]), 0);
        let r = seen
            .get(&seq)
            .with_context(|| format!("the Rust client has no seq {seq}"))?;
        assert_eq!(u64_of(&s["session"]), r.session);
        assert_eq!(u64_of(&s["stamp_ns"]), r.stamp_ns);
        assert_eq!(u64_of(&s["publish_ns"]), r.publish_ns);
        assert_eq!(u64_of(&s["algorithm"]), u64::from(r.algorithm));
        assert_eq!(u64_of(&s["flags"]), u64::from(r.flags));
        assert_eq!(f64s(&s["acc"]), r.acc, "seq {seq}");
        assert_eq!(f64s(&s["gyr"]), r.gyr, "seq {seq}");
        assert_eq!(f64s(&s["mag"]), r.mag, "seq {seq}");
        assert_eq!(s["temperature"].as_f64(), Some(r.temperature));
        assert_eq!(f64s(&s["alpha"]), r.alpha, "seq {seq}");
        assert_eq!(f64s(&s["r_hat"]), r.r_hat, "seq {seq}");
        assert_eq!(f64s(&s["noise_std"]), r.noise_std, "seq {seq}");
        assert_eq!(f64s(&s["smoothing_tau_s"]), r.smoothing_tau_s, "seq {seq}");
    }
    // drain() continues the stream and its numpy values are the Rust client's
    let drained_gyr = v["drained"]["gyr"].as_array().context("gyr")?;
    let drained_acc = v["drained"]["acc"].as_array().context("acc")?;
    assert!(!drained.is_empty(), "drain() after 0.2 s returned nothing");
    for (i, seq) in drained.iter().enumerate() {
        assert_eq!(Some(*seq), prev.map(|p| p + 1), "drained seq");
        prev = Some(*seq);
        let r = seen.get(seq).context("drained seq unknown to Rust")?;
        assert_eq!(f64s(&drained_gyr[i]), r.gyr);
        assert_eq!(f64s(&drained_acc[i]), r.acc);
    }

    // accounting: the fast subscription lost nothing, like the Rust client
    let st = &v["stats"];
    let received = COUNT + drained.len() as u64;
    assert_eq!(u64_of(&st["received"]), received);
    assert_eq!(u64_of(&st["missed"]), 0);
    assert_eq!(u64_of(&st["sessions"]), 1);
    let rust_stats = rust.stats();
    assert_eq!(rust_stats.missed, 0);
    assert_eq!(rust_stats.sessions, 1);
    // the subscription left to overflow: its missed count is the gaps in what it received
    let lossy = &v["lossy"];
    let seqs: Vec<u64> = lossy["seqs"]
        .as_array()
        .context("lossy seqs")?
        .iter()
        .map(u64_of)
        .collect();
    let missed_before: Vec<u64> = lossy["missed_before"]
        .as_array()
        .context("lossy missed_before")?
        .iter()
        .map(u64_of)
        .collect();
    ensure!(seqs.len() >= 2, "the lossy subscription got {seqs:?}");
    let gaps: u64 = seqs.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(
        gaps > 0,
        "a queue of 8 left for 0.2 s at 500 Hz lost nothing"
    );
    assert_eq!(missed_before.iter().sum::<u64>(), gaps);
    assert_eq!(u64_of(&lossy["stats"]["missed"]), gaps);
    assert_eq!(u64_of(&lossy["stats"]["received"]), seqs.len() as u64);
    assert_eq!(
        seqs[seqs.len() - 1] - seqs[0] + 1,
        seqs.len() as u64 + gaps,
        "received + missed spans the seqs"
    );

    // the example prints live roll and pitch: level at rest
    let out = Command::new(&py)
        .arg(workspace().join("python/examples/roll_pitch.py"))
        .args(["--prefix", &inst.transport.prefix])
        .args(["--root-path", &inst.transport.root_path])
        .args(["--count", "300"])
        .output()?;
    let text = String::from_utf8_lossy(&out.stdout);
    ensure!(
        out.status.success(),
        "roll_pitch.py: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = text.lines().last().unwrap_or_default();
    let words: Vec<&str> = last.split_whitespace().collect();
    ensure!(words.len() == 9 && words[0] == "final", "{text}");
    let (roll, pitch): (f64, f64) = (words[2].parse()?, words[4].parse()?);
    assert!(roll.abs() < 3.0 && pitch.abs() < 3.0, "{text}");
    assert_eq!(words[6], "300", "{text}");
    assert_eq!(words[8], "0", "missed: {text}");
    assert!(
        text.lines().filter(|l| l.starts_with("seq ")).count() >= 5,
        "{text}"
    );
    Ok(())
}
