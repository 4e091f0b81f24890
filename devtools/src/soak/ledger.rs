//! The loss ledger: every MTData2 frame the emulator produced (its `--log-sent` JSON lines)
//! matched, in order, against every raw sample the driver published (as the fast consumer
//! received them), so each frame that was not published is known and classified.
//!
//! Matching key: SampleTimeFine (the low 32 bits of the sample's unwrapped value equal the
//! emulator's), searched forward from the last match within [`MATCH_WINDOW_NS`] of the
//! sample's stamp. The frames skipped between two matches of one driver session are the
//! driver's losses; each is explained by a fault the emulator logged for it (a field whose
//! name says it cost the frame: `corrupted`, `dropped`, `unplugged`, …), or by the reconnect
//! after an unplug (frames produced after the replug, before the driver reopened the port),
//! or it is unexplained. Frames before the first published sample, between two driver
//! sessions (a restart) and after the last one are counted apart.

use mti_emulator::SentFrame;
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use thiserror::Error;

/// A line of the emulator's sent-frames log that is not a [`SentFrame`].
#[derive(Debug, Error)]
#[error("sent-frames log line {line:?}: {source}")]
pub struct LedgerError {
    /// The line.
    pub line: String,
    /// What serde said (the field at fault).
    pub source: serde_json::Error,
}

/// How far (ns) past a sample's stamp the matching frame is searched for in the log.
pub(super) const MATCH_WINDOW_NS: u64 = 5_000_000_000;
/// At most this many log frames wait for a published sample; older ones are counted as
/// [`Ledger::overflow`] (a driver that published nothing for minutes).
const MAX_PENDING_LOG: usize = 2_000_000;
/// Unexplained frames kept as examples.
const MAX_EXAMPLES: usize = 10;

/// One frame of the emulator's log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Sent {
    pc: u16,
    stf: u32,
    t_ns: u64,
    /// Bit i: fault field i of [`Ledger::fields`] was set for this frame.
    faults: u64,
}

/// One sample the driver published, as the fast consumer received it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Published {
    /// Driver session.
    pub session: u64,
    /// `seq` within the session.
    pub seq: u64,
    /// Unwrapped PacketCounter.
    pub packet_counter: u64,
    /// Unwrapped SampleTimeFine, 10 kHz ticks.
    pub sample_time_fine: u64,
    /// Measurement instant, `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// Samples the fast consumer missed just before this one.
    pub missed_before: u64,
}

/// A frame that was not published and that no fault explains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub(super) struct Unexplained {
    /// Its PacketCounter (16 bits, as sent).
    pub pc: u16,
    /// Its SampleTimeFine (32 bits, as sent).
    pub stf: u32,
    /// Its true sample instant, `CLOCK_MONOTONIC` ns.
    pub t_ns: u64,
}

/// What the ledger has counted so far.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub(super) struct LedgerCounts {
    /// Frames the emulator produced (log lines read).
    pub frames: u64,
    /// Frames per fault field that was set (true or above 0), whether the frame was lost or
    /// not.
    pub faulted: BTreeMap<String, u64>,
    /// Sums of the numeric fields (`skipped_bytes`, `bad_checksums`, `garbage` bytes, …):
    /// what a conforming decoder counts, by the emulator's reckoning.
    pub sums: BTreeMap<String, u64>,
    /// Unplug events (runs of `unplugged` frames).
    pub unplugs: u64,
    /// Published samples matched to a frame.
    pub matched: u64,
    /// Published samples with no frame in the log (should be 0).
    pub unmatched_published: u64,
    /// Published samples whose frame the log says did not reach the host intact, per fault
    /// (should be empty: a damaged frame published, or a wrong log).
    pub published_faulted: BTreeMap<String, u64>,
    /// Frames before the first published sample (the driver was setting the device up).
    pub before_first: u64,
    /// Frames between two driver sessions (the driver was restarting).
    pub between_sessions: u64,
    /// Frames after the last published sample (the run was stopping); final only.
    pub after_last: u64,
    /// Frames lost within a driver session (the driver's PacketCounter gaps).
    pub lost_in_session: u64,
    /// Of those, explained per fault field.
    pub explained: BTreeMap<String, u64>,
    /// Of those, produced after a replug before the driver reopened the port.
    pub reconnect: u64,
    /// Of those, behind a gap of the fast consumer (counted there, not here).
    pub consumer_gap: u64,
    /// Of those, with no explanation.
    pub unexplained: u64,
    /// Gaps whose PacketCounter step disagrees with the frames missing in the log.
    pub counter_mismatch: u64,
    /// Frames dropped from a log that waited too long for a published sample.
    pub overflow: u64,
    /// Most published samples that waited at once for their frame to appear in the log (the
    /// emulator logs a frame once it knows its fate).
    pub max_waiting_published: u64,
    /// Most log frames that waited at once for a published sample.
    pub max_waiting_frames: u64,
    /// The first unexplained frames.
    pub examples: Vec<Unexplained>,
}

