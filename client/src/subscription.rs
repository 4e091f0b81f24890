//! A typed subscription to one topic.

use crate::ClientError;
use crate::accounting::{SeqAccounting, SeqEvent};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use mti_schemas::config::ClientConfig;
use mti_schemas::names::Topic;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{
    EVENT_PUBLISHER_DEAD, EVENT_PUBLISHER_DOWN, EVENT_PUBLISHER_UP, EVENT_SAMPLE, Ipc, PortError,
    ReceiveError, TopicServices, open_topic,
};
use std::fmt::Debug;
use std::ops::Deref;
use std::time::{Duration, Instant};

/// A sample type with a topic of its own.
pub trait ImuSample: Debug + Copy + ZeroCopySend + 'static {
    /// The topic this type is published on.
    const TOPIC: Topic;
    /// The driver-session-local sequence number.
    fn seq(&self) -> u64;
    /// The driver session.
    fn session(&self) -> u64;
    /// The measurement instant, `CLOCK_MONOTONIC` ns.
    fn stamp_ns(&self) -> u64;
    /// When the *driver* published the sample (for filtered samples: the raw sample's
    /// publish time), `CLOCK_MONOTONIC` ns: the start of the end-to-end latency.
    fn origin_publish_ns(&self) -> u64;
    /// The first field that `present` says holds a value but that is not finite (NaN or
    /// infinite), by name; `None` when every present value is finite.
    fn nonfinite_field(&self) -> Option<&'static str>;
}

/// The name of the first field among `fields` whose bit is set in `present` and whose
/// values are not all finite.
fn first_nonfinite(present: u32, fields: &[(u32, &'static str, &[f64])]) -> Option<&'static str> {
    fields
        .iter()
        .find(|(bit, _, v)| present & bit != 0 && !v.iter().all(|x| x.is_finite()))
        .map(|(_, name, _)| *name)
}

impl ImuSample for RawImuSample {
    const TOPIC: Topic = Topic::Raw;
    fn seq(&self) -> u64 {
        self.seq
    }
    fn session(&self) -> u64 {
        self.session
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn origin_publish_ns(&self) -> u64 {
        self.publish_ns
    }
    fn nonfinite_field(&self) -> Option<&'static str> {
        use mti_schemas::flags::present as p;
        first_nonfinite(
            self.present,
            &[
                (p::ACC, "acc", &self.acc),
                (p::GYR, "gyr", &self.gyr),
                (p::MAG, "mag", &self.mag),
                (p::QUAT, "quat", &self.quat),
                (p::TEMPERATURE, "temperature", &[self.temperature]),
            ],
        )
    }
}

impl ImuSample for FilteredImuSample {
    const TOPIC: Topic = Topic::Filtered;
    fn seq(&self) -> u64 {
        self.seq
    }
    fn session(&self) -> u64 {
        self.session
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn origin_publish_ns(&self) -> u64 {
        self.raw_publish_ns
    }
    fn nonfinite_field(&self) -> Option<&'static str> {
        use mti_schemas::flags::present as p;
        first_nonfinite(
            self.present,
            &[
                (p::ACC, "acc", &self.acc),
                (p::GYR, "gyr", &self.gyr),
                (p::MAG, "mag", &self.mag),
                (p::TEMPERATURE, "temperature", &[self.temperature]),
                (p::INERTIAL, "alpha", &self.alpha),
                (p::INERTIAL, "r_hat", &self.r_hat),
                (p::INERTIAL, "noise_std", &self.noise_std),
                (p::INERTIAL, "smoothing_tau_s", &self.smoothing_tau_s),
            ],
        )
    }
}

/// A received sample, read in place in shared memory. Dereferences to the sample; dropping
/// it returns the slot to the publisher.
pub struct Received<T: ImuSample> {
    sample: Sample<Ipc, T, ()>,
    /// Samples missed just before this one (within its session, or of a new session).
    pub missed_before: u64,
    /// This sample starts a new driver session.
    pub new_session: bool,
    /// Samples just before this one that arrived but were withheld because a value
    /// `present` marks was not finite (they are not in `missed_before`).
    pub invalid_before: u64,
}

impl<T: ImuSample> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

impl<T: ImuSample> Debug for Received<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Received")
            .field("sample", self.sample.payload())
            .field("missed_before", &self.missed_before)
            .field("new_session", &self.new_session)
            .field("invalid_before", &self.invalid_before)
            .finish()
    }
}

/// What the subscription knows about the publisher from iceoryx2's notifier events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PublisherState {
    /// No publisher event seen yet (it may have been up before we subscribed).
    Unknown,
    /// A publisher came up (or a sample arrived).
    Up,
    /// The publisher shut down cleanly.
    Down,
    /// The publisher's process died; iceoryx2 cleaned up after it.
    Dead,
}

