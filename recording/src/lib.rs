//! MCAP recordings of a device's topics (DESIGN.md §MCAP): the channels, their encodings
//! (JSON with JSON Schema for the mti types, CDR `sensor_msgs/msg/Imu` for ROS 2 tools and
//! Foxglove), a writer and a reader.
//!
//! `log_time` is the wall clock at recording, `publish_time` the sample's `stamp_ns` mapped to
//! the wall clock, `sequence` the low 32 bits of `seq`.
//!
//! The principal types: [`Recorder`] writes (`raw`, `filtered`, `truth` and the derived `imu`
//! channel; [`Counts`] of what it wrote); [`read`], [`read_raw`] and [`read_salvage`] give a
//! [`Recording`], [`stream_raw`] a [`RawStream`]; [`ImuTruth`] is the simulator's truth
//! channel; [`ros2_imu`] and [`rosbag2`] hold the ROS 2 encodings; every failure is a
//! [`RecordingError`] naming the file.

use mti_schemas::names::mcap_topic;
use mti_schemas::time::{monotonic_ns, wall_ns};
use mti_schemas::{FilteredImuSample, RawImuSample};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use thiserror::Error;

mod reader;
pub mod ros2_imu;
pub mod rosbag2;
pub use reader::{RawStream, Recording, read, read_raw, read_salvage, stream_raw};

/// Name of the metadata record holding what the recorder knew (device id, product code,
/// firmware, rate, project version, config …).
pub const METADATA_NAME: &str = "mti-shm";

/// JSON Schema of `mti.RawImuSample`.
pub const RAW_SCHEMA: &str = include_str!("../jsonschema/RawImuSample.json");
/// JSON Schema of `mti.FilteredImuSample`.
pub const FILTERED_SCHEMA: &str = include_str!("../jsonschema/FilteredImuSample.json");
/// JSON Schema of `mti.ImuTruth`.
pub const TRUTH_SCHEMA: &str = include_str!("../jsonschema/ImuTruth.json");

/// `sensor_msgs/msg/Imu` with its dependencies, in the `ros2msg` schema encoding.
pub const IMU_MSG: &str = "\
std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// The simulator's noiseless signal for one published sample (channel `truth`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ImuTruth {
    /// `seq` of the raw sample.
    pub seq: u64,
    /// Driver session.
    pub session: u64,
    /// Measurement instant, `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// Device time since the start, s.
    pub t_s: f64,
    /// True rate of turn, rad/s.
    pub gyr: [f64; 3],
    /// True specific force, m/s².
    pub acc: [f64; 3],
    /// True magnetic field, a.u.
    pub mag: [f64; 3],
    /// True orientation (w, x, y, z).
    pub quat: [f64; 4],
    /// True temperature, °C.
    pub temperature: f64,
    /// Constant turn-on bias (gyr x, y, z, acc x, y, z): scoring truth = truth + this.
    pub turn_on_bias: [f64; 6],
}

/// Which of the recorder's encode buffers a message is written from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    /// The JSON of the mti channels.
    Json,
    /// The CDR of the ROS 2 `imu` channel.
    Cdr,
}

/// Why a recording could not be written or read.
#[derive(Debug, Error)]
pub enum RecordingError {
    /// The file could not be created, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP library refused the file.
    #[error("{path}: not a valid MCAP recording: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP error.
        source: mcap::McapError,
    },
    /// A checksum over part of the file does not match: the file is damaged.
    #[error(
        "{path}: damaged: the {section} CRC does not match (stored {stored:#010x}, computed {computed:#010x})"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Which part of the file: `data section` or `summary section`.
        section: &'static str,
        /// The CRC the file stores.
        stored: u32,
        /// The CRC of the bytes as read.
        computed: u32,
    },
    /// A message did not decode as its channel's type.
    #[error("{path}: message {sequence} on {topic} does not decode: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel topic.
        topic: String,
        /// The message's sequence number.
        sequence: u32,
        /// The JSON error.
        source: serde_json::Error,
    },
}

/// How many messages a recording holds per channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// `raw` messages.
    pub raw: u64,
    /// `filtered` messages.
    pub filtered: u64,
    /// `imu` (CDR) messages.
    pub imu: u64,
    /// `truth` messages.
    pub truth: u64,
}

/// Diagonal covariances of the `imu` channel, from the sensor's noise figures: the variance
/// of one sample, (rad/s)² and (m/s²)².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuCovariance {
    /// Angular-velocity variance per axis, (rad/s)².
    pub gyr_var: f64,
    /// Linear-acceleration variance per axis, (m/s²)².
    pub acc_var: f64,
}

