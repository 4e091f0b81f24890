//! Reading a recording back: the mti channels of one device, decoded, with every byte of the
//! file checked (the data-section and summary CRCs of a finished file, the CRC of every chunk).
//!
//! A finished file is read through its chunk index, its chunks decompressed and decoded on all
//! cores at once, each thread taking a run of consecutive chunks so the result keeps file
//! order. A file without a summary (cut, or written by a tool that leaves it out) is read
//! linearly, which is also how a cut file is salvaged.

use super::ros2_imu::{IMU_SCHEMA_NAME, decode_imu};
use super::{ImuTruth, METADATA_NAME, RecordingError};
use mcap::read::{Options, Summary};
use mti_schemas::{FilteredImuSample, RawImuSample};
use std::collections::BTreeMap;
use std::path::Path;

/// The mti channels of a recording, decoded.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// `raw` samples in file order.
    pub raw: Vec<RawImuSample>,
    /// `filtered` samples in file order.
    pub filtered: Vec<FilteredImuSample>,
    /// `truth` in file order.
    pub truth: Vec<ImuTruth>,
    /// The device of the channels read.
    pub device: Option<String>,
}

/// Reads the `raw`, `filtered` and `truth` channels of `path` (of `device`, or of the first
/// device found when `None`), validating the chunk CRCs. The `imu` channel is derived from
/// `raw` and not read back. A file without an mti `raw` channel (a rosbag2 MCAP of another
/// driver) gives its first `sensor_msgs/msg/Imu` CDR channel as `raw` instead (`seq` from 0
/// in file order, one session, stamps from the headers). A cut or damaged file is an error.
pub fn read(path: &Path, device: Option<&str>) -> Result<Recording, RecordingError> {
    read_with(path, device, Integrity::Whole, Channels::All).map(|(r, _)| r)
}

/// Reads only the `raw` channel (what a replay needs; the other channels are not decoded).
pub fn read_raw(path: &Path, device: Option<&str>) -> Result<Vec<RawImuSample>, RecordingError> {
    read_with(path, device, Integrity::Whole, Channels::RawOnly).map(|(r, _)| r.raw)
}

/// Reads what a cut file still holds (a recorder killed before it finished): every complete
/// chunk up to the first damaged or missing one. Returns the recording and whether the file
/// was complete.
pub fn read_salvage(
    path: &Path,
    device: Option<&str>,
) -> Result<(Recording, bool), RecordingError> {
    read_with(path, device, Integrity::Salvage, Channels::All)
}

/// Whether the file must be whole, or what a cut file holds is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Integrity {
    /// A cut or damaged file is an error.
    Whole,
    /// Every complete chunk up to the first damaged or missing one.
    Salvage,
}

/// Which channels a reader decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Channels {
    /// `raw`, `filtered` and `truth`.
    All,
    /// `raw` only (a replay).
    RawOnly,
}

/// The mti channels a reader decodes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Raw,
    Filtered,
    Truth,
    /// A ROS 2 `sensor_msgs/msg/Imu` CDR channel, read as `raw`.
    RosImu,
}

/// The session given to samples read from a ROS 2 Imu channel.
const ROS_SESSION: u64 = 1;

/// Whether a channel carries `sensor_msgs/msg/Imu` in CDR.
fn is_ros_imu(c: &mcap::Channel) -> bool {
    c.message_encoding == "cdr" && c.schema.as_ref().is_some_and(|s| s.name == IMU_SCHEMA_NAME)
}

/// Numbers samples read from a ROS 2 channel in file order.
fn number(raw: &mut [RawImuSample], first: u64) {
    for (i, s) in raw.iter_mut().enumerate() {
        s.seq = first + i as u64;
        s.packet_counter = s.seq;
    }
}

impl Kind {
    /// The channel kind of an mti topic `/mti/<device>/<channel>`, with its device.
    fn of_topic(topic: &str, channels: Channels) -> Option<(&str, Kind)> {
        let (dev, channel) = topic.strip_prefix("/mti/")?.split_once('/')?;
        let kind = match channel {
            "raw" => Kind::Raw,
            "filtered" if channels == Channels::All => Kind::Filtered,
            "truth" if channels == Channels::All => Kind::Truth,
            _ => return None,
        };
        Some((dev, kind))
    }
}

