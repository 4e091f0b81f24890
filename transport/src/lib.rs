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
//!
//! The principal items: [`iceoryx_config`] (the iceoryx2 config of a `[transport]` section)
//! and [`create_node`]; [`open_topic`] gives a topic's [`TopicServices`], on which a
//! [`TopicPublisher`] sends with a [`Delivery`]; [`LatestPublisher`] and [`LatestSubscriber`]
//! are the latest-value services ([`DeviceInfoPublisher`], [`StatsPublisher`],
//! [`FilterStatsPublisher`] and their subscribers); a topic's single publisher is named by
//! [`PublisherOwner`]; every operation has its own error ([`InstanceError`], [`NodeError`],
//! [`OpenError`], [`PortError`], [`SendError`], [`ReceiveError`], any of them a
//! [`TransportError`]).

use iceoryx2::config::Config;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use mti_schemas::config::TransportConfig;
use mti_schemas::device_info::DeviceInfo;
use mti_schemas::names::{Topic, device_info_service_name, service_name};
use mti_schemas::stats::{DriverStats, FilterStats};
use std::fmt::Debug;

mod error;
pub use error::{
    InstanceError, NodeError, OpenError, PortError, ReceiveError, SendError, TransportError,
};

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
/// Publishers per topic: one. A second driver or filter for a device is refused
/// ([`PortError::Taken`]); a dead one's place is reclaimed by the dead-node cleanup.
pub const MAX_PUBLISHERS: usize = 1;
/// Notifiers per topic's event service: the publisher's, and room for a dead one's until the
/// dead-node cleanup removes it.
pub const MAX_NOTIFIERS: usize = 4;
/// Processes per topic.
pub const MAX_NODES: usize = 48;

/// The process that holds a topic's publisher, as iceoryx2 lists its node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublisherOwner {
    /// The node's name (`mti-driver`, `mti-filter` …); empty if the node has no details.
    pub node: String,
    /// The process's executable file name.
    pub executable: String,
    /// The process id.
    pub pid: i32,
}

impl std::fmt::Display for PublisherOwner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "node `{}` (pid {}, {})",
            self.node, self.pid, self.executable
        )
    }
}

/// The live processes that publish on a service, and whether a dead node still holds a port
/// of it.
fn publisher_owners<T: Debug + ZeroCopySend + 'static>(
    service: &publish_subscribe::PortFactory<Ipc, T, ()>,
) -> (Vec<PublisherOwner>, bool) {
    use iceoryx2::node::{NodeState, NodeView};
    use iceoryx2::prelude::PortFactory;
    let mut ids = Vec::new();
    service.dynamic_config().list_publishers(|p| {
        ids.push(p.node_id);
        CallbackProgression::Continue
    });
    let mut owners = Vec::new();
    let mut dead = false;
    // a listing failure leaves the owner unnamed; the refusal stands
    let _ = service.nodes(|state| {
        match &state {
            NodeState::Alive(view) if ids.contains(view.id()) => {
                let details = view.details().as_ref();
                owners.push(PublisherOwner {
                    node: details.map(|d| d.name().to_string()).unwrap_or_default(),
                    executable: details
                        .map(|d| d.executable().to_string())
                        .unwrap_or_default(),
                    pid: details.map_or(0, |d| d.process_id().value()),
                });
            }
            NodeState::Dead(_) => dead = true,
            _ => {}
        }
        CallbackProgression::Continue
    });
    (owners, dead)
}

/// How long a publisher's creation waits for the dead-node cleanup of a killed predecessor.
const RECLAIM_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// Creates the one publisher of a service with `build`. If the service has one already, a dead
/// node's is reclaimed (the dead-node cleanup, retried for up to 2 s) and a live process's is a
/// [`PortError::Taken`] naming it.
fn sole_publisher<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
    service: &publish_subscribe::PortFactory<Ipc, T, ()>,
    build: impl Fn() -> Result<iceoryx2::port::publisher::Publisher<Ipc, T, ()>, PublisherCreateError>,
) -> Result<iceoryx2::port::publisher::Publisher<Ipc, T, ()>, PortError> {
    let deadline = std::time::Instant::now() + RECLAIM_WAIT;
    loop {
        match build() {
            Ok(p) => return Ok(p),
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                let (owners, dead) = publisher_owners(service);
                if let Some(owner) = owners.into_iter().next() {
                    return Err(PortError::Taken {
                        service: name.to_owned(),
                        owner,
                    });
                }
                if std::time::Instant::now() >= deadline {
                    return Err(PortError::Publisher {
                        service: name.to_owned(),
                        source: PublisherCreateError::ExceedsMaxSupportedPublishers,
                    });
                }
                if dead {
                    let cleanup = node.blocking_cleanup_dead_nodes(DEAD_NODE_CLEANUP_WAIT);
                    tracing::info!(
                        service = name,
                        dead_nodes = cleanup.cleanups,
                        "reclaimed the publisher of a dead node"
                    );
                } else {
                    // the holder is going away (or is not listed yet): look again shortly
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
            }
            Err(source) => {
                return Err(PortError::Publisher {
                    service: name.to_owned(),
                    source,
                });
            }
        }
    }
}

