//! The iceoryx2 side every process must agree on: the config built from `[transport]`, and
//! the services of a device's topics with one set of quality-of-service settings, so any
//! process may be the one that creates them.
//!
//! Each topic is a publish-subscribe service plus an event service of the same name. The
//! publisher notifies [`EVENT_SAMPLE`] after each send; iceoryx2 itself emits
//! [`EVENT_PUBLISHER_UP`], [`EVENT_PUBLISHER_DOWN`] and [`EVENT_PUBLISHER_DEAD`] when a
//! notifier appears, is dropped, or is found dead, which is how subscribers learn that the
//! publisher went away without polling.
//!
//! The service has no safe overflow: whether a full subscriber queue drops the new sample
//! (real time: the driver never stalls) or makes the publisher wait (replay at full speed:
//! nothing lost) is the publisher's choice, per port.

use iceoryx2::config::Config;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use mti_schemas::config::TransportConfig;
use mti_schemas::device_info::DeviceInfo;
use mti_schemas::names::{Topic, device_info_service_name, service_name};
use std::fmt::Debug;
use thiserror::Error;

/// The iceoryx2 service flavour of every port: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

/// Event id the publisher notifies after each sample.
pub const EVENT_SAMPLE: usize = 0;
/// Event id iceoryx2 emits when a publisher's notifier is created.
pub const EVENT_PUBLISHER_UP: usize = 1;
/// Event id iceoryx2 emits when a publisher's notifier is dropped (clean exit).
pub const EVENT_PUBLISHER_DOWN: usize = 2;
/// Event id iceoryx2 emits when a publisher's notifier is found dead (killed process).
pub const EVENT_PUBLISHER_DEAD: usize = 3;

/// Largest queue a subscriber may ask for, samples.
pub use mti_schemas::config::MAX_BUFFER_SIZE;
/// Samples a subscriber may hold borrowed at once.
pub const MAX_BORROWED: usize = 16;
/// Subscribers per topic.
pub const MAX_SUBSCRIBERS: usize = 32;
/// Publishers per topic (one live, room for a restarting one while the dead is cleaned up).
pub const MAX_PUBLISHERS: usize = 4;
/// Processes per topic.
pub const MAX_NODES: usize = 48;

/// Why the transport could not be set up.
#[derive(Debug, Error)]
pub enum TransportError {
    /// The prefix is not a valid file name.
    #[error(
        "transport.prefix `{0}` is not a valid file name prefix (1 to {MAX_PREFIX_LEN} bytes, no `/`)"
    )]
    Prefix(String),
    /// The root path is not a valid absolute path.
    #[error(
        "transport.root_path `{0}` is not a valid path (absolute, at most {MAX_ROOT_PATH_LEN} bytes)"
    )]
    RootPath(String),
    /// A service name could not be formed.
    #[error("service name `{0}` is invalid")]
    ServiceName(String),
    /// iceoryx2 refused an operation.
    #[error("iceoryx2: {what} `{service}`: {detail}")]
    Iceoryx {
        /// What was attempted.
        what: &'static str,
        /// The service.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
}

impl TransportError {
    /// An iceoryx2 failure of `what` on `service`, keeping iceoryx2's error text.
    pub fn iceoryx(what: &'static str, service: &str, e: impl Debug) -> Self {
        TransportError::Iceoryx {
            what,
            service: service.to_owned(),
            detail: format!("{e:?}"),
        }
    }
}

/// Longest `transport.prefix`, bytes.
pub const MAX_PREFIX_LEN: usize = 32;
/// Longest `transport.root_path`, bytes.
pub const MAX_ROOT_PATH_LEN: usize = 128;

