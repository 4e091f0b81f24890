//! The baseline pipelines' processes, run by re-executing `mti-dev` with the hidden `bench-role`
//! subcommand: a publisher and a relay over bare iceoryx2 (the same payloads as the raw and
//! filtered samples, the same service settings, an event service notified after each send,
//! a WaitSet in the relay — or spinning), and the same two roles over Unix datagram sockets
//! (blocking `recv`, or non-blocking spinning). The third process, the receiver, is the bench
//! itself.

use clap::{Args, ValueEnum};
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};
use mti_logging::{Common, StopHandlerError};
use mti_schemas::config::{ConfigError, TransportConfig};
use mti_schemas::time::monotonic_ns;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{
    Ipc, MAX_BORROWED, MAX_BUFFER_SIZE, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS, TransportError,
    create_node, iceoryx_config,
};
use std::fmt::Debug;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use thiserror::Error;

/// Service name of the first hop (publisher → relay).
pub const HOP1: &str = "mti-bench/raw";
/// Service name of the second hop (relay → receiver).
pub const HOP2: &str = "mti-bench/filtered";
/// Size of the first hop's datagram: a raw sample.
pub const UDS_RAW: usize = std::mem::size_of::<RawImuSample>();
/// Size of the second hop's datagram: a filtered sample.
pub const UDS_FILTERED: usize = std::mem::size_of::<FilteredImuSample>();