impl ImuCovariance {
    /// From white-noise densities (u/√Hz) at a stream rate (Hz): variance = N²·f_s.
    pub fn from_density(gyr_density: f64, acc_density: f64, rate_hz: f64) -> Self {
        Self {
            gyr_var: gyr_density * gyr_density * rate_hz,
            acc_var: acc_density * acc_density * rate_hz,
        }
    }
}

/// Encodes a raw sample as `sensor_msgs/msg/Imu` CDR (little-endian, XCDR1, with the 4-byte
/// encapsulation header). The header stamp is `wall_stamp_ns`; without an orientation the
/// orientation covariance's first element is −1 (the ROS convention for "none").
pub fn imu_cdr(
    s: &RawImuSample,
    wall_stamp_ns: u64,
    frame_id: &str,
    cov: &ImuCovariance,
    out: &mut Vec<u8>,
) {
    out.clear();
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    let sec = (wall_stamp_ns / 1_000_000_000) as i32;
    let nsec = (wall_stamp_ns % 1_000_000_000) as u32;
    out.extend_from_slice(&sec.to_le_bytes());
    out.extend_from_slice(&nsec.to_le_bytes());
    let id = frame_id.as_bytes();
    out.extend_from_slice(&((id.len() + 1) as u32).to_le_bytes());
    out.extend_from_slice(id);
    out.push(0);
    // float64 fields align to 8 relative to the start of the payload (after the header)
    while !(out.len() - 4).is_multiple_of(8) {
        out.push(0);
    }
    let f = |out: &mut Vec<u8>, v: f64| out.extend_from_slice(&v.to_le_bytes());
    let has_quat = s.present & mti_schemas::flags::present::QUAT != 0;
    let [w, x, y, z] = if has_quat {
        s.quat
    } else {
        [1.0, 0.0, 0.0, 0.0]
    };
    for v in [x, y, z, w] {
        f(out, v);
    }
    let diag = |out: &mut Vec<u8>, d: f64, first: f64| {
        for i in 0..9 {
            f(
                out,
                if i == 0 {
                    first
                } else if i % 4 == 0 {
                    d
                } else {
                    0.0
                },
            );
        }
    };
    if has_quat {
        diag(out, 0.0, 0.0);
    } else {
        diag(out, 0.0, -1.0);
    }
    for v in s.gyr {
        f(out, v);
    }
    diag(out, cov.gyr_var, cov.gyr_var);
    for v in s.acc {
        f(out, v);
    }
    diag(out, cov.acc_var, cov.acc_var);
}

/// Uncompressed bytes per chunk (about a second of raw, filtered and imu at 400 Hz).
const CHUNK_BYTES: u64 = 256 * 1024;

/// Writes a recording of one device's topics.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    raw: u16,
    filtered: u16,
    imu: u16,
    truth: u16,
    device: String,
    cov: ImuCovariance,
    wall_minus_mono: i128,
    counts: Counts,
    json: Vec<u8>,
    cdr: Vec<u8>,
}

