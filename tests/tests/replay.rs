//! Record and replay through the real processes: `mti-driver --record`, `mti-filter offline`,
//! `mti-driver --source replay` into `mti-filter` and a client.

use anyhow::{Context, Result};
use mti_recording::read;
use mti_tests::{Instance, bin, record_sim};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn a_recording_holds_raw_and_truth_and_offline_keeps_truth() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = inst.dir().join("sim.mcap");
    record_sim(&inst, &rec, 1000, 1500, &["--profile", "drone"])?;
    let r = read(&rec, None)?;
    assert_eq!(r.raw.len(), 1500);
    assert_eq!(r.truth.len(), 1500);
    assert!(r.raw.windows(2).all(|w| w[1].seq == w[0].seq + 1));
    assert!(
        r.raw
            .iter()
            .zip(&r.truth)
            .all(|(a, t)| a.seq == t.seq && a.session == t.session)
    );
    let out = inst.dir().join("filtered.mcap");
    let st = Command::new(bin("mti-filter"))
        .args(["offline", "--input"])
        .arg(&rec)
        .arg("--output")
        .arg(&out)
        .status()?;
    assert!(st.success());
    let f = read(&out, None)?;
    assert_eq!(
        (f.raw.len(), f.filtered.len(), f.truth.len()),
        (1500, 1500, 1500)
    );
    assert_eq!(f.raw, r.raw);
    assert!(f.filtered.iter().zip(&r.raw).all(|(x, y)| x.seq == y.seq));
    Ok(())
}

#[test]
fn a_replay_at_full_speed_delivers_every_sample_equal_to_offline() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = inst.dir().join("sim.mcap");
    record_sim(&inst, &rec, 2000, 6000, &["--profile", "drone"])?;
    let off = inst.dir().join("offline.mcap");
    let st = Command::new(bin("mti-filter"))
        .args(["offline", "--input"])
        .arg(&rec)
        .arg("--output")
        .arg(&off)
        .status()?;
    assert!(st.success());
    let expected = read(&off, None)?.filtered;

    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let device = client.subscribe_device_info()?;
    let mut info = None;
    let _filter = inst.spawn("mti-filter", &["--lossless"])?;
    std::thread::sleep(Duration::from_millis(300)); // the filter subscribes to raw
    let rec_s = rec.display().to_string();
    let mut driver = inst.spawn(
        "mti-driver",
        &["--source", "replay", "--replay", &rec_s, "--speed", "max"],
    )?;
    let mut got = Vec::with_capacity(expected.len());
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.len() < expected.len() {
        anyhow::ensure!(
            Instant::now() < deadline,
            "received {} of {}",
            got.len(),
            expected.len()
        );
        if let Some(s) = sub.recv_timeout(Duration::from_millis(500))? {
            got.push(*s);
        }
        if let Some(i) = device.latest()? {
            info = Some(i.metadata()?);
        }
    }
    assert_eq!(driver.wait_exit(Duration::from_secs(10))?, Some(0));
    assert_eq!(sub.stats().missed, 0);
    // the replay describes the recorded device and where it comes from, without the
    // recording's configuration
    let info = info.context("no device information published")?;
    assert_eq!(info.get("device_id").map(String::as_str), Some("simulated"));
    assert_eq!(info.get("source").map(String::as_str), Some("replay"));
    assert!(
        info.get("replayed_from")
            .is_some_and(|f| f.ends_with("sim.mcap")),
        "{info:?}"
    );
    assert!(!info.contains_key("config"), "{info:?}");
    for (k, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert_eq!(g.seq, k as u64);
        assert_eq!((g.gyr, g.acc), (e.gyr, e.acc), "sample {k}");
        assert_eq!(
            (g.alpha, g.r_hat, g.flags, g.algorithm),
            (e.alpha, e.r_hat, e.flags, e.algorithm),
            "sample {k}"
        );
        assert_eq!(g.stamp_ns, e.stamp_ns, "stamps come from the file");
    }
    Ok(())
}