/// Builds the iceoryx2 config of a `[transport]` section, starting from iceoryx2's built-in
/// defaults (not a global config file, so every process sees the same).
pub fn iceoryx_config(t: &TransportConfig) -> Result<Config, TransportError> {
    // iceoryx2 paths hold at most 255 bytes and it aborts on longer ones: the node folders and
    // tags under the root path take about 90 bytes besides the root and the prefix
    if t.prefix.len() > MAX_PREFIX_LEN {
        return Err(TransportError::Prefix(t.prefix.clone()));
    }
    if t.root_path.len() > MAX_ROOT_PATH_LEN {
        return Err(TransportError::RootPath(t.root_path.clone()));
    }
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(t.prefix.as_bytes()).map_err(|_| TransportError::Prefix(t.prefix.clone()))?;
    let mut root = t.root_path.clone();
    if !root.ends_with('/') {
        root.push('/');
    }
    if !root.starts_with('/') {
        return Err(TransportError::RootPath(t.root_path.clone()));
    }
    let path =
        Path::new(root.as_bytes()).map_err(|_| TransportError::RootPath(t.root_path.clone()))?;
    config.global.set_root_path(&path);
    // Dead-node cleanup, pinned here rather than left to iceoryx2's defaults: a process
    // killed with SIGKILL leaves its node and ports behind, and nothing may stop the next
    // start. `create_node` cleans up right after creating the node (and says so); opening a
    // service and dropping a node clean up what they find too.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = true;
    config.global.service.cleanup_dead_nodes_on_open = true;
    Ok(config)
}

/// How long `create_node` waits for another process that is cleaning up the same dead node.
const DEAD_NODE_CLEANUP_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// Creates a node in the given instance, then removes what dead nodes of the instance left
/// behind (processes killed without cleaning up), so that their stale ports never block this
/// process's services; logs how many it cleaned up. Signal handling is left to the process
/// (iceoryx2's own handler would fight the binaries' Ctrl-C handling).
pub fn create_node(config: &Config, name: &str) -> Result<Node<Ipc>, TransportError> {
    let node_name =
        NodeName::new(name).map_err(|e| TransportError::iceoryx("node name", name, e))?;
    // owner-only instance: the root path 0700 before the node, the management segment after
    owner_only_root(config)?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| TransportError::iceoryx("create node", name, e))?;
    owner_only_mgmt_segment(config);
    let cleanup = node.blocking_cleanup_dead_nodes(DEAD_NODE_CLEANUP_WAIT);
    if cleanup.cleanups > 0 {
        tracing::info!(
            node = name,
            dead_nodes = cleanup.cleanups,
            "cleaned up after dead iceoryx2 nodes"
        );
    }
    if cleanup.failed_cleanups > 0 {
        tracing::warn!(
            node = name,
            dead_nodes = cleanup.failed_cleanups,
            "could not clean up after dead iceoryx2 nodes"
        );
    }
    Ok(node)
}

/// Mode bits of group and others.
const GROUP_OTHER: u32 = 0o077;

/// Whether a file mode has no group or other bits.
pub fn owner_only(mode: u32) -> bool {
    mode & GROUP_OTHER == 0
}

/// Makes the root path a directory of mode 0700, created if missing (missing parents 0700
/// too), narrowed if it is ours and has group or other bits. iceoryx2 creates its folders in
/// it with 0750, so this keeps everything below it from other users. A root of another user
/// is left as it is (iceoryx2 then reports what it cannot do there).
fn owner_only_root(config: &Config) -> Result<(), TransportError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let root = config.global.root_path().to_string();
    let fail = |e: std::io::Error| TransportError::RootPath(format!("{root}: {e}"));
    let dir = std::path::Path::new(&root);
    if !dir.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(dir)
            .map_err(fail)?;
    }
    let meta = std::fs::metadata(dir).map_err(fail)?;
    if !meta.is_dir() {
        return Err(TransportError::RootPath(format!("{root}: not a directory")));
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    if meta.uid() == me && !owner_only(meta.mode()) {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(meta.mode() & 0o7700))
            .map_err(fail)?;
    }
    Ok(())
}

/// iceoryx2 0.10 makes its per-prefix management segment (a node counter,
/// `<prefix>…_node.<version>.global_mgmt` in `/dev/shm`) readable and writable by everyone so
/// that users may share an instance; this narrows ours to 0600. Best effort: a segment of
/// another user is left alone, a failure is logged.
fn owner_only_mgmt_segment(config: &Config) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = config.global.prefix.to_string();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with(&prefix) && name.ends_with(".global_mgmt")) {
            continue;
        }
        let path = entry.path();
        if let Ok(meta) = std::fs::metadata(&path)
            && meta.uid() == me
            && !owner_only(meta.mode())
            && let Err(e) = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))
        {
            tracing::warn!(file = %path.display(), error = %e,
                "cannot make the iceoryx2 management segment owner-only");
        }
    }
}

