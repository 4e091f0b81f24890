//! Recordings ROS 2 tools accept: a rosbag2 bag (a folder with `metadata.yaml` and one MCAP
//! file of profile `ros2`) whose channels are all CDR — `sensor_msgs/msg/Imu` of `raw` and of
//! `filtered` — each with its `offered_qos_profiles`, as `ros2 bag record` writes them.
//! `metadata.yaml` is written as JSON, which YAML readers (rosbag2's, `rosbags`') accept.

use crate::{IMU_MSG, ImuCovariance, RecordingError, imu_cdr};
use mti_schemas::flags::present;
use mti_schemas::time::{monotonic_ns, wall_ns};
use mti_schemas::{FilteredImuSample, RawImuSample};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// `sensor_msgs/msg/Imu`'s type hash in ROS 2 Jazzy and later.
pub const IMU_TYPE_HASH: &str =
    "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b";

/// The QoS rosbag2 records for a sensor topic: keep last, reliable, volatile, no deadline,
/// lifespan or lease (rosbag2's YAML form, numbers as in `rmw_qos_profile_t`).
pub const OFFERED_QOS: &str = "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n";

/// Uncompressed bytes per chunk.
const CHUNK_BYTES: u64 = 256 * 1024;

/// The topics of a rosbag2 recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2Topics {
    /// `raw` as `sensor_msgs/msg/Imu`.
    pub imu_raw: String,
    /// `filtered` as `sensor_msgs/msg/Imu`.
    pub imu_filtered: String,
}

impl Default for Ros2Topics {
    fn default() -> Self {
        Self {
            imu_raw: "/imu/data_raw".to_owned(),
            imu_filtered: "/imu/data".to_owned(),
        }
    }
}

/// Writes a rosbag2 bag of one device's `raw` and `filtered` samples.
pub struct Ros2Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    dir: PathBuf,
    file_name: String,
    topics: Ros2Topics,
    raw: u16,
    filtered: u16,
    frame_id: String,
    cov: ImuCovariance,
    wall_minus_mono: i128,
    counts: [u64; 2],
    first_ns: Option<u64>,
    last_ns: u64,
    cdr: Vec<u8>,
}