/// iceoryx2 connects a subscriber to a new publisher only on its first receive and drops what
/// does not fit its queue until then. A lossless replay must not lose samples to a consumer that
/// is slow to wake up: here the filter is stopped (SIGSTOP) while the replay starts, and the
/// client's subscription is only read a second later.
#[test]
fn a_lossless_replay_loses_nothing_to_consumers_that_connect_late() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = inst.dir().join("sim.mcap");
    let n = 3000;
    record_sim(&inst, &rec, 1000, n, &[])?;
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let filter = inst.spawn("mti-filter", &["--lossless"])?;
    std::thread::sleep(Duration::from_millis(300)); // the filter subscribes to raw
    filter.signal(libc::SIGSTOP);
    let rec_s = rec.display().to_string();
    let mut driver = inst.spawn(
        "mti-driver",
        &["--source", "replay", "--replay", &rec_s, "--speed", "max"],
    )?;
    std::thread::sleep(Duration::from_millis(1000)); // far more than a queue's worth published
    filter.signal(libc::SIGCONT);
    std::thread::sleep(Duration::from_millis(1000)); // the filter's queue to us fills up too
    let mut seqs = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while seqs.len() < n as usize && Instant::now() < deadline {
        if let Some(s) = sub.recv_timeout(Duration::from_millis(200))? {
            seqs.push(s.seq);
        }
    }
    assert_eq!(driver.wait_exit(Duration::from_secs(10))?, Some(0));
    assert_eq!(seqs.len(), n as usize, "received {} of {n}", seqs.len());
    assert!(
        seqs.iter().enumerate().all(|(k, &q)| q == k as u64),
        "seq out of order"
    );
    assert_eq!(sub.stats().missed, 0);
    Ok(())
}

#[test]
fn cut_and_corrupted_recordings_are_refused_with_the_file_named() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = inst.dir().join("sim.mcap");
    record_sim(&inst, &rec, 1000, 500, &["--profile", "drone"])?;
    let bytes = std::fs::read(&rec)?;
    let cut = inst.dir().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3])?;
    let mut flipped = bytes.clone();
    for i in (64..flipped.len()).step_by(97) {
        flipped[i] ^= 0x5a;
    }
    let bad = inst.dir().join("flipped.mcap");
    std::fs::write(&bad, &flipped)?;
    for file in [&cut, &bad] {
        let name = file
            .file_name()
            .context("name")?
            .to_string_lossy()
            .into_owned();
        let out = Command::new(bin("mti-driver"))
            .arg("--config")
            .arg(&inst.config_path)
            .args(["--source", "replay", "--speed", "max", "--replay"])
            .arg(file)
            .output()?;
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "replay accepted {name}");
        assert!(err.contains(&name), "no file name in: {err}");
        assert!(!err.contains("panicked"), "{err}");
        let out = Command::new(bin("mti-filter"))
            .args(["offline", "--output"])
            .arg(inst.dir().join("o.mcap"))
            .arg("--input")
            .arg(file)
            .output()?;
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "offline accepted {name}");
        assert!(err.contains(&name) && !err.contains("panicked"), "{err}");
    }
    Ok(())
}

#[test]
fn the_pypi_mcap_readers_validate_the_crcs_and_decode_the_cdr_channel() -> Result<()> {
    let inst = Instance::new("")?;
    let rec = inst.dir().join("sim.mcap");
    record_sim(&inst, &rec, 1000, 800, &["--profile", "drone"])?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_mcap.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&rec)
        .args(["--expect-raw", "800"])
        .output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}\n(needs: python3 -m pip install mcap mcap-ros2-support)",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or("{}"))?;
    assert_eq!(v["counts"]["/mti/imu0/raw"], 800);
    assert_eq!(v["counts"]["/mti/imu0/imu"], 800);
    assert_eq!(v["counts"]["/mti/imu0/truth"], 800);
    assert_eq!(v["imu_mismatches"], 0);
    // what Foxglove and rosbag2 users look for: the device and the config that made the file
    let meta = &v["metadata"]["mti-shm"];
    assert_eq!(meta["device_id"], "simulated", "{meta}");
    assert_eq!(meta["product_code"], "MTi-10 (simulated)");
    assert_eq!(meta["rate_hz"], "1000");
    assert_eq!(meta["mti_shm_version"], env!("CARGO_PKG_VERSION"));
    assert!(
        meta["config"]
            .as_str()
            .is_some_and(|c| c.contains("rate = 1000")),
        "{meta}"
    );
    let att = &v["attachments"][0];
    assert_eq!(att["name"], "config.toml");
    assert_eq!(att["media_type"], "application/toml");
    assert!(att["size"].as_u64().is_some_and(|n| n > 100), "{att}");

    // a recording of a replay keeps the device it came from, and says where it came from
    let rep = inst.dir().join("replayed.mcap");
    let st = Command::new(bin("mti-driver"))
        .arg("--config")
        .arg(&inst.config_path)
        .args(["--source", "replay", "--speed", "100", "--replay"])
        .arg(&rec)
        .arg("--record")
        .arg(&rep)
        .output()?;
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let out = Command::new("python3").arg(&script).arg(&rep).output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or("{}"))?;
    let meta = &v["metadata"]["mti-shm"];
    assert_eq!(meta["device_id"], "simulated", "{meta}");
    assert_eq!(meta["source"], "replay");
    assert_eq!(meta["rate_hz"], "1000");
    assert!(
        meta["replayed_from"]
            .as_str()
            .is_some_and(|f| f.ends_with("sim.mcap")),
        "{meta}"
    );
    assert_eq!(v["counts"]["/mti/imu0/raw"], 800);
    Ok(())
}

