//! The baseline pipelines' processes, run by re-executing `mti-dev` with the hidden `bench-role`
//! subcommand: a publisher and a relay over bare iceoryx2 (the same payloads as the raw and
//! filtered samples, the same service settings, an event service notified after each send,
//! a WaitSet in the relay — or spinning), and the same two roles over Unix datagram sockets
//! (blocking `recv`, or non-blocking spinning). The third process, the receiver, is the bench
//! itself.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use mti_logging::Common;
use mti_schemas::config::TransportConfig;
use mti_schemas::time::monotonic_ns;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{
    Ipc, MAX_BORROWED, MAX_BUFFER_SIZE, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS, create_node,
    iceoryx_config,
};
use std::fmt::Debug;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Service name of the first hop (publisher → relay).
pub const HOP1: &str = "mti-bench/raw";
/// Service name of the second hop (relay → receiver).
pub const HOP2: &str = "mti-bench/filtered";
/// Size of the first hop's datagram: a raw sample.
pub const UDS_RAW: usize = std::mem::size_of::<RawImuSample>();
/// Size of the second hop's datagram: a filtered sample.
pub const UDS_FILTERED: usize = std::mem::size_of::<FilteredImuSample>();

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
pub fn run(common: &Common, args: RoleArgs) -> Result<()> {
    let stop = mti_logging::stop_flag()?;
    let file = common.file()?;
    let transport: TransportConfig = file.section("transport")?;
    match args.role {
        Role::IoxPub => iox_pub(&transport, &args, &stop),
        Role::IoxRelay => iox_relay(&transport, &args, &stop),
        Role::UdsPub => uds_pub(&args, &stop),
        Role::UdsRelay => uds_relay(&args, &stop),
    }
}

/// The two services of one bare hop, with the project's service settings.
pub struct Hop<T: Debug + ZeroCopySend + 'static> {
    /// Publish-subscribe.
    pub data: publish_subscribe::PortFactory<Ipc, T, ()>,
    /// Its event.
    pub event: event::PortFactory<Ipc>,
}

/// Opens (or creates) a bare hop's services.
pub fn hop<T: Debug + ZeroCopySend + 'static>(node: &Node<Ipc>, name: &str) -> Result<Hop<T>> {
    let service_name: ServiceName = name
        .try_into()
        .with_context(|| format!("service name {name}"))?;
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
        .with_context(|| format!("opening {name}"))?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .with_context(|| format!("opening event {name}"))?;
    Ok(Hop { data, event })
}

fn publisher<T: Debug + ZeroCopySend + 'static>(
    hop: &Hop<T>,
    lossless: bool,
) -> Result<(
    iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    iceoryx2::port::notifier::Notifier<Ipc>,
)> {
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
        .context("create publisher")?;
    let n = hop
        .event
        .notifier_builder()
        .default_event_id(EventId::new(0))
        .create()
        .context("create notifier")?;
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

fn iox_pub(t: &TransportConfig, args: &RoleArgs, stop: &AtomicBool) -> Result<()> {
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
        let slot = publisher.loan_uninit().context("loan")?;
        let sample = RawImuSample {
            seq: i,
            session,
            publish_ns: monotonic_ns(),
            ..Default::default()
        };
        slot.write_payload(sample).send().context("send")?;
        notifier.notify().context("notify")?;
        i += 1;
    }
    Ok(())
}

fn iox_relay(t: &TransportConfig, args: &RoleArgs, stop: &AtomicBool) -> Result<()> {
    let config = iceoryx_config(t)?;
    let node = create_node(&config, "bench-relay")?;
    let hop1 = hop::<RawImuSample>(&node, HOP1)?;
    let hop2 = hop::<FilteredImuSample>(&node, HOP2)?;
    let subscriber = hop1
        .data
        .subscriber_builder()
        .buffer_size(args.buffer)
        .create()
        .context("create subscriber")?;
    let listener = hop1
        .event
        .listener_builder()
        .create()
        .context("create listener")?;
    let (publisher, notifier) = publisher(&hop2, args.lossless)?;
    let mut relayed = 0u64;
    let drain = || -> Result<u64> {
        let mut n = 0;
        while let Some(s) = subscriber.receive().context("receive")? {
            let raw = *s.payload();
            drop(s);
            let slot = publisher.loan_uninit().context("loan")?;
            let out = FilteredImuSample {
                seq: raw.seq,
                session: raw.session,
                raw_publish_ns: raw.publish_ns,
                publish_ns: monotonic_ns(),
                ..Default::default()
            };
            slot.write_payload(out).send().context("send")?;
            notifier.notify().context("notify")?;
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
        .context("waitset")?;
    let _g1 = waitset.attach_notification(&listener).context("attach")?;
    let _g2 = waitset
        .attach_interval(Duration::from_millis(100))
        .context("attach")?;
    while !stop.load(Ordering::Relaxed) && !done(relayed) {
        waitset
            .wait_and_process_once(|_| CallbackProgression::Continue)
            .context("wait")?;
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

fn uds_pub(args: &RoleArgs, stop: &AtomicBool) -> Result<()> {
    let to = args.to.as_ref().context("uds-pub needs --to")?;
    let sock = UnixDatagram::unbound().context("creating a Unix datagram socket")?;
    sock.connect(to)
        .with_context(|| format!("connecting to {}", to.display()))?;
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
            Err(e) => return Err(e).context("sending a datagram"),
        }
        i += 1;
    }
    Ok(())
}

fn uds_relay(args: &RoleArgs, stop: &AtomicBool) -> Result<()> {
    let bind = args.bind.as_ref().context("uds-relay needs --bind")?;
    let to = args.to.as_ref().context("uds-relay needs --to")?;
    let sock = UnixDatagram::bind(bind).with_context(|| format!("binding {}", bind.display()))?;
    let out = UnixDatagram::unbound().context("creating a Unix datagram socket")?;
    out.connect(to)
        .with_context(|| format!("connecting to {}", to.display()))?;
    if args.spin {
        sock.set_nonblocking(true)?;
    } else {
        sock.set_read_timeout(Some(Duration::from_millis(100)))?;
    }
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
                    Err(e) => return Err(e).context("sending a datagram"),
                }
                relayed += 1;
            }
            Ok(n) => bail!("datagram of {n} bytes, expected {UDS_RAW}"),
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
            Err(e) => return Err(e).context("receiving a datagram"),
        }
    }
    Ok(())
}
