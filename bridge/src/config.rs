//! `[bridge]`: what the bridge carries, in which direction, over which zenoh links, and how
//! it names the ROS 2 topics.

use mti_schemas::config::{ConfigError, check_range};
use serde::{Deserialize, Serialize};

/// Which way a bridge carries the samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Local iceoryx2 → zenoh (the host with the driver).
    Export,
    /// zenoh → local iceoryx2 (a far host; its consumers use mti-client unchanged).
    Import,
}

/// The zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Peer to peer (with explicit endpoints, or a router for discovery).
    Peer,
    /// Through a zenoh router only (`connect` names it).
    Client,
}

impl Mode {
    /// The zenoh configuration value.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
        }
    }
}

/// `[bridge]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// `mti up` starts `mti-bridge` beside the driver and filter.
    pub enabled: bool,
    /// `export` (iceoryx2 → zenoh) or `import` (zenoh → iceoryx2).
    pub role: Role,
    /// zenoh mode: `peer` or `client`.
    pub mode: Mode,
    /// zenoh endpoints to connect to, such as `tcp/192.168.1.10:7447`.
    pub connect: Vec<String>,
    /// zenoh endpoints to listen on, such as `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// zenoh multicast scouting (UDP 224.0.0.224:7446) to find peers without endpoints; off by
    /// default, as in rmw_zenoh.
    pub multicast_scouting: bool,
    /// A zenoh configuration file (JSON5) to start from; the keys above override it.
    pub zenoh_config: Option<String>,
    /// First chunk of the native key expressions `<key_prefix>/<device>/{raw,filtered,device}`.
    pub key_prefix: String,
    /// An export bridge also publishes the ROS 2 topics (rmw_zenoh's wire format).
    pub ros2: bool,
    /// ROS 2 domain id (0–232).
    pub domain_id: u32,
    /// ROS 2 namespace of the node and of relative topic names (`""` or `/…`).
    pub namespace: String,
    /// ROS 2 node name.
    pub node_name: String,
    /// `header.frame_id` of every message; empty: `<device>_imu`.
    pub frame_id: String,
    /// Topic of `raw` as `sensor_msgs/msg/Imu`.
    pub imu_raw_topic: String,
    /// Topic of `filtered` as `sensor_msgs/msg/Imu`.
    pub imu_filtered_topic: String,
    /// Topic of the magnetometer as `sensor_msgs/msg/MagneticField`.
    pub mag_topic: String,
    /// Topic of the temperature as `sensor_msgs/msg/Temperature`.
    pub temperature_topic: String,
    /// Tesla per magnetometer unit (the MTi reports a.u., 1 ≈ the field at calibration).
    pub mag_tesla_per_unit: f64,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            role: Role::Export,
            mode: Mode::Peer,
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            zenoh_config: None,
            key_prefix: "mti".to_owned(),
            ros2: true,
            domain_id: 0,
            namespace: String::new(),
            node_name: "mti_bridge".to_owned(),
            frame_id: String::new(),
            imu_raw_topic: "imu/data_raw".to_owned(),
            imu_filtered_topic: "imu/data".to_owned(),
            mag_topic: "imu/mag".to_owned(),
            temperature_topic: "imu/temperature".to_owned(),
            mag_tesla_per_unit: 5.0e-5,
        }
    }
}

/// Whether `s` is a ROS 2 name token sequence: `[A-Za-z0-9_]` chunks separated by `/`, no
/// chunk starting with a digit, no empty chunk.
fn ros_name_ok(s: &str) -> bool {
    !s.is_empty()
        && s.split('/').all(|c| {
            !c.is_empty()
                && !c.starts_with(|ch: char| ch.is_ascii_digit())
                && c.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
        })
}

fn bad(origin: &str, key: &str, value: &str, reason: &str) -> ConfigError {
    ConfigError::Range {
        origin: origin.to_owned(),
        key: key.to_owned(),
        value: format!("\"{value}\""),
        reason: reason.to_owned(),
    }
}