/// Matches the emulator's log against the published samples as both arrive.
#[derive(Debug, Default)]
pub(super) struct Ledger {
    fields: Vec<String>,
    log: VecDeque<Sent>,
    published: VecDeque<Published>,
    /// The last matched sample: session and PacketCounter.
    last: Option<(u64, u64)>,
    in_unplug: bool,
    counts: LedgerCounts,
    partial: String,
}

/// The fault fields that cost a frame, in the order they explain a lost frame that has
/// several (the unplug first: it is why the rest happened).
const LOSS_FIELDS: [&str; 5] = [
    "unplugged",
    "dropped",
    "corrupted",
    "byte_dropped",
    "line_dropped",
];

/// Whether a fault field's name says the frame did not reach the driver intact (the
/// [`LOSS_FIELDS`] and any other name with one of their stems).
fn costs_the_frame(field: &str) -> bool {
    ["corrupt", "drop", "unplug", "cut", "trunc"]
        .iter()
        .any(|w| field.contains(w))
}

enum Search {
    Found(usize),
    NotFound,
    NeedMore,
}

impl Ledger {
    /// An empty ledger.
    pub(super) fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub(super) fn counts(&self) -> &LedgerCounts {
        &self.counts
    }

    /// Takes bytes read from the log file (any split); complete lines are parsed. Lines that
    /// are not JSON objects are an error naming the line.
    pub(super) fn feed_bytes(&mut self, bytes: &[u8]) -> Result<(), LedgerError> {
        self.partial.push_str(&String::from_utf8_lossy(bytes));
        let text = std::mem::take(&mut self.partial);
        let complete = text.rfind('\n').map_or(0, |i| i + 1);
        let (lines, rest) = text.split_at(complete);
        for line in lines.lines().map(str::trim).filter(|l| !l.is_empty()) {
            self.feed_line(line)?;
        }
        self.partial = rest.to_owned();
        Ok(())
    }

    /// Frames and samples waiting to be matched.
    pub(super) fn pending(&self) -> (usize, usize) {
        (self.log.len(), self.published.len())
    }

    /// Takes one log line: a [`SentFrame`].
    pub(super) fn feed_line(&mut self, line: &str) -> Result<(), LedgerError> {
        let frame: SentFrame = serde_json::from_str(line).map_err(|source| LedgerError {
            line: line.to_owned(),
            source,
        })?;
        let (pc, stf, t_ns) = (frame.pc, frame.stf, frame.t_ns);
        let mut faults = 0u64;
        for (k, flag, n) in frame.fate_fields() {
            if !flag {
                *self.counts.sums.entry(k.to_owned()).or_default() += n;
            }
            if n == 0 {
                continue;
            }
            let i = match self.fields.iter().position(|f| f == k) {
                Some(i) => i,
                None => {
                    self.fields.push(k.to_owned());
                    self.fields.len() - 1
                }
            };
            if i < 64 {
                faults |= 1 << i;
            }
            *self.counts.faulted.entry(k.to_owned()).or_default() += 1;
        }
        let unplugged = self.has(faults, "unplugged");
        if unplugged && !self.in_unplug {
            self.counts.unplugs += 1;
        }
        self.in_unplug = unplugged;
        self.counts.frames += 1;
        self.log.push_back(Sent {
            pc,
            stf,
            t_ns,
            faults,
        });
        let n = self.log.len() as u64;
        self.counts.max_waiting_frames = self.counts.max_waiting_frames.max(n);
        while self.log.len() > MAX_PENDING_LOG {
            self.log.pop_front();
            self.counts.overflow += 1;
        }
        Ok(())
    }