/// Decodes one message of `kind` into `out`.
fn decode_into(
    out: &mut Recording,
    kind: Kind,
    path: &Path,
    message: &mcap::Message,
) -> Result<(), RecordingError> {
    let decode_err = |source| RecordingError::Decode {
        path: path.to_owned(),
        topic: message.channel.topic.clone(),
        sequence: message.sequence,
        source,
    };
    let data: &[u8] = &message.data;
    match kind {
        Kind::Raw => out
            .raw
            .push(serde_json::from_slice(data).map_err(decode_err)?),
        Kind::Filtered => out
            .filtered
            .push(serde_json::from_slice(data).map_err(decode_err)?),
        Kind::Truth => out
            .truth
            .push(serde_json::from_slice(data).map_err(decode_err)?),
        Kind::RosImu => {
            let m = decode_imu(data).map_err(|e| RecordingError::Decode {
                path: path.to_owned(),
                topic: message.channel.topic.clone(),
                sequence: message.sequence,
                source: serde::de::Error::custom(e),
            })?;
            out.raw.push(m.to_raw(0, ROS_SESSION));
        }
    }
    Ok(())
}

fn read_with(
    path: &Path,
    device: Option<&str>,
    integrity: Integrity,
    channels: Channels,
) -> Result<(Recording, bool), RecordingError> {
    let bytes = std::fs::read(path).map_err(|source| RecordingError::Io {
        path: path.to_owned(),
        source,
    })?;
    if integrity == Integrity::Whole
        && let Some(r) = read_indexed(path, &bytes, device, channels)?
    {
        return Ok((r, true));
    }
    read_linear(path, &bytes, device, integrity, channels)
}

/// Bytes of a DataEnd record: opcode, length, CRC.
const DATA_END_LEN: usize = 1 + 8 + 4;
/// The DataEnd record's opcode.
const DATA_END_OP: u8 = 0x0f;
/// Bytes at the end of a file after the footer's `summary_crc`: the closing magic.
const MAGIC_LEN: usize = 8;

/// Checks the data-section and summary CRCs of a finished file (a stored CRC of 0 means the
/// writer did not compute it).
fn check_crcs(
    path: &Path,
    bytes: &[u8],
    footer: &mcap::records::Footer,
) -> Result<(), RecordingError> {
    let damaged = |section, stored, computed| RecordingError::Damaged {
        path: path.to_owned(),
        section,
        stored,
        computed,
    };
    let summary_start = usize::try_from(footer.summary_start).unwrap_or(usize::MAX);
    let data_end = summary_start
        .checked_sub(DATA_END_LEN)
        .filter(|&at| {
            bytes.get(at) == Some(&DATA_END_OP)
                && bytes.get(at + 1..at + 9) == Some(&4u64.to_le_bytes()[..])
        })
        .ok_or_else(|| damaged("data section", 0, 0))?;
    let stored = bytes
        .get(data_end + 9..data_end + DATA_END_LEN)
        .and_then(|b| b.try_into().ok())
        .map(u32::from_le_bytes)
        .ok_or_else(|| damaged("data section", 0, 0))?;
    if stored != 0 {
        let computed = crc32fast::hash(&bytes[..data_end]);
        if computed != stored {
            return Err(damaged("data section", stored, computed));
        }
    }
    if footer.summary_crc != 0 {
        let end = bytes.len().saturating_sub(MAGIC_LEN + 4);
        let covered = bytes
            .get(summary_start..end)
            .ok_or_else(|| damaged("summary section", footer.summary_crc, 0))?;
        let computed = crc32fast::hash(covered);
        if computed != footer.summary_crc {
            return Err(damaged("summary section", footer.summary_crc, computed));
        }
    }
    Ok(())
}

/// What to decode from a finished file: its index, the chunks holding wanted channels in file
/// order, and the wanted channel ids of the chosen device.
struct Plan {
    metadata: BTreeMap<String, String>,
    summary: Summary,
    chunks: Vec<mcap::records::ChunkIndex>,
    channels: Vec<(u16, Kind)>,
    device: Option<String>,
}