impl Ros2Recorder {
    /// Creates the folder `dir` (it must not exist) and its MCAP file `<name>_0.mcap`.
    pub fn create(
        dir: &Path,
        topics: Ros2Topics,
        frame_id: &str,
        cov: ImuCovariance,
    ) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            path: dir.to_owned(),
            source,
        };
        std::fs::create_dir(dir).map_err(io)?;
        let stem = dir
            .file_name()
            .map_or_else(|| "bag".to_owned(), |n| n.to_string_lossy().into_owned());
        let file_name = format!("{stem}_0.mcap");
        let path = dir.join(&file_name);
        let mc = |source| RecordingError::Mcap {
            path: path.clone(),
            source,
        };
        let file = File::create(&path).map_err(|source| RecordingError::Io {
            path: path.clone(),
            source,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("ros2")
            .library(concat!("mti-shm ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mc)?;
        let schema = writer
            .add_schema("sensor_msgs/msg/Imu", "ros2msg", IMU_MSG.as_bytes())
            .map_err(mc)?;
        let meta = BTreeMap::from([("offered_qos_profiles".to_owned(), OFFERED_QOS.to_owned())]);
        let raw = writer
            .add_channel(schema, &topics.imu_raw, "cdr", &meta)
            .map_err(mc)?;
        let filtered = writer
            .add_channel(schema, &topics.imu_filtered, "cdr", &meta)
            .map_err(mc)?;
        Ok(Self {
            writer,
            dir: dir.to_owned(),
            file_name,
            topics,
            raw,
            filtered,
            frame_id: frame_id.to_owned(),
            cov,
            wall_minus_mono: i128::from(wall_ns()) - i128::from(monotonic_ns()),
            counts: [0; 2],
            first_ns: None,
            last_ns: 0,
            cdr: Vec::with_capacity(512),
        })
    }

    fn put(&mut self, channel: u16, seq: u64, stamp_ns: u64) -> Result<(), RecordingError> {
        let wall = (i128::from(stamp_ns) + self.wall_minus_mono).max(0) as u64;
        self.first_ns.get_or_insert(wall);
        self.last_ns = self.last_ns.max(wall);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq as u32,
            log_time: wall,
            publish_time: wall,
        };
        let path = self.dir.join(&self.file_name);
        self.writer
            .write_to_known_channel(&header, &self.cdr)
            .map_err(|source| RecordingError::Mcap { path, source })
    }

    /// Records a raw sample (header stamp: its `stamp_ns` on the wall clock).
    pub fn raw(&mut self, s: &RawImuSample) -> Result<(), RecordingError> {
        let wall = (i128::from(s.stamp_ns) + self.wall_minus_mono).max(0) as u64;
        let mut cdr = std::mem::take(&mut self.cdr);
        imu_cdr(s, wall, &self.frame_id, &self.cov, &mut cdr);
        self.cdr = cdr;
        self.put(self.raw, s.seq, s.stamp_ns)?;
        self.counts[0] += 1;
        Ok(())
    }

    /// Records a filtered sample (no orientation: the filter estimates none).
    pub fn filtered(&mut self, s: &FilteredImuSample) -> Result<(), RecordingError> {
        let wall = (i128::from(s.stamp_ns) + self.wall_minus_mono).max(0) as u64;
        let mut cdr = std::mem::take(&mut self.cdr);
        imu_cdr(
            &filtered_as_raw(s),
            wall,
            &self.frame_id,
            &self.cov,
            &mut cdr,
        );
        self.cdr = cdr;
        self.put(self.filtered, s.seq, s.stamp_ns)?;
        self.counts[1] += 1;
        Ok(())
    }

    /// Messages written so far: `raw`, `filtered`.
    pub fn counts(&self) -> [u64; 2] {
        self.counts
    }

    /// Closes the MCAP file and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<[u64; 2], RecordingError> {
        let path = self.dir.join(&self.file_name);
        self.writer
            .finish()
            .map_err(|source| RecordingError::Mcap {
                path: path.clone(),
                source,
            })?;
        let start = self.first_ns.unwrap_or(0);
        let duration = self.last_ns.saturating_sub(start);
        let total = self.counts[0] + self.counts[1];
        let topic = |name: &str, count: u64| {
            serde_json::json!({
                "topic_metadata": {
                    "name": name,
                    "type": "sensor_msgs/msg/Imu",
                    "serialization_format": "cdr",
                    "offered_qos_profiles": OFFERED_QOS,
                    "type_description_hash": IMU_TYPE_HASH,
                },
                "message_count": count,
            })
        };
        let meta = serde_json::json!({
            "rosbag2_bagfile_information": {
                "version": 8,
                "storage_identifier": "mcap",
                "duration": {"nanoseconds": duration},
                "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": total,
                "topics_with_message_count": [
                    topic(&self.topics.imu_raw, self.counts[0]),
                    topic(&self.topics.imu_filtered, self.counts[1]),
                ],
                "compression_format": "",
                "compression_mode": "",
                "relative_file_paths": [self.file_name],
                "files": [{
                    "path": self.file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": total,
                }],
                "custom_data": {},
                "ros_distro": "",
            }
        });
        let yaml = self.dir.join("metadata.yaml");
        let text = serde_json::to_string_pretty(&meta).unwrap_or_default();
        std::fs::write(&yaml, text).map_err(|source| RecordingError::Io { path: yaml, source })?;
        Ok(self.counts)
    }
}

/// A filtered sample in the shape the Imu encoder takes: its rate of turn and acceleration,
/// no orientation.
pub fn filtered_as_raw(s: &FilteredImuSample) -> RawImuSample {
    RawImuSample {
        seq: s.seq,
        session: s.session,
        stamp_ns: s.stamp_ns,
        present: s.present & !present::QUAT,
        acc: s.acc,
        gyr: s.gyr,
        ..Default::default()
    }
}
