//! `mti view` as real processes (issue 16, acceptance 4): a driver and a filter in an isolated
//! iceoryx2 instance, `mti view` serving them over the Foxglove WebSocket protocol on
//! loopback, and an independent client (PyPI `websockets`, CDR decoded by PyPI
//! `mcap-ros2-support` from the advertised schema text) that reads the advertisements,
//! subscribes and decodes the messages; their values are compared with what an mti-client
//! subscriber received from iceoryx2.

use anyhow::{Context, Result, bail, ensure};
use mti_client::{Received, Subscription};
use mti_schemas::time::{monotonic_ns, wall_ns};
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_tests::{Instance, Proc};
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// Whether python3 can import the client's packages; outside CI a missing one skips the test.
fn python_has(modules: &str) -> Result<bool> {
    let ok = std::process::Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok && std::env::var_os("CI").is_some() {
        bail!("python3 cannot import {modules}: .ci/run must pip-install tests/requirements.txt");
    }
    Ok(ok)
}

fn first<T: mti_client::ImuSample>(
    sub: &mut Subscription<T>,
    timeout: Duration,
) -> Result<Received<T>> {
    match sub.recv_timeout(timeout)? {
        Some(s) => Ok(s),
        None => bail!("no sample on {} within {timeout:?}", sub.service_name()),
    }
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn xyz(v: &Value) -> [f64; 3] {
    [&v["x"], &v["y"], &v["z"]].map(|c| c.as_f64().unwrap_or(f64::NAN))
}

fn diag(d: f64, first: f64) -> Vec<f64> {
    (0..9)
        .map(|i| match i {
            0 => first,
            4 | 8 => d,
            _ => 0.0,
        })
        .collect()
}

/// A ROS 2 header's stamp, ns since the epoch.
fn header_ns(m: &Value) -> Result<u64> {
    let st = &m["header"]["stamp"];
    Ok(st["sec"].as_u64().context("sec")? * 1_000_000_000
        + st["nanosec"].as_u64().context("nanosec")?)
}

/// Runs the independent client against `url` while collecting what `raw` and `filtered`
/// carry; returns its output and the samples by `seq`.
#[allow(clippy::type_complexity)]
fn run_client(
    dir: &Path,
    url: &str,
    topics: &[&str],
    count: usize,
    raw: &mut Subscription<RawImuSample>,
    filtered: &mut Subscription<FilteredImuSample>,
    server: &Proc,
) -> Result<(
    Value,
    HashMap<u64, RawImuSample>,
    HashMap<u64, FilteredImuSample>,
)> {
    let out = dir.join("foxglove.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/foxglove_client.py");
    let mut py = std::process::Command::new("python3")
        .arg(&script)
        .args(["--url", url, "--count", &count.to_string()])
        .args(["--topics", &topics.join(",")])
        .arg("--out")
        .arg(&out)
        .spawn()?;
    let (mut raws, mut filts) = (HashMap::new(), HashMap::new());
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = py.try_wait()? {
            break status;
        }
        if Instant::now() > deadline {
            let _ = py.kill();
            bail!(
                "the Foxglove client did not finish; server log:\n{}",
                server.log_text()
            );
        }
        mti_client::wait_any(&[&*raw, &*filtered], Duration::from_millis(20))?;
        for s in raw.drain() {
            let s = *s?;
            raws.insert(s.seq, s);
        }
        for s in filtered.drain() {
            let s = *s?;
            filts.insert(s.seq, s);
        }
    };
    ensure!(
        status.success(),
        "the Foxglove client failed ({status}); server log:\n{}",
        server.log_text()
    );
    Ok((serde_json::from_slice(&std::fs::read(&out)?)?, raws, filts))
}

