//! The filter service loop: waits on the `raw` event (no busy loop by default), filters every
//! sample that arrived and publishes it on `filtered` with a notification. It outlives the
//! driver: when the driver goes away it waits, and a new driver session re-initialises the
//! bank.
//!
//! With `[filter] busy_poll = true` the loop spins on the `raw` queue instead of sleeping on
//! the event (lowest latency, one busy core); `spin_before_sleep_us` > 0 bounds the spin after
//! the last sample, after which the loop sleeps on the event again until the next one. While
//! spinning it leaves the event's notifications unread, so the driver's notify stays a
//! shared-memory flag (iceoryx2 only writes to the socket when the listener has read the last
//! notification).

use crate::bank::{BankStats, FilterBank};
use crate::config::FilterConfig;
use iceoryx2::prelude::*;
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{
    Delivery, Ipc, PortError, ReceiveError, TopicPublisher, TransportError, open_topic,
};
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
}

/// Each per-operation transport error is a [`ServiceError::Transport`].
macro_rules! transport_from {
    ($($error:ident),*) => {$(
        impl From<mti_transport::$error> for ServiceError {
            fn from(e: mti_transport::$error) -> Self {
                ServiceError::Transport(e.into())
            }
        }
    )*};
}
transport_from!(OpenError, PortError, SendError, ReceiveError);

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
    poll: Poll,
}

/// How the loop waits for samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Poll {
    /// Sleep on the `raw` event.
    Sleep,
    /// Spin on the queue; after this long without a sample (if any) sleep on the event.
    Spin(Option<Duration>),
}

impl Poll {
    fn of(config: &FilterConfig) -> Self {
        match (config.busy_poll, config.spin_before_sleep_us) {
            (false, _) => Poll::Sleep,
            (true, 0) => Poll::Spin(None),
            (true, us) => Poll::Spin(Some(Duration::from_micros(us))),
        }
    }
}

/// Subscriber → bank → publisher.
struct SamplePath {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, RawImuSample, ()>,
    publisher: TopicPublisher<FilteredImuSample>,
    bank: FilterBank,
    published: u64,
    raw: mti_transport::TopicServices<RawImuSample>,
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
        let subscriber = raw
            .data
            .subscriber_builder()
            .buffer_size(buffer_size)
            .create()
            .map_err(|source| PortError::Subscriber {
                service: raw.name.clone(),
                source,
            })?;
        let listener =
            raw.event
                .listener_builder()
                .create()
                .map_err(|source| PortError::Listener {
                    service: raw.name.clone(),
                    source,
                })?;
        let publisher = TopicPublisher::create(node, device, Topic::Filtered, delivery)?;
        let poll = Poll::of(&config);
        Ok(Self {
            listener,
            poll,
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
    /// Spins on the `raw` queue until `stop`, or until `budget` passed without a sample.
    /// Logs the status every 10 s from here too (never per sample).
    fn spin(&mut self, stop: &AtomicBool, budget: Option<Duration>) -> Result<(), ServiceError> {
        let mut last_sample = Instant::now();
        let mut last_log = last_sample;
        let mut logged = self.stats();
        let mut idle_rounds: u32 = 0;
        while !stop.load(Ordering::Relaxed) {
            if self.drain()? > 0 {
                idle_rounds = 0;
                if budget.is_some() {
                    last_sample = Instant::now();
                }
                continue;
            }
            std::hint::spin_loop();
            idle_rounds = idle_rounds.wrapping_add(1);
            // Clock reads only every 64 idle rounds: the spin stays a load of the queue.
            if idle_rounds.is_multiple_of(64) {
                let now = Instant::now();
                if budget.is_some_and(|b| now.duration_since(last_sample) >= b) {
                    return Ok(());
                }
                if now.duration_since(last_log) >= Duration::from_secs(10) {
                    logged = self.log_status(logged);
                    last_log = now;
                }
            }
        }
        Ok(())
    }

    /// Logs missed samples and counts since `logged`; returns the counts now.
    fn log_status(&self, logged: ServiceStats) -> ServiceStats {
        let now = self.stats();
        if now.bank.missed > logged.bank.missed {
            tracing::warn!(
                missed = now.bank.missed - logged.bank.missed,
                "raw samples missed in the last 10 s"
            );
        }
        let (sd, tau) = self.bank.learned();
        tracing::info!(
            published = now.published,
            sessions = now.bank.sessions,
            noise_std_gyr_rad_s = ?[sd[0], sd[1], sd[2]],
            noise_std_acc_m_s2 = ?[sd[3], sd[4], sd[5]],
            smoothing_tau_gyr_s = ?[tau[0], tau[1], tau[2]],
            smoothing_tau_acc_s = ?[tau[3], tau[4], tau[5]],
            "status: what the filter learned"
        );
        now
    }

    fn drain(&mut self) -> Result<usize, ServiceError> {
        let mut n = 0;
        loop {
            let received = self
                .subscriber
                .receive()
                .map_err(|source| ReceiveError::Receive {
                    service: self.raw.name.clone(),
                    source,
                })?;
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
            .map_err(ReceiveError::WaitSetCreate)?;
        let _event_guard = waitset
            .attach_notification(&self.listener)
            .map_err(ReceiveError::WaitSetAttach)?;
        let _tick_guard = waitset
            .attach_interval(TICK)
            .map_err(ReceiveError::WaitSetAttach)?;
        let mut last_log = Instant::now();
        let mut logged = self.path.stats();
        // Spin (in busy-poll mode) at the start and after every wake-up that brought samples.
        let mut spin_next = true;
        while !stop.load(Ordering::Relaxed) {
            if let (Poll::Spin(budget), true) = (self.poll, spin_next) {
                self.path.spin(stop, budget)?;
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                // The spin budget ran out: read the notifications so the next sample wakes
                // the WaitSet, and take what arrived meanwhile before sleeping.
                let _ = self.listener.try_wait(|_| {});
                if self.path.drain()? > 0 {
                    continue;
                }
            }
            waitset
                .wait_and_process_once(|_| CallbackProgression::Continue)
                .map_err(ReceiveError::WaitSetRun)?;
            // Consume the notifications, then the samples (also on a tick: nothing waits
            // longer than TICK even if a notification was lost).
            let _ = self.listener.try_wait(|_| {});
            spin_next = self.path.drain()? > 0;
            if last_log.elapsed() >= Duration::from_secs(10) {
                logged = self.path.log_status(logged);
                last_log = Instant::now();
            }
        }
        Ok(self.path.stats())
    }
}