    fn has(&self, faults: u64, field: &str) -> bool {
        self.fields
            .iter()
            .position(|f| f == field)
            .is_some_and(|i| i < 64 && faults & (1 << i) != 0)
    }

    /// Takes one published sample.
    pub(super) fn feed_published(&mut self, p: Published) {
        self.published.push_back(p);
        let n = self.published.len() as u64;
        self.counts.max_waiting_published = self.counts.max_waiting_published.max(n);
    }

    /// Matches what can be matched. With `last`, the log is complete: samples still
    /// unmatched have no frame, and the frames left are after the last sample.
    pub(super) fn step(&mut self, last: bool) {
        while let Some(&p) = self.published.front() {
            match self.search(&p) {
                Search::Found(k) => {
                    self.published.pop_front();
                    let skipped: Vec<Sent> = self.log.drain(..k).collect();
                    if let Some(f) = self.log.pop_front()
                        && let Some(cause) = self.cause(&f)
                    {
                        *self.counts.published_faulted.entry(cause).or_default() += 1;
                    }
                    self.account(&p, &skipped);
                }
                Search::NotFound => {
                    self.published.pop_front();
                    self.counts.unmatched_published += 1;
                }
                Search::NeedMore if last => {
                    self.published.pop_front();
                    self.counts.unmatched_published += 1;
                }
                Search::NeedMore => break,
            }
        }
        if last {
            self.counts.after_last += self.log.len() as u64;
            self.log.clear();
        }
    }

    fn search(&self, p: &Published) -> Search {
        let stf = p.sample_time_fine as u32;
        let limit = p.stamp_ns.saturating_add(MATCH_WINDOW_NS);
        for (k, f) in self.log.iter().enumerate() {
            if f.stf == stf {
                return Search::Found(k);
            }
            if f.t_ns > limit {
                return Search::NotFound;
            }
        }
        Search::NeedMore
    }

    fn account(&mut self, p: &Published, skipped: &[Sent]) {
        self.counts.matched += 1;
        let n = skipped.len() as u64;
        match self.last {
            None => self.counts.before_first += n,
            Some((session, _)) if session != p.session => self.counts.between_sessions += n,
            Some((_, last_pc)) => {
                if p.packet_counter.wrapping_sub(last_pc) != n + 1 {
                    self.counts.counter_mismatch += 1;
                }
                self.counts.lost_in_session += n;
                if p.missed_before > 0 {
                    self.counts.consumer_gap += n;
                } else {
                    self.classify(skipped);
                }
            }
        }
        self.last = Some((p.session, p.packet_counter));
    }

    /// The fault that cost frame `f`, if one did.
    fn cause(&self, f: &Sent) -> Option<String> {
        LOSS_FIELDS
            .iter()
            .map(|n| (*n).to_owned())
            .find(|n| self.has(f.faults, n))
            .or_else(|| {
                self.fields
                    .iter()
                    .enumerate()
                    .find(|(i, n)| *i < 64 && f.faults & (1 << i) != 0 && costs_the_frame(n))
                    .map(|(_, n)| n.clone())
            })
    }

