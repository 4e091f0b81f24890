//! The typed records `mti-fault-client` writes ([`FaultRecord`], one JSON object per line, to
//! the file given by its `--records` flag), and reading them back: the whole file
//! ([`read_records`]) or as it grows ([`RecordTail`]). The client flushes each line before
//! its next receive, so a client killed at any moment leaves complete records and at most one
//! partial last line, which is not a record.

use crate::LogTail;
use mti_schemas::names::Topic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why records could not be written or read.
#[derive(Debug, Error)]
pub enum RecordError {
    /// A record did not encode as JSON.
    #[error("encoding a fault-client record: {0}")]
    Encode(#[source] serde_json::Error),
    /// The records file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The records file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A complete line is not a [`FaultRecord`].
    #[error("{path}: not a fault-client record: `{line}`: {source}")]
    Parse {
        /// The records file.
        path: PathBuf,
        /// The line.
        line: String,
        /// What serde said.
        source: serde_json::Error,
    },
}

/// One record of the fault client.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "record", rename_all = "snake_case")]
pub enum FaultRecord {
    /// Both subscriptions exist (`CLOCK_MONOTONIC` ns).
    Ready {
        /// When, ns.
        ns: u64,
    },
    /// One sample as the client library reported it.
    Sample {
        /// `raw` or `filtered`.
        #[serde(with = "topic_name")]
        topic: Topic,
        /// The sample's session.
        session: u64,
        /// The sample's `seq`.
        seq: u64,
        /// Samples the client reports missed before this one.
        missed_before: u64,
        /// The first sample of a new session.
        new_session: bool,
        /// The sample's device-clock stamp, ns.
        stamp_ns: u64,
        /// When the driver published the sample (or its raw origin), `CLOCK_MONOTONIC` ns.
        origin_publish_ns: u64,
        /// When the client received it, `CLOCK_MONOTONIC` ns.
        recv_ns: u64,
    },
    /// The subscription's counters (`stats()`), every 100 samples and at exit.
    Stats {
        /// `raw` or `filtered`.
        #[serde(with = "topic_name")]
        topic: Topic,
        /// Samples received.
        received: u64,
        /// Samples missed.
        missed: u64,
        /// Sessions seen.
        sessions: u64,
        /// Samples whose `seq` went backwards.
        backwards: u64,
    },
    /// The start or end of a stall (`--stall-after-ms`).
    Stall {
        /// Start or end.
        phase: StallPhase,
        /// When, `CLOCK_MONOTONIC` ns.
        ns: u64,
        /// Samples held borrowed during the stall.
        held: u64,
    },
    /// The client finished cleanly (`CLOCK_MONOTONIC` ns).
    End {
        /// When, ns.
        ns: u64,
    },
}

/// Which end of a stall a [`FaultRecord::Stall`] marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StallPhase {
    /// The client stops reading (holding its samples).
    Start,
    /// The client releases them and reads on.
    End,
}

/// A topic as its name (`"raw"`, `"filtered"`).
mod topic_name {
    use mti_schemas::names::Topic;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(t: &Topic, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(t.as_str())
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Topic, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// One record as a JSON line.
pub fn to_line(record: &FaultRecord) -> Result<String, RecordError> {
    serde_json::to_string(record).map_err(RecordError::Encode)
}

fn parse(line: &str, path: &Path) -> Result<FaultRecord, RecordError> {
    serde_json::from_str(line).map_err(|source| RecordError::Parse {
        path: path.to_owned(),
        line: line.to_owned(),
        source,
    })
}

/// Every complete record of the file (a partial last line is not one).
pub fn read_records(path: &Path) -> Result<Vec<FaultRecord>, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Read {
        path: path.to_owned(),
        source,
    })?;
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    complete.lines().map(|l| parse(l, path)).collect()
}

/// Follows a records file as the client writes it.
pub struct RecordTail {
    path: PathBuf,
    tail: LogTail,
}

impl RecordTail {
    /// Follows `path` from its start.
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            tail: LogTail::new(path),
        }
    }

    /// The complete records added since the last call.
    pub fn records(&mut self) -> Result<Vec<FaultRecord>, RecordError> {
        self.tail
            .lines()
            .iter()
            .map(|l| parse(l, &self.path))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_as_json_lines() {
        let r = FaultRecord::Sample {
            topic: Topic::Filtered,
            session: 9,
            seq: 4,
            missed_before: 1,
            new_session: false,
            stamp_ns: 10,
            origin_publish_ns: 11,
            recv_ns: 12,
        };
        let line = to_line(&r).unwrap();
        assert!(line.contains("\"record\":\"sample\""), "{line}");
        assert!(line.contains("\"topic\":\"filtered\""), "{line}");
        assert_eq!(parse(&line, Path::new("x")).unwrap(), r);
        assert!(
            parse(
                "{\"record\":\"sample\",\"topic\":\"other\"}",
                Path::new("x")
            )
            .is_err()
        );
    }
}