impl Plan {
    /// The plan for a finished file, its CRCs checked first. `None` when the file has no
    /// summary or no chunk index (then the linear reader takes it).
    fn of(
        path: &Path,
        bytes: &[u8],
        device: Option<&str>,
        channels: Channels,
    ) -> Result<Option<Plan>, RecordingError> {
        let mc = |source| RecordingError::Mcap {
            path: path.to_owned(),
            source,
        };
        let footer = mcap::read::footer(bytes).map_err(mc)?;
        if footer.summary_start == 0 {
            return Ok(None);
        }
        check_crcs(path, bytes, &footer)?;
        let Some(summary) = Summary::read(bytes).map_err(mc)? else {
            return Ok(None);
        };
        if summary.chunk_indexes.is_empty() {
            return Ok(None);
        }
        // The wanted channels: of `device`, or of the device with the lowest channel id.
        let mut found: Vec<(u16, &str, Kind)> = summary
            .channels
            .iter()
            .filter_map(|(&id, c)| {
                let (dev, kind) = Kind::of_topic(&c.topic, channels)?;
                Some((id, dev, kind))
            })
            .collect();
        found.sort_by_key(|&(id, _, _)| id);
        let chosen = device
            .or_else(|| found.first().map(|&(_, dev, _)| dev))
            .map(str::to_owned);
        let mut channels: Vec<(u16, Kind)> = found
            .iter()
            .filter(|&&(_, dev, _)| Some(dev) == chosen.as_deref())
            .map(|&(id, _, kind)| (id, kind))
            .collect();
        let mut chosen = chosen;
        // only a file with no mti raw channel of any device (our own recordings carry a CDR
        // Imu channel beside their raw one)
        if !found.iter().any(|&(_, _, k)| k == Kind::Raw)
            && let Some(id) = summary
                .channels
                .iter()
                .filter(|(_, c)| is_ros_imu(c))
                .map(|(&id, _)| id)
                .min()
        {
            // no mti raw channel: the first ROS 2 Imu channel stands for it
            channels = vec![(id, Kind::RosImu)];
            chosen = None;
        }
        let mut chunks: Vec<mcap::records::ChunkIndex> = summary
            .chunk_indexes
            .iter()
            .filter(|c| {
                c.message_index_offsets.is_empty()
                    || c.message_index_offsets
                        .keys()
                        .any(|id| channels.iter().any(|(c, _)| c == id))
            })
            .cloned()
            .collect();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        if channels.is_empty() {
            chunks.clear();
        }
        let mut metadata = BTreeMap::new();
        for index in summary
            .metadata_indexes
            .iter()
            .filter(|m| m.name == METADATA_NAME)
        {
            metadata.extend(mcap::read::metadata(bytes, index).map_err(mc)?.metadata);
        }
        Ok(Some(Plan {
            metadata,
            summary,
            chunks,
            channels,
            device: chosen,
        }))
    }

    fn kind_of(&self, id: u16) -> Option<Kind> {
        self.channels
            .iter()
            .find(|&&(c, _)| c == id)
            .map(|&(_, k)| k)
    }

    /// Decodes the wanted messages of `chunks` (a run of this plan's chunks) in order.
    fn decode(
        &self,
        path: &Path,
        bytes: &[u8],
        chunks: &[mcap::records::ChunkIndex],
    ) -> Result<Recording, RecordingError> {
        let mc = |source| RecordingError::Mcap {
            path: path.to_owned(),
            source,
        };
        let mut part = Recording::default();
        for index in chunks {
            for message in self.summary.stream_chunk(bytes, index).map_err(mc)? {
                let message = message.map_err(mc)?;
                if let Some(kind) = self.kind_of(message.channel.id) {
                    decode_into(&mut part, kind, path, &message)?;
                }
            }
        }
        Ok(part)
    }
}

/// Reads a finished file through its chunk index, runs of chunks decoded on all cores. `None`
/// when the file has no summary or no chunk index.
fn read_indexed(
    path: &Path,
    bytes: &[u8],
    device: Option<&str>,
    channels: Channels,
) -> Result<Option<Recording>, RecordingError> {
    let Some(plan) = Plan::of(path, bytes, device, channels)? else {
        return Ok(None);
    };
    let threads = std::thread::available_parallelism()
        .map_or(1, usize::from)
        .clamp(1, 8)
        .min(plan.chunks.len().max(1));
    let per_thread = plan.chunks.len().div_ceil(threads).max(1);
    let plan = &plan;
    let parts: Vec<Result<Recording, RecordingError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = plan
            .chunks
            .chunks(per_thread)
            .map(|run| scope.spawn(move || plan.decode(path, bytes, run)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(worker_died(path))))
            .collect()
    });
    let mut out = Recording::default();
    for part in parts {
        let part = part?;
        out.raw.extend(part.raw);
        out.filtered.extend(part.filtered);
        out.truth.extend(part.truth);
    }
    if plan.channels.iter().any(|&(_, k)| k == Kind::RosImu) {
        number(&mut out.raw, 0);
    }
    if !(out.raw.is_empty() && out.filtered.is_empty() && out.truth.is_empty()) {
        out.device.clone_from(&plan.device);
    }
    Ok(Some(out))
}

/// The error for a decoding thread that panicked (a bug, reported rather than propagated).
fn worker_died(path: &Path) -> RecordingError {
    RecordingError::Mcap {
        path: path.to_owned(),
        source: mcap::McapError::BadIndex,
    }
}