    fn classify(&mut self, run: &[Sent]) {
        let mut after_unplug = false;
        for f in run {
            let cause = self.cause(f);
            if self.has(f.faults, "unplugged") {
                after_unplug = true;
            }
            match cause {
                Some(c) => *self.counts.explained.entry(c).or_default() += 1,
                None if after_unplug => self.counts.reconnect += 1,
                None => {
                    self.counts.unexplained += 1;
                    if self.counts.examples.len() < MAX_EXAMPLES {
                        self.counts.examples.push(Unexplained {
                            pc: f.pc,
                            stf: f.stf,
                            t_ns: f.t_ns,
                        });
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(pc: u16, faults: &str) -> String {
        let f = |k: &str| faults.contains(k);
        SentFrame {
            pc,
            stf: 1000 + u32::from(pc) * 5,
            t_ns: u64::from(pc) * 500_000,
            corrupted: f("c"),
            dropped: f("d"),
            unplugged: f("u"),
            split: if f("s") { 17 } else { 0 },
            skipped_bytes: if f("c") { 40 } else { 0 },
            ..SentFrame::default()
        }
        .json_line()
    }

    fn publish(l: &mut Ledger, session: u64, seq: u64, pc: u16) {
        l.feed_published(Published {
            session,
            seq,
            packet_counter: u64::from(pc),
            sample_time_fine: 1000 + u64::from(pc) * 5,
            stamp_ns: u64::from(pc) * 500_000,
            missed_before: 0,
        });
    }

    #[test]
    fn faults_unplugs_reconnects_and_unexplained_losses_are_told_apart() -> Result<(), LedgerError>
    {
        let mut l = Ledger::new();
        // 0 before the driver; 1–3 published; 4 dropped, 5 corrupted; 6 published; 7–8
        // unplugged, 9 after the replug; 10 published; 11 split and lost (unexplained);
        // 12 published; 13 clean and lost (unexplained); 14 published; 15 after the end.
        let faults = [
            "", "", "", "", "d", "c", "", "u", "u", "", "", "s", "", "", "", "",
        ];
        let mut text = String::new();
        for (pc, f) in faults.iter().enumerate() {
            text.push_str(&line(pc as u16, f));
        }
        // split anywhere in the bytes
        let (a, b) = text.as_bytes().split_at(37);
        l.feed_bytes(a)?;
        for (seq, pc) in [1u16, 2, 3, 6, 10, 12, 14].iter().enumerate() {
            publish(&mut l, 7, seq as u64, *pc);
        }
        l.step(false);
        assert_eq!(l.counts().matched, 0, "nothing to match yet");
        l.feed_bytes(b)?;
        l.step(true);
        let c = l.counts();
        assert_eq!(c.frames, 16);
        assert_eq!(c.matched, 7);
        assert_eq!(c.before_first, 1);
        assert_eq!(c.after_last, 1);
        assert_eq!(c.lost_in_session, 7);
        assert_eq!(c.explained.get("dropped"), Some(&1));
        assert_eq!(c.explained.get("corrupted"), Some(&1));
        assert_eq!(c.explained.get("unplugged"), Some(&2));
        assert_eq!(c.reconnect, 1);
        assert_eq!(c.unexplained, 2);
        assert_eq!(c.unplugs, 1);
        assert_eq!(c.faulted.get("split"), Some(&1));
        assert_eq!(c.sums.get("split"), Some(&17));
        assert_eq!(c.sums.get("skipped_bytes"), Some(&40));
        assert_eq!(c.counter_mismatch, 0);
        assert_eq!(c.examples.first().map(|e| e.pc), Some(11));
        assert!(c.published_faulted.is_empty());
        Ok(())
    }

    #[test]
    fn a_restart_and_a_sample_without_frame_are_counted_apart() -> Result<(), LedgerError> {
        let mut l = Ledger::new();
        for pc in 0..10u16 {
            l.feed_line(line(pc, "").trim())?;
        }
        publish(&mut l, 1, 0, 0);
        publish(&mut l, 1, 1, 1);
        publish(&mut l, 2, 0, 5);
        // a sample whose stf is in no frame, far past the log's last instant
        l.feed_published(Published {
            session: 2,
            seq: 1,
            packet_counter: 6,
            sample_time_fine: 3,
            stamp_ns: 0,
            missed_before: 0,
        });
        publish(&mut l, 2, 2, 6);
        l.feed_line(line(10, "c").trim())?;
        publish(&mut l, 2, 3, 10);
        l.step(true);
        let c = l.counts();
        assert_eq!(c.between_sessions, 3);
        assert_eq!(c.unmatched_published, 1);
        assert_eq!(c.after_last, 0);
        assert_eq!(c.lost_in_session, 3);
        assert_eq!(c.published_faulted.get("corrupted"), Some(&1));
        assert!(l.feed_line("{\"pc\":1}").is_err());
        assert!(l.feed_line("garbage").is_err());
        Ok(())
    }
}
