//! `mti view`: a live Foxglove connection. A Foxglove WebSocket server (the `foxglove` SDK)
//! serves one device's topics, each with its schema, so that the Foxglove app connected to
//! `ws://<host>:<port>` plots them as they are published:
//!
//! - `/mti/<device>/raw`, `/mti/<device>/filtered` and `/mti/<device>/device`: the samples and
//!   the device information as JSON with JSON Schema (the channels of our recordings, with
//!   `seq`, `session` and every field);
//! - with `[view] ros2`, the bridge's ROS 2 topics (`[bridge]` names, namespace, `frame_id`)
//!   as CDR with `ros2msg` schemas: `sensor_msgs/msg/Imu` (raw and filtered),
//!   `MagneticField` and `Temperature`, the payloads the bridge puts on zenoh.
//!
//! A message's log time is the sample's `stamp_ns` on the wall clock (the measurement
//! instant, as in recordings), so that Foxglove's timeline shows when the IMU measured.

use crate::BridgeError;
use crate::app::Settings;
use crate::config::BridgeConfig;
use crate::ros2::messages::{self, Variances};
use crate::wire::DeviceInfoWire;
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use mti_client::Client;
use mti_recording::{FILTERED_SCHEMA, IMU_MSG, RAW_SCHEMA};
use mti_schemas::RawImuSample;
use mti_schemas::config::ConfigError;
use mti_schemas::names::mcap_topic;
use mti_schemas::time::{monotonic_ns, wall_ns};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The JSON Schema of the device information channel.
pub const DEVICE_INFO_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "mti.DeviceInfo",
  "description": "The driver's device information, repeated once a second",
  "type": "object",
  "properties": {
    "session": {"type": "integer", "minimum": 0, "description": "driver session"},
    "metadata": {
      "type": "object",
      "additionalProperties": {"type": "string"},
      "description": "device id, product code, firmware, port, rate …"
    }
  },
  "required": ["session", "metadata"]
}"#;

/// `[view]`: the Foxglove WebSocket server.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewConfig {
    /// An export bridge also serves Foxglove (beside `mti view`, which always does).
    pub enabled: bool,
    /// Address to listen on: `127.0.0.1` for this host only, `0.0.0.0` for every interface.
    pub host: String,
    /// TCP port (Foxglove's default is 8765; 0 lets the system choose).
    pub port: u16,
    /// Also serve the ROS 2 messages (CDR, `ros2msg` schemas) under the `[bridge]` topics.
    pub ros2: bool,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            host: "127.0.0.1".to_owned(),
            port: 8765,
            ros2: true,
        }
    }
}

impl ViewConfig {
    /// Checks every value.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        if self.host.parse::<std::net::IpAddr>().is_err() && self.host != "localhost" {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "view.host".to_owned(),
                value: format!("\"{}\"", self.host),
                reason: "must be an IP address (such as 127.0.0.1 or 0.0.0.0) or localhost"
                    .to_owned(),
            });
        }
        Ok(())
    }
}

/// What a view run sent: messages on channels a client had subscribed to (nothing is
/// encoded for a channel without one).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewCounts {
    /// Raw samples.
    pub raw: u64,
    /// Filtered samples.
    pub filtered: u64,
    /// Device information messages.
    pub device: u64,
    /// ROS 2 messages (all topics).
    pub ros2: u64,
}

/// The ROS 2 channels.
struct RosChannels {
    imu_raw: Arc<RawChannel>,
    imu_filtered: Arc<RawChannel>,
    mag: Arc<RawChannel>,
    temperature: Arc<RawChannel>,
    frame_id: String,
    tesla_per_unit: f64,
    variances: Variances,
}

/// The server's channels.
struct Channels {
    raw: Arc<RawChannel>,
    filtered: Arc<RawChannel>,
    device: Arc<RawChannel>,
    ros: Option<RosChannels>,
}

fn channel(
    ctx: &Arc<Context>,
    topic: &str,
    encoding: &str,
    schema_name: &str,
    schema_encoding: &str,
    schema: &'static str,
) -> Result<Arc<RawChannel>, BridgeError> {
    ctx.channel_builder(topic)
        .message_encoding(encoding)
        .schema(Schema::new(schema_name, schema_encoding, schema.as_bytes()))
        .build_raw()
        .map_err(|source| BridgeError::FoxgloveChannel {
            topic: topic.to_owned(),
            source,
        })
}