/// Chunks a streaming reader decodes ahead of its consumer.
const STREAM_AHEAD: usize = 16;

/// The `raw` samples of a recording as a stream of batches (one per chunk), decoded on a
/// background thread while the consumer works on the earlier ones. The file's CRCs are checked
/// before the first batch, so a damaged file is refused before anything is used; an error on
/// a later chunk (a message that does not decode) ends the stream with that error.
pub struct RawStream {
    batches: std::sync::mpsc::Receiver<Result<Vec<RawImuSample>, RecordingError>>,
    device: Option<String>,
    expected: Option<u64>,
    metadata: BTreeMap<String, String>,
}

impl RawStream {
    /// The recording's `mti-shm` metadata (device id, product code, rate, config …; empty for
    /// a file without a summary).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// How many `raw` samples the file's statistics say it holds (`None`: no statistics).
    pub fn expected(&self) -> Option<u64> {
        self.expected
    }

    /// The device whose `raw` channel this streams (`None` when the file holds none).
    pub fn device(&self) -> Option<&str> {
        self.device.as_deref()
    }
}

impl Iterator for RawStream {
    type Item = Result<Vec<RawImuSample>, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.batches.recv().ok()
    }
}

/// Opens `path` and streams its `raw` channel (of `device`, or of the first device). A file
/// without a summary is read whole first and streamed as one batch.
pub fn stream_raw(path: &Path, device: Option<&str>) -> Result<RawStream, RecordingError> {
    let bytes = std::fs::read(path).map_err(|source| RecordingError::Io {
        path: path.to_owned(),
        source,
    })?;
    let (tx, rx) = std::sync::mpsc::sync_channel(STREAM_AHEAD);
    let Some(plan) = Plan::of(path, &bytes, device, Channels::RawOnly)? else {
        let (rec, _) = read_linear(path, &bytes, device, Integrity::Whole, Channels::RawOnly)?;
        // the receiver is alive: it is returned below
        let expected = Some(rec.raw.len() as u64);
        let _ = tx.send(Ok(rec.raw));
        return Ok(RawStream {
            batches: rx,
            device: rec.device,
            expected,
            metadata: BTreeMap::new(),
        });
    };
    let device = plan.device.clone();
    let metadata = plan.metadata.clone();
    let expected = plan.summary.stats.as_ref().map(|st| {
        plan.channels
            .iter()
            .filter(|&&(_, k)| k == Kind::Raw || k == Kind::RosImu)
            .filter_map(|(id, _)| st.channel_message_counts.get(id))
            .sum()
    });
    let file = path.to_owned();
    std::thread::Builder::new()
        .name("mcap-decode".to_owned())
        .spawn(move || {
            let ros = plan.channels.iter().any(|&(_, k)| k == Kind::RosImu);
            let mut next_seq = 0;
            for chunk in plan.chunks.chunks(1) {
                let batch = plan.decode(&file, &bytes, chunk).map(|mut r| {
                    if ros {
                        number(&mut r.raw, next_seq);
                        next_seq += r.raw.len() as u64;
                    }
                    r.raw
                });
                let failed = batch.is_err();
                if tx.send(batch).is_err() || failed {
                    return;
                }
            }
        })
        .map_err(|source| RecordingError::Io {
            path: path.to_owned(),
            source,
        })?;
    Ok(RawStream {
        batches: rx,
        device,
        expected,
        metadata,
    })
}