/// Counts of one subscription.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SubscriptionStats {
    /// Samples delivered to the application.
    pub received: u64,
    /// Samples known missed: gaps in `seq` (a slow reader, a full queue, a restart).
    pub missed: u64,
    /// Driver sessions seen.
    pub sessions: u64,
    /// Samples dropped because their `seq` went backwards within a session.
    pub backwards: u64,
    /// Samples withheld because a value `present` marks was not finite (NaN or infinite);
    /// they count neither as received nor as missed.
    pub invalid: u64,
}

/// A subscription to `mti/<device>/raw` or `mti/<device>/filtered`.
pub struct Subscription<T: ImuSample> {
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    services: TopicServices<T>,
    accounting: SeqAccounting,
    publisher: PublisherState,
    last_sample: Option<Instant>,
    stale_after: Duration,
    busy_poll: bool,
    /// With `busy_poll`: how long one receive spins before it sleeps on the event (`None`:
    /// spins until a sample arrives or the timeout ends).
    spin_budget: Option<Duration>,
    /// Withhold samples with non-finite present values (see [`Self::set_reject_invalid`]).
    reject_invalid: bool,
    /// Samples withheld as invalid since the last one delivered.
    invalid_pending: u64,
}

impl<T: ImuSample> Subscription<T> {
    pub(crate) fn new(
        node: &Node<Ipc>,
        device: &str,
        config: &ClientConfig,
    ) -> Result<Self, ClientError> {
        let services = open_topic::<T>(node, device, T::TOPIC)?;
        let subscriber = services
            .data
            .subscriber_builder()
            .buffer_size(config.buffer_size)
            .create()
            .map_err(|source| PortError::Subscriber {
                service: services.name.clone(),
                source,
            })?;
        let listener = services
            .event
            .listener_builder()
            .create()
            .map_err(|source| PortError::Listener {
                service: services.name.clone(),
                source,
            })?;
        Ok(Self {
            subscriber,
            listener,
            services,
            accounting: SeqAccounting::default(),
            publisher: PublisherState::Unknown,
            last_sample: None,
            stale_after: Duration::from_millis(config.stale_after_ms),
            busy_poll: config.busy_poll,
            spin_budget: match config.spin_before_sleep_us {
                0 => None,
                us => Some(Duration::from_micros(us)),
            },
            reject_invalid: true,
            invalid_pending: 0,
        })
    }

    /// The iceoryx2 service name, `mti/<device>/<topic>`.
    pub fn service_name(&self) -> &str {
        &self.services.name
    }

    /// Counts so far.
    pub fn stats(&self) -> SubscriptionStats {
        SubscriptionStats {
            received: self.accounting.received,
            missed: self.accounting.missed,
            sessions: self.accounting.sessions,
            backwards: self.accounting.backwards,
            invalid: self.accounting.invalid,
        }
    }

    /// Spin instead of sleeping in [`Self::recv`] and [`Self::recv_timeout`].
    pub fn set_busy_poll(&mut self, on: bool) {
        self.busy_poll = on;
    }

    /// With busy polling: spin at most `budget` per receive, then sleep on the event
    /// (`None`: spin until a sample arrives or the timeout ends). `[client]
    /// spin_before_sleep_us` sets it.
    pub fn set_spin_before_sleep(&mut self, budget: Option<Duration>) {
        self.spin_budget = budget;
    }

    /// Whether samples whose present values are not all finite are withheld (the default:
    /// they are counted in [`SubscriptionStats::invalid`], reported in
    /// [`Received::invalid_before`] and logged). A recorder that must keep the stream as
    /// published turns this off.
    pub fn set_reject_invalid(&mut self, on: bool) {
        self.reject_invalid = on;
    }

