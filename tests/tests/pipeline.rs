//! The pipeline as separate processes: mti-driver → mti-filter → clients, on the simulator.

use anyhow::Result;
use mti_client::Subscription;
use mti_schemas::flags::filter as flag;
use mti_schemas::{Algorithm, FilteredImuSample, RawImuSample};
use mti_tests::Instance;
use std::time::{Duration, Instant};

/// Receives `n` samples or fails after `timeout`.
fn take<T: mti_client::ImuSample>(
    sub: &mut Subscription<T>,
    n: usize,
    timeout: Duration,
) -> Result<Vec<T>> {
    let deadline = Instant::now() + timeout;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        anyhow::ensure!(
            !left.is_zero(),
            "received {} of {n} samples before the timeout",
            out.len()
        );
        if let Some(s) = sub.recv_timeout(left)? {
            out.push(*s);
        }
    }
    Ok(out)
}

fn assert_contiguous(seqs: &[u64]) {
    for w in seqs.windows(2) {
        assert_eq!(w[1], w[0] + 1, "seq jumps from {} to {}", w[0], w[1]);
    }
}

#[test]
fn clients_receive_contiguous_samples_and_a_late_client_joins() -> Result<()> {
    let inst = Instance::new("")?;
    let client = inst.client()?;
    let mut first = client.subscribe_filtered()?;
    let _driver = inst.spawn("mti-driver", &["--rate", "200", "--seed", "11"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    let a = take(&mut first, 300, Duration::from_secs(20))?;
    assert_contiguous(&a.iter().map(|s| s.seq).collect::<Vec<_>>());
    assert!(a.iter().all(|s| s.session == a[0].session));
    assert!(a.iter().all(|s| s.algorithm == Algorithm::Msharkf.code()));
    assert!(
        a.iter()
            .all(|s| s.gyr.iter().chain(&s.acc).all(|v| v.is_finite()))
    );
    // at rest, gravity on z
    let mean_z = a.iter().map(|s| s.acc[2]).sum::<f64>() / a.len() as f64;
    assert!((mean_z - 9.81).abs() < 0.2, "mean acc z {mean_z}");

    let late_client = inst.client()?;
    let mut late = late_client.subscribe_filtered()?;
    let b = take(&mut late, 100, Duration::from_secs(10))?;
    assert_contiguous(&b.iter().map(|s| s.seq).collect::<Vec<_>>());
    assert!(b[0].seq > a[0].seq, "the late client joined mid-stream");
    assert_eq!(b[0].session, a[0].session);
    // the first client kept receiving without loss meanwhile
    let more = take(&mut first, 100, Duration::from_secs(10))?;
    assert_eq!(more[0].seq, a[a.len() - 1].seq + 1);
    assert_eq!(first.stats().missed, 0);
    Ok(())
}

#[test]
fn filter_none_passes_raw_values_through_exactly() -> Result<()> {
    let inst = Instance::new("")?;
    let client = inst.client()?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let _driver = inst.spawn(
        "mti-driver",
        &["--rate", "100", "--seed", "5", "--profile", "drone"],
    )?;
    let _filter = inst.spawn("mti-filter", &["--algorithm", "none"])?;
    let f: Vec<FilteredImuSample> = take(&mut filtered, 50, Duration::from_secs(20))?;
    let r: Vec<RawImuSample> = take(&mut raw, 400, Duration::from_secs(20))?;
    let mut matched = 0;
    for fs in &f {
        if let Some(rs) = r.iter().find(|rs| rs.seq == fs.seq) {
            assert_eq!(fs.gyr, rs.gyr);
            assert_eq!(fs.acc, rs.acc);
            assert_eq!(fs.mag, rs.mag);
            assert_eq!(fs.stamp_ns, rs.stamp_ns);
            assert_eq!(fs.raw_publish_ns, rs.publish_ns);
            assert!(fs.publish_ns >= rs.publish_ns);
            assert_eq!(fs.algorithm, Algorithm::None.code());
            matched += 1;
        }
    }
    assert!(matched >= 40, "only {matched} samples matched by seq");
    Ok(())
}

#[test]
fn a_driver_restart_is_a_new_session_for_filter_and_clients() -> Result<()> {
    let inst = Instance::new("")?;
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let mut driver = inst.spawn("mti-driver", &["--rate", "200", "--seed", "1"])?;
    let mut filter = inst.spawn("mti-filter", &[])?;
    let before = take(&mut sub, 100, Duration::from_secs(20))?;
    driver.signal(libc::SIGTERM);
    assert_eq!(driver.wait_exit(Duration::from_secs(2))?, Some(0));
    let _driver2 = inst.spawn("mti-driver", &["--rate", "200", "--seed", "2"])?;
    // skip what was still queued from the first session
    let deadline = Instant::now() + Duration::from_secs(20);
    let first_new = loop {
        anyhow::ensure!(
            Instant::now() < deadline,
            "no sample of a new session arrived"
        );
        if let Some(s) = sub.recv_timeout(Duration::from_millis(500))?
            && s.session != before[0].session
        {
            break (*s, s.new_session);
        }
    };
    let (s, new_session) = first_new;
    assert!(new_session);
    assert_eq!(s.flags & flag::RESET, flag::RESET, "flags {:#x}", s.flags);
    assert_eq!(
        s.flags & flag::NEW_SESSION,
        flag::NEW_SESSION,
        "flags {:#x}",
        s.flags
    );
    assert!(
        s.seq < 20,
        "the new session starts near seq 0, got {}",
        s.seq
    );
    let after = take(&mut sub, 100, Duration::from_secs(10))?;
    assert_contiguous(&[vec![s.seq], after.iter().map(|s| s.seq).collect()].concat());
    assert_eq!(sub.stats().sessions, 2);
    // the filter process never restarted
    assert!(
        filter.wait_exit(Duration::from_millis(10)).is_err(),
        "mti-filter exited"
    );
    Ok(())
}

#[test]
fn mti_echo_json_prints_the_design_field_names() -> Result<()> {
    let inst = Instance::new("")?;
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let _driver = inst.spawn("mti-driver", &["--rate", "200", "--seed", "3"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    take(&mut sub, 1, Duration::from_secs(20))?;
    let out = std::process::Command::new(mti_tests::bin("mti"))
        .args(["echo", "filtered", "--count", "5", "--json", "--config"])
        .arg(&inst.config_path)
        .output()?;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout)?;
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5, "{text}");
    let mut last_seq = None;
    for line in lines {
        let v: serde_json::Value = serde_json::from_str(line)?;
        for key in FilteredImuSample::DESIGN_FIELDS {
            assert!(v.get(key).is_some(), "no `{key}` in {line}");
        }
        assert_eq!(v["algorithm"], "msharkf");
        assert_eq!(v["alpha"].as_array().map(Vec::len), Some(6));
        assert!(
            v["r_hat"][0].as_f64().is_some_and(|r| r > 0.0),
            "r_hat filled: {line}"
        );
        let seq = v["seq"].as_u64().unwrap_or(0);
        if let Some(prev) = last_seq {
            assert_eq!(seq, prev + 1);
        }
        last_seq = Some(seq);
    }
    Ok(())
}