/// The two services of one topic.
pub struct TopicServices<T: Debug + ZeroCopySend + 'static> {
    /// The iceoryx2 service name, `mti/<device>/<topic>`.
    pub name: String,
    /// The publish-subscribe service carrying the samples.
    pub data: publish_subscribe::PortFactory<Ipc, T, ()>,
    /// The event service signalling them.
    pub event: event::PortFactory<Ipc>,
}

/// Opens (or creates) the services of a device's topic with the project's settings.
pub fn open_topic<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    device: &str,
    topic: Topic,
) -> Result<TopicServices<T>, TransportError> {
    let name = service_name(device, topic);
    let service_name: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|_| TransportError::ServiceName(name.clone()))?;
    let data = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(MAX_BUFFER_SIZE)
        .subscriber_max_borrowed_samples(MAX_BORROWED)
        .history_size(0)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| TransportError::iceoryx("open publish-subscribe service", &name, e))?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .notifier_created_event(EventId::new(EVENT_PUBLISHER_UP))
        .notifier_dropped_event(EventId::new(EVENT_PUBLISHER_DOWN))
        .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DEAD))
        .open_or_create()
        .map_err(|e| TransportError::iceoryx("open event service", &name, e))?;
    Ok(TopicServices { name, data, event })
}

/// The publishing end of a topic: publisher plus notifier.
pub struct TopicPublisher<T: Debug + ZeroCopySend + 'static> {
    /// The sample publisher.
    pub publisher: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    /// Notifies [`EVENT_SAMPLE`] after each send.
    pub notifier: iceoryx2::port::notifier::Notifier<Ipc>,
    /// Keeps the services open.
    pub services: TopicServices<T>,
    delivery: Delivery,
    /// Lossless only: the subscriber count at which a resend gave up (a subscriber that never
    /// connected); no more resends until the count changes.
    gave_up_at: std::cell::Cell<Option<usize>>,
}

/// How long a lossless publisher resends a sample that a subscriber did not get because it has
/// not connected yet (iceoryx2 connects a subscriber on its first receive, and drops what does
/// not fit its queue until then).
const LOSSLESS_CONNECT_WAIT: std::time::Duration = std::time::Duration::from_secs(2);
/// Pause between such resends.
const LOSSLESS_RESEND_PAUSE: std::time::Duration = std::time::Duration::from_micros(500);

/// Whether a publisher waits for slow subscribers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Real time: a subscriber whose queue is full misses the sample (it sees a `seq` gap).
    RealTime,
    /// Lossless: the publisher waits until every subscriber has room (replay at full speed).
    Lossless,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> TopicPublisher<T> {
    /// Creates the publisher and notifier of a device's topic.
    pub fn create(
        node: &Node<Ipc>,
        device: &str,
        topic: Topic,
        delivery: Delivery,
    ) -> Result<Self, TransportError> {
        let services = open_topic::<T>(node, device, topic)?;
        let strategy = match delivery {
            Delivery::RealTime => BackpressureStrategy::DiscardData,
            Delivery::Lossless => BackpressureStrategy::RetryUntilDelivered,
        };
        let publisher = services
            .data
            .publisher_builder()
            .max_loaned_samples(2)
            .backpressure_strategy(strategy)
            .create()
            .map_err(|e| TransportError::iceoryx("create publisher", &services.name, e))?;
        let notifier = services
            .event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| TransportError::iceoryx("create notifier", &services.name, e))?;
        Ok(Self {
            publisher,
            notifier,
            services,
            delivery,
            gave_up_at: std::cell::Cell::new(None),
        })
    }

    /// Subscribers registered on the topic now (connected or not yet).
    pub fn subscribers(&self) -> usize {
        use iceoryx2::prelude::PortFactory;
        self.services.data.dynamic_config().number_of_subscribers()
    }

    fn send(&self, value: T) -> Result<usize, TransportError> {
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|e| TransportError::iceoryx("loan sample", &self.services.name, e))?;
        slot.write_payload(value)
            .send()
            .map_err(|e| TransportError::iceoryx("send sample", &self.services.name, e))
    }

    fn notify(&self) -> Result<(), TransportError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| TransportError::iceoryx("notify", &self.services.name, e))
    }

    /// Writes one sample into a loaned shared-memory slot, sends it and notifies. `fill` may
    /// set the last fields (such as `publish_ns`) right before the send, after the loan. Returns how many
    /// subscribers received it.
    ///
    /// Lossless delivery also covers a subscriber that registered but has not connected yet:
    /// iceoryx2 queues for it up to its buffer size and then drops, so when fewer subscribers
    /// got the sample than are registered, it is sent again (after a notification, so the late
    /// one wakes and connects) until all have it, for up to 2 s. Subscribers that already had
    /// it see a repeated `seq`, which they discard and count.
    pub fn publish(&self, sample: T, fill: impl FnOnce(&mut T)) -> Result<usize, TransportError> {
        let mut value = sample;
        // loan first, so that `fill` (which stamps `publish_ns`) runs right before the send
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|e| TransportError::iceoryx("loan sample", &self.services.name, e))?;
        fill(&mut value);
        let mut delivered = slot
            .write_payload(value)
            .send()
            .map_err(|e| TransportError::iceoryx("send sample", &self.services.name, e))?;
        if self.delivery == Delivery::Lossless && delivered < self.subscribers() {
            let registered = self.subscribers();
            if self.gave_up_at.get() != Some(registered) {
                let deadline = std::time::Instant::now() + LOSSLESS_CONNECT_WAIT;
                while delivered < self.subscribers() && std::time::Instant::now() < deadline {
                    self.notify()?;
                    std::thread::sleep(LOSSLESS_RESEND_PAUSE);
                    delivered = self.send(value)?;
                }
                if delivered < self.subscribers() {
                    tracing::warn!(service = %self.services.name, registered, delivered,
                        "a subscriber does not connect: lossless delivery to it given up");
                    self.gave_up_at.set(Some(registered));
                }
            }
        }
        self.notify()?;
        Ok(delivered)
    }
}

