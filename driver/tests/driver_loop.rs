//! The driver's loop runs in-process (issue 15): `Driver::run` over the simulator in an
//! isolated iceoryx2 instance publishes every sample, and its final counters on
//! `mti/<device>/stats` are what it returns.

use mti_driver::config::DriverConfig;
use mti_driver::run::Driver;
use mti_driver::sim::SimConfig;
use mti_driver::source::sim::SimSource;
use mti_schemas::RawImuSample;
use mti_schemas::config::TransportConfig;
use mti_schemas::names::{Topic, stats_service_name};
use mti_schemas::stats::DriverStats;
use mti_transport::{Delivery, StatsSubscriber, create_node, iceoryx_config, open_topic};
use std::sync::atomic::AtomicBool;

/// Removes the instance's files in `/dev/shm` however the test ends.
struct ShmGuard(String);

impl Drop for ShmGuard {
    fn drop(&mut self) {
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.0) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

#[test]
fn the_loop_publishes_every_sample_and_its_final_counters() -> Result<(), Box<dyn std::error::Error>>
{
    let dir = tempfile::tempdir()?;
    let transport = TransportConfig {
        prefix: format!("mtid{}_", std::process::id()),
        root_path: format!("{}/iox2/", dir.path().display()),
    };
    let _guard = ShmGuard(transport.prefix.clone());
    let config = iceoryx_config(&transport)?;
    let node = create_node(&config, "driver-loop-test")?;
    // a consumer first: the raw topic and the counters
    let raw = open_topic::<RawImuSample>(&node, "imu0", Topic::Raw)?;
    let subscriber = raw.data.subscriber_builder().buffer_size(256).create()?;
    let stats = StatsSubscriber::create(&node, &stats_service_name("imu0"))?;

    let driver_config = DriverConfig {
        rate: 1000.0,
        ..DriverConfig::default()
    };
    let mut driver = Driver::new(&node, "imu0", driver_config.clone(), Delivery::RealTime)?;
    // the topics are claimed: a second driver for the device is refused
    let second = Driver::new(&node, "imu0", driver_config.clone(), Delivery::RealTime);
    assert!(
        second.as_ref().is_err_and(|e| e.is_taken()),
        "a second driver was not refused: {:?}",
        second.err()
    );
    let mut source = SimSource::new(
        &SimConfig {
            rate_hz: driver_config.rate,
            seed: 3,
            profile: driver_config.profile,
            noise: driver_config.noise,
        },
        0.0,
    );
    let stop = AtomicBool::new(false);
    let final_stats = driver.run(&mut source, &stop, Some(50))?;

    let mut seqs = Vec::new();
    while let Some(s) = subscriber.receive()? {
        assert_eq!(s.payload().session, driver.session());
        seqs.push(s.payload().seq);
    }
    assert_eq!(seqs, (0..50).collect::<Vec<u64>>());
    assert_eq!(final_stats.published, 50);
    assert_eq!(final_stats.sessions, 1);
    assert_eq!(final_stats.stopped, 1);
    assert_eq!(final_stats.session, driver.session());
    let sent = stats.latest()?.ok_or("no counters on mti/imu0/stats")?;
    assert_eq!(sent.stopped, 1, "{sent:?}");
    assert_eq!(
        DriverStats {
            stamp_ns: 0,
            ..sent
        },
        DriverStats {
            stamp_ns: 0,
            ..final_stats
        }
    );
    Ok(())
}
