//! `mti record -o FILE.mcap [--duration S] [--topics raw,filtered]`: records the live topics
//! (and `imu`, derived from `raw`) into an MCAP file with zstd chunks, finished properly on
//! Ctrl-C / SIGTERM or at `--duration`.

use crate::common::{Common, stop_flag};
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget};
use mti_driver::config::DriverConfig;
use mti_recording::{ImuCovariance, Recorder};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Arguments of `mti record`.
#[derive(Debug, Args)]
pub(crate) struct RecordArgs {
    /// The MCAP file to write.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C / SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Topics to record, comma separated: raw, filtered.
    #[arg(long, value_delimiter = ',', default_value = "raw,filtered")]
    topics: Vec<mti_schemas::names::Topic>,
    /// Write a rosbag2 bag instead (OUTPUT is its folder): `sensor_msgs/msg/Imu` CDR on
    /// /imu/data_raw and /imu/data, profile ros2, offered QoS, metadata.yaml.
    #[arg(long)]
    ros2: bool,
}

/// Runs `mti record`.
pub(crate) fn run(common: &Common, args: RecordArgs) -> Result<()> {
    use mti_schemas::names::Topic;
    let file = common.file()?;
    let driver: DriverConfig = file.section("driver")?;
    if let Some(s) = args.duration {
        mti_schemas::config::check_range("command line", "--duration", s, 1e-3, 1e9)?;
    }
    if args.ros2 {
        return record_ros2(common, &args, &driver);
    }
    let client = crate::common::client(common)?;
    let want_raw = args.topics.contains(&Topic::Raw);
    let want_filtered = args.topics.contains(&Topic::Filtered);
    let device_info = client.subscribe_device_info()?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    // a recording keeps the stream as published, non-finite values included
    raw.set_reject_invalid(false);
    filtered.set_reject_invalid(false);
    let stop = stop_flag()?;
    let cov = ImuCovariance::from_density(
        driver.noise.gyr.noise_density,
        driver.noise.acc.noise_density,
        driver.rate,
    );
    let mut meta = BTreeMap::new();
    meta.insert("recorded_by".to_owned(), "mti record".to_owned());
    meta.insert("rate_hz".to_owned(), driver.rate.to_string());
    let mut rec = Recorder::create(&args.output, &common.device, cov, &meta)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    let until = args
        .duration
        .map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut described: Option<BTreeMap<String, String>> = None;
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        mti_client::wait_any(&[&raw, &filtered], Duration::from_millis(50))?;
        if let Some(info) = device_info.latest()? {
            note_device(&mut rec, &mut described, &info, &args.output)?;
        }
        for s in raw.drain() {
            let s = s?;
            if want_raw {
                rec.raw(&s)?;
            }
        }
        for s in filtered.drain() {
            let s = s?;
            if want_filtered {
                rec.filtered(&s)?;
            }
        }
        let c = rec.counts();
        bar.set_message(format!("raw {}  filtered {}", c.raw, c.filtered));
        bar.tick();
    }
    bar.finish_and_clear();
    if described.is_none() {
        tracing::warn!(
            "{}: no device information arrived from the driver (mti/{}/device): the recording names no device id",
            args.output.display(),
            common.device
        );
    }
    let counts = rec
        .finish()
        .with_context(|| format!("finishing {}", args.output.display()))?;
    let (r, f) = (raw.stats(), filtered.stats());
    eprintln!(
        "{}: raw {} filtered {} imu {} messages; missed raw {} filtered {}; sessions {}",
        args.output.display(),
        counts.raw,
        counts.filtered,
        counts.imu,
        r.missed,
        f.missed,
        r.sessions.max(f.sessions)
    );
    if r.missed + f.missed > 0 {
        tracing::warn!(
            raw = r.missed,
            filtered = f.missed,
            "samples were missed while recording"
        );
    }
    Ok(())
}

/// `mti record --ros2`: the topics as a rosbag2 bag.
fn record_ros2(common: &Common, args: &RecordArgs, driver: &DriverConfig) -> Result<()> {
    use mti_recording::rosbag2::{Ros2Recorder, Ros2Topics};
    use mti_schemas::names::Topic;
    let client = crate::common::client(common)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    raw.set_reject_invalid(false);
    filtered.set_reject_invalid(false);
    let stop = stop_flag()?;
    let cov = ImuCovariance::from_density(
        driver.noise.gyr.noise_density,
        driver.noise.acc.noise_density,
        driver.rate,
    );
    let frame = format!("{}_imu", common.device);
    let mut rec = Ros2Recorder::create(&args.output, Ros2Topics::default(), &frame, cov)
        .with_context(|| format!("creating the bag {}", args.output.display()))?;
    let until = args
        .duration
        .map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let (want_raw, want_filtered) = (
        args.topics.contains(&Topic::Raw),
        args.topics.contains(&Topic::Filtered),
    );
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        mti_client::wait_any(&[&raw, &filtered], Duration::from_millis(50))?;
        for s in raw.drain() {
            let s = s?;
            if want_raw {
                rec.raw(&s)?;
            }
        }
        for s in filtered.drain() {
            let s = s?;
            if want_filtered {
                rec.filtered(&s)?;
            }
        }
    }
    let [r, f] = rec
        .finish()
        .with_context(|| format!("finishing {}", args.output.display()))?;
    let (rs, fs) = (raw.stats(), filtered.stats());
    eprintln!(
        "{}: rosbag2 bag, /imu/data_raw {r} /imu/data {f} messages; missed raw {} filtered {}",
        args.output.display(),
        rs.missed,
        fs.missed
    );
    Ok(())
}

/// Writes the driver's device information into the recording's metadata when it is new or
/// has changed (another device after a reconnect), and logs it. Information that does not
/// decode is logged and skipped: it came from another process.
fn note_device(
    rec: &mut Recorder,
    described: &mut Option<BTreeMap<String, String>>,
    info: &mti_schemas::device_info::DeviceInfo,
    output: &std::path::Path,
) -> Result<()> {
    let meta = match info.metadata() {
        Ok(m) => m,
        Err(e) => {
            tracing::warn!(error = %e, "device information skipped");
            return Ok(());
        }
    };
    if described.as_ref() == Some(&meta) {
        return Ok(());
    }
    tracing::info!(
        device_id = meta.get("device_id").map_or("?", String::as_str),
        product_code = meta.get("product_code").map_or("?", String::as_str),
        "recording the device information"
    );
    rec.add_metadata(&meta)
        .with_context(|| format!("writing the device information to {}", output.display()))?;
    *described = Some(meta);
    Ok(())
}