/// Opens (or creates) a device's information service `mti/<device>/device`: safe overflow, a
/// queue of one and a history of one, so a subscriber always holds the latest and one that
/// comes late gets it when the publisher next sends (the driver sends once a second).
fn open_device_info(
    node: &Node<Ipc>,
    device: &str,
) -> Result<(String, publish_subscribe::PortFactory<Ipc, DeviceInfo, ()>), TransportError> {
    let name = device_info_service_name(device);
    let service_name: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|_| TransportError::ServiceName(name.clone()))?;
    let service = node
        .service_builder(&service_name)
        .publish_subscribe::<DeviceInfo>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .history_size(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| TransportError::iceoryx("open publish-subscribe service", &name, e))?;
    Ok((name, service))
}

/// The driver's end of `mti/<device>/device`.
pub struct DeviceInfoPublisher {
    publisher: iceoryx2::port::publisher::Publisher<Ipc, DeviceInfo, ()>,
    name: String,
    _service: publish_subscribe::PortFactory<Ipc, DeviceInfo, ()>,
}

impl DeviceInfoPublisher {
    /// Creates the publisher of `device`'s information.
    pub fn create(node: &Node<Ipc>, device: &str) -> Result<Self, TransportError> {
        let (name, service) = open_device_info(node, device)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| TransportError::iceoryx("create publisher", &name, e))?;
        Ok(Self {
            publisher,
            name,
            _service: service,
        })
    }

    /// Sends `info` (it replaces what every subscriber holds).
    pub fn publish(&self, info: &DeviceInfo) -> Result<(), TransportError> {
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|e| TransportError::iceoryx("loan sample", &self.name, e))?;
        slot.write_payload(*info)
            .send()
            .map(|_| ())
            .map_err(|e| TransportError::iceoryx("send sample", &self.name, e))
    }
}

/// A reader of `mti/<device>/device`.
pub struct DeviceInfoSubscriber {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, DeviceInfo, ()>,
    name: String,
    _service: publish_subscribe::PortFactory<Ipc, DeviceInfo, ()>,
}

impl DeviceInfoSubscriber {
    /// Subscribes to `device`'s information (before or after the driver starts).
    pub fn create(node: &Node<Ipc>, device: &str) -> Result<Self, TransportError> {
        let (name, service) = open_device_info(node, device)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| TransportError::iceoryx("create subscriber", &name, e))?;
        Ok(Self {
            subscriber,
            name,
            _service: service,
        })
    }

    /// The newest information received since the last call, if any.
    pub fn latest(&self) -> Result<Option<DeviceInfo>, TransportError> {
        let mut last = None;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| TransportError::iceoryx("receive", &self.name, e))?
        {
            last = Some(*sample.payload());
        }
        Ok(last)
    }
}
