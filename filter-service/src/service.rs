//! The filter service loop: waits on the `raw` event (no busy loop), filters every sample
//! that arrived and publishes it on `filtered` with a notification. It outlives the driver:
//! when the driver goes away it waits, and a new driver session re-initialises the bank.

use crate::bank::{BankStats, FilterBank};
use crate::config::FilterConfig;
use iceoryx2::prelude::*;
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_schemas::transport::{Delivery, Ipc, TopicPublisher, TransportError, open_topic};
use mti_schemas::{FilteredImuSample, RawImuSample};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How often the loop wakes without an event, to check for a stop request and log.
const TICK: Duration = Duration::from_millis(100);

/// Why the service stopped with an error.
#[derive(Debug, Error)]
pub enum ServiceError {
    /// Setting up or using the transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The WaitSet failed.
    #[error("iceoryx2 waitset: {0}")]
    WaitSet(String),
}

/// What the service did, reported when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServiceStats {
    /// The bank's counts.
    pub bank: BankStats,
    /// Samples published on `filtered`.
    pub published: u64,
}

/// The running service: the `raw` listener it sleeps on, and the path samples take.
pub struct FilterService {
    listener: iceoryx2::port::listener::Listener<Ipc>,
    path: SamplePath,
}

/// Subscriber → bank → publisher.
struct SamplePath {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, RawImuSample, ()>,
    publisher: TopicPublisher<FilteredImuSample>,
    bank: FilterBank,
    published: u64,
    raw: mti_schemas::transport::TopicServices<RawImuSample>,
}

impl FilterService {
    /// Opens `raw` (creating it if the driver is not up yet) and `filtered` of `device`.
    /// `Delivery::Lossless` makes the service wait for slow consumers of `filtered` (replay
    /// at full speed); real time drops for them instead.
    pub fn new(
        node: &Node<Ipc>,
        device: &str,
        config: FilterConfig,
        buffer_size: usize,
        delivery: Delivery,
    ) -> Result<Self, ServiceError> {
        let raw = open_topic::<RawImuSample>(node, device, Topic::Raw)?;
        let iox = |what, e: &dyn std::fmt::Debug| TransportError::iceoryx(what, &raw.name, e);
        let subscriber = raw
            .data
            .subscriber_builder()
            .buffer_size(buffer_size)
            .create()
            .map_err(|e| iox("create subscriber", &e))?;
        let listener = raw
            .event
            .listener_builder()
            .create()
            .map_err(|e| iox("create listener", &e))?;
        let publisher = TopicPublisher::create(node, device, Topic::Filtered, delivery)?;
        Ok(Self {
            listener,
            path: SamplePath {
                subscriber,
                publisher,
                bank: FilterBank::new(config),
                published: 0,
                raw,
            },
        })
    }

    /// Counts so far.
    pub fn stats(&self) -> ServiceStats {
        self.path.stats()
    }

    /// Filters and publishes every sample waiting in the queue; returns how many.
    pub fn drain(&mut self) -> Result<usize, ServiceError> {
        self.path.drain()
    }
}

impl SamplePath {
    fn drain(&mut self) -> Result<usize, ServiceError> {
        let mut n = 0;
        loop {
            let received = self
                .subscriber
                .receive()
                .map_err(|e| TransportError::iceoryx("receive", &self.raw.name, e))?;
            let Some(sample) = received else { break };
            let filtered = self.bank.process(&sample);
            drop(sample);
            self.publisher
                .publish(filtered, |f| f.publish_ns = monotonic_ns())?;
            self.published += 1;
            n += 1;
        }
        Ok(n)
    }

    fn stats(&self) -> ServiceStats {
        ServiceStats {
            bank: self.bank.stats(),
            published: self.published,
        }
    }
}

impl FilterService {
    /// Runs until `stop` is raised.
    pub fn run(&mut self, stop: &AtomicBool) -> Result<ServiceStats, ServiceError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| ServiceError::WaitSet(format!("{e:?}")))?;
        let _event_guard = waitset
            .attach_notification(&self.listener)
            .map_err(|e| ServiceError::WaitSet(format!("{e:?}")))?;
        let _tick_guard = waitset
            .attach_interval(TICK)
            .map_err(|e| ServiceError::WaitSet(format!("{e:?}")))?;
        let mut last_log = Instant::now();
        let mut logged = self.path.stats();
        while !stop.load(Ordering::Relaxed) {
            waitset
                .wait_and_process_once(|_| CallbackProgression::Continue)
                .map_err(|e| ServiceError::WaitSet(format!("{e:?}")))?;
            // Consume the notifications, then the samples (also on a tick: nothing waits
            // longer than TICK even if a notification was lost).
            let _ = self.listener.try_wait(|_| {});
            self.path.drain()?;
            if last_log.elapsed() >= Duration::from_secs(10) {
                let now = self.path.stats();
                if now.bank.missed > logged.bank.missed {
                    tracing::warn!(
                        missed = now.bank.missed - logged.bank.missed,
                        "raw samples missed in the last 10 s"
                    );
                }
                tracing::debug!(
                    published = now.published,
                    sessions = now.bank.sessions,
                    "status"
                );
                logged = now;
                last_log = Instant::now();
            }
        }
        Ok(self.path.stats())
    }
}