impl BridgeConfig {
    /// Checks every value.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        check_range(origin, "bridge.domain_id", self.domain_id, 0, 232)?;
        if !(self.mag_tesla_per_unit.is_finite() && self.mag_tesla_per_unit > 0.0) {
            return Err(ConfigError::Range {
                origin: origin.to_owned(),
                key: "bridge.mag_tesla_per_unit".to_owned(),
                value: self.mag_tesla_per_unit.to_string(),
                reason: "must be a positive number".to_owned(),
            });
        }
        if self.key_prefix.is_empty()
            || self.key_prefix.starts_with('/')
            || self.key_prefix.ends_with('/')
            || self.key_prefix.contains(['*', '$', '?', '#', '@'])
        {
            return Err(bad(
                origin,
                "bridge.key_prefix",
                &self.key_prefix,
                "must be a zenoh key (chunks separated by `/`, no wildcards, no leading or trailing `/`)",
            ));
        }
        let namespace_ok =
            self.namespace.is_empty() || self.namespace.strip_prefix('/').is_some_and(ros_name_ok);
        if !namespace_ok {
            return Err(bad(
                origin,
                "bridge.namespace",
                &self.namespace,
                "must be empty or `/` followed by ROS 2 name chunks (A-Z a-z 0-9 _)",
            ));
        }
        if !ros_name_ok(&self.node_name) || self.node_name.contains('/') {
            return Err(bad(
                origin,
                "bridge.node_name",
                &self.node_name,
                "must be one ROS 2 name chunk (A-Z a-z 0-9 _, not starting with a digit)",
            ));
        }
        for (key, topic) in [
            ("bridge.imu_raw_topic", &self.imu_raw_topic),
            ("bridge.imu_filtered_topic", &self.imu_filtered_topic),
            ("bridge.mag_topic", &self.mag_topic),
            ("bridge.temperature_topic", &self.temperature_topic),
        ] {
            if !ros_name_ok(topic.strip_prefix('/').unwrap_or(topic)) {
                return Err(bad(
                    origin,
                    key,
                    topic,
                    "must be a ROS 2 topic name (chunks of A-Z a-z 0-9 _ separated by `/`)",
                ));
            }
        }
        Ok(())
    }

    /// The `frame_id` for `device`.
    pub fn frame_id_for(&self, device: &str) -> String {
        if self.frame_id.is_empty() {
            format!("{device}_imu")
        } else {
            self.frame_id.clone()
        }
    }

    /// A topic's fully qualified name: absolute as given, relative under the namespace.
    pub fn fully_qualified(&self, topic: &str) -> String {
        if topic.starts_with('/') {
            topic.to_owned()
        } else {
            format!("{}/{topic}", self.namespace)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_config::ConfigFile;
    use std::path::Path;

    #[test]
    fn the_section_parses_and_bad_values_are_named() {
        let p = Path::new("b.toml");
        let c = ConfigFile::parse(
            "[bridge]\nrole = \"import\"\nconnect = [\"tcp/127.0.0.1:7447\"]\nnamespace = \"/robot1\"\n",
            p,
        )
        .unwrap();
        let b: BridgeConfig = c.section("bridge").unwrap();
        assert_eq!(b.role, Role::Import);
        assert_eq!(b.connect, ["tcp/127.0.0.1:7447"]);
        b.validate("b.toml").unwrap();
        assert_eq!(b.fully_qualified("imu/data"), "/robot1/imu/data");
        assert_eq!(b.fully_qualified("/abs"), "/abs");
        assert_eq!(b.frame_id_for("imu0"), "imu0_imu");

        let c = ConfigFile::parse("[bridge]\nrole = \"sideways\"\n", p).unwrap();
        let e = c.section::<BridgeConfig>("bridge").unwrap_err().to_string();
        assert!(e.contains("sideways") && e.contains("[bridge]"), "{e}");

        for (toml, key) in [
            ("namespace = \"robot1\"", "bridge.namespace"),
            ("node_name = \"a/b\"", "bridge.node_name"),
            ("imu_raw_topic = \"imu//raw\"", "bridge.imu_raw_topic"),
            ("domain_id = 300", "bridge.domain_id"),
            ("key_prefix = \"mti/*\"", "bridge.key_prefix"),
            ("mag_tesla_per_unit = 0.0", "bridge.mag_tesla_per_unit"),
        ] {
            let c = ConfigFile::parse(&format!("[bridge]\n{toml}\n"), p).unwrap();
            let b: BridgeConfig = c.section("bridge").unwrap();
            let e = b.validate("b.toml").unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("b.toml"), "{toml}: {e}");
        }
    }
}

#[cfg(test)]
mod example {
    use super::BridgeConfig;
    use mti_config::ConfigFile;
    use std::path::Path;

    #[test]
    fn the_example_config_lists_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mti.toml");
        let file = ConfigFile::load(Some(&path)).unwrap();
        let b: BridgeConfig = file.section("bridge").unwrap();
        assert_eq!(b, BridgeConfig::default());
    }
}