#[test]
fn a_foxglove_client_gets_the_advertised_channels_and_the_published_samples() -> Result<()> {
    if !python_has("websockets, mcap_ros2")? {
        eprintln!(
            "SKIPPED: python3 cannot import websockets and mcap_ros2 (pip install websockets mcap-ros2-support)"
        );
        return Ok(());
    }
    let port = free_port()?;
    let inst = Instance::new(
        "[driver]\nrate = 200.0\n[bridge]\nnamespace = \"/robot1\"\nframe_id = \"imu_link\"\n",
    )?;
    let deep = mti_schemas::config::ClientConfig {
        buffer_size: mti_transport::MAX_BUFFER_SIZE,
        ..Default::default()
    };
    let client = mti_client::Client::with_config("imu0", &inst.transport, &deep)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let device_info = client.subscribe_device_info()?;
    let _driver = inst.spawn("mti-driver", &["--seed", "5"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    let view = inst.spawn("mti", &["view", "--port", &port.to_string()])?;
    first(&mut raw, Duration::from_secs(20))?;
    first(&mut filtered, Duration::from_secs(20))?;
    // this process's wall − monotonic offset, to check the log times' clock
    let wall_minus_mono = i128::from(wall_ns()) - i128::from(monotonic_ns());

    let topics = [
        "/mti/imu0/raw",
        "/mti/imu0/filtered",
        "/mti/imu0/device:2",
        "/robot1/imu/data_raw",
        "/robot1/imu/data",
        "/robot1/imu/mag",
        "/robot1/imu/temperature",
    ];
    let count = 60;
    let (v, raws, filts) = run_client(
        inst.dir(),
        &format!("ws://127.0.0.1:{port}"),
        &topics,
        count,
        &mut raw,
        &mut filtered,
        &view,
    )?;
    assert_eq!(v["server_name"], "mti-shm");

    // the advertisements: encodings and schemas
    let ch = |t: &str, k: &str| v["channels"][t][k].clone();
    assert_eq!(
        v["channels"].as_object().map(|o| o.len()),
        Some(topics.len())
    );
    for (t, enc, name, schema_enc) in [
        ("/mti/imu0/raw", "json", "mti.RawImuSample", "jsonschema"),
        (
            "/mti/imu0/filtered",
            "json",
            "mti.FilteredImuSample",
            "jsonschema",
        ),
        ("/mti/imu0/device", "json", "mti.DeviceInfo", "jsonschema"),
        (
            "/robot1/imu/data_raw",
            "cdr",
            "sensor_msgs/msg/Imu",
            "ros2msg",
        ),
        ("/robot1/imu/data", "cdr", "sensor_msgs/msg/Imu", "ros2msg"),
        (
            "/robot1/imu/mag",
            "cdr",
            "sensor_msgs/msg/MagneticField",
            "ros2msg",
        ),
        (
            "/robot1/imu/temperature",
            "cdr",
            "sensor_msgs/msg/Temperature",
            "ros2msg",
        ),
    ] {
        assert_eq!(
            (
                ch(t, "encoding"),
                ch(t, "schemaName"),
                ch(t, "schemaEncoding")
            ),
            (Value::from(enc), Value::from(name), Value::from(schema_enc)),
            "{t}"
        );
    }
    let schema = |t: &str| -> Result<Value> {
        Ok(serde_json::from_str(
            ch(t, "schema").as_str().context("schema")?,
        )?)
    };
    assert_eq!(
        schema("/mti/imu0/raw")?,
        serde_json::from_str::<Value>(mti_recording::RAW_SCHEMA)?
    );
    assert_eq!(
        schema("/mti/imu0/filtered")?,
        serde_json::from_str::<Value>(mti_recording::FILTERED_SCHEMA)?
    );
    let msgs = |t: &str| -> Result<Vec<Value>> {
        let a = v["messages"][t]
            .as_array()
            .with_context(|| format!("{t}: no messages"))?;
        ensure!(
            a.len() == count || t.ends_with("/device"),
            "{t}: {} messages",
            a.len()
        );
        Ok(a.clone())
    };

    // raw as JSON: every sample equal to iceoryx2's, in order, log time = stamp on the wall clock
    let mut offset: Option<i128> = None;
    let mut last_seq = None;
    for m in msgs("/mti/imu0/raw")? {
        let got: RawImuSample = serde_json::from_value(m["msg"].clone())?;
        let s = raws
            .get(&got.seq)
            .with_context(|| format!("seq {} not on iceoryx2", got.seq))?;
        assert_eq!(&got, s);
        if let Some(l) = last_seq {
            assert_eq!(got.seq, l + 1, "raw: a gap");
        }
        last_seq = Some(got.seq);
        let log = i128::from(m["log_time"].as_u64().context("log_time")?);
        let d = log - i128::from(s.stamp_ns);
        assert_eq!(
            *offset.get_or_insert(d),
            d,
            "one clock offset for the stream"
        );
    }
    let offset = offset.context("no raw messages")?;
    assert!(
        (offset - wall_minus_mono).abs() < 100_000_000,
        "log time is not the wall clock: offset {offset} ns, here {wall_minus_mono} ns"
    );
    for m in msgs("/mti/imu0/filtered")? {
        let got: FilteredImuSample = serde_json::from_value(m["msg"].clone())?;
        let s = filts
            .get(&got.seq)
            .with_context(|| format!("filtered seq {}", got.seq))?;
        assert_eq!(&got, s);
        assert_eq!(
            i128::from(m["log_time"].as_u64().context("log_time")?) - i128::from(s.stamp_ns),
            offset
        );
    }

    // the ROS 2 messages, decoded from the advertised schema: values of the same samples
    let driver = mti_driver::config::DriverConfig {
        rate: 200.0,
        ..Default::default()
    };
    let var = mti_bridge::variances(&driver, 5.0e-5);
    let sample_of = |m: &Value| -> Result<u64> {
        let stamp = header_ns(&m["msg"])?;
        assert_eq!(
            m["log_time"].as_u64(),
            Some(stamp),
            "log time = header stamp"
        );
        assert_eq!(m["msg"]["header"]["frame_id"], "imu_link");
        Ok((i128::from(stamp) - offset) as u64)
    };
    let raw_at = |stamp: u64| {
        raws.values()
            .find(|s| s.stamp_ns == stamp)
            .copied()
            .with_context(|| format!("no iceoryx2 raw sample stamped {stamp}"))
    };
    for m in msgs("/robot1/imu/data_raw")? {
        let s = raw_at(sample_of(&m)?)?;
        let msg = &m["msg"];
        assert_eq!(xyz(&msg["angular_velocity"]), s.gyr);
        assert_eq!(xyz(&msg["linear_acceleration"]), s.acc);
        assert_eq!(msg["orientation"]["w"].as_f64(), Some(1.0));
        assert_eq!(
            f64s(&msg["orientation_covariance"])[0],
            -1.0,
            "no orientation"
        );
        assert_eq!(
            f64s(&msg["angular_velocity_covariance"]),
            diag(var.imu.gyr_var, var.imu.gyr_var)
        );
        assert_eq!(
            f64s(&msg["linear_acceleration_covariance"]),
            diag(var.imu.acc_var, var.imu.acc_var)
        );
    }
    for m in msgs("/robot1/imu/data")? {
        let stamp = sample_of(&m)?;
        let s = filts
            .values()
            .find(|s| s.stamp_ns == stamp)
            .with_context(|| format!("no filtered sample stamped {stamp}"))?;
        assert_eq!(xyz(&m["msg"]["angular_velocity"]), s.gyr);
        assert_eq!(xyz(&m["msg"]["linear_acceleration"]), s.acc);
    }
    for m in msgs("/robot1/imu/mag")? {
        let s = raw_at(sample_of(&m)?)?;
        assert_eq!(xyz(&m["msg"]["magnetic_field"]), s.mag.map(|x| x * 5.0e-5));
        assert_eq!(f64s(&m["msg"]["magnetic_field_covariance"])[8], var.mag_t2);
    }
    for m in msgs("/robot1/imu/temperature")? {
        let s = raw_at(sample_of(&m)?)?;
        assert_eq!(m["msg"]["temperature"].as_f64(), Some(s.temperature));
        assert_eq!(m["msg"]["variance"].as_f64(), Some(var.temperature_c2));
    }

    // the device information: the driver's session and map
    let info = device_info
        .latest()?
        .context("no device information on iceoryx2")?;
    let dev = msgs("/mti/imu0/device")?;
    ensure!(!dev.is_empty(), "no device information on Foxglove");
    let session = raws.values().next().context("no raw sample")?.session;
    for m in dev {
        assert_eq!(m["msg"]["session"].as_u64(), Some(session));
        let map: std::collections::BTreeMap<String, String> =
            serde_json::from_value(m["msg"]["metadata"].clone())?;
        assert_eq!(map, info.metadata()?);
    }
    Ok(())
}

#[test]
fn an_export_bridge_with_view_enabled_serves_foxglove_too() -> Result<()> {
    if !python_has("websockets, mcap_ros2")? {
        eprintln!("SKIPPED: python3 cannot import websockets and mcap_ros2");
        return Ok(());
    }
    let port = free_port()?;
    let inst = Instance::new(&format!(
        "[driver]\nrate = 200.0\n[bridge]\nros2 = false\nlisten = [\"tcp/127.0.0.1:{}\"]\n\
         multicast_scouting = false\n[view]\nenabled = true\nport = {port}\nros2 = false\n",
        free_port()?
    ))?;
    let client = inst.client()?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let _driver = inst.spawn("mti-driver", &["--seed", "6"])?;
    let bridge = inst.spawn("mti-bridge", &[])?;
    first(&mut raw, Duration::from_secs(20))?;
    let (v, raws, _) = run_client(
        inst.dir(),
        &format!("ws://127.0.0.1:{port}"),
        &["/mti/imu0/raw"],
        20,
        &mut raw,
        &mut filtered,
        &bridge,
    )?;
    let a = v["messages"]["/mti/imu0/raw"]
        .as_array()
        .context("raw messages")?;
    assert_eq!(a.len(), 20);
    for m in a {
        let got: RawImuSample = serde_json::from_value(m["msg"].clone())?;
        assert_eq!(Some(&got), raws.get(&got.seq));
    }
    Ok(())
}
