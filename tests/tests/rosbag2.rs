//! A rosbag2 bag of `sensor_msgs/msg/Imu`, as a ROS 2 IMU driver records it, written by the
//! PyPI `rosbags` package from our own recording's `raw` values: `mti allan`, `mti-filter
//! offline` and the replay stream read it with the same results as our recording (issue 16,
//! acceptance 3, second half).

use anyhow::{Context, Result, bail, ensure};
use mti_recording::{read, stream_raw};
use mti_tests::{Instance, bin};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Whether python3 can import `modules`; outside CI a missing one skips the test.
fn python_has(modules: &str) -> Result<bool> {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok && std::env::var_os("CI").is_some() {
        bail!("python3 cannot import {modules}: pip install -r tests/requirements.txt");
    }
    Ok(ok)
}

fn run(inst: &Instance, program: &str, args: &[&str]) -> Result<String> {
    let out = Command::new(bin(program))
        .arg("--config")
        .arg(&inst.config_path)
        .args(args)
        .output()?;
    ensure!(
        out.status.success(),
        "{program} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The one `.mcap` file of a rosbag2 folder.
fn bag_file(dir: &Path) -> Result<PathBuf> {
    std::fs::read_dir(dir)?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .with_context(|| format!("no .mcap in {}", dir.display()))
}

#[test]
fn a_rosbags_imu_bag_goes_through_allan_offline_and_replay_like_our_recording() -> Result<()> {
    if !python_has("rosbags, mcap, numpy")? {
        eprintln!(
            "SKIPPED: python3 cannot import rosbags, mcap and numpy (pip install -r tests/requirements.txt)"
        );
        return Ok(());
    }
    // a device clock that keeps time with the host's: the bag's header stamps then give the
    // filter the same sample intervals our recording's device counter gives it
    let inst = Instance::new("[driver]\nrate = 200.0\nclock_drift_ppm = 0.0\n")?;
    let ours = inst.dir().join("ours.mcap");
    run(
        &inst,
        "mti-driver",
        &[
            "simulate",
            "--output",
            &ours.display().to_string(),
            "--duration",
            "60",
        ],
    )?;
    let bag_dir = inst.dir().join("bag");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/rosbag2_from_mcap.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&ours)
        .arg(&bag_dir)
        .output()?;
    ensure!(
        out.status.success(),
        "rosbag2_from_mcap.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    ensure!(
        bag_dir.join("metadata.yaml").is_file(),
        "no rosbag2 metadata.yaml"
    );
    let bag = bag_file(&bag_dir)?;

    // the reader takes the bag's Imu channel as raw: the same values and stamps, seq from 0
    let a = read(&ours, None)?.raw;
    let b = read(&bag, None)?.raw;
    assert_eq!(a.len(), 12_000);
    assert_eq!(b.len(), a.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            (x.seq, x.stamp_ns, x.gyr, x.acc),
            (y.seq, y.stamp_ns, y.gyr, y.acc)
        );
    }
    let streamed: Vec<_> = stream_raw(&bag, None)?
        .collect::<Result<Vec<_>, _>>()?
        .concat();
    assert_eq!(streamed, b, "the replay stream reads what read() reads");

    // mti allan: the same analysis, line for line
    let allan_ours = run(
        &inst,
        "mti",
        &["allan", &ours.display().to_string(), "--json"],
    )?;
    let allan_bag = run(
        &inst,
        "mti",
        &["allan", &bag.display().to_string(), "--json"],
    )?;
    assert_eq!(allan_ours.lines().count(), 6, "{allan_ours}");
    assert_eq!(allan_bag, allan_ours);

    // mti-filter offline: the same filtered samples
    let (fo, fb) = (
        inst.dir().join("f-ours.mcap"),
        inst.dir().join("f-bag.mcap"),
    );
    for (input, output) in [(&ours, &fo), (&bag, &fb)] {
        run(
            &inst,
            "mti-filter",
            &[
                "offline",
                "--input",
                &input.display().to_string(),
                "--output",
                &output.display().to_string(),
            ],
        )?;
    }
    let (x, y) = (read(&fo, None)?.filtered, read(&fb, None)?.filtered);
    assert_eq!(x.len(), a.len());
    assert_eq!(y.len(), x.len());
    // (a ROS 2 bag has no device clock: the filter's sample interval is the header stamps'
    // in whole 100 µs ticks, equal here to the device's)
    for (p, q) in x.iter().zip(&y) {
        assert_eq!(
            (p.seq, p.stamp_ns, p.gyr, p.acc, p.alpha, p.r_hat),
            (q.seq, q.stamp_ns, q.gyr, q.acc, q.alpha, q.r_hat)
        );
    }
    Ok(())
}