    /// The next sample if one is queued, without waiting.
    pub fn try_recv(&mut self) -> Result<Option<Received<T>>, ClientError> {
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|source| ReceiveError::Receive {
                    service: self.services.name.clone(),
                    source,
                })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            let (session, seq) = (sample.payload().session(), sample.payload().seq());
            let (missed_before, new_session) = match self.accounting.observe(session, seq) {
                SeqEvent::InOrder { missed } => (missed, false),
                SeqEvent::NewSession { missed } => (missed, true),
                SeqEvent::Backwards => {
                    tracing::warn!(service = %self.services.name, session, seq, "dropped a sample whose seq went backwards");
                    continue;
                }
            };
            if self.reject_invalid
                && let Some(field) = sample.payload().nonfinite_field()
            {
                self.accounting.reject_received();
                self.invalid_pending += 1;
                // the first and then every 1024th: a stream of NaNs must not flood the log
                if (self.accounting.invalid - 1).is_multiple_of(1024) {
                    tracing::warn!(service = %self.services.name, session, seq, field,
                        invalid = self.accounting.invalid,
                        "withheld a sample with a non-finite value");
                }
                continue;
            }
            let invalid_before = std::mem::take(&mut self.invalid_pending);
            self.last_sample = Some(Instant::now());
            self.publisher = PublisherState::Up;
            return Ok(Some(Received {
                sample,
                missed_before,
                new_session,
                invalid_before,
            }));
        }
    }

    /// Waits for the next sample (forever).
    pub fn recv(&mut self) -> Result<Received<T>, ClientError> {
        loop {
            if let Some(s) = self.recv_timeout(Duration::from_secs(3600))? {
                return Ok(s);
            }
        }
    }

    /// Waits up to `timeout` for the next sample.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<Received<T>>, ClientError> {
        let start = Instant::now();
        let deadline = start + timeout;
        let spin_until = match (self.busy_poll, self.spin_budget) {
            (false, _) => start,
            (true, None) => deadline,
            (true, Some(budget)) => start + budget.min(timeout),
        };
        let mut rounds: u32 = 0;
        loop {
            if let Some(s) = self.try_recv()? {
                return Ok(Some(s));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if now < spin_until {
                // Publisher events are read only every 256 rounds: reading them re-arms the
                // notification, which makes the publisher's next notify a syscall.
                rounds = rounds.wrapping_add(1);
                if rounds.is_multiple_of(256) {
                    self.poll_events()?;
                }
                std::hint::spin_loop();
            } else {
                let mut state = self.publisher;
                self.listener
                    .timed_wait(|a| apply_event(&mut state, a.id.as_value()), deadline - now)
                    .map_err(|source| ReceiveError::Wait {
                        service: self.services.name.clone(),
                        source,
                    })?;
                self.publisher = state;
            }
        }
    }

    /// Every sample queued now, without waiting.
    pub fn drain(&mut self) -> Drain<'_, T> {
        Drain { sub: self }
    }

    /// Reads pending publisher events without waiting.
    fn poll_events(&mut self) -> Result<(), ClientError> {
        let mut state = self.publisher;
        self.listener
            .try_wait(|a| apply_event(&mut state, a.id.as_value()))
            .map_err(|source| ReceiveError::Wait {
                service: self.services.name.clone(),
                source,
            })?;
        self.publisher = state;
        Ok(())
    }

    /// What is known of the publisher, after reading pending events.
    pub fn publisher_state(&mut self) -> Result<PublisherState, ClientError> {
        self.poll_events()?;
        Ok(self.publisher)
    }

    /// Time since the last sample arrived, if any did.
    pub fn last_sample_age(&self) -> Option<Duration> {
        self.last_sample.map(|t| t.elapsed())
    }

    /// True when no sample arrived within `[client] stale_after_ms` or the publisher is known
    /// to be gone.
    pub fn is_stale(&mut self) -> Result<bool, ClientError> {
        let state = self.publisher_state()?;
        Ok(matches!(state, PublisherState::Down | PublisherState::Dead)
            || self
                .last_sample_age()
                .is_none_or(|age| age > self.stale_after))
    }

    pub(crate) fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    pub(crate) fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }
}

fn apply_event(state: &mut PublisherState, id: usize) {
    *state = match id {
        EVENT_PUBLISHER_UP | EVENT_SAMPLE => PublisherState::Up,
        EVENT_PUBLISHER_DOWN => PublisherState::Down,
        EVENT_PUBLISHER_DEAD => PublisherState::Dead,
        _ => *state,
    };
}

/// Iterator over the samples queued at the time of each call to `next`.
pub struct Drain<'a, T: ImuSample> {
    sub: &'a mut Subscription<T>,
}

impl<T: ImuSample> Iterator for Drain<'_, T> {
    type Item = Result<Received<T>, ClientError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.sub.try_recv().transpose()
    }
}