/// Longest `transport.prefix`, bytes.
pub const MAX_PREFIX_LEN: usize = 32;
/// Longest `transport.root_path`, bytes.
pub const MAX_ROOT_PATH_LEN: usize = 128;

/// Builds the iceoryx2 config of a `[transport]` section, starting from iceoryx2's built-in
/// defaults (not a global config file, so every process sees the same).
pub fn iceoryx_config(t: &TransportConfig) -> Result<Config, InstanceError> {
    // iceoryx2 paths hold at most 255 bytes and it aborts on longer ones: the node folders and
    // tags under the root path take about 90 bytes besides the root and the prefix
    if t.prefix.len() > MAX_PREFIX_LEN {
        return Err(InstanceError::Prefix(t.prefix.clone()));
    }
    if t.root_path.len() > MAX_ROOT_PATH_LEN {
        return Err(InstanceError::RootPath(t.root_path.clone()));
    }
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(t.prefix.as_bytes()).map_err(|_| InstanceError::Prefix(t.prefix.clone()))?;
    let mut root = t.root_path.clone();
    if !root.ends_with('/') {
        root.push('/');
    }
    if !root.starts_with('/') {
        return Err(InstanceError::RootPath(t.root_path.clone()));
    }
    let path =
        Path::new(root.as_bytes()).map_err(|_| InstanceError::RootPath(t.root_path.clone()))?;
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

/// Dead nodes this process's [`create_node`] calls have cleaned up (or waited for another
/// process to clean up) since it started.
static DEAD_NODES_CLEANED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The dead nodes this process's [`create_node`] calls have cleaned up, or waited for another
/// process to clean up, since the process started: what its counters on the stats services
/// report (`dead_nodes_cleaned` of `DriverStats` and `FilterStats`).
pub fn dead_nodes_cleaned() -> u64 {
    DEAD_NODES_CLEANED.load(std::sync::atomic::Ordering::Relaxed)
}

/// Creates a node in the given instance, then removes what dead nodes of the instance left
/// behind (processes killed without cleaning up), so that their stale ports never block this
/// process's services; logs how many it cleaned up and counts them ([`dead_nodes_cleaned`]). Signal handling is left to the process
/// (iceoryx2's own handler would fight the binaries' Ctrl-C handling).
pub fn create_node(config: &Config, name: &str) -> Result<Node<Ipc>, TransportError> {
    let node_name = NodeName::new(name).map_err(|source| NodeError::Name {
        name: name.to_owned(),
        source,
    })?;
    // owner-only instance: the root path 0700 before the node, the management segment after
    owner_only_root(config)?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|source| NodeError::Create {
            name: name.to_owned(),
            source,
        })?;
    owner_only_mgmt_segment(config);
    let cleanup = node.blocking_cleanup_dead_nodes(DEAD_NODE_CLEANUP_WAIT);
    DEAD_NODES_CLEANED.fetch_add(cleanup.cleanups, std::sync::atomic::Ordering::Relaxed);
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
fn owner_only_root(config: &Config) -> Result<(), InstanceError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let root = config.global.root_path().to_string();
    let fail = |source: std::io::Error| InstanceError::RootPathIo {
        path: root.clone(),
        source,
    };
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
        return Err(InstanceError::RootPathNotDirectory(root));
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
) -> Result<TopicServices<T>, OpenError> {
    let name = service_name(device, topic);
    let service_name: ServiceName =
        name.as_str()
            .try_into()
            .map_err(|source| OpenError::ServiceName {
                name: name.clone(),
                source,
            })?;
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
        .map_err(|source| OpenError::PublishSubscribe {
            service: name.clone(),
            source,
        })?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .notifier_created_event(EventId::new(EVENT_PUBLISHER_UP))
        .notifier_dropped_event(EventId::new(EVENT_PUBLISHER_DOWN))
        .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DEAD))
        .open_or_create()
        .map_err(|source| OpenError::Event {
            service: name.clone(),
            source,
        })?;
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
        let publisher = sole_publisher(node, &services.name, &services.data, || {
            services
                .data
                .publisher_builder()
                .max_loaned_samples(2)
                .backpressure_strategy(strategy)
                .create()
        })?;
        let notifier = services
            .event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|source| PortError::Notifier {
                service: services.name.clone(),
                source,
            })?;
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

    fn send(&self, value: T) -> Result<usize, SendError> {
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|source| SendError::Loan {
                service: self.services.name.clone(),
                source,
            })?;
        slot.write_payload(value)
            .send()
            .map_err(|source| SendError::Send {
                service: self.services.name.clone(),
                source,
            })
    }

    fn notify(&self) -> Result<(), SendError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|source| SendError::Notify {
                service: self.services.name.clone(),
                source,
            })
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
    pub fn publish(&self, sample: T, fill: impl FnOnce(&mut T)) -> Result<usize, SendError> {
        let mut value = sample;
        // loan first, so that `fill` (which stamps `publish_ns`) runs right before the send
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|source| SendError::Loan {
                service: self.services.name.clone(),
                source,
            })?;
        fill(&mut value);
        let mut delivered = slot
            .write_payload(value)
            .send()
            .map_err(|source| SendError::Send {
                service: self.services.name.clone(),
                source,
            })?;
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

