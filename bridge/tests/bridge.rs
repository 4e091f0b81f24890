//! The bridge as real processes: two isolated iceoryx2 instances joined only by zenoh on
//! loopback (peer mode, explicit endpoints, no multicast scouting), and an independent ROS 2
//! subscriber (PyPI `eclipse-zenoh` + `rosbags`) reading the rmw_zenoh topics.

use anyhow::{Context, Result, bail, ensure};
use mti_client::{Received, Subscription};
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_tests::{Instance, Proc};
use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// A free TCP port on loopback (bound, read, released).
fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// `[bridge]` of one side: peer mode, listen on `listen`, connect to `connect`, no scouting.
fn bridge_toml(role: &str, listen: u16, connect: u16, extra: &str) -> String {
    format!(
        "[bridge]\nrole = \"{role}\"\nmode = \"peer\"\nlisten = [\"{}\"]\nconnect = [\"{}\"]\nmulticast_scouting = false\n{extra}",
        endpoint(listen),
        endpoint(connect)
    )
}

/// How long the lossless phase of the two-host test runs: `MTI_BRIDGE_TEST_SECS` (60 for the
/// acceptance run), 10 s by default so that CI stays short.
fn lossless_secs() -> u64 {
    std::env::var("MTI_BRIDGE_TEST_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10)
}

/// Waits up to `timeout` for the first sample of `sub`.
fn first<T: mti_client::ImuSample>(
    sub: &mut Subscription<T>,
    timeout: Duration,
) -> Result<Received<T>> {
    match sub.recv_timeout(timeout)? {
        Some(s) => Ok(s),
        None => bail!("no sample on {} within {timeout:?}", sub.service_name()),
    }
}

/// Drains `sub` until it has been quiet for `quiet` (the bridge is down), at most `limit`.
fn until_quiet<T: mti_client::ImuSample>(
    sub: &mut Subscription<T>,
    quiet: Duration,
    limit: Duration,
) -> Result<Option<u64>> {
    let deadline = Instant::now() + limit;
    let mut last = None;
    while Instant::now() < deadline {
        match sub.recv_timeout(quiet)? {
            Some(s) => last = Some(s.seq()),
            None => return Ok(last),
        }
    }
    bail!("{} never went quiet", sub.service_name())
}

/// Restarts a bridge and returns how long the far consumer waited for its next sample, and
/// that sample's gap.
fn restart_and_recover(
    sub: &mut Subscription<RawImuSample>,
    respawn: impl FnOnce() -> Result<Proc>,
) -> Result<(Proc, Duration, u64, bool, u64, u64)> {
    let t0 = Instant::now();
    let proc = respawn()?;
    let s = first(sub, Duration::from_secs(10))?;
    Ok((
        proc,
        t0.elapsed(),
        s.missed_before,
        s.new_session,
        s.seq,
        s.session,
    ))
}

#[test]
fn a_far_consumer_gets_every_sample_and_sees_bridge_restarts_as_gaps() -> Result<()> {
    let (pa, pb) = (free_port()?, free_port()?);
    let near = Instance::new(&bridge_toml("export", pa, pb, "ros2 = false\n"))?;
    let far = Instance::new(&bridge_toml("import", pb, pa, ""))?;
    assert_ne!(near.transport, far.transport);

    // consumers with the longest queue, so that a stall of this test thread loses nothing
    let deep = mti_schemas::config::ClientConfig {
        buffer_size: mti_transport::MAX_BUFFER_SIZE,
        ..Default::default()
    };
    let near_client = mti_client::Client::with_config("imu0", &near.transport, &deep)?;
    let far_client = mti_client::Client::with_config("imu0", &far.transport, &deep)?;
    let mut local = near_client.subscribe_raw()?;
    let mut remote = far_client.subscribe_raw()?;
    let mut remote_filtered = far_client.subscribe_filtered()?;
    let remote_info = far_client.subscribe_device_info()?;
    let local_info = near_client.subscribe_device_info()?;

    let _driver = near.spawn("mti-driver", &["--rate", "1000", "--seed", "3"])?;
    let _filter = near.spawn("mti-filter", &[])?;
    let mut export = near.spawn("mti-bridge", &[])?;
    let mut import = far.spawn("mti-bridge", &[])?;

    // both sides running: from the far consumer's first sample on, compare for the duration
    let start = first(&mut remote, Duration::from_secs(20)).with_context(|| {
        format!(
            "export log:\n{}\nimport log:\n{}",
            export.log_text(),
            import.log_text()
        )
    })?;
    let (session, from) = (start.session, start.seq);
    drop(start);
    let mut remote_seqs = vec![from];
    let mut local_seqs = Vec::new();
    let mut filtered_seqs = Vec::new();
    let until = Instant::now() + Duration::from_secs(lossless_secs());
    while Instant::now() < until {
        mti_client::wait_any(&[&local, &remote], Duration::from_millis(100))?;
        for s in local.drain() {
            let s = s?;
            if s.seq >= from {
                local_seqs.push(s.seq);
            }
        }
        for s in remote.drain() {
            remote_seqs.push(s?.seq);
        }
        for s in remote_filtered.drain() {
            filtered_seqs.push(s?.seq);
        }
    }
    // let the far side catch up with what the near side saw
    let last_local = *local_seqs
        .last()
        .context("the local consumer got nothing")?;
    let catch_up = Instant::now() + Duration::from_secs(5);
    while remote_seqs.last() < Some(&last_local) && Instant::now() < catch_up {
        if let Some(s) = remote.recv_timeout(Duration::from_millis(100))? {
            remote_seqs.push(s.seq);
        }
    }
    for s in local.drain() {
        let s = s?;
        if s.seq > last_local {
            local_seqs.push(s.seq);
        }
    }
    let n = remote_seqs
        .iter()
        .position(|&s| s == last_local)
        .context("the far side never got the local consumer's last sample")?
        + 1;
    let min_expected = (lossless_secs() * 1000 * 9 / 10) as usize;
    assert!(
        n >= min_expected,
        "only {n} samples in {} s at 1000 Hz",
        lossless_secs()
    );
    let local_from = local_seqs
        .iter()
        .position(|&s| s == from)
        .context("the local consumer missed the far side's first sample")?;
    let gaps = |v: &[u64]| -> Vec<(u64, u64)> {
        v.windows(2)
            .filter(|w| w[1] != w[0] + 1)
            .map(|w| (w[0], w[1]))
            .take(10)
            .collect()
    };
    assert_eq!(
        gaps(&remote_seqs[..n]),
        [],
        "far side: seq jumps (first ten), local side {:?}",
        gaps(&local_seqs)
    );
    assert!(
        remote_seqs[..n] == local_seqs[local_from..local_from + n],
        "the far consumer's stream differs from the local one's"
    );
    let (ls, rs) = (local.stats(), remote.stats());
    assert_eq!(
        (rs.missed, rs.sessions, rs.backwards),
        (0, 1, 0),
        "far {rs:?}"
    );
    assert_eq!(
        (ls.missed, ls.sessions),
        (rs.missed, rs.sessions),
        "local {ls:?}"
    );
    assert!(
        filtered_seqs.len() > n / 2,
        "filtered: {} samples",
        filtered_seqs.len()
    );
    assert_eq!(remote_filtered.stats().missed, 0);
    // the device information crossed too, unchanged
    let info = remote_info
        .latest()?
        .context("no device information on the far side")?;
    let here = local_info
        .latest()?
        .context("no device information on the near side")?;
    assert_eq!(info.session, session);
    assert_eq!(info.metadata()?, here.metadata()?);
    assert!(!info.metadata()?.is_empty());

    // the export bridge dies: a gap in the same session, recovery within 2 s of its restart
    export.signal(libc::SIGKILL);
    export.wait_exit(Duration::from_secs(5))?;
    let before = until_quiet(
        &mut remote,
        Duration::from_millis(300),
        Duration::from_secs(10),
    )?;
    let (export2, took, missed, new_session, seq, s_session) =
        restart_and_recover(&mut remote, || Ok(near.spawn("mti-bridge", &[])?))?;
    eprintln!("export restart: first far sample {took:?} after the restart, {missed} missed");
    assert!(took < Duration::from_secs(2), "recovery took {took:?}");
    assert!(missed > 0 && !new_session && s_session == session);
    if let Some(b) = before {
        assert_eq!(
            missed,
            seq - b - 1,
            "the gap is what the far side did not get"
        );
    }
    let _export = export2;

    // the import bridge dies: the far consumer follows the new publisher, again with a gap
    import.signal(libc::SIGKILL);
    import.wait_exit(Duration::from_secs(5))?;
    let before = until_quiet(
        &mut remote,
        Duration::from_millis(300),
        Duration::from_secs(10),
    )?;
    let (_import, took, missed, new_session, seq, s_session) =
        restart_and_recover(&mut remote, || Ok(far.spawn("mti-bridge", &[])?))?;
    eprintln!("import restart: first far sample {took:?} after the restart, {missed} missed");
    assert!(took < Duration::from_secs(2), "recovery took {took:?}");
    assert!(missed > 0 && !new_session && s_session == session);
    if let Some(b) = before {
        assert_eq!(missed, seq - b - 1);
    }
    // and the stream goes on without loss
    let mut last = seq;
    for _ in 0..500 {
        let s = first(&mut remote, Duration::from_secs(2))?;
        assert_eq!(s.seq, last + 1);
        last = s.seq;
    }
    assert_eq!(remote.stats().sessions, 1);
    Ok(())
}

/// Whether python3 can import the packages; outside CI a missing one skips the test.
fn python_has(modules: &str) -> Result<bool> {
    let ok = std::process::Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok && std::env::var_os("CI").is_some() {
        bail!(
            "python3 cannot import {modules}: .ci/run must pip-install eclipse-zenoh and rosbags"
        );
    }
    Ok(ok)
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default()
}

fn diag(d: f64, first: f64) -> Vec<f64> {
    (0..9)
        .map(|i| {
            if i == 0 {
                first
            } else if i % 4 == 0 {
                d
            } else {
                0.0
            }
        })
        .collect()
}

#[test]
fn an_independent_ros2_subscriber_sees_rmw_zenoh_topics_with_our_values() -> Result<()> {
    if !python_has("zenoh, rosbags")? {
        eprintln!(
            "SKIPPED: python3 cannot import zenoh and rosbags (pip install eclipse-zenoh rosbags)"
        );
        return Ok(());
    }
    let port = free_port()?;
    let inst = Instance::new(&format!(
        "[driver]\nrate = 200.0\n[bridge]\nmode = \"peer\"\nlisten = [\"{}\"]\nmulticast_scouting = false\n\
         domain_id = 7\nnamespace = \"/robot1\"\nframe_id = \"imu_link\"\n",
        endpoint(port)
    ))?;
    let client = inst.client()?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let _driver = inst.spawn("mti-driver", &["--seed", "9"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    let bridge = inst.spawn("mti-bridge", &[])?;
    first(&mut raw, Duration::from_secs(20))?;

    let topics = [
        "/robot1/imu/data_raw",
        "/robot1/imu/data",
        "/robot1/imu/mag",
        "/robot1/imu/temperature",
    ];
    let out = inst.dir().join("ros2.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/ros2_subscriber.py");
    let count = 100;
    let mut py = std::process::Command::new("python3")
        .arg(&script)
        .args(["--connect", &endpoint(port), "--domain", "7"])
        .args(["--count", &count.to_string(), "--topics", &topics.join(",")])
        .arg("--out")
        .arg(&out)
        .spawn()?;
    // what iceoryx2 carried meanwhile, by the exact rate of turn (unique per sample)
    let mut raws: HashMap<[u64; 3], RawImuSample> = HashMap::new();
    let mut filts: HashMap<[u64; 3], FilteredImuSample> = HashMap::new();
    let key = |g: [f64; 3]| g.map(f64::to_bits);
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = py.try_wait()? {
            break status;
        }
        ensure!(
            Instant::now() < deadline,
            "the Python subscriber did not finish"
        );
        mti_client::wait_any(&[&raw, &filtered], Duration::from_millis(20))?;
        for s in raw.drain() {
            let s = *s?;
            raws.insert(key(s.gyr), s);
        }
        for s in filtered.drain() {
            let s = *s?;
            filts.insert(key(s.gyr), s);
        }
    };
    ensure!(
        status.success(),
        "the Python subscriber failed ({status}); bridge log:\n{}",
        bridge.log_text()
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out)?)?;

    // liveliness: the node and one publisher per topic, in the namespace
    let tokens: Vec<String> = v["tokens"]
        .as_array()
        .context("tokens")?
        .iter()
        .filter_map(|t| t.as_str().map(str::to_owned))
        .collect();
    let node: Vec<_> = tokens
        .iter()
        .filter(|t| t.contains("/NN/") && t.ends_with("/%/%robot1/mti_bridge"))
        .collect();
    assert_eq!(node.len(), 1, "node tokens among {tokens:?}");
    assert!(node[0].starts_with("@ros2_lv/7/"));
    let imu_hash = "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b";
    assert_eq!(
        v["topics"]["/robot1/imu/data_raw"]["key"],
        format!("7/robot1/imu/data_raw/sensor_msgs::msg::dds_::Imu_/{imu_hash}")
    );
    assert_eq!(
        v["topics"]["/robot1/imu/data"]["key"],
        format!("7/robot1/imu/data/sensor_msgs::msg::dds_::Imu_/{imu_hash}")
    );
    let gids: Vec<_> = topics
        .iter()
        .map(|t| v["topics"][t]["gid"].clone())
        .collect();
    for (i, g) in gids.iter().enumerate() {
        assert!(!gids[..i].contains(g), "publishers share a gid");
    }

    // the values: what the independent decoder read equals what iceoryx2 carried
    let driver = mti_driver::config::DriverConfig {
        rate: 200.0,
        ..Default::default()
    };
    let var = mti_bridge::variances(&driver, 5.0e-5);
    let mut offset: Option<i128> = None;
    let mut by_stamp: HashMap<u64, RawImuSample> = HashMap::new();
    for m in v["topics"]["/robot1/imu/data_raw"]["messages"]
        .as_array()
        .context("raw messages")?
    {
        let gyr: [f64; 3] = f64s(&m["gyr"])
            .try_into()
            .map_err(|_| anyhow::anyhow!("gyr"))?;
        let s = raws
            .get(&key(gyr))
            .with_context(|| format!("no iceoryx2 raw sample with gyr {gyr:?}"))?;
        assert_eq!(f64s(&m["acc"]), s.acc);
        assert_eq!(m["frame_id"], "imu_link");
        assert_eq!(
            f64s(&m["gyr_covariance"]),
            diag(var.imu.gyr_var, var.imu.gyr_var)
        );
        assert_eq!(
            f64s(&m["acc_covariance"]),
            diag(var.imu.acc_var, var.imu.acc_var)
        );
        assert_eq!(
            f64s(&m["orientation_covariance"])[0],
            -1.0,
            "no orientation"
        );
        let stamp = m["stamp_ns"].as_u64().context("stamp")?;
        let d = i128::from(stamp) - i128::from(s.stamp_ns);
        // one wall-clock offset for the whole stream
        assert_eq!(*offset.get_or_insert(d), d, "stamp offset changed");
        by_stamp.insert(stamp, *s);
    }
    for m in v["topics"]["/robot1/imu/data"]["messages"]
        .as_array()
        .context("filtered messages")?
    {
        let gyr: [f64; 3] = f64s(&m["gyr"])
            .try_into()
            .map_err(|_| anyhow::anyhow!("gyr"))?;
        let s = filts
            .get(&key(gyr))
            .with_context(|| format!("no iceoryx2 filtered sample with gyr {gyr:?}"))?;
        assert_eq!(f64s(&m["acc"]), s.acc);
        let stamp = m["stamp_ns"].as_u64().context("stamp")?;
        assert_eq!(Some(i128::from(stamp) - i128::from(s.stamp_ns)), offset);
    }
    let mut matched = 0;
    for m in v["topics"]["/robot1/imu/mag"]["messages"]
        .as_array()
        .context("mag messages")?
    {
        let stamp = m["stamp_ns"].as_u64().context("stamp")?;
        if let Some(s) = by_stamp.get(&stamp) {
            assert_eq!(f64s(&m["mag"]), s.mag.map(|x| x * 5.0e-5));
            assert_eq!(f64s(&m["mag_covariance"])[4], var.mag_t2);
            matched += 1;
        }
    }
    for m in v["topics"]["/robot1/imu/temperature"]["messages"]
        .as_array()
        .context("temperature messages")?
    {
        let stamp = m["stamp_ns"].as_u64().context("stamp")?;
        if let Some(s) = by_stamp.get(&stamp) {
            assert_eq!(m["temperature"].as_f64(), Some(s.temperature));
            assert_eq!(m["variance"].as_f64(), Some(var.temperature_c2));
            matched += 1;
        }
    }
    // the four topics come from the same samples: most stamps meet
    assert!(
        matched > count,
        "only {matched} mag/temperature messages matched raw ones"
    );
    Ok(())
}

#[test]
fn mti_up_supervises_the_bridge_when_the_config_enables_it() -> Result<()> {
    let (pa, pb) = (free_port()?, free_port()?);
    let near = Instance::new(&bridge_toml(
        "export",
        pa,
        pb,
        "enabled = true\nros2 = false\n",
    ))?;
    let far = Instance::new(&bridge_toml("import", pb, pa, ""))?;
    let far_client = far.client()?;
    let mut remote = far_client.subscribe_raw()?;
    let up = near.spawn("mti", &["up", "--rate", "200", "--status-every", "0"])?;
    let _import = far.spawn("mti-bridge", &[])?;
    let s = first(&mut remote, Duration::from_secs(30))
        .with_context(|| format!("mti up log:\n{}", up.log_text()))?;
    let session = s.session;
    drop(s);
    let bridge = mti_tests::child_named(up.pid(), "mti-bridge")
        .context("mti up runs no mti-bridge child")?;
    // killed, it is restarted by mti up: the far side resumes with a gap in the same session
    // SAFETY: kill only sends a signal to the bridge, a child of the mti up we started.
    unsafe {
        libc::kill(bridge as libc::pid_t, libc::SIGKILL);
    }
    // (mti up restarts it within its 100 ms backoff: the stream need not go quiet)
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        ensure!(Instant::now() < deadline, "no gap within 10 s of the kill");
        let s = first(&mut remote, Duration::from_secs(10))?;
        assert!(!s.new_session && s.session == session);
        if s.missed_before > 0 {
            break;
        }
    }
    let again = mti_tests::child_named(up.pid(), "mti-bridge").context("no restarted bridge")?;
    assert_ne!(again, bridge);
    Ok(())
}