/// Reads the file record by record (a file without a summary; salvage of a cut file).
fn read_linear(
    path: &Path,
    bytes: &[u8],
    device: Option<&str>,
    integrity: Integrity,
    channels: Channels,
) -> Result<(Recording, bool), RecordingError> {
    let mc = |source| RecordingError::Mcap {
        path: path.to_owned(),
        source,
    };
    let salvage = integrity == Integrity::Salvage;
    let options = if salvage {
        Options::ValidateChunkCrcs | Options::IgnoreEndMagic
    } else {
        Options::ValidateChunkCrcs.into()
    };
    let mut out = Recording::default();
    let mut complete = true;
    // a ROS 2 Imu channel, used as raw if the file has no mti raw channel
    let mut ros = Recording::default();
    let mut ros_channel: Option<u16> = None;
    let mut saw_raw = false;
    for message in mcap::MessageStream::new_with_options(bytes, options).map_err(mc)? {
        let m = match message {
            Ok(m) => m,
            Err(_) if salvage => {
                complete = false;
                break;
            }
            Err(e) => return Err(mc(e)),
        };
        let Some((dev, kind)) = Kind::of_topic(&m.channel.topic, channels) else {
            if is_ros_imu(&m.channel) && *ros_channel.get_or_insert(m.channel.id) == m.channel.id {
                decode_into(&mut ros, Kind::RosImu, path, &m)?;
            }
            continue;
        };
        saw_raw |= kind == Kind::Raw;
        match (&out.device, device) {
            (_, Some(want)) if want != dev => continue,
            (Some(seen), None) if seen != dev => continue,
            _ => {}
        }
        decode_into(&mut out, kind, path, &m)?;
        if out.device.is_none() {
            out.device = Some(dev.to_owned());
        }
    }
    if !saw_raw && !ros.raw.is_empty() {
        number(&mut ros.raw, 0);
        out.raw = ros.raw;
    }
    Ok((out, complete))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ImuCovariance, Recorder};
    use std::collections::BTreeMap;

    fn write(path: &Path, n: u64) -> Vec<RawImuSample> {
        let cov = ImuCovariance::from_density(5e-4, 8e-4, 100.0);
        let meta = BTreeMap::from([("device_id".to_owned(), "0160 TEST".to_owned())]);
        let mut r = Recorder::create(path, "imu0", cov, &meta).unwrap();
        r.attach(
            "config.toml",
            "application/toml",
            b"[driver]\nrate = 100.0\n",
        )
        .unwrap();
        let raws: Vec<_> = (0..n)
            .map(|k| RawImuSample {
                seq: k,
                stamp_ns: 1_000_000_000 + k * 10_000_000,
                gyr: [1e-3 * k as f64, 0.5, -0.25],
                ..Default::default()
            })
            .collect();
        for s in &raws {
            r.raw(s).unwrap();
            r.truth(&ImuTruth {
                seq: s.seq,
                ..Default::default()
            })
            .unwrap();
        }
        r.finish().unwrap();
        raws
    }

    #[test]
    fn indexed_and_linear_reads_agree_over_many_chunks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("many.mcap");
        let raws = write(&path, 6000); // several 256 KiB chunks
        let bytes = std::fs::read(&path).unwrap();
        let indexed = read_indexed(&path, &bytes, None, Channels::All)
            .unwrap()
            .unwrap();
        let (linear, complete) =
            read_linear(&path, &bytes, None, Integrity::Whole, Channels::All).unwrap();
        assert!(complete);
        let chunks = Summary::read(&bytes).unwrap().unwrap().chunk_indexes.len();
        assert!(chunks > 2, "only {chunks} chunks");
        assert!(
            indexed.raw == raws,
            "indexed read differs from what was written"
        );
        assert!(linear.raw == raws);
        assert_eq!(indexed.truth.len(), 6000);
        assert_eq!(indexed.device.as_deref(), Some("imu0"));
        assert!(
            read_indexed(&path, &bytes, Some("imu1"), Channels::All)
                .unwrap()
                .unwrap()
                .raw
                .is_empty()
        );
    }

    #[test]
    fn the_stream_yields_what_read_raw_returns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let raws = write(&path, 6000);
        let stream = stream_raw(&path, None).unwrap();
        assert_eq!(stream.expected(), Some(6000));
        assert_eq!(stream.device(), Some("imu0"));
        assert_eq!(stream.metadata()["device_id"], "0160 TEST");
        assert_eq!(
            stream.metadata()["mti_shm_version"],
            env!("CARGO_PKG_VERSION")
        );
        let mut batches = 0;
        let mut got = Vec::new();
        for b in stream {
            got.extend(b.unwrap());
            batches += 1;
        }
        assert!(batches > 2, "{batches} batches");
        assert!(got == raws, "streamed samples differ");
        // a damaged file is refused before the first batch
        let mut bytes = std::fs::read(&path).unwrap();
        let mid = bytes.len() / 3;
        bytes[mid] ^= 1;
        let bad = dir.path().join("bad.mcap");
        std::fs::write(&bad, &bytes).unwrap();
        let e = stream_raw(&bad, None).err().unwrap().to_string();
        assert!(e.contains("bad.mcap") && e.contains("CRC"), "{e}");
    }

    #[test]
    fn a_flipped_byte_anywhere_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.mcap");
        write(&path, 300);
        let bytes = std::fs::read(&path).unwrap();
        let bad = dir.path().join("bad.mcap");
        // every byte but the closing magic's last one, in steps that hit every record kind
        for at in (0..bytes.len() - 1).step_by(13) {
            let mut b = bytes.clone();
            b[at] ^= 0x10;
            std::fs::write(&bad, &b).unwrap();
            let footer = mcap::read::footer(&b).ok();
            assert!(
                read(&bad, None).is_err(),
                "flip at {at} of {} read as good; {footer:?}",
                b.len()
            );
        }
    }
}