impl Channels {
    fn declare(
        ctx: &Arc<Context>,
        view: &ViewConfig,
        b: &BridgeConfig,
        device: &str,
        variances: Variances,
    ) -> Result<Self, BridgeError> {
        let json = |name: &str, title: &str, schema: &'static str| {
            channel(
                ctx,
                &mcap_topic(device, name),
                "json",
                title,
                "jsonschema",
                schema,
            )
        };
        let ros = |topic: &str, ty: &str, schema: &'static str| {
            channel(ctx, &b.fully_qualified(topic), "cdr", ty, "ros2msg", schema)
        };
        Ok(Self {
            raw: json("raw", "mti.RawImuSample", RAW_SCHEMA)?,
            filtered: json("filtered", "mti.FilteredImuSample", FILTERED_SCHEMA)?,
            device: json("device", "mti.DeviceInfo", DEVICE_INFO_SCHEMA)?,
            ros: if view.ros2 {
                Some(RosChannels {
                    imu_raw: ros(&b.imu_raw_topic, "sensor_msgs/msg/Imu", IMU_MSG)?,
                    imu_filtered: ros(&b.imu_filtered_topic, "sensor_msgs/msg/Imu", IMU_MSG)?,
                    mag: ros(
                        &b.mag_topic,
                        "sensor_msgs/msg/MagneticField",
                        messages::MAGNETIC_FIELD_MSG,
                    )?,
                    temperature: ros(
                        &b.temperature_topic,
                        "sensor_msgs/msg/Temperature",
                        messages::TEMPERATURE_MSG,
                    )?,
                    frame_id: b.frame_id_for(device),
                    tesla_per_unit: b.mag_tesla_per_unit,
                    variances,
                })
            } else {
                None
            },
        })
    }
}

fn at(log_time_ns: u64) -> PartialMetadata {
    PartialMetadata {
        log_time: Some(log_time_ns),
    }
}

/// Starts the Foxglove WebSocket server of `view` in `ctx`; returns its handle (with the
/// port it listens on).
pub fn serve(ctx: &Arc<Context>, view: &ViewConfig) -> Result<WebSocketServerHandle, BridgeError> {
    ctx.websocket_server()
        .name("mti-shm")
        .bind(&view.host, view.port)
        .start_blocking()
        .map_err(|source| BridgeError::Foxglove {
            host: view.host.clone(),
            port: view.port,
            source,
        })
}

/// Serves `device`'s topics of the iceoryx2 instance `[transport]` to Foxglove as `[view]`
/// says (ROS 2 names and covariances from `[bridge]` and `[driver]`) until `stop` is set.
/// `on_listening` is told the port the server listens on.
pub fn run(
    settings: &Settings,
    device: &str,
    stop: &AtomicBool,
    on_listening: impl FnOnce(u16),
) -> Result<ViewCounts, BridgeError> {
    let (view, b) = (&settings.view, &settings.bridge);
    let client = Client::with_config(device, &settings.transport, &settings.client)?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let device_info = client.subscribe_device_info()?;

    let ctx = Context::new();
    let channels = Channels::declare(&ctx, view, b, device, settings.variances())?;
    let server = serve(&ctx, view)?;
    let port = server.port();
    tracing::info!(url = %format!("ws://{}:{port}", view.host), device, ros2 = view.ros2, "Foxglove WebSocket server");
    on_listening(port);

    let wall_minus_mono = i128::from(wall_ns()) - i128::from(monotonic_ns());
    let to_wall = |mono: u64| (i128::from(mono) + wall_minus_mono).max(0) as u64;
    let mut counts = ViewCounts::default();
    let mut json = Vec::with_capacity(1024);
    let mut cdr = Vec::with_capacity(512);
    while !stop.load(Ordering::Relaxed) {
        mti_client::wait_any(&[&raw, &filtered], Duration::from_millis(50))?;
        if let Some(info) = device_info.latest()?
            && channels.device.has_sinks()
        {
            match DeviceInfoWire::from_sample(&info) {
                Ok(w) => {
                    json.clear();
                    // a u64 and a string map always serialize
                    let _ = serde_json::to_writer(&mut json, &w);
                    channels.device.log(&json);
                    counts.device += 1;
                }
                Err(e) => tracing::warn!(error = %e, "device information not shown"),
            }
        }
        for s in raw.drain() {
            let s = s?;
            let wall = to_wall(s.stamp_ns);
            counts.raw += log_json(&channels.raw, &*s, wall, &mut json);
            if let Some(r) = &channels.ros {
                counts.ros2 += ros_raw(r, &s, wall, &mut cdr);
            }
        }
        for s in filtered.drain() {
            let s = s?;
            let wall = to_wall(s.stamp_ns);
            counts.filtered += log_json(&channels.filtered, &*s, wall, &mut json);
            if let Some(r) = &channels.ros
                && r.imu_filtered.has_sinks()
            {
                messages::imu_from_filtered(&s, wall, &r.frame_id, &r.variances, &mut cdr);
                r.imu_filtered.log_with_meta(&cdr, at(wall));
                counts.ros2 += 1;
            }
        }
    }
    server.stop().wait_blocking();
    tracing::info!(
        raw = counts.raw,
        filtered = counts.filtered,
        device = counts.device,
        ros2 = counts.ros2,
        raw_missed = raw.stats().missed,
        "Foxglove WebSocket server stopped"
    );
    Ok(counts)
}

