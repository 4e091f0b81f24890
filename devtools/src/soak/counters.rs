//! The counters of the supervised children, read from their latest-value services with the
//! client (`mti/<device>/stats`: [`DriverStats`], `mti/<device>/filter_stats`:
//! [`FilterStats`]), kept per start of the child ([`Starts`]): nothing is read from a log.

use mti_client::{Client, ClientError};
use mti_schemas::stats::{DriverStats, FilterStats};
use mti_transport::{FilterStatsSubscriber, ReceiveError, StatsSubscriber};

/// The counters of every start of one child: the last value each start sent.
#[derive(Debug, Clone)]
pub(super) struct Starts<T> {
    /// The starts that ended (its last value; `None`: it sent none).
    ended: Vec<Option<T>>,
    /// The running start's last value.
    current: Option<T>,
    /// Whether a start is running.
    running: bool,
}

impl<T> Default for Starts<T> {
    fn default() -> Self {
        Self {
            ended: Vec::new(),
            current: None,
            running: false,
        }
    }
}

impl<T: Copy> Starts<T> {
    /// A start began.
    pub(super) fn started(&mut self) {
        if self.running {
            self.ended();
        }
        self.running = true;
    }

    /// The running start sent `value`.
    pub(super) fn see(&mut self, value: T) {
        self.current = Some(value);
    }

    /// The running start ended (its process is gone: what it sent was read).
    pub(super) fn ended(&mut self) {
        if self.running {
            self.ended.push(self.current.take());
            self.running = false;
        }
    }

    /// The last value of every start, oldest first (the running one last).
    pub(super) fn each(&self) -> impl Iterator<Item = Option<T>> + '_ {
        let current = self.running.then_some(self.current);
        self.ended.iter().copied().chain(current)
    }
}

/// The driver's serial counters, from `mti/<device>/stats`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub(super) struct DriverCounters {
    /// Frames missing by PacketCounter.
    pub lost_frames: u64,
    /// Frames whose checksum was wrong.
    pub bad_checksums: u64,
    /// Frames whose header was impossible.
    pub bad_headers: u64,
    /// MTData2 frames whose payload did not decode.
    pub bad_mtdata2: u64,
    /// Bytes that were not part of a valid frame.
    pub bytes_skipped: u64,
    /// Reopened ports after an outage.
    pub reconnects: u64,
    /// Whether every start's counters are its final ones (sent as it stopped).
    pub final_line: bool,
}

impl DriverCounters {
    /// The counters of one start.
    pub(super) fn from_stats(s: &DriverStats) -> Self {
        Self {
            lost_frames: s.lost_frames,
            bad_checksums: s.bad_checksums,
            bad_headers: s.bad_headers,
            bad_mtdata2: s.bad_mtdata2,
            bytes_skipped: s.bytes_skipped,
            reconnects: s.reconnects,
            final_line: s.stopped == 1,
        }
    }

    /// Frames the driver refused: bad checksums, bad headers, undecodable payloads.
    pub(super) fn bad_frames(&self) -> u64 {
        self.bad_checksums + self.bad_headers + self.bad_mtdata2
    }

    /// The sum over several driver runs.
    pub(super) fn add(self, o: Self) -> Self {
        Self {
            lost_frames: self.lost_frames + o.lost_frames,
            bad_checksums: self.bad_checksums + o.bad_checksums,
            bad_headers: self.bad_headers + o.bad_headers,
            bad_mtdata2: self.bad_mtdata2 + o.bad_mtdata2,
            bytes_skipped: self.bytes_skipped + o.bytes_skipped,
            reconnects: self.reconnects + o.reconnects,
            final_line: self.final_line && o.final_line,
        }
    }
}

/// The counters summed over the starts that sent any.
pub(super) fn driver_counters(starts: &Starts<DriverStats>) -> DriverCounters {
    starts
        .each()
        .flatten()
        .map(|s| DriverCounters::from_stats(&s))
        .fold(
            DriverCounters {
                final_line: true,
                ..DriverCounters::default()
            },
            DriverCounters::add,
        )
}

/// The sum over starts of `f` of the final counters; `None` if one start sent no final ones.
pub(super) fn final_sum<T: Copy>(
    starts: &Starts<T>,
    stopped: fn(&T) -> bool,
    f: fn(&T) -> u64,
) -> Option<u64> {
    starts
        .each()
        .map(|s| s.filter(stopped).map(|s| f(&s)))
        .sum()
}

/// The readers of both children's counters and what they read.
pub(super) struct Counters {
    driver_sub: StatsSubscriber,
    filter_sub: FilterStatsSubscriber,
    /// The driver's, per start.
    pub driver: Starts<DriverStats>,
    /// The filter's, per start.
    pub filter: Starts<FilterStats>,
}

impl Counters {
    /// Subscribes to both services (before the children start, so nothing is missed).
    pub(super) fn subscribe(client: &Client) -> Result<Self, ClientError> {
        Ok(Self {
            driver_sub: client.subscribe_stats()?,
            filter_sub: client.subscribe_filter_stats()?,
            driver: Starts::default(),
            filter: Starts::default(),
        })
    }

    /// Takes what arrived since the last call.
    pub(super) fn poll(&mut self) -> Result<(), ReceiveError> {
        if let Some(s) = self.driver_sub.latest()? {
            self.driver.see(s);
        }
        if let Some(s) = self.filter_sub.latest()? {
            self.filter.see(s);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(published: u64, lost_frames: u64, stopped: u64) -> DriverStats {
        DriverStats {
            published,
            lost_frames,
            stopped,
            ..DriverStats::default()
        }
    }

    #[test]
    fn counters_are_summed_over_starts_and_final_only_if_every_start_stopped() {
        let mut s = Starts::default();
        s.started();
        s.see(stats(10, 1, 0));
        s.see(stats(20, 2, 1));
        s.ended();
        s.started();
        s.see(stats(5, 3, 0));
        let c = driver_counters(&s);
        assert_eq!((c.lost_frames, c.final_line), (5, false));
        let published = |s: &Starts<DriverStats>| {
            final_sum(s, |x| x.stopped == 1, |x: &DriverStats| x.published)
        };
        assert_eq!(published(&s), None, "the running start has no final count");
        s.see(stats(7, 3, 1));
        s.ended();
        assert_eq!(published(&s), Some(27));
        assert!(driver_counters(&s).final_line);
        // a start that sent nothing (killed at once) leaves the sum unknown
        s.started();
        s.started();
        assert_eq!(s.each().count(), 4);
        assert_eq!(published(&s), None);
        assert_eq!(driver_counters(&s).lost_frames, 5);
    }
}
