//! The emulator's typed files: the sent-frames log (`--log-sent FILE`), one [`SentFrame`] per
//! MTData2 frame it produced, as a JSON line, with the frame's fate ([`read_sent_log`] reads
//! it back); and its summary (`--summary FILE`), the [`EmulatorStats`] it ends with as one
//! JSON object ([`write_summary`], [`read_summary`]). The types the emulator writes and the
//! tests and `mti-dev soak` read: nothing reads the emulator's log text.

use crate::EmulatorStats;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// One frame the emulator produced, with its fate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SentFrame {
    /// The frame's PacketCounter.
    pub pc: u16,
    /// The frame's SampleTimeFine, in ticks of 100 µs.
    pub stf: u32,
    /// The true sample instant, `CLOCK_MONOTONIC` ns (the stamp the driver should give).
    pub t_ns: u64,
    /// Written damaged: the checksum (or header) fails.
    pub corrupted: bool,
    /// Not written at all.
    pub dropped: bool,
    /// Written with one byte deleted.
    pub byte_dropped: bool,
    /// Produced while unplugged, in flight when the cable was pulled, or after a replug
    /// before the host set the device up again: never reached the host.
    pub unplugged: bool,
    /// Lost on the line: bytes the pty did not take, or sent while the host's port ran at
    /// another speed.
    pub line_dropped: bool,
    /// Bytes of random garbage written before the frame.
    pub garbage: u64,
    /// Bytes of a false preamble written before the frame.
    pub false_preamble: u64,
    /// The byte offset the frame's write was cut in two at (0: written whole).
    pub split: u64,
    /// Bytes a conforming decoder skips while it reads this write (and what it resolves of
    /// the ones before).
    pub skipped_bytes: u64,
    /// Bad checksums a conforming decoder counts on this write.
    pub bad_checksums: u64,
    /// Bad headers a conforming decoder counts on this write.
    pub bad_headers: u64,
    /// The emulator stopped before the host read it.
    pub unread: bool,
}

impl SentFrame {
    /// Reached the host intact: a conforming driver publishes it.
    pub fn clean(&self) -> bool {
        !(self.corrupted
            || self.dropped
            || self.byte_dropped
            || self.unplugged
            || self.line_dropped)
    }

    /// What a conforming decoder counts for this write: bytes skipped, bad checksums, bad
    /// headers.
    pub fn counts(&self) -> [u64; 3] {
        [self.skipped_bytes, self.bad_checksums, self.bad_headers]
    }

    /// The fate fields by name, in the order of the log: each a flag (`true`: 0 or 1) or a
    /// count (`false`), with its value.
    pub fn fate_fields(&self) -> [(&'static str, bool, u64); 12] {
        let f = u64::from;
        [
            ("corrupted", true, f(self.corrupted)),
            ("dropped", true, f(self.dropped)),
            ("byte_dropped", true, f(self.byte_dropped)),
            ("unplugged", true, f(self.unplugged)),
            ("line_dropped", true, f(self.line_dropped)),
            ("garbage", false, self.garbage),
            ("false_preamble", false, self.false_preamble),
            ("split", false, self.split),
            ("skipped_bytes", false, self.skipped_bytes),
            ("bad_checksums", false, self.bad_checksums),
            ("bad_headers", false, self.bad_headers),
            ("unread", true, f(self.unread)),
        ]
    }

    /// The frame as one line of the log (JSON and a newline).
    pub fn json_line(&self) -> String {
        // a struct of numbers and bools always serializes
        let mut line = serde_json::to_string(self).unwrap_or_default();
        line.push('\n');
        line
    }
}

/// Why a sent-frames log could not be read.
#[derive(Debug, Error)]
pub enum SentLogError {
    /// The file could not be read.
    #[error("reading the sent-frames log {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The summary could not be written.
    #[error("writing the emulator's summary {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The summary is not an [`EmulatorStats`].
    #[error("the emulator's summary {path}: {source}")]
    Summary {
        /// The file.
        path: PathBuf,
        /// What serde said (the field at fault).
        source: serde_json::Error,
    },
    /// A line is not a [`SentFrame`].
    #[error("sent-frames log {path}, line {line}: {source}")]
    Line {
        /// The file.
        path: PathBuf,
        /// The line number, from 1.
        line: usize,
        /// What serde said (the field at fault).
        source: serde_json::Error,
    },
}

/// Reads a sent-frames log: every line must be a whole [`SentFrame`].
pub fn read_sent_log(path: &Path) -> Result<Vec<SentFrame>, SentLogError> {
    let text = std::fs::read_to_string(path).map_err(|source| SentLogError::Read {
        path: path.to_owned(),
        source,
    })?;
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|source| SentLogError::Line {
                path: path.to_owned(),
                line: i + 1,
                source,
            })
        })
        .collect()
}

/// Writes the emulator's summary: `stats` as one JSON object.
pub fn write_summary(path: &Path, stats: &EmulatorStats) -> Result<(), SentLogError> {
    // a struct of numbers always serializes
    let text = serde_json::to_string_pretty(stats).unwrap_or_default();
    std::fs::write(path, text + "\n").map_err(|source| SentLogError::Write {
        path: path.to_owned(),
        source,
    })
}

/// Reads the emulator's summary (`--summary FILE`): it must be a whole [`EmulatorStats`].
pub fn read_summary(path: &Path) -> Result<EmulatorStats, SentLogError> {
    let text = std::fs::read_to_string(path).map_err(|source| SentLogError::Read {
        path: path.to_owned(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| SentLogError::Summary {
        path: path.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_round_trips_and_a_missing_field_is_refused() {
        let f = SentFrame {
            pc: 65535,
            stf: 7,
            t_ns: 1,
            dropped: true,
            garbage: 3,
            ..SentFrame::default()
        };
        let line = f.json_line();
        assert!(line.ends_with('\n') && !line.trim_end().contains('\n'));
        assert_eq!(serde_json::from_str::<SentFrame>(&line).unwrap(), f);
        assert!(!f.clean());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sent.jsonl");
        std::fs::write(&path, format!("{line}{{\"pc\":1}}\n")).unwrap();
        let e = read_sent_log(&path).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("missing field"), "{e}");
    }

    #[test]
    fn the_summary_round_trips_and_a_foreign_field_is_refused() {
        let mut stats = EmulatorStats {
            frames: 12,
            unplugs: 2,
            replugs: 2,
            resets: 1,
            ..EmulatorStats::default()
        };
        stats.lateness.p99_ns = 4000;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("emulator.json");
        write_summary(&path, &stats).unwrap();
        assert_eq!(read_summary(&path).unwrap(), stats);
        std::fs::write(&path, "{\"frames\": 1, \"extra\": 2}").unwrap();
        let e = read_summary(&path).unwrap_err().to_string();
        assert!(e.contains("emulator.json") && e.contains("extra"), "{e}");
    }
}