impl Recorder {
    /// Creates `path` (zstd chunks) with the four channels of `device` and `metadata`
    /// (device id, product code, rate, version, config … as the caller knows them).
    pub fn create(
        path: &Path,
        device: &str,
        cov: ImuCovariance,
        metadata: &BTreeMap<String, String>,
    ) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            path: path.to_owned(),
            source,
        };
        let mc = |source| RecordingError::Mcap {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // small chunks: a recorder killed without finishing loses at most about a second
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(concat!("mti-shm ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mc)?;
        let none = BTreeMap::new();
        let raw_s = writer
            .add_schema("mti.RawImuSample", "jsonschema", RAW_SCHEMA.as_bytes())
            .map_err(mc)?;
        let filtered_s = writer
            .add_schema(
                "mti.FilteredImuSample",
                "jsonschema",
                FILTERED_SCHEMA.as_bytes(),
            )
            .map_err(mc)?;
        let truth_s = writer
            .add_schema("mti.ImuTruth", "jsonschema", TRUTH_SCHEMA.as_bytes())
            .map_err(mc)?;
        let imu_s = writer
            .add_schema("sensor_msgs/msg/Imu", "ros2msg", IMU_MSG.as_bytes())
            .map_err(mc)?;
        let raw = writer
            .add_channel(raw_s, &mcap_topic(device, "raw"), "json", &none)
            .map_err(mc)?;
        let filtered = writer
            .add_channel(filtered_s, &mcap_topic(device, "filtered"), "json", &none)
            .map_err(mc)?;
        let imu = writer
            .add_channel(imu_s, &mcap_topic(device, "imu"), "cdr", &none)
            .map_err(mc)?;
        let truth = writer
            .add_channel(truth_s, &mcap_topic(device, "truth"), "json", &none)
            .map_err(mc)?;
        let mut meta = metadata.clone();
        meta.entry("device".to_owned())
            .or_insert_with(|| device.to_owned());
        meta.insert(
            "mti_shm_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        );
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_owned(),
                metadata: meta,
            })
            .map_err(mc)?;
        Ok(Self {
            writer,
            path: path.to_owned(),
            raw,
            filtered,
            imu,
            truth,
            device: device.to_owned(),
            cov,
            wall_minus_mono: i128::from(wall_ns()) - i128::from(monotonic_ns()),
            counts: Counts::default(),
            json: Vec::with_capacity(1024),
            cdr: Vec::with_capacity(512),
        })
    }

    fn to_wall(&self, mono_ns: u64) -> u64 {
        (i128::from(mono_ns) + self.wall_minus_mono).max(0) as u64
    }

    fn put(
        &mut self,
        channel: u16,
        seq: u64,
        stamp_ns: u64,
        encoding: Encoding,
    ) -> Result<(), RecordingError> {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq as u32,
            log_time: wall_ns(),
            publish_time: self.to_wall(stamp_ns),
        };
        let data = match encoding {
            Encoding::Cdr => &self.cdr,
            Encoding::Json => &self.json,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| RecordingError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    fn encode<T: Serialize>(&mut self, value: &T) {
        self.json.clear();
        // serializing plain numeric structs into a Vec cannot fail
        let _ = serde_json::to_writer(&mut self.json, value);
    }

    /// Adds `metadata` to the recording's `mti-shm` metadata (a further record; readers merge
    /// them in file order, so a key given again replaces the earlier value), e.g. the device
    /// information a recorder learns after it started.
    pub fn add_metadata(
        &mut self,
        metadata: &BTreeMap<String, String>,
    ) -> Result<(), RecordingError> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_owned(),
                metadata: metadata.clone(),
            })
            .map_err(|source| RecordingError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Attaches a file to the recording (e.g. the configuration as `config.toml`,
    /// `application/toml`), stamped now; Foxglove and `mcap` list attachments.
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
    ) -> Result<(), RecordingError> {
        let now = wall_ns();
        self.writer
            .attach(&mcap::Attachment {
                log_time: now,
                create_time: now,
                name: name.to_owned(),
                media_type: media_type.to_owned(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .map_err(|source| RecordingError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Records a raw sample on `raw` and, as CDR, on `imu`.
    pub fn raw(&mut self, s: &RawImuSample) -> Result<(), RecordingError> {
        self.encode(s);
        self.put(self.raw, s.seq, s.stamp_ns, Encoding::Json)?;
        let wall = self.to_wall(s.stamp_ns);
        let frame = format!("{}_imu", self.device);
        let mut cdr = std::mem::take(&mut self.cdr);
        imu_cdr(s, wall, &frame, &self.cov, &mut cdr);
        self.cdr = cdr;
        self.put(self.imu, s.seq, s.stamp_ns, Encoding::Cdr)?;
        self.counts.raw += 1;
        self.counts.imu += 1;
        Ok(())
    }

    /// Records a filtered sample.
    pub fn filtered(&mut self, s: &FilteredImuSample) -> Result<(), RecordingError> {
        self.encode(s);
        self.put(self.filtered, s.seq, s.stamp_ns, Encoding::Json)?;
        self.counts.filtered += 1;
        Ok(())
    }

    /// Records the truth of a sample.
    pub fn truth(&mut self, t: &ImuTruth) -> Result<(), RecordingError> {
        self.encode(t);
        self.put(self.truth, t.seq, t.stamp_ns, Encoding::Json)?;
        self.counts.truth += 1;
        Ok(())
    }

    /// What was written so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<Counts, RecordingError> {
        self.writer
            .finish()
            .map_err(|source| RecordingError::Mcap {
                path: self.path.clone(),
                source,
            })?;
        Ok(self.counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(k: u64) -> RawImuSample {
        RawImuSample {
            seq: k,
            session: 7,
            stamp_ns: 1_000_000_000 + k * 10_000_000,
            present: mti_schemas::flags::present::INERTIAL,
            acc: [0.1 * k as f64, -0.2, 9.81],
            gyr: [0.01, 0.02 * k as f64, -0.03],
            ..Default::default()
        }
    }

    #[test]
    fn a_recording_reads_back_value_for_value() {
        let dir = std::env::temp_dir().join(format!("mti-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let cov = ImuCovariance::from_density(5e-4, 8e-4, 100.0);
        let mut r = Recorder::create(&path, "imu0", cov, &BTreeMap::new()).unwrap();
        let raws: Vec<_> = (0..500).map(sample).collect();
        for s in &raws {
            r.raw(s).unwrap();
            r.filtered(&FilteredImuSample {
                seq: s.seq,
                gyr: s.gyr,
                ..Default::default()
            })
            .unwrap();
            r.truth(&ImuTruth {
                seq: s.seq,
                t_s: s.seq as f64 * 0.01,
                ..Default::default()
            })
            .unwrap();
        }
        let counts = r.finish().unwrap();
        assert_eq!(
            counts,
            Counts {
                raw: 500,
                filtered: 500,
                imu: 500,
                truth: 500
            }
        );
        let back = read(&path, None).unwrap();
        assert_eq!(back.raw.len(), raws.len());
        assert!(back.raw == raws, "raw samples differ after the round trip");
        assert_eq!(back.filtered.len(), 500);
        assert_eq!(back.truth[499].t_s, 4.99);
        assert_eq!(back.device.as_deref(), Some("imu0"));
        assert!(read(&path, Some("other")).unwrap().raw.is_empty());

        // a cut file is an error, not a panic
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read(&cut, None).unwrap_err().to_string();
        assert!(e.contains("cut.mcap"), "{e}");
        // … but its complete chunks can be salvaged, in order
        let (part, complete) = read_salvage(&cut, None).unwrap();
        assert!(!complete);
        assert!(
            !part.raw.is_empty() && part.raw.len() < 500,
            "{}",
            part.raw.len()
        );
        assert!(part.raw.iter().zip(&raws).all(|(a, b)| a == b));
        let (whole, complete) = read_salvage(&path, None).unwrap();
        assert!(complete && whole.raw.len() == 500);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn imu_cdr_has_the_ros2_layout() {
        let cov = ImuCovariance {
            gyr_var: 2.0,
            acc_var: 3.0,
        };
        let mut out = Vec::new();
        imu_cdr(
            &sample(3),
            1_700_000_000_123_456_789,
            "imu0_imu",
            &cov,
            &mut out,
        );
        assert_eq!(&out[..4], &[0, 1, 0, 0]);
        assert_eq!(
            i32::from_le_bytes(out[4..8].try_into().unwrap()),
            1_700_000_000
        );
        assert_eq!(
            u32::from_le_bytes(out[8..12].try_into().unwrap()),
            123_456_789
        );
        assert_eq!(u32::from_le_bytes(out[12..16].try_into().unwrap()), 9); // "imu0_imu\0"
        // header 4 + stamp 8 + len 4 + 9 bytes = 25 → padded to 4 + 24 = 28
        let f = |i: usize| f64::from_le_bytes(out[28 + 8 * i..36 + 8 * i].try_into().unwrap());
        assert_eq!([f(0), f(1), f(2), f(3)], [0.0, 0.0, 0.0, 1.0]); // identity, x y z w
        assert_eq!(f(4), -1.0); // no orientation
        assert_eq!([f(13), f(14), f(15)], sample(3).gyr);
        assert_eq!([f(16), f(20), f(24)], [2.0, 2.0, 2.0]);
        assert_eq!([f(25), f(26), f(27)], sample(3).acc);
        assert_eq!([f(28), f(32), f(36)], [3.0, 3.0, 3.0]);
        assert_eq!(out.len(), 28 + 37 * 8);
    }

    #[test]
    fn json_schemas_list_exactly_the_serialized_fields() {
        let check = |schema: &str, value: serde_json::Value| {
            let s: serde_json::Value = serde_json::from_str(schema).unwrap();
            let props: Vec<_> = s["properties"]
                .as_object()
                .unwrap()
                .keys()
                .cloned()
                .collect();
            let mut fields: Vec<_> = value.as_object().unwrap().keys().cloned().collect();
            let mut props_sorted = props.clone();
            props_sorted.sort();
            fields.sort();
            assert_eq!(props_sorted, fields);
            let mut required: Vec<_> = s["required"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap().to_owned())
                .collect();
            required.sort();
            assert_eq!(required, props_sorted);
        };
        check(
            RAW_SCHEMA,
            serde_json::to_value(RawImuSample::default()).unwrap(),
        );
        check(
            FILTERED_SCHEMA,
            serde_json::to_value(FilteredImuSample::default()).unwrap(),
        );
        check(
            TRUTH_SCHEMA,
            serde_json::to_value(ImuTruth::default()).unwrap(),
        );
    }
}
