//! The export direction: the local iceoryx2 topics of one device onto zenoh, on the bridge's
//! own keys (lossless: the publication waits for a congested link rather than dropping) and,
//! when `[bridge] ros2` is on, as ROS 2 topics the way rmw_zenoh publishes them.

use crate::BridgeError;
use crate::config::BridgeConfig;
use crate::ros2::{self, NodeIdentity, messages, messages::Variances, typehash};
use crate::wire::{self, DeviceInfoWire, WireType};
use mti_client::Client;
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::time::{monotonic_ns, wall_ns};
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::MAX_BUFFER_SIZE;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

/// What an export run forwarded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExportCounts {
    /// `raw` samples put on zenoh.
    pub raw: u64,
    /// `filtered` samples put on zenoh.
    pub filtered: u64,
    /// Device information samples put on zenoh.
    pub device: u64,
    /// ROS 2 messages put on zenoh (all topics).
    pub ros2: u64,
}

fn zerr(what: &'static str, key: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh {
        what,
        key: key.to_owned(),
        detail: e.to_string(),
    }
}

fn declare_native<'a>(
    session: &'a zenoh::Session,
    key: &str,
    encoding: zenoh::bytes::Encoding,
) -> Result<Publisher<'a>, BridgeError> {
    session
        .declare_publisher(key.to_owned())
        .encoding(encoding)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| zerr("declare publisher", key, e))
}

/// One ROS 2 publisher: its zenoh publisher, liveliness token, gid and sequence counter.
struct RosPublisher<'a> {
    publisher: Publisher<'a>,
    _token: LivelinessToken,
    gid: [u8; 16],
    sequence: i64,
    key: String,
}

impl RosPublisher<'_> {
    fn put(&mut self, payload: &[u8]) -> Result<(), BridgeError> {
        self.sequence += 1;
        let attachment = ros2::attachment(self.sequence, wall_ns() as i64, &self.gid);
        self.publisher
            .put(payload.to_vec())
            .attachment(attachment)
            .wait()
            .map_err(|e| zerr("put", &self.key, e))
    }
}

/// The bridge as a ROS 2 node with its four publishers.
struct RosNode<'a> {
    _node_token: LivelinessToken,
    imu_raw: RosPublisher<'a>,
    imu_filtered: RosPublisher<'a>,
    mag: RosPublisher<'a>,
    temperature: RosPublisher<'a>,
    frame_id: String,
    tesla_per_unit: f64,
    variances: Variances,
    cdr: Vec<u8>,
}

impl<'a> RosNode<'a> {
    fn declare(
        session: &'a zenoh::Session,
        b: &BridgeConfig,
        device: &str,
        variances: Variances,
    ) -> Result<Self, BridgeError> {
        let node = NodeIdentity {
            domain_id: b.domain_id,
            zid: session.zid().to_string(),
            node_id: 0,
            namespace: b.namespace.clone(),
            name: b.node_name.clone(),
        };
        let token = node.node_token();
        let node_token = session
            .liveliness()
            .declare_token(token.clone())
            .wait()
            .map_err(|e| zerr("declare liveliness token", &token, e))?;
        let publisher = |entity_id: u32, topic: &str, t: &typehash::TypeDescription| {
            let name = b.fully_qualified(topic);
            let key = ros2::topic_key(b.domain_id, &name, t);
            let token = node.publisher_token(entity_id, &name, t);
            let publisher = session
                .declare_publisher(key.clone())
                .encoding(zenoh::bytes::Encoding::APPLICATION_CDR)
                .congestion_control(CongestionControl::Drop)
                .wait()
                .map_err(|e| zerr("declare publisher", &key, e))?;
            let live = session
                .liveliness()
                .declare_token(token.clone())
                .wait()
                .map_err(|e| zerr("declare liveliness token", &token, e))?;
            tracing::info!(topic = %name, key = %key, "ROS 2 publisher");
            Ok::<_, BridgeError>(RosPublisher {
                publisher,
                _token: live,
                gid: ros2::gid(&token),
                sequence: 0,
                key,
            })
        };
        Ok(Self {
            imu_raw: publisher(1, &b.imu_raw_topic, &typehash::IMU)?,
            imu_filtered: publisher(2, &b.imu_filtered_topic, &typehash::IMU)?,
            mag: publisher(3, &b.mag_topic, &typehash::MAGNETIC_FIELD)?,
            temperature: publisher(4, &b.temperature_topic, &typehash::TEMPERATURE)?,
            _node_token: node_token,
            frame_id: b.frame_id_for(device),
            tesla_per_unit: b.mag_tesla_per_unit,
            variances,
            cdr: Vec::with_capacity(512),
        })
    }