#[test]
fn rosbags_opens_mti_record_ros2_output_with_types_counts_and_stamps() -> Result<()> {
    if !python_has("rosbags")? {
        eprintln!("SKIPPED: python3 cannot import rosbags (pip install -r tests/requirements.txt)");
        return Ok(());
    }
    let inst = Instance::new("[driver]\nrate = 200.0\n")?;
    let _driver = inst.spawn("mti-driver", &["--seed", "4"])?;
    let _filter = inst.spawn("mti-filter", &[])?;
    let bag = inst.dir().join("bag");
    run(
        &inst,
        "mti",
        &[
            "record",
            "--ros2",
            "-o",
            &bag.display().to_string(),
            "--duration",
            "3",
        ],
    )?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_rosbag2.py");
    let out = Command::new("python3").arg(&script).arg(&bag).output()?;
    ensure!(
        out.status.success(),
        "check_rosbag2.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let mut total = 0;
    for topic in ["/imu/data_raw", "/imu/data"] {
        let t = &v["topics"][topic];
        assert_eq!(t["type"], "sensor_msgs/msg/Imu", "{topic}");
        let stamps: Vec<u64> = t["stamps"]
            .as_array()
            .context("stamps")?
            .iter()
            .filter_map(|x| x.as_u64())
            .collect();
        let n = stamps.len() as u64;
        assert_eq!(t["count_metadata"].as_u64(), Some(n), "{topic}: counts");
        assert!(n >= 400, "{topic}: only {n} messages in 3 s at 200 Hz");
        total += n;
        // header stamps: the samples' instants on the wall clock, rising, 5 ms apart on
        // average, equal to the log times
        let log: Vec<u64> = t["log_times"]
            .as_array()
            .context("log times")?
            .iter()
            .filter_map(|x| x.as_u64())
            .collect();
        assert_eq!(log, stamps, "{topic}: log times");
        assert!(
            stamps.windows(2).all(|w| w[1] > w[0]),
            "{topic}: stamps not rising"
        );
        let mean = (stamps[stamps.len() - 1] - stamps[0]) as f64 / (n - 1) as f64;
        assert!(
            (mean - 5e6).abs() < 2.5e5,
            "{topic}: mean spacing {mean} ns"
        );
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)?
            .as_nanos() as u64;
        assert!(
            now.abs_diff(stamps[0]) < 600_000_000_000,
            "{topic}: not a wall-clock stamp"
        );
        assert_eq!(t["qos"][0]["reliability"], 1);
        assert_eq!(t["qos"][0]["durability"], 2);
    }
    assert_eq!(v["message_count"].as_u64(), Some(total));
    // our own reader takes the bag's first Imu channel as raw: the same values rosbags decoded
    let file = bag_file(&bag)?;
    let ours = read(&file, None)?.raw;
    let gyr = v["topics"]["/imu/data_raw"]["gyr"]
        .as_array()
        .context("gyr")?;
    assert_eq!(ours.len(), gyr.len());
    for (s, g) in ours.iter().zip(gyr) {
        let g: Vec<f64> = g
            .as_array()
            .context("gyr")?
            .iter()
            .filter_map(|x| x.as_f64())
            .collect();
        assert_eq!(s.gyr.to_vec(), g);
    }
    Ok(())
}
