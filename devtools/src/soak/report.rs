//! What `mti-dev soak` prints: one [`Interval`] per `--interval`, a [`Summary`] at the end, as
//! text lines or (`--json`) one JSON object per line.

use super::consumers::{Tallies, TopicTally};
use super::counters::DriverCounters;
use super::ledger::LedgerCounts;
use super::memory::Mem;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Received and reported-missed samples of one topic at one consumer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct Counts {
    /// Samples received.
    pub received: u64,
    /// Samples the client reported missed.
    pub missed: u64,
}

impl From<&TopicTally> for Counts {
    fn from(t: &TopicTally) -> Self {
        Self {
            received: t.received(),
            missed: t.missed(),
        }
    }
}

/// Both topics at one consumer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct ConsumerCounts {
    /// `raw`.
    pub raw: Counts,
    /// `filtered`.
    pub filtered: Counts,
}

/// Latency percentiles, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub(super) struct Latency {
    /// Samples measured.
    pub n: u64,
    /// Median, µs.
    pub p50: f64,
    /// 99th percentile, µs.
    pub p99: f64,
    /// 99.9th percentile, µs.
    pub p999: f64,
    /// Largest, µs.
    pub max: f64,
}

impl From<&Histogram<u64>> for Latency {
    fn from(h: &Histogram<u64>) -> Self {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
        Self {
            n: h.len(),
            p50: us(0.5),
            p99: us(0.99),
            p999: us(0.999),
            max: h.max() as f64 / 1e3,
        }
    }
}

/// Resident memory of the processes, MiB (`VmRSS`); absent while a process is not running.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub(super) struct Rss {
    /// `mti-driver --source serial`.
    pub driver: Option<f64>,
    /// `mti-filter`.
    pub filter: Option<f64>,
    /// `mti-emulator`.
    pub emulator: Option<f64>,
    /// This `mti-dev soak` process (the consumers and the ledger).
    pub mti: Option<f64>,
}

/// Restarts of the supervised children.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct Restarts {
    /// Driver restarts.
    pub driver: u64,
    /// Filter restarts.
    pub filter: u64,
}

/// One line per `--interval`.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Interval {
    /// Always `"interval"`.
    pub kind: &'static str,
    /// Seconds since the driver started.
    pub elapsed_s: f64,
    /// Raw samples the driver published so far (all sessions: last `seq` + 1 summed, as the
    /// fast consumer saw them).
    pub published: u64,
    /// Published per second over this interval, Hz.
    pub rate_hz: f64,
    /// Driver sessions so far.
    pub sessions: u64,
    /// The fast consumer.
    pub fast: ConsumerCounts,
    /// The slow consumer.
    pub slow: ConsumerCounts,
    /// Frames missing by PacketCounter in the published samples so far.
    pub lost_frames: u64,
    /// Of those, and of the other frames the ledger has classified, unexplained so far.
    pub unexplained_frames: u64,
    /// The driver's own counters (its last status line: up to 10 s old).
    pub driver: DriverCounters,
    /// Frames the emulator faulted so far, per fault.
    pub emulator_faults: BTreeMap<String, u64>,
    /// Unplugs so far.
    pub unplugs: u64,
    /// Frames of the emulator's log and published samples the ledger holds unmatched.
    pub ledger_pending: (usize, usize),
    /// Restarts so far.
    pub restarts: Restarts,
    /// Fast consumer's filtered samples in this interval: reception − raw publish, µs.
    pub latency_us: Latency,
    /// Resident memory now (`VmRSS`).
    pub rss_mib: Rss,
    /// Of that, anonymous (`RssAnon`: heap and stacks).
    pub anon_mib: Rss,
}

impl Interval {
    /// The interval as one text line.
    pub(super) fn text(&self) -> String {
        let mib = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.1}"));
        format!(
            "{:>6.0} s  pub {:>8} ({:>6.1} Hz)  fast raw {}/{} filt {}/{}  slow raw {}/{} filt {}/{}  lost {} (unexpl {})  bad {}  unplugs {}  restarts {}/{}  lat p50 {:.0} p99 {:.0} max {:.0} µs  rss drv {} flt {} emu {} mti {} MiB",
            self.elapsed_s,
            self.published,
            self.rate_hz,
            self.fast.raw.received,
            self.fast.raw.missed,
            self.fast.filtered.received,
            self.fast.filtered.missed,
            self.slow.raw.received,
            self.slow.raw.missed,
            self.slow.filtered.received,
            self.slow.filtered.missed,
            self.lost_frames,
            self.unexplained_frames,
            self.driver.bad_frames(),
            self.unplugs,
            self.restarts.driver,
            self.restarts.filter,
            self.latency_us.p50,
            self.latency_us.p99,
            self.latency_us.max,
            mib(self.rss_mib.driver),
            mib(self.rss_mib.filter),
            mib(self.rss_mib.emulator),
            mib(self.rss_mib.mti),
        )
    }
}

