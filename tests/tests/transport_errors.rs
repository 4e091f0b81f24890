//! The transport's errors keep iceoryx2's values (issue 15): a caller tells "incompatible
//! sample layout: rebuild every process" from "another process publishes" by variant, not by
//! text.

use anyhow::{Result, bail, ensure};
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use mti_client::ClientError;
use mti_schemas::RawImuSample;
use mti_schemas::names::Topic;
use mti_tests::Instance;
use mti_transport::{
    Delivery, OpenError, PortError, TopicPublisher, TransportError, create_node, iceoryx_config,
};

/// `RawImuSample` under its type name as a build with another layout has it: fewer fields,
/// another size.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("mti.RawImuSample.v1")]
#[repr(C)]
struct OldRawImuSample {
    seq: u64,
    session: u64,
    stamp_ns: u64,
    acc: [f64; 3],
    gyr: [f64; 3],
}

#[test]
fn a_sample_layout_of_another_build_is_told_by_variant() -> Result<()> {
    let inst = Instance::new("")?;
    let config = iceoryx_config(&inst.transport)?;
    let old = create_node(&config, "old-build")?;
    // a process of another build publishes `mti/imu0/raw` with its layout
    let _publisher =
        TopicPublisher::<OldRawImuSample>::create(&old, "imu0", Topic::Raw, Delivery::RealTime)?;
    // this build's client cannot open it, and says why by variant
    let client = inst.client()?;
    let Err(e) = client.subscribe_raw() else {
        bail!("a subscription to a service of another layout was accepted");
    };
    let ClientError::Transport(TransportError::Open(open)) = &e else {
        bail!("not an open error: {e:?}");
    };
    ensure!(
        matches!(
            open,
            OpenError::PublishSubscribe {
                source: PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes
                ),
                service,
            } if service == "mti/imu0/raw"
        ),
        "{open:?}"
    );
    ensure!(open.is_incompatible_layout());
    // and this build's publisher neither
    let new = create_node(&config, "new-build")?;
    let Err(e) =
        TopicPublisher::<RawImuSample>::create(&new, "imu0", Topic::Raw, Delivery::RealTime)
    else {
        bail!("a publisher of another layout was accepted");
    };
    ensure!(e.is_incompatible_layout() && !e.is_taken(), "{e:?}");
    Ok(())
}

/// `DriverStats` as a build before `dead_nodes_cleaned` has it: its type name and layout.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("mti.DriverStats.v1")]
#[repr(C)]
struct DriverStatsV1 {
    session: u64,
    stamp_ns: u64,
    published: u64,
    sessions: u64,
    samples: u64,
    lost_frames: u64,
    duplicate_frames: u64,
    bad_mtdata2: u64,
    frames: u64,
    bad_checksums: u64,
    bad_headers: u64,
    bytes_skipped: u64,
    bytes_consumed: u64,
    reconnects: u64,
    device_restarts: u64,
    stopped: u64,
}

#[test]
fn a_driver_of_the_previous_counters_layout_is_told_by_variant() -> Result<()> {
    let inst = Instance::new("")?;
    let config = iceoryx_config(&inst.transport)?;
    let old = create_node(&config, "old-driver")?;
    // a driver of the previous build sends its counters on `mti/imu0/stats`
    let name = mti_schemas::names::stats_service_name("imu0");
    let publisher = mti_transport::LatestPublisher::<DriverStatsV1>::create(&old, &name)?;
    publisher.publish(&DriverStatsV1 {
        published: 5,
        ..DriverStatsV1::default()
    })?;
    // this build's reader of the counters is refused by variant, never handed those bytes
    let client = inst.client()?;
    let Err(e) = client.subscribe_stats() else {
        bail!("a subscription to the counters of another layout was accepted");
    };
    let ClientError::Transport(t) = &e else {
        bail!("not a transport error: {e:?}");
    };
    ensure!(t.is_incompatible_layout() && !t.is_taken(), "{e:?}");
    Ok(())
}

#[test]
fn a_second_publisher_is_told_by_variant_with_the_holder() -> Result<()> {
    let inst = Instance::new("")?;
    let config = iceoryx_config(&inst.transport)?;
    let first = create_node(&config, "first-driver")?;
    let _held =
        TopicPublisher::<RawImuSample>::create(&first, "imu0", Topic::Raw, Delivery::RealTime)?;
    let second = create_node(&config, "second-driver")?;
    let Err(e) =
        TopicPublisher::<RawImuSample>::create(&second, "imu0", Topic::Raw, Delivery::RealTime)
    else {
        bail!("a second publisher was accepted");
    };
    let TransportError::Port(PortError::Taken { service, owner }) = &e else {
        bail!("not a Taken error: {e:?}");
    };
    ensure!(service == "mti/imu0/raw", "{service}");
    ensure!(owner.node == "first-driver", "{owner:?}");
    ensure!(owner.pid == std::process::id() as i32, "{owner:?}");
    ensure!(e.is_taken() && !e.is_incompatible_layout());
    // another device's topic is free
    let _other =
        TopicPublisher::<RawImuSample>::create(&second, "imu1", Topic::Raw, Delivery::RealTime)?;
    Ok(())
}
