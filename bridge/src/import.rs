//! The import direction: a device's topics from zenoh into the local iceoryx2 instance, each
//! sample unchanged (`seq`, `session`, stamps), so that unchanged `mti-client` consumers here
//! count sessions and losses as consumers on the driver's host do.

use crate::BridgeError;
use crate::config::BridgeConfig;
use crate::wire::{self, DeviceInfoWire, WireType};
use mti_schemas::config::TransportConfig;
use mti_schemas::names::Topic;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{Delivery, DeviceInfoPublisher, TopicPublisher, create_node, iceoryx_config};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use zenoh::Wait;
use zenoh::handlers::FifoChannel;

/// Samples the zenoh subscriber queues before zenoh's receive side waits for the bridge.
const QUEUE: usize = 8192;

/// What an import run published.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ImportCounts {
    /// `raw` samples published into iceoryx2.
    pub raw: u64,
    /// `filtered` samples published into iceoryx2.
    pub filtered: u64,
    /// Device information samples published.
    pub device: u64,
    /// Samples refused (another schema, undecodable).
    pub refused: u64,
}

/// Publishes what arrives on `<key_prefix>/<device>/*` into the iceoryx2 instance
/// `transport` until `stop` is set.
pub fn run(
    session: &zenoh::Session,
    b: &BridgeConfig,
    device: &str,
    transport: &TransportConfig,
    stop: &AtomicBool,
) -> Result<ImportCounts, BridgeError> {
    let iox = iceoryx_config(transport)?;
    let node = create_node(&iox, "mti-bridge")?;
    let raw_pub =
        TopicPublisher::<RawImuSample>::create(&node, device, Topic::Raw, Delivery::RealTime)?;
    let filtered_pub = TopicPublisher::<FilteredImuSample>::create(
        &node,
        device,
        Topic::Filtered,
        Delivery::RealTime,
    )?;
    let device_pub = DeviceInfoPublisher::create(&node, device)?;

    let pattern = wire::key(&b.key_prefix, device, "*");
    let subscriber = session
        .declare_subscriber(pattern.clone())
        .with(FifoChannel::new(QUEUE))
        .wait()
        .map_err(|e| BridgeError::Zenoh {
            what: "declare subscriber",
            key: pattern.clone(),
            detail: e.to_string(),
        })?;
    tracing::info!(device, key = %pattern, "importing from zenoh");
    let raw_key = wire::key(&b.key_prefix, device, RawImuSample::CHANNEL);
    let filtered_key = wire::key(&b.key_prefix, device, FilteredImuSample::CHANNEL);
    let device_key = wire::key(&b.key_prefix, device, DeviceInfoWire::CHANNEL);

    let mut counts = ImportCounts::default();
    while !stop.load(Ordering::Relaxed) {
        let sample = subscriber
            .recv_timeout(Duration::from_millis(50))
            .map_err(|e| BridgeError::Zenoh {
                what: "receive",
                key: pattern.clone(),
                detail: e.to_string(),
            })?;
        let Some(sample) = sample else { continue };
        let key = sample.key_expr().as_str();
        let payload = sample.payload().to_bytes();
        let encoding = sample.encoding();
        let result = if key == raw_key {
            wire::decode::<RawImuSample>(key, encoding, &payload)
                .map(|s| raw_pub.publish(s, |_| {}).map(|_| counts.raw += 1))
        } else if key == filtered_key {
            wire::decode::<FilteredImuSample>(key, encoding, &payload).map(|s| {
                filtered_pub
                    .publish(s, |_| {})
                    .map(|_| counts.filtered += 1)
            })
        } else if key == device_key {
            wire::decode::<DeviceInfoWire>(key, encoding, &payload)
                .and_then(|w| w.to_sample(key))
                .map(|info| device_pub.publish(&info).map(|_| counts.device += 1))
        } else {
            continue;
        };
        match result {
            Ok(published) => published?,
            Err(e) => {
                counts.refused += 1;
                // the first and then every 1000th: a wrong peer must not flood the log
                if (counts.refused - 1).is_multiple_of(1000) {
                    tracing::warn!(error = %e, refused = counts.refused, "sample from zenoh refused");
                }
            }
        }
    }
    Ok(counts)
}