/// `value` as JSON on `channel` at `wall` if a client subscribed to it; returns the messages
/// sent (0 or 1).
fn log_json<T: Serialize>(channel: &RawChannel, value: &T, wall: u64, json: &mut Vec<u8>) -> u64 {
    if !channel.has_sinks() {
        return 0;
    }
    json.clear();
    // plain numeric structs always serialize (non-finite values as null)
    let _ = serde_json::to_writer(&mut *json, value);
    channel.log_with_meta(json, at(wall));
    1
}

/// A raw sample as `Imu`, and as `MagneticField` and `Temperature` where it holds them, on
/// the channels a client subscribed to; returns the messages sent.
fn ros_raw(r: &RosChannels, s: &RawImuSample, wall: u64, cdr: &mut Vec<u8>) -> u64 {
    use mti_schemas::flags::present;
    let mut sent = 0;
    if r.imu_raw.has_sinks() {
        messages::imu_from_raw(s, wall, &r.frame_id, &r.variances, cdr);
        r.imu_raw.log_with_meta(cdr, at(wall));
        sent += 1;
    }
    if s.present & present::MAG != 0 && r.mag.has_sinks() {
        messages::magnetic_field(s, wall, &r.frame_id, r.tesla_per_unit, &r.variances, cdr);
        r.mag.log_with_meta(cdr, at(wall));
        sent += 1;
    }
    if s.present & present::TEMPERATURE != 0 && r.temperature.has_sinks() {
        messages::temperature(s, wall, &r.frame_id, &r.variances, cdr);
        r.temperature.log_with_meta(cdr, at(wall));
        sent += 1;
    }
    sent
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_config::ConfigFile;
    use std::path::Path;

    #[test]
    fn the_section_parses_and_a_bad_host_is_named() {
        let p = Path::new("v.toml");
        let c = ConfigFile::parse("[view]\nhost = \"0.0.0.0\"\nport = 9000\n", p).unwrap();
        let v: ViewConfig = c.section("view").unwrap();
        assert_eq!((v.host.as_str(), v.port, v.ros2), ("0.0.0.0", 9000, true));
        v.validate("v.toml").unwrap();
        let c = ConfigFile::parse("[view]\nhost = \"not a host\"\n", p).unwrap();
        let v: ViewConfig = c.section("view").unwrap();
        let e = v.validate("v.toml").unwrap_err().to_string();
        assert!(e.contains("view.host") && e.contains("v.toml"), "{e}");
        let c = ConfigFile::parse("[view]\nport = 70000\n", p).unwrap();
        assert!(c.section::<ViewConfig>("view").is_err());
    }

    #[test]
    fn the_example_config_lists_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mti.toml");
        let file = ConfigFile::load(Some(&path)).unwrap();
        let v: ViewConfig = file.section("view").unwrap();
        assert_eq!(v, ViewConfig::default());
    }

    #[test]
    fn the_ros2_schemas_name_every_dependency() {
        for (msg, deps) in [
            (
                messages::MAGNETIC_FIELD_MSG,
                &[
                    "std_msgs/Header",
                    "builtin_interfaces/Time",
                    "geometry_msgs/Vector3",
                ][..],
            ),
            (
                messages::TEMPERATURE_MSG,
                &["std_msgs/Header", "builtin_interfaces/Time"][..],
            ),
        ] {
            for d in deps {
                assert_eq!(msg.matches(&format!("MSG: {d}\n")).count(), 1, "{d}");
            }
        }
        let schema: serde_json::Value = serde_json::from_str(DEVICE_INFO_SCHEMA).unwrap();
        assert_eq!(schema["title"], "mti.DeviceInfo");
    }
}