/// One topic at one consumer checked against what was published, per driver session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct TopicCheck {
    /// Samples received.
    pub received: u64,
    /// Samples the client reported missed (per session, summed).
    pub reported_missed: u64,
    /// Samples published in the sessions it saw that it did not receive.
    pub true_loss: u64,
    /// The client's `stats()`: received.
    pub client_received: u64,
    /// The client's `stats()`: missed.
    pub client_missed: u64,
    /// Samples whose `seq` went backwards (dropped by the client).
    pub backwards: u64,
    /// Sum over sessions of |received + reported missed − published|, plus the difference
    /// between the client's totals and the counts here: 0 when the accounting is exact.
    pub mismatch: u64,
    /// Samples of the last session published after the last one received: still queued for
    /// the consumer when the driver stopped. iceoryx2 discards a stopped publisher's
    /// undelivered samples, and no client can report a loss after its last sample, so these
    /// are counted here and kept out of `true_loss` and `mismatch`.
    pub unread_at_stop: u64,
}

impl TopicCheck {
    /// Checks `t` against `published(session)`.
    pub(super) fn new(t: &TopicTally, published: impl Fn(u64) -> u64) -> Self {
        let mut c = Self {
            received: t.received(),
            reported_missed: t.missed(),
            client_received: t.client_received,
            client_missed: t.client_missed,
            backwards: t.client_backwards,
            ..Self::default()
        };
        let last = t.sessions.len().saturating_sub(1);
        for (i, s) in t.sessions.iter().enumerate() {
            let mut p = published(s.session);
            if i == last && s.received > 0 {
                let seen = s.last_seq + 1;
                c.unread_at_stop = p.saturating_sub(seen);
                p = p.min(seen);
            }
            c.true_loss += p.saturating_sub(s.received);
            c.mismatch += (s.received + s.missed).abs_diff(p);
        }
        c.mismatch +=
            c.client_received.abs_diff(c.received) + c.client_missed.abs_diff(c.reported_missed);
        c
    }
}

/// The four topic checks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct Checks {
    /// Fast consumer, `raw`.
    pub fast_raw: TopicCheck,
    /// Fast consumer, `filtered`.
    pub fast_filtered: TopicCheck,
    /// Slow consumer, `raw`.
    pub slow_raw: TopicCheck,
    /// Slow consumer, `filtered`.
    pub slow_filtered: TopicCheck,
}

impl Checks {
    /// Every topic against what was published: `raw` per session against the fast consumer's
    /// `raw` (which must miss nothing; its own total is checked against the driver's counters),
    /// `filtered` against the fast consumer's `filtered`.
    pub(super) fn new(t: &Tallies) -> Self {
        let raw = |s: u64| t.fast_raw.session(s).map_or(0, |x| x.received + x.missed);
        let filtered = |s: u64| {
            t.fast_filtered
                .session(s)
                .map_or(0, |x| x.received + x.missed)
        };
        Self {
            fast_raw: TopicCheck::new(&t.fast_raw, raw),
            fast_filtered: TopicCheck::new(&t.fast_filtered, filtered),
            slow_raw: TopicCheck::new(&t.slow_raw, raw),
            slow_filtered: TopicCheck::new(&t.slow_filtered, filtered),
        }
    }
}