/// Why an operation on a bare iceoryx2 hop failed: each names the service and keeps
/// iceoryx2's error.
#[derive(Debug, Error)]
pub enum IoxError {
    /// The name is not a valid iceoryx2 service name.
    #[error("service name {name}: {source}")]
    ServiceName {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: ServiceNameError,
    },
    /// The publish-subscribe service could not be opened or created.
    #[error("opening {service}: {source}")]
    Open {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service could not be opened or created.
    #[error("opening event {service}: {source}")]
    OpenEvent {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: EventOpenOrCreateError,
    },
    /// The publisher could not be created.
    #[error("create publisher of {service}: {source}")]
    Publisher {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: PublisherCreateError,
    },
    /// The notifier could not be created.
    #[error("create notifier of {service}: {source}")]
    Notifier {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: NotifierCreateError,
    },
    /// The subscriber could not be created.
    #[error("create subscriber of {service}: {source}")]
    Subscriber {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: SubscriberCreateError,
    },
    /// The listener could not be created.
    #[error("create listener of {service}: {source}")]
    Listener {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: ListenerCreateError,
    },
    /// No sample could be loaned.
    #[error("loan on {service}: {source}")]
    Loan {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: iceoryx2::port::LoanError,
    },
    /// A sample could not be sent.
    #[error("send on {service}: {source}")]
    Send {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: iceoryx2::port::SendError,
    },
    /// The listeners could not be notified.
    #[error("notify on {service}: {source}")]
    Notify {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: NotifierNotifyError,
    },
    /// A sample could not be received.
    #[error("receive on {service}: {source}")]
    Receive {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: iceoryx2::port::ReceiveError,
    },
    /// Waiting on the event failed.
    #[error("wait on {service}: {source}")]
    Wait {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: ListenerWaitError,
    },
    /// The WaitSet could not be created.
    #[error("waitset: {0}")]
    WaitSetCreate(#[source] WaitSetCreateError),
    /// The listener or the interval could not be attached to the WaitSet.
    #[error("attach to the waitset of {service}: {source}")]
    WaitSetAttach {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: WaitSetAttachmentError,
    },
    /// Waiting on the WaitSet failed.
    #[error("wait on the waitset of {service}: {source}")]
    WaitSetRun {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: WaitSetRunError,
    },
}

/// Why a Unix datagram socket operation failed.
#[derive(Debug, Error)]
pub enum UdsError {
    /// A role was started without a socket option it needs.
    #[error("{role} needs {option}")]
    MissingOption {
        /// The role, `uds-pub` or `uds-relay`.
        role: &'static str,
        /// The option, `--to` or `--bind`.
        option: &'static str,
    },
    /// An unbound socket could not be created.
    #[error("creating a Unix datagram socket: {0}")]
    Socket(#[source] std::io::Error),
    /// The socket could not be connected.
    #[error("connecting to {path}: {source}")]
    Connect {
        /// The peer's socket.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The socket could not be bound.
    #[error("binding {path}: {source}")]
    Bind {
        /// The socket's path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The socket could not be made non-blocking or given its read timeout.
    #[error("setting up the socket {path}: {source}")]
    Configure {
        /// The socket's path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A datagram could not be sent.
    #[error("sending a datagram: {0}")]
    Send(#[source] std::io::Error),
    /// A datagram could not be received.
    #[error("receiving a datagram: {0}")]
    Receive(#[source] std::io::Error),
    /// A datagram of another size than a sample's arrived.
    #[error("datagram of {got} bytes, expected {expected}")]
    Size {
        /// Its size, bytes.
        got: usize,
        /// A sample's, bytes.
        expected: usize,
    },
}

/// Why a baseline role stopped with an error.
#[derive(Debug, Error)]
pub enum RoleError {
    /// The Ctrl-C / SIGTERM handler could not be installed.
    #[error(transparent)]
    StopHandler(#[from] StopHandlerError),
    /// The config file or its `[transport]` is unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The `[transport]` section makes no iceoryx2 instance.
    #[error(transparent)]
    Instance(#[from] mti_transport::InstanceError),
    /// The node could not be created.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A bare iceoryx2 operation failed.
    #[error(transparent)]
    Iox(#[from] IoxError),
    /// A socket operation failed.
    #[error(transparent)]
    Uds(#[from] UdsError),
}

/// Which baseline process to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Role {
    /// Publishes raw-sized samples on bare iceoryx2 at `--rate` (0: as fast as the relay takes
    /// them, nothing lost).
    IoxPub,
    /// Receives the raw-sized samples and publishes filtered-sized ones.
    IoxRelay,
    /// Sends raw-sized datagrams to `--to` at `--rate`.
    UdsPub,
    /// Receives datagrams on `--bind` and sends filtered-sized ones to `--to`.
    UdsRelay,
}

/// `mti-dev bench-role`: one process of a baseline pipeline (used by `mti-dev bench`).
#[derive(Debug, Args)]
pub struct RoleArgs {
    /// The role.
    #[arg(value_enum)]
    pub role: Role,
    /// Samples per second (0: as fast as possible, lossless).
    #[arg(long, default_value_t = 2000.0)]
    pub rate: f64,
    /// Stop after this many samples (0: until SIGTERM).
    #[arg(long, default_value_t = 0)]
    pub count: u64,
    /// Spin on the queue (or a non-blocking socket) instead of sleeping on the event.
    #[arg(long)]
    pub spin: bool,
    /// Wait for a slow receiver instead of dropping for it.
    #[arg(long)]
    pub lossless: bool,
    /// The relay's subscriber queue, samples (as `[client] buffer_size` for the filter).
    #[arg(long, default_value_t = 256)]
    pub buffer: usize,
    /// Unix socket to bind (relay).
    #[arg(long)]
    pub bind: Option<PathBuf>,
    /// Unix socket to send to.
    #[arg(long)]
    pub to: Option<PathBuf>,
}

/// Runs a role until its count is reached or SIGTERM.
pub fn run(common: &Common, args: RoleArgs) -> Result<(), RoleError> {
    let stop = mti_logging::stop_flag()?;
    let file = common.file()?;
    let transport: TransportConfig = file.section("transport")?;
    match args.role {
        Role::IoxPub => iox_pub(&transport, &args, &stop),
        Role::IoxRelay => iox_relay(&transport, &args, &stop),
        Role::UdsPub => Ok(uds_pub(&args, &stop)?),
        Role::UdsRelay => Ok(uds_relay(&args, &stop)?),
    }
}

/// The two services of one bare hop, with the project's service settings.
pub struct Hop<T: Debug + ZeroCopySend + 'static> {
    /// The service name.
    pub name: String,
    /// Publish-subscribe.
    pub data: publish_subscribe::PortFactory<Ipc, T, ()>,
    /// Its event.
    pub event: event::PortFactory<Ipc>,
}

/// Opens (or creates) a bare hop's services.
pub fn hop<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<Hop<T>, IoxError> {
    let service_name: ServiceName = name.try_into().map_err(|source| IoxError::ServiceName {
        name: name.to_owned(),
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
        .map_err(|source| IoxError::Open {
            service: name.to_owned(),
            source,
        })?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|source| IoxError::OpenEvent {
            service: name.to_owned(),
            source,
        })?;
    Ok(Hop {
        name: name.to_owned(),
        data,
        event,
    })
}

/// A hop's publisher and the notifier of its event.
type Ports<T> = (
    iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    iceoryx2::port::notifier::Notifier<Ipc>,
);

fn publisher<T: Debug + ZeroCopySend + 'static>(
    hop: &Hop<T>,
    lossless: bool,
) -> Result<Ports<T>, IoxError> {
    let strategy = if lossless {
        BackpressureStrategy::RetryUntilDelivered
    } else {
        BackpressureStrategy::DiscardData
    };
    let p = hop
        .data
        .publisher_builder()
        .max_loaned_samples(2)
        .backpressure_strategy(strategy)
        .create()
        .map_err(|source| IoxError::Publisher {
            service: hop.name.clone(),
            source,
        })?;
    let n = hop
        .event
        .notifier_builder()
        .default_event_id(EventId::new(0))
        .create()
        .map_err(|source| IoxError::Notifier {
            service: hop.name.clone(),
            source,
        })?;
    Ok((p, n))
}

/// Paces sample `i` at `rate` Hz from `start_ns` (no pacing at rate 0).
fn pace(start_ns: u64, i: u64, rate: f64) {
    if rate > 0.0 {
        // paced as the driver paces; nothing raises the stop flag of a baseline role
        mti_driver::source::sim::sleep_until(
            start_ns + (i as f64 * 1e9 / rate) as u64,
            &std::sync::atomic::AtomicBool::new(false),
        );
    }
}

fn iox_pub(t: &TransportConfig, args: &RoleArgs, stop: &AtomicBool) -> Result<(), RoleError> {
    let config = iceoryx_config(t)?;
    let node = create_node(&config, "bench-pub")?;
    let hop1 = hop::<RawImuSample>(&node, HOP1)?;
    let lossless = args.lossless || args.rate <= 0.0;
    let (publisher, notifier) = publisher(&hop1, lossless)?;
    if lossless {
        while hop1.data.dynamic_config().number_of_subscribers() == 0 {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        // iceoryx2 drops what a lossless publisher sends into a full queue whose subscriber
        // has not attached to the new connection yet; the relay attaches within ~100 µs of
        // seeing this publisher (see `iox_relay`), so give it that time.
        std::thread::sleep(Duration::from_millis(10));
    }
    let session = monotonic_ns();
    let start = monotonic_ns();
    let mut i = 0u64;
    while !stop.load(Ordering::Relaxed) && (args.count == 0 || i < args.count) {
        pace(start, i, args.rate);
        let slot = publisher.loan_uninit().map_err(|source| IoxError::Loan {
            service: hop1.name.clone(),
            source,
        })?;
        let sample = RawImuSample {
            seq: i,
            session,
            publish_ns: monotonic_ns(),
            ..Default::default()
        };
        slot.write_payload(sample)
            .send()
            .map_err(|source| IoxError::Send {
                service: hop1.name.clone(),
                source,
            })?;
        notifier.notify().map_err(|source| IoxError::Notify {
            service: hop1.name.clone(),
            source,
        })?;
        i += 1;
    }
    Ok(())
}

fn iox_relay(t: &TransportConfig, args: &RoleArgs, stop: &AtomicBool) -> Result<(), RoleError> {
    let config = iceoryx_config(t)?;
    let node = create_node(&config, "bench-relay")?;
    let hop1 = hop::<RawImuSample>(&node, HOP1)?;
    let hop2 = hop::<FilteredImuSample>(&node, HOP2)?;
    let subscriber = hop1
        .data
        .subscriber_builder()
        .buffer_size(args.buffer)
        .create()
        .map_err(|source| IoxError::Subscriber {
            service: hop1.name.clone(),
            source,
        })?;
    let listener = hop1
        .event
        .listener_builder()
        .create()
        .map_err(|source| IoxError::Listener {
            service: hop1.name.clone(),
            source,
        })?;
    let (publisher, notifier) = publisher(&hop2, args.lossless)?;
    let mut relayed = 0u64;
    let drain = || -> Result<u64, IoxError> {
        let mut n = 0;
        while let Some(s) = subscriber.receive().map_err(|source| IoxError::Receive {
            service: hop1.name.clone(),
            source,
        })? {
            let raw = *s.payload();
            drop(s);
            let slot = publisher.loan_uninit().map_err(|source| IoxError::Loan {
                service: hop2.name.clone(),
                source,
            })?;
            let out = FilteredImuSample {
                seq: raw.seq,
                session: raw.session,
                raw_publish_ns: raw.publish_ns,
                publish_ns: monotonic_ns(),
                ..Default::default()
            };
            slot.write_payload(out)
                .send()
                .map_err(|source| IoxError::Send {
                    service: hop2.name.clone(),
                    source,
                })?;
            notifier.notify().map_err(|source| IoxError::Notify {
                service: hop2.name.clone(),
                source,
            })?;
            n += 1;
        }
        Ok(n as u64)
    };
    if args.lossless {
        // Attach to the publisher's connection as soon as it appears (see `iox_pub`).
        while hop1.data.dynamic_config().number_of_publishers() == 0 {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            std::thread::sleep(Duration::from_micros(100));
        }
        relayed += drain()?;
    }
    let done = |relayed: u64| args.count > 0 && relayed >= args.count;
    if args.spin {
        while !stop.load(Ordering::Relaxed) {
            match drain()? {
                0 => std::hint::spin_loop(),
                n => relayed += n,
            }
            if done(relayed) {
                break;
            }
        }
        return Ok(());
    }
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(IoxError::WaitSetCreate)?;
    let attach_error = |source| IoxError::WaitSetAttach {
        service: hop1.name.clone(),
        source,
    };
    let _g1 = waitset
        .attach_notification(&listener)
        .map_err(attach_error)?;
    let _g2 = waitset
        .attach_interval(Duration::from_millis(100))
        .map_err(attach_error)?;
    while !stop.load(Ordering::Relaxed) && !done(relayed) {
        waitset
            .wait_and_process_once(|_| CallbackProgression::Continue)
            .map_err(|source| IoxError::WaitSetRun {
                service: hop1.name.clone(),
                source,
            })?;
        let _ = listener.try_wait(|_| {});
        relayed += drain()?;
    }
    tracing::debug!(relayed, "relay stopped");
    Ok(())
}

/// Writes the fields a datagram carries at the offsets of the sample types.
pub fn put_u64(buf: &mut [u8], index: usize, v: u64) {
    buf[index * 8..index * 8 + 8].copy_from_slice(&v.to_ne_bytes());
}

/// Reads the `index`-th u64 of a datagram.
pub fn get_u64(buf: &[u8], index: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&buf[index * 8..index * 8 + 8]);
    u64::from_ne_bytes(b)
}

/// The socket path of `option` for `role`.
fn socket_option<'a>(
    path: &'a Option<PathBuf>,
    role: &'static str,
    option: &'static str,
) -> Result<&'a Path, UdsError> {
    path.as_deref()
        .ok_or(UdsError::MissingOption { role, option })
}

/// An unbound socket connected to `to`.
fn connected(to: &Path) -> Result<UnixDatagram, UdsError> {
    let sock = UnixDatagram::unbound().map_err(UdsError::Socket)?;
    sock.connect(to).map_err(|source| UdsError::Connect {
        path: to.to_owned(),
        source,
    })?;
    Ok(sock)
}

/// Makes `sock` (bound at `path`) non-blocking to spin, or gives it a 100 ms read timeout.
pub(crate) fn configure(sock: &UnixDatagram, path: &Path, spin: bool) -> Result<(), UdsError> {
    let set = if spin {
        sock.set_nonblocking(true)
    } else {
        sock.set_read_timeout(Some(Duration::from_millis(100)))
    };
    set.map_err(|source| UdsError::Configure {
        path: path.to_owned(),
        source,
    })
}

fn uds_pub(args: &RoleArgs, stop: &AtomicBool) -> Result<(), UdsError> {
    let to = socket_option(&args.to, "uds-pub", "--to")?;
    let sock = connected(to)?;
    let mut buf = [0u8; UDS_RAW];
    let session = monotonic_ns();
    let start = monotonic_ns();
    let mut i = 0u64;
    while !stop.load(Ordering::Relaxed) && (args.count == 0 || i < args.count) {
        pace(start, i, args.rate);
        put_u64(&mut buf, 0, i);
        put_u64(&mut buf, 1, session);
        put_u64(&mut buf, 6, monotonic_ns()); // RawImuSample::publish_ns
        match sock.send(&buf) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(UdsError::Send(e)),
        }
        i += 1;
    }
    Ok(())
}

fn uds_relay(args: &RoleArgs, stop: &AtomicBool) -> Result<(), UdsError> {
    let bind = socket_option(&args.bind, "uds-relay", "--bind")?;
    let to = socket_option(&args.to, "uds-relay", "--to")?;
    let sock = UnixDatagram::bind(bind).map_err(|source| UdsError::Bind {
        path: bind.to_owned(),
        source,
    })?;
    let out = connected(to)?;
    configure(&sock, bind, args.spin)?;
    let mut inb = [0u8; UDS_RAW];
    let mut outb = [0u8; UDS_FILTERED];
    let mut relayed = 0u64;
    while !stop.load(Ordering::Relaxed) && (args.count == 0 || relayed < args.count) {
        match sock.recv(&mut inb) {
            Ok(n) if n == UDS_RAW => {
                put_u64(&mut outb, 0, get_u64(&inb, 0));
                put_u64(&mut outb, 1, get_u64(&inb, 1));
                put_u64(&mut outb, 4, get_u64(&inb, 6)); // FilteredImuSample::raw_publish_ns
                put_u64(&mut outb, 5, monotonic_ns()); // FilteredImuSample::publish_ns
                match out.send(&outb) {
                    Ok(_) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                    Err(e) => return Err(UdsError::Send(e)),
                }
                relayed += 1;
            }
            Ok(n) => {
                return Err(UdsError::Size {
                    got: n,
                    expected: UDS_RAW,
                });
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if args.spin {
                    std::hint::spin_loop();
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(UdsError::Receive(e)),
        }
    }
    Ok(())
}