#[test]
fn mti_record_holds_every_sample_published_in_its_window() -> Result<()> {
    let inst = Instance::new("")?;
    let _driver = inst.spawn("mti-driver", &["--rate", "400", "--seed", "9"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    std::thread::sleep(Duration::from_millis(500));
    let out = inst.dir().join("rec.mcap");
    let st = Command::new(bin("mti"))
        .arg("--config")
        .arg(&inst.config_path)
        // the acceptance's window: 60 s at 400 Hz
        .args(["record", "--duration", "60", "-o"])
        .arg(&out)
        .output()?;
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let r = read(&out, None)?;
    let n = r.raw.len() as u64;
    // 24 000 expected; a loaded machine may start the recorder's subscription a little late
    assert!(n > 23_000, "60 s at 400 Hz gave {n} raw samples");
    let (first, last) = (r.raw[0].seq, r.raw[r.raw.len() - 1].seq);
    assert_eq!(
        last - first + 1,
        n,
        "every seq between the first and the last recorded"
    );
    // The filtered topic runs behind raw by the filter's latency, so its window is shifted by
    // that much (a few samples; up to 0.25 s allowed for a loaded machine) but just as whole.
    let f = &r.filtered;
    anyhow::ensure!(!f.is_empty(), "no filtered sample recorded");
    assert_eq!(
        f[f.len() - 1].seq - f[0].seq + 1,
        f.len() as u64,
        "every filtered seq between the first and the last recorded"
    );
    assert!(f.len() as u64 + 100 > n, "filtered {} of raw {n}", f.len());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_mcap.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(&out)
        .args(["--expect-raw", &n.to_string()])
        .output()?;
    assert!(
        py.status.success(),
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    // the device as the driver described it on mti/imu0/device, beside the recorder's own
    // keys, read by this project's reader and by the PyPI one
    let ours = mti_recording::stream_raw(&out, None)?.metadata().clone();
    let v: serde_json::Value = serde_json::from_slice(&py.stdout)?;
    let theirs = &v["metadata"]["mti-shm"];
    for (key, want) in [
        ("device_id", "simulated"),
        ("product_code", "MTi-10 (simulated)"),
        ("source", "sim"),
        ("rate_hz", "400"),
        ("recorded_by", "mti record"),
    ] {
        assert_eq!(
            ours.get(key).map(String::as_str),
            Some(want),
            "{key}: {ours:?}"
        );
        assert_eq!(theirs[key], want, "{key}: {theirs}");
    }
    Ok(())
}

#[test]
fn a_killed_recorder_leaves_complete_chunks_that_can_be_salvaged() -> Result<()> {
    let inst = Instance::new("")?;
    let _driver = inst.spawn("mti-driver", &["--rate", "400", "--seed", "4"])?;
    let out = inst.dir().join("killed.mcap");
    let out_s = out.display().to_string();
    let mut rec = inst.spawn("mti", &["record", "-o", &out_s])?;
    std::thread::sleep(Duration::from_secs(4));
    rec.signal(libc::SIGKILL);
    let _ = rec.wait_exit(Duration::from_secs(2))?;
    assert!(
        read(&out, None).is_err(),
        "a killed recording is incomplete"
    );
    let fixed = inst.dir().join("fixed.mcap");
    let st = Command::new(bin("mti-filter"))
        .args(["offline", "--salvage", "--input"])
        .arg(&out)
        .arg("--output")
        .arg(&fixed)
        .output()?;
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let r = read(&fixed, None)?;
    assert!(
        r.raw.len() > 200,
        "salvaged {} raw samples of about 1600",
        r.raw.len()
    );
    assert!(
        r.raw.windows(2).all(|w| w[1].seq == w[0].seq + 1),
        "salvaged samples are contiguous"
    );
    Ok(())
}