/// One process's resident memory over the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub(super) struct RssGrowth {
    /// The process.
    pub process: String,
    /// At the end of the warm-up, MiB.
    pub warm_mib: Option<f64>,
    /// At the end, MiB.
    pub end_mib: Option<f64>,
    /// End − warm-up, MiB.
    pub growth_mib: Option<f64>,
    /// End − warm-up of `RssAnon` (heap), MiB.
    pub anon_growth_mib: Option<f64>,
    /// End − warm-up of `RssFile`, MiB.
    pub file_growth_mib: Option<f64>,
    /// End − warm-up of `RssShmem` (iceoryx2 segments touched), MiB.
    pub shmem_growth_mib: Option<f64>,
    /// The whole reading at the end of the warm-up.
    pub warm: Option<Mem>,
    /// The whole reading at the end.
    pub end: Option<Mem>,
    /// Largest `VmRSS` seen, MiB.
    pub max_mib: Option<f64>,
    /// Whether it restarted after the warm-up (the growth is then not of one process).
    pub restarted: bool,
}

/// Where the unexplained loss comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct Unexplained {
    /// Frames lost within a driver session that no emulator fault explains.
    pub frames: u64,
    /// Published samples with no frame in the emulator's log.
    pub unmatched_published: u64,
    /// PacketCounter gaps that disagree with the frames missing in the log.
    pub counter_mismatch: u64,
    /// Frames the ledger had to drop unclassified.
    pub overflow: u64,
    /// Samples the fast consumer missed (`raw` + `filtered`), less the raw samples the filter
    /// counted as missed (those `filtered` samples were never published).
    pub fast_missed: u64,
    /// Accounting differences of the four topic checks, and between the fast consumer's
    /// totals and what the driver and the filter counted as published (their stats services).
    pub accounting: u64,
}

impl Unexplained {
    /// The total.
    pub(super) fn total(&self) -> u64 {
        self.frames
            + self.unmatched_published
            + self.counter_mismatch
            + self.overflow
            + self.fast_missed
            + self.accounting
    }
}

/// The end of the run.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Summary {
    /// Always `"summary"`.
    pub kind: &'static str,
    /// Seconds the driver ran.
    pub duration_s: f64,
    /// The requested rate, Hz.
    pub rate_hz: f64,
    /// Line rate, Bd.
    pub baud: u32,
    /// The seed of the emulator's faults and the slow consumer's pauses.
    pub seed: u64,
    /// The emulator's options.
    pub emulator_args: Vec<String>,
    /// Raw samples published (the fast consumer's count over all sessions).
    pub published: u64,
    /// What the driver counted as published (its final `mti/<device>/stats`, summed over its
    /// starts; `None` if one start sent no final counters).
    pub driver_published: Option<u64>,
    /// What the filter counted as published (its final `mti/<device>/filter_stats`, summed
    /// over its starts).
    pub filter_published: Option<u64>,
    /// Raw samples the filter counted as missed (its `raw` queue overflowed): gaps in
    /// `filtered` for every consumer, counted by the filter.
    pub filter_missed: Option<u64>,
    /// Driver sessions.
    pub sessions: u64,
    /// Restarts.
    pub restarts: Restarts,
    /// The frame-by-frame ledger.
    pub ledger: LedgerCounts,
    /// The driver's counters at exit (summed over its starts).
    pub driver: DriverCounters,
    /// The consumers against what was published.
    pub consumers: Checks,
    /// Long pauses the slow consumer took.
    pub slow_long_pauses: u64,
    /// Fast consumer's filtered samples over the whole run: reception − raw publish, µs.
    pub latency_us: Latency,
    /// The warm-up after which memory growth is measured, s.
    pub warmup_s: f64,
    /// Per process.
    pub rss: Vec<RssGrowth>,
    /// The growth allowed, MiB.
    pub rss_limit_mib: f64,
    /// Driver and filter (the middleware's processes) each grew less than the limit after
    /// the warm-up.
    pub rss_flat: bool,
    /// The emulator (the stand-in for the device) grew less than the limit after the
    /// warm-up; reported, not part of [`Self::pass`].
    pub emulator_rss_flat: bool,
    /// Where the unexplained loss comes from.
    pub unexplained: Unexplained,
    /// Its total: 0 is the acceptance.
    pub unexplained_loss: u64,
    /// No unexplained loss and memory flat.
    pub pass: bool,
}

