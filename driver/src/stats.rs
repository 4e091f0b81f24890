//! The driver's counters on `mti/<device>/stats` ([`StatsReporter`]): what it published, how
//! many sessions, and what its source counted (lost frames, decoder counts, reconnects), sent
//! once a second and when it stops.

use crate::source::Source;
use iceoryx2::prelude::Node;
use mti_schemas::names::stats_service_name;
use mti_schemas::stats::{DriverStats, Phase};
use mti_schemas::time::monotonic_ns;
use mti_transport::{Ipc, StatsPublisher, TransportError};
use std::time::{Duration, Instant};

/// How often the counters are sent.
pub const STATS_PERIOD: Duration = Duration::from_secs(1);

/// Counts what the driver publishes and sends the counters.
pub struct StatsReporter {
    publisher: StatsPublisher,
    published: u64,
    sessions: u64,
    last: Option<Instant>,
    warned: bool,
}

impl StatsReporter {
    /// Creates the publisher of `mti/<device>/stats` (one per device, as the samples').
    pub fn create(node: &Node<Ipc>, device: &str) -> Result<Self, TransportError> {
        Ok(Self {
            publisher: StatsPublisher::create(node, &stats_service_name(device))?,
            published: 0,
            sessions: 1,
            last: None,
            warned: false,
        })
    }

    /// Counts one published sample.
    pub fn published(&mut self) {
        self.published += 1;
    }

    /// Counts a new session.
    pub fn new_session(&mut self) {
        self.sessions += 1;
    }

    /// The counters now.
    pub fn stats(&self, session: u64, source: &dyn Source, phase: Phase) -> DriverStats {
        let mut stats = DriverStats {
            session,
            stamp_ns: monotonic_ns(),
            published: self.published,
            sessions: self.sessions,
            dead_nodes_cleaned: mti_transport::dead_nodes_cleaned(),
            stopped: phase.stopped_field(),
            ..DriverStats::default()
        };
        source.fill_stats(&mut stats);
        stats
    }

    /// Sends the counters if [`STATS_PERIOD`] has passed since the last time (or none was
    /// sent yet).
    pub fn tick(&mut self, session: u64, source: &dyn Source) {
        if self.last.is_some_and(|t| t.elapsed() < STATS_PERIOD) {
            return;
        }
        self.send(&self.stats(session, source, Phase::Running));
    }

    /// Sends the final counters (`stopped` = 1).
    pub fn finish(&mut self, session: u64, source: &dyn Source) {
        self.send(&self.stats(session, source, Phase::Stopped));
    }

    fn send(&mut self, stats: &DriverStats) {
        self.last = Some(Instant::now());
        if let Err(e) = self.publisher.publish(stats)
            && !self.warned
        {
            tracing::warn!(error = %e, "cannot send the driver's counters");
            self.warned = true;
        }
    }
}