/// Opens (or creates) a latest-value service (`mti/<device>/device`, `mti/<device>/stats`):
/// safe overflow, a queue of one and a history of one, so a subscriber always holds the latest
/// and one that comes late gets it when the publisher next sends (the driver sends once a
/// second).
fn open_latest<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<publish_subscribe::PortFactory<Ipc, T, ()>, OpenError> {
    let service_name: ServiceName = name.try_into().map_err(|source| OpenError::ServiceName {
        name: name.to_owned(),
        source,
    })?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .history_size(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|source| OpenError::PublishSubscribe {
            service: name.to_owned(),
            source,
        })
}

/// The one publisher of a latest-value service: each sample replaces what every subscriber
/// holds.
pub struct LatestPublisher<T: Debug + ZeroCopySend + 'static> {
    publisher: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    name: String,
    _service: publish_subscribe::PortFactory<Ipc, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LatestPublisher<T> {
    /// Creates the publisher of the service `name` (refused while another process has it).
    pub fn create(node: &Node<Ipc>, name: &str) -> Result<Self, TransportError> {
        let service = open_latest::<T>(node, name)?;
        let publisher = sole_publisher(node, name, &service, || {
            service.publisher_builder().max_loaned_samples(1).create()
        })?;
        Ok(Self {
            publisher,
            name: name.to_owned(),
            _service: service,
        })
    }

    /// Sends `value` (it replaces what every subscriber holds).
    pub fn publish(&self, value: &T) -> Result<(), SendError> {
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|source| SendError::Loan {
                service: self.name.clone(),
                source,
            })?;
        slot.write_payload(*value)
            .send()
            .map(|_| ())
            .map_err(|source| SendError::Send {
                service: self.name.clone(),
                source,
            })
    }
}

/// A reader of a latest-value service.
pub struct LatestSubscriber<T: Debug + ZeroCopySend + 'static> {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    name: String,
    _service: publish_subscribe::PortFactory<Ipc, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LatestSubscriber<T> {
    /// Subscribes to the service `name` (before or after its publisher starts).
    pub fn create(node: &Node<Ipc>, name: &str) -> Result<Self, TransportError> {
        let service = open_latest::<T>(node, name)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|source| PortError::Subscriber {
                service: name.to_owned(),
                source,
            })?;
        Ok(Self {
            subscriber,
            name: name.to_owned(),
            _service: service,
        })
    }

    /// The newest value received since the last call, if any (also one sent just before its
    /// publisher stopped).
    pub fn latest(&self) -> Result<Option<T>, ReceiveError> {
        let mut last = None;
        while let Some(sample) =
            self.subscriber
                .receive()
                .map_err(|source| ReceiveError::Receive {
                    service: self.name.clone(),
                    source,
                })?
        {
            last = Some(*sample.payload());
        }
        Ok(last)
    }
}

/// The driver's end of `mti/<device>/device`.
pub struct DeviceInfoPublisher(LatestPublisher<DeviceInfo>);

impl DeviceInfoPublisher {
    /// Creates the publisher of `device`'s information.
    pub fn create(node: &Node<Ipc>, device: &str) -> Result<Self, TransportError> {
        LatestPublisher::create(node, &device_info_service_name(device)).map(Self)
    }

    /// Sends `info` (it replaces what every subscriber holds).
    pub fn publish(&self, info: &DeviceInfo) -> Result<(), SendError> {
        self.0.publish(info)
    }
}

/// A reader of `mti/<device>/device`.
pub struct DeviceInfoSubscriber(LatestSubscriber<DeviceInfo>);

impl DeviceInfoSubscriber {
    /// Subscribes to `device`'s information (before or after the driver starts).
    pub fn create(node: &Node<Ipc>, device: &str) -> Result<Self, TransportError> {
        LatestSubscriber::create(node, &device_info_service_name(device)).map(Self)
    }

    /// The newest information received since the last call, if any.
    pub fn latest(&self) -> Result<Option<DeviceInfo>, ReceiveError> {
        self.0.latest()
    }
}

/// The driver's end of `mti/<device>/stats`.
pub type StatsPublisher = LatestPublisher<DriverStats>;
/// A reader of `mti/<device>/stats`.
pub type StatsSubscriber = LatestSubscriber<DriverStats>;
/// The filter service's end of `mti/<device>/filter_stats`.
pub type FilterStatsPublisher = LatestPublisher<FilterStats>;
/// A reader of `mti/<device>/filter_stats`.
pub type FilterStatsSubscriber = LatestSubscriber<FilterStats>;