impl Summary {
    /// The summary as text lines.
    pub(super) fn text(&self) -> String {
        let opt = |v: Option<u64>| v.map_or("-".to_owned(), |v| v.to_string());
        let mut s = String::new();
        let l = &self.ledger;
        let c = &self.consumers;
        let _ = writeln!(
            s,
            "soak: {:.0} s at {} Hz, {} Bd, seed {}; emulator {}",
            self.duration_s,
            self.rate_hz,
            self.baud,
            self.seed,
            self.emulator_args.join(" ")
        );
        let _ = writeln!(
            s,
            "published {} in {} session(s) (driver counted {}); filter published {} missed {}; restarts driver {} filter {}",
            self.published,
            self.sessions,
            opt(self.driver_published),
            opt(self.filter_published),
            opt(self.filter_missed),
            self.restarts.driver,
            self.restarts.filter
        );
        let _ = writeln!(
            s,
            "frames {}: faulted {:?}; {} unplug(s)",
            l.frames, l.faulted, l.unplugs
        );
        let _ = writeln!(
            s,
            "lost in session {}: explained {:?}, reconnect {}, unexplained {}; counter mismatches {}; unmatched samples {}; published but logged as lost {:?}; before first {}, between sessions {}, after last {}",
            l.lost_in_session,
            l.explained,
            l.reconnect,
            l.unexplained,
            l.counter_mismatch,
            l.unmatched_published,
            l.published_faulted,
            l.before_first,
            l.between_sessions,
            l.after_last
        );
        let d = &self.driver;
        let _ = writeln!(
            s,
            "driver: lost_frames {} bad_checksums {} bad_headers {} bad_mtdata2 {} bytes_skipped {} reconnects {}",
            d.lost_frames,
            d.bad_checksums,
            d.bad_headers,
            d.bad_mtdata2,
            d.bytes_skipped,
            d.reconnects
        );
        for (name, t) in [
            ("fast raw", &c.fast_raw),
            ("fast filtered", &c.fast_filtered),
            ("slow raw", &c.slow_raw),
            ("slow filtered", &c.slow_filtered),
        ] {
            let _ = writeln!(
                s,
                "{name:>13}: received {} reported missed {} true loss {} mismatch {} unread at stop {}",
                t.received, t.reported_missed, t.true_loss, t.mismatch, t.unread_at_stop
            );
        }
        let t = &self.latency_us;
        let _ = writeln!(
            s,
            "latency (filtered, raw publish → fast consumer): n {} p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs",
            t.n, t.p50, t.p99, t.p999, t.max
        );
        for r in &self.rss {
            let f = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.2}"));
            let _ = writeln!(
                s,
                "rss {:>8}: at {:.0} s {} MiB, end {} MiB, growth {} MiB (anon {}, file {}, shmem {}), max {} MiB{}",
                r.process,
                self.warmup_s,
                f(r.warm_mib),
                f(r.end_mib),
                f(r.growth_mib),
                f(r.anon_growth_mib),
                f(r.file_growth_mib),
                f(r.shmem_growth_mib),
                f(r.max_mib),
                if r.restarted { " (restarted)" } else { "" }
            );
        }
        let _ = write!(
            s,
            "unexplained loss {} {:?}; rss of driver and filter flat (< {} MiB): {} (emulator: {}); {}",
            self.unexplained_loss,
            self.unexplained,
            self.rss_limit_mib,
            self.rss_flat,
            self.emulator_rss_flat,
            if self.pass { "PASS" } else { "FAIL" }
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::soak::consumers::SessionTally;

    #[test]
    fn a_topic_check_finds_every_accounting_difference() {
        let t = TopicTally {
            sessions: vec![
                SessionTally {
                    session: 1,
                    received: 90,
                    missed: 10,
                    last_seq: 99,
                },
                SessionTally {
                    session: 2,
                    received: 40,
                    missed: 5,
                    last_seq: 44,
                },
            ],
            client_received: 130,
            client_missed: 15,
            client_backwards: 0,
        };
        let exact = TopicCheck::new(&t, |s| if s == 1 { 100 } else { 45 });
        assert_eq!((exact.true_loss, exact.mismatch), (15, 0));
        // the driver published 3 more in session 1 than the consumer accounts for
        let short = TopicCheck::new(&t, |s| if s == 1 { 103 } else { 45 });
        assert_eq!((short.true_loss, short.mismatch), (18, 3));
        // 3 more after the last sample of the last session: unread when the driver stopped
        let tail = TopicCheck::new(&t, |s| if s == 1 { 100 } else { 48 });
        assert_eq!(
            (tail.true_loss, tail.mismatch, tail.unread_at_stop),
            (15, 0, 3)
        );
    }
}
