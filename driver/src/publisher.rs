//! The raw publisher: numbers samples within a session and writes them into shared memory,
//! one loan per sample, with an event notification after each send.

use iceoryx2::prelude::Node;
use mti_schemas::RawImuSample;
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_transport::{Delivery, Ipc, TopicPublisher, TransportError};

/// Publishes `mti/<device>/raw`.
pub struct RawPublisher {
    topic: TopicPublisher<RawImuSample>,
    session: u64,
    seq: u64,
}

impl RawPublisher {
    /// Opens the topic and starts a new session (a random id).
    pub fn new(node: &Node<Ipc>, device: &str, delivery: Delivery) -> Result<Self, TransportError> {
        Ok(Self {
            topic: TopicPublisher::create(node, device, Topic::Raw, delivery)?,
            session: new_session_id(),
            seq: 0,
        })
    }

    /// This driver session's id.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// Samples published so far in this session.
    pub fn published(&self) -> u64 {
        self.seq
    }

    /// Publishes one sample: sets `seq`, `session` and `publish_ns`. Returns the sample as
    /// published.
    pub fn publish(&mut self, sample: RawImuSample) -> Result<RawImuSample, TransportError> {
        let seq = self.seq;
        let session = self.session;
        let mut published = sample;
        self.topic.publish(sample, |s| {
            s.seq = seq;
            s.session = session;
            s.publish_ns = monotonic_ns();
            published = *s;
        })?;
        self.seq += 1;
        Ok(published)
    }

    /// Starts a new session: a new random id, `seq` from 0.
    pub fn new_session(&mut self) {
        self.session = new_session_id();
        self.seq = 0;
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.topic.subscribers()
    }
}

/// A random, non-zero session id.
pub fn new_session_id() -> u64 {
    loop {
        let id: u64 = rand::random();
        if id != 0 {
            return id;
        }
    }
}