    fn raw(&mut self, s: &RawImuSample, wall_stamp_ns: u64) -> Result<u64, BridgeError> {
        use mti_schemas::flags::present;
        let mut sent = 0;
        messages::imu_from_raw(
            s,
            wall_stamp_ns,
            &self.frame_id,
            &self.variances,
            &mut self.cdr,
        );
        self.imu_raw.put(&self.cdr)?;
        sent += 1;
        if s.present & present::MAG != 0 {
            messages::magnetic_field(
                s,
                wall_stamp_ns,
                &self.frame_id,
                self.tesla_per_unit,
                &self.variances,
                &mut self.cdr,
            );
            self.mag.put(&self.cdr)?;
            sent += 1;
        }
        if s.present & present::TEMPERATURE != 0 {
            messages::temperature(
                s,
                wall_stamp_ns,
                &self.frame_id,
                &self.variances,
                &mut self.cdr,
            );
            self.temperature.put(&self.cdr)?;
            sent += 1;
        }
        Ok(sent)
    }

    fn filtered(&mut self, s: &FilteredImuSample, wall_stamp_ns: u64) -> Result<u64, BridgeError> {
        messages::imu_from_filtered(
            s,
            wall_stamp_ns,
            &self.frame_id,
            &self.variances,
            &mut self.cdr,
        );
        self.imu_filtered.put(&self.cdr)?;
        Ok(1)
    }
}

/// Forwards `device`'s topics from the iceoryx2 instance `transport` to `session` until
/// `stop` is set.
pub fn run(
    session: &zenoh::Session,
    b: &BridgeConfig,
    device: &str,
    transport: &TransportConfig,
    client_config: &ClientConfig,
    variances: Variances,
    stop: &AtomicBool,
) -> Result<ExportCounts, BridgeError> {
    // the longest queue iceoryx2 allows (4 s at 1000 Hz): a bridge held up by a slow link or
    // a busy host must not lose what the far side would then count as missed
    let relay = ClientConfig {
        buffer_size: MAX_BUFFER_SIZE,
        ..client_config.clone()
    };
    let client = Client::with_config(device, transport, &relay)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    // the far side gets the stream as published, non-finite values included
    raw.set_reject_invalid(false);
    filtered.set_reject_invalid(false);
    let device_info = client.subscribe_device_info()?;

    let raw_key = wire::key(&b.key_prefix, device, RawImuSample::CHANNEL);
    let filtered_key = wire::key(&b.key_prefix, device, FilteredImuSample::CHANNEL);
    let device_key = wire::key(&b.key_prefix, device, DeviceInfoWire::CHANNEL);
    let raw_pub = declare_native(session, &raw_key, wire::encoding::<RawImuSample>())?;
    let filtered_pub = declare_native(
        session,
        &filtered_key,
        wire::encoding::<FilteredImuSample>(),
    )?;
    let device_pub = declare_native(session, &device_key, wire::encoding::<DeviceInfoWire>())?;
    let mut ros = if b.ros2 {
        Some(RosNode::declare(session, b, device, variances)?)
    } else {
        None
    };
    tracing::info!(device, raw = %raw_key, filtered = %filtered_key, ros2 = b.ros2, "exporting to zenoh");

    let wall_minus_mono = i128::from(wall_ns()) - i128::from(monotonic_ns());
    let to_wall = |mono: u64| (i128::from(mono) + wall_minus_mono).max(0) as u64;
    let mut counts = ExportCounts::default();
    let mut buf = Vec::with_capacity(1024);
    while !stop.load(Ordering::Relaxed) {
        mti_client::wait_any(&[&raw, &filtered], Duration::from_millis(50))?;
        if let Some(info) = device_info.latest()? {
            match DeviceInfoWire::from_sample(&info) {
                Ok(w) => {
                    wire::encode(&w, &mut buf);
                    device_pub
                        .put(buf.clone())
                        .wait()
                        .map_err(|e| zerr("put", &device_key, e))?;
                    counts.device += 1;
                }
                Err(e) => tracing::warn!(error = %e, "device information not forwarded"),
            }
        }
        for s in raw.drain() {
            let s = s?;
            if s.missed_before > 0 {
                tracing::warn!(
                    seq = s.seq,
                    missed = s.missed_before,
                    "raw samples missed before the bridge read them"
                );
            }
            wire::encode(&*s, &mut buf);
            raw_pub
                .put(buf.clone())
                .wait()
                .map_err(|e| zerr("put", &raw_key, e))?;
            counts.raw += 1;
            if let Some(r) = ros.as_mut() {
                counts.ros2 += r.raw(&s, to_wall(s.stamp_ns))?;
            }
        }
        for s in filtered.drain() {
            let s = s?;
            wire::encode(&*s, &mut buf);
            filtered_pub
                .put(buf.clone())
                .wait()
                .map_err(|e| zerr("put", &filtered_key, e))?;
            counts.filtered += 1;
            if let Some(r) = ros.as_mut() {
                counts.ros2 += r.filtered(&s, to_wall(s.stamp_ns))?;
            }
        }
    }
    let (r, f) = (raw.stats(), filtered.stats());
    tracing::info!(
        raw_missed = r.missed,
        filtered_missed = f.missed,
        sessions = r.sessions,
        "export subscriptions"
    );
    Ok(counts)
}
