//! The multi-process runs: the real pipeline (mti-driver → mti-filter → an mti-client
//! subscription in this process) and its two baselines of the same shape (bare iceoryx2 and
//! Unix datagram sockets, publisher and relay being `mti-dev bench-role` processes), each on its
//! own isolated iceoryx2 instance.

use super::iso::{
    Instance, InstanceError, PinError, ProcReadError, ProcessError, SiblingError, SpawnError,
    cpu_ns, current_exe, rss_mib, sibling,
};
use super::roles::{self, HOP1, HOP2, IoxError, UDS_FILTERED, UdsError, get_u64};
use iceoryx2::prelude::*;
use mti_client::{Client, ClientError};
use mti_schemas::config::ClientConfig;
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_schemas::{FilteredImuSample, RawImuSample};
use mti_transport::{Delivery, OpenError, TransportError, create_node, iceoryx_config, open_topic};
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a latency, CPU or replay run of a pipeline failed.
#[derive(Debug, Error)]
pub enum PipelineError {
    /// The run's isolated instance could not be made.
    #[error(transparent)]
    Instance(#[from] InstanceError),
    /// A binary beside `mti-dev` is missing.
    #[error(transparent)]
    Sibling(#[from] SiblingError),
    /// A process could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// A process failed or did not exit in time.
    #[error(transparent)]
    Process(#[from] ProcessError),
    /// A process's CPU time or memory could not be read.
    #[error(transparent)]
    ProcRead(#[from] ProcReadError),
    /// The busy-poll processes could not be pinned to their CPUs.
    #[error(transparent)]
    Pin(#[from] PinError),
    /// The mti client or its subscription failed.
    #[error(transparent)]
    Client(#[from] ClientError),
    /// The `[transport]` section makes no iceoryx2 instance.
    #[error(transparent)]
    Config(#[from] mti_transport::InstanceError),
    /// The probe's node could not be created.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The probe could not open a topic of the mti pipeline.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// A bare iceoryx2 operation of the receiver failed.
    #[error(transparent)]
    Iox(#[from] IoxError),
    /// A socket operation of the receiver failed.
    #[error(transparent)]
    Uds(#[from] UdsError),
    /// No subscriber (the relay or filter) appeared on a service within 10 s.
    #[error("no subscriber after 10 s: {log}")]
    NoSubscriber {
        /// The end of the relay's (filter's) log.
        log: String,
    },
    /// No publisher (the relay or filter) appeared on a service within 10 s.
    #[error("no publisher after 10 s: {log}")]
    NoPublisher {
        /// The end of the relay's (filter's) log.
        log: String,
    },
    /// The socket relay did not bind its socket within 10 s.
    #[error("the relay did not bind {path}")]
    NotBound {
        /// The relay's socket.
        path: PathBuf,
    },
    /// The socket pipeline has no CPU figure.
    #[error("no CPU figure for the socket pipeline")]
    NoSocketCpu,
    /// The socket pipeline has no replay.
    #[error("no replay through the socket pipeline")]
    NoSocketReplay,
}

/// The three pipelines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    /// mti-driver → mti-filter → mti-client.
    Mti,
    /// Bare iceoryx2: publisher → relay → subscriber.
    Iox,
    /// Unix datagram sockets: publisher → relay → receiver.
    Uds,
}

impl Kind {
    /// Its name in messages: `Mti`, `Iox`, `Uds`.
    pub(super) fn name(self) -> &'static str {
        match self {
            Kind::Mti => "Mti",
            Kind::Iox => "Iox",
            Kind::Uds => "Uds",
        }
    }
}

/// How the relay and the receiver wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Wake {
    /// Sleep on the event (or a blocking `recv`).
    Event,
    /// Spin.
    Spin,
}

impl Wake {
    /// Its name in messages: `Event`, `Spin`.
    pub(super) fn name(self) -> &'static str {
        match self {
            Wake::Event => "Event",
            Wake::Spin => "Spin",
        }
    }
}

/// Per-sample times of a latency run, ns: end to end, first hop (publish → relay's publish),
/// second hop (relay's publish → receive).
#[derive(Debug, Default)]
pub(super) struct Latency {
    /// End to end.
    pub e2e: Vec<u64>,
    /// Publisher → relay's publish (for mti: driver publish → filter publish, filtering
    /// included).
    pub hop1: Vec<u64>,
    /// Relay's publish → receive.
    pub hop2: Vec<u64>,
    /// Samples published.
    pub sent: u64,
    /// Samples received (warm-up included).
    pub received: u64,
}

/// p50, p99, p99.9 and max of a set of times.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pct {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

/// The percentiles of `v` (sorted in place); zeros if empty.
pub(super) fn pct(v: &mut [u64]) -> Pct {
    if v.is_empty() {
        return Pct {
            p50: 0.0,
            p99: 0.0,
            p999: 0.0,
            max: 0.0,
        };
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() as f64 * q) as usize).min(v.len() - 1)] as f64;
    Pct {
        p50: at(0.5),
        p99: at(0.99),
        p999: at(0.999),
        max: v[v.len() - 1] as f64,
    }
}

/// Collects per-sample times after a warm-up, into vectors allocated up front.
struct Collector {
    warm: u64,
    total: u64,
    lat: Latency,
}

impl Collector {
    fn new(warm: u64, total: u64) -> Self {
        let n = total.saturating_sub(warm) as usize;
        Self {
            warm,
            total,
            lat: Latency {
                e2e: Vec::with_capacity(n),
                hop1: Vec::with_capacity(n),
                hop2: Vec::with_capacity(n),
                sent: total,
                received: 0,
            },
        }
    }

    #[inline]
    fn push(&mut self, seq: u64, origin: u64, mid: u64, now: u64) {
        self.lat.received += 1;
        if seq >= self.warm {
            self.lat.e2e.push(now.saturating_sub(origin));
            self.lat.hop1.push(mid.saturating_sub(origin));
            self.lat.hop2.push(now.saturating_sub(mid));
        }
    }

    fn done(&self) -> bool {
        self.lat.received >= self.total
    }
}

/// In busy-poll runs: the relay (filter) spins on one CPU, this process' receiving thread on
/// another, the publisher (driver) sleeps between samples and may run on either; the same for
/// every pipeline. Unpinned, the two spinners and the waking publisher share the two cores as
/// the scheduler pleases and a sample waits for a time slice (about a millisecond), whichever
/// the transport. Restores this thread's CPUs when dropped.
struct Pinning {
    saved: Vec<usize>,
}

impl Pinning {
    /// Pins `relay` and this thread apart, if busy polling and there are two CPUs.
    fn apply(wake: Wake, relay: u32) -> Result<Option<Self>, PipelineError> {
        let cpus = super::iso::allowed_cpus();
        if wake != Wake::Spin || cpus.len() < 2 {
            return Ok(None);
        }
        super::iso::pin(relay, &cpus[1..2])?;
        super::iso::pin(0, &cpus[0..1])?;
        Ok(Some(Self { saved: cpus }))
    }

    /// Lets a process started from this (pinned) thread run on every CPU again.
    fn unpin(pinning: &Option<Self>, pid: u32) -> Result<(), PinError> {
        match pinning {
            Some(p) => super::iso::pin(pid, &p.saved),
            None => Ok(()),
        }
    }
}

impl Drop for Pinning {
    fn drop(&mut self) {
        let _ = super::iso::pin(0, &self.saved);
    }
}

/// How long a receiver waits for the next sample before it gives up on the rest.
const IDLE: Duration = Duration::from_secs(3);

/// Waits until a service has `n` subscribers.
fn wait_subscribers<T: std::fmt::Debug + ZeroCopySend + 'static>(
    data: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        mti_transport::Ipc,
        T,
        (),
    >,
    n: usize,
    inst: &mut Instance,
    child: usize,
) -> Result<(), PipelineError> {
    let deadline = Instant::now() + Duration::from_secs(10);
    while data.dynamic_config().number_of_subscribers() < n {
        inst.proc(child).ensure_running()?;
        if Instant::now() >= deadline {
            return Err(PipelineError::NoSubscriber {
                log: inst.proc(child).log_tail(),
            });
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// The subscriber queue of the replay runs (filter's `raw` and the client's `filtered`, the
/// relay's and the receiver's), samples: iceoryx2 drops what a lossless publisher sends into
/// a full queue whose subscriber has not attached to the connection yet (it attaches on its
/// first receive after the publisher appeared), so a deep queue covers the start.
const REPLAY_BUFFER: usize = mti_transport::MAX_BUFFER_SIZE;

fn instance_toml(wake: Wake, delivery: Delivery) -> String {
    let mut t = String::new();
    if wake == Wake::Spin {
        t.push_str("[filter]\nbusy_poll = true\n");
    }
    if delivery == Delivery::Lossless {
        t.push_str(&format!("[client]\nbuffer_size = {REPLAY_BUFFER}\n"));
    }
    t
}

/// Waits until a service has a publisher, so a receive attaches to its connection.
fn wait_publisher<T: std::fmt::Debug + ZeroCopySend + 'static>(
    data: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        mti_transport::Ipc,
        T,
        (),
    >,
    inst: &mut Instance,
    child: usize,
) -> Result<(), PipelineError> {
    let deadline = Instant::now() + Duration::from_secs(10);
    while data.dynamic_config().number_of_publishers() < 1 {
        inst.proc(child).ensure_running()?;
        if Instant::now() >= deadline {
            return Err(PipelineError::NoPublisher {
                log: inst.proc(child).log_tail(),
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// End-to-end latency of `count` samples (the first `warm` not kept) at `rate` Hz.
pub(super) fn latency(
    kind: Kind,
    wake: Wake,
    rate: f64,
    count: u64,
    warm: u64,
) -> Result<Latency, PipelineError> {
    match kind {
        Kind::Mti => mti_latency(wake, rate, count, warm),
        Kind::Iox => iox_latency(wake, rate, count, warm),
        Kind::Uds => uds_latency(wake, rate, count, warm),
    }
}

/// The mti pipeline's receiving end in this process, with the driver's and filter's
/// instance.
struct MtiPipeline {
    sub: mti_client::Subscription<FilteredImuSample>,
    _client: Client,
    filter: usize,
    /// Last: its drop stops the processes and removes the instance's files.
    inst: Instance,
}

impl MtiPipeline {
    fn start(wake: Wake, delivery: Delivery) -> Result<Self, PipelineError> {
        let lossless = delivery == Delivery::Lossless;
        let mut inst = Instance::new(&instance_toml(wake, delivery))?;
        let config = ClientConfig {
            busy_poll: wake == Wake::Spin,
            buffer_size: if lossless {
                REPLAY_BUFFER
            } else {
                ClientConfig::default().buffer_size
            },
            ..ClientConfig::default()
        };
        let client = Client::with_config("imu0", &inst.transport, &config)?;
        let sub = client.subscribe_filtered()?;
        let mut args = vec!["-q"];
        if lossless {
            args.push("--lossless");
        }
        let filter = inst.spawn(&sibling("mti-filter")?, &args)?;
        let node = create_node(&iceoryx_config(&inst.transport)?, "bench-probe")?;
        let raw = open_topic::<RawImuSample>(&node, "imu0", Topic::Raw)?;
        wait_subscribers(&raw.data, 1, &mut inst, filter)?;
        let filtered = open_topic::<FilteredImuSample>(&node, "imu0", Topic::Filtered)?;
        wait_publisher(&filtered.data, &mut inst, filter)?;
        let mut sub = sub;
        // Attach to the filter's connection now, before samples flow.
        let _ = sub.try_recv()?;
        Ok(Self {
            inst,
            sub,
            _client: client,
            filter,
        })
    }

    /// Receives into `c` until it is complete or nothing arrived for [`IDLE`].
    fn receive(&mut self, c: &mut Collector) -> Result<(), PipelineError> {
        let mut last = Instant::now();
        while !c.done() {
            match self.sub.recv_timeout(Duration::from_millis(100))? {
                Some(s) => {
                    let now = monotonic_ns();
                    c.push(s.seq, s.raw_publish_ns, s.publish_ns, now);
                    last = Instant::now();
                }
                None if last.elapsed() > IDLE => break,
                None => {}
            }
        }
        Ok(())
    }
}

fn mti_latency(wake: Wake, rate: f64, count: u64, warm: u64) -> Result<Latency, PipelineError> {
    let mut p = MtiPipeline::start(wake, Delivery::RealTime)?;
    let pinning = Pinning::apply(wake, p.inst.proc(p.filter).pid())?;
    let (rate_s, count_s) = (rate.to_string(), count.to_string());
    let driver = p.inst.spawn(
        &sibling("mti-driver")?,
        &["-q", "--rate", &rate_s, "--count", &count_s],
    )?;
    Pinning::unpin(&pinning, p.inst.proc(driver).pid())?;
    let mut c = Collector::new(warm, count);
    p.receive(&mut c)?;
    p.inst.proc(driver).wait_success(Duration::from_secs(10))?;
    p.inst.proc(p.filter).ensure_running()?;
    Ok(c.lat)
}

/// A filtered-sized sample received over bare iceoryx2.
type FilteredSample = iceoryx2::sample::Sample<mti_transport::Ipc, FilteredImuSample, ()>;

/// The bare iceoryx2 receiving end in this process.
struct IoxReceiver {
    _node: Node<mti_transport::Ipc>,
    sub: iceoryx2::port::subscriber::Subscriber<mti_transport::Ipc, FilteredImuSample, ()>,
    listener: iceoryx2::port::listener::Listener<mti_transport::Ipc>,
    hop1: roles::Hop<RawImuSample>,
    hop2: roles::Hop<FilteredImuSample>,
}

impl IoxReceiver {
    fn new(inst: &Instance, buffer: usize) -> Result<Self, PipelineError> {
        let node = create_node(&iceoryx_config(&inst.transport)?, "bench-sub")?;
        let hop1 = roles::hop::<RawImuSample>(&node, HOP1)?;
        let hop2 = roles::hop::<FilteredImuSample>(&node, HOP2)?;
        let sub = hop2
            .data
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|source| IoxError::Subscriber {
                service: hop2.name.clone(),
                source,
            })?;
        let listener =
            hop2.event
                .listener_builder()
                .create()
                .map_err(|source| IoxError::Listener {
                    service: hop2.name.clone(),
                    source,
                })?;
        Ok(Self {
            _node: node,
            sub,
            listener,
            hop1,
            hop2,
        })
    }

    /// Waits for the relay's publisher and attaches to its connection.
    fn attach(&self, inst: &mut Instance, relay: usize) -> Result<(), PipelineError> {
        wait_publisher(&self.hop2.data, inst, relay)?;
        let _ = self.try_receive()?;
        Ok(())
    }

    /// The next queued sample, if one is.
    fn try_receive(&self) -> Result<Option<FilteredSample>, IoxError> {
        self.sub.receive().map_err(|source| IoxError::Receive {
            service: self.hop2.name.clone(),
            source,
        })
    }

    /// Sleeps on the event of `filtered` for up to `timeout`.
    fn wait(&self, timeout: Duration) -> Result<(), IoxError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(drop)
            .map_err(|source| IoxError::Wait {
                service: self.hop2.name.clone(),
                source,
            })
    }

    /// Receives into `c` as the client does: take what is queued, else sleep on the event
    /// (or spin).
    fn receive(&self, c: &mut Collector, wake: Wake) -> Result<(), PipelineError> {
        let mut last = Instant::now();
        while !c.done() {
            let got = self.try_receive()?;
            if let Some(s) = got {
                let now = monotonic_ns();
                let f = s.payload();
                c.push(f.seq, f.raw_publish_ns, f.publish_ns, now);
                last = Instant::now();
                continue;
            }
            match wake {
                Wake::Event => self.wait(Duration::from_millis(100))?,
                Wake::Spin => std::hint::spin_loop(),
            }
            if last.elapsed() > IDLE {
                break;
            }
        }
        Ok(())
    }
}

fn role_args<'a>(role: &'a str, wake: Wake, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["-q", "bench-role", role];
    if wake == Wake::Spin {
        v.push("--spin");
    }
    v.extend_from_slice(extra);
    v
}

fn iox_latency(wake: Wake, rate: f64, count: u64, warm: u64) -> Result<Latency, PipelineError> {
    let mut inst = Instance::new("")?;
    let rx = IoxReceiver::new(&inst, ClientConfig::default().buffer_size)?;
    let mti = current_exe()?;
    let relay = inst.spawn(&mti, &role_args("iox-relay", wake, &[]))?;
    wait_subscribers(&rx.hop1.data, 1, &mut inst, relay)?;
    rx.attach(&mut inst, relay)?;
    let pinning = Pinning::apply(wake, inst.proc(relay).pid())?;
    let (rate_s, count_s) = (rate.to_string(), count.to_string());
    let publisher = inst.spawn(
        &mti,
        &role_args(
            "iox-pub",
            Wake::Event,
            &["--rate", &rate_s, "--count", &count_s],
        ),
    )?;
    Pinning::unpin(&pinning, inst.proc(publisher).pid())?;
    let mut c = Collector::new(warm, count);
    rx.receive(&mut c, wake)?;
    inst.proc(publisher).wait_success(Duration::from_secs(10))?;
    inst.proc(relay).ensure_running()?;
    Ok(c.lat)
}

fn uds_latency(wake: Wake, rate: f64, count: u64, warm: u64) -> Result<Latency, PipelineError> {
    let mut inst = Instance::new("")?;
    let recv_path = inst.dir().join("recv.sock");
    let relay_path = inst.dir().join("relay.sock");
    let sock = UnixDatagram::bind(&recv_path).map_err(|source| UdsError::Bind {
        path: recv_path.clone(),
        source,
    })?;
    let mti = current_exe()?;
    let (bind_s, to_s) = (
        relay_path.display().to_string(),
        recv_path.display().to_string(),
    );
    let relay = inst.spawn(
        &mti,
        &role_args("uds-relay", wake, &["--bind", &bind_s, "--to", &to_s]),
    )?;
    let deadline = Instant::now() + Duration::from_secs(10);
    while !relay_path.exists() {
        inst.proc(relay).ensure_running()?;
        if Instant::now() >= deadline {
            return Err(PipelineError::NotBound { path: relay_path });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let pinning = Pinning::apply(wake, inst.proc(relay).pid())?;
    let (rate_s, count_s) = (rate.to_string(), count.to_string());
    let publisher = inst.spawn(
        &mti,
        &role_args(
            "uds-pub",
            Wake::Event,
            &["--rate", &rate_s, "--count", &count_s, "--to", &bind_s],
        ),
    )?;
    Pinning::unpin(&pinning, inst.proc(publisher).pid())?;
    roles::configure(&sock, &recv_path, wake == Wake::Spin)?;
    let mut c = Collector::new(warm, count);
    let mut buf = [0u8; UDS_FILTERED];
    let mut last = Instant::now();
    while !c.done() {
        match sock.recv(&mut buf) {
            Ok(n) if n == UDS_FILTERED => {
                let now = monotonic_ns();
                c.push(get_u64(&buf, 0), get_u64(&buf, 4), get_u64(&buf, 5), now);
                last = Instant::now();
            }
            Ok(n) => {
                return Err(UdsError::Size {
                    got: n,
                    expected: UDS_FILTERED,
                }
                .into());
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                if last.elapsed() > IDLE {
                    break;
                }
                if wake == Wake::Spin {
                    std::hint::spin_loop();
                }
            }
            Err(e) => return Err(UdsError::Receive(e).into()),
        }
    }
    inst.proc(publisher).wait_success(Duration::from_secs(10))?;
    inst.proc(relay).ensure_running()?;
    Ok(c.lat)
}

/// CPU (% of one core) and resident memory (MiB) of the publisher and the relay.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cpu {
    /// Publisher (driver) CPU, %.
    pub pub_pct: f64,
    /// Relay (filter) CPU, %.
    pub relay_pct: f64,
    /// Publisher RSS, MiB.
    pub pub_rss: f64,
    /// Relay RSS, MiB.
    pub relay_rss: f64,
    /// Samples received in the window.
    pub received: u64,
}

/// CPU and memory of the publisher and relay of `kind` (event-driven) at `rate` Hz over a
/// `window`, after a second of settling; this process receives meanwhile.
pub(super) fn cpu(kind: Kind, rate: f64, window: Duration) -> Result<Cpu, PipelineError> {
    let settle = Duration::from_secs(1);
    let rate_s = rate.to_string();
    match kind {
        Kind::Mti => {
            let mut p = MtiPipeline::start(Wake::Event, Delivery::RealTime)?;
            let driver = p
                .inst
                .spawn(&sibling("mti-driver")?, &["-q", "--rate", &rate_s])?;
            let pids = (p.inst.proc(driver).pid(), p.inst.proc(p.filter).pid());
            let mut received = 0u64;
            let r = measure(pids, settle, window, || {
                if p.sub.recv_timeout(Duration::from_millis(50))?.is_some() {
                    received += 1;
                }
                Ok(())
            })?;
            p.inst.proc(driver).ensure_running()?;
            p.inst.proc(p.filter).ensure_running()?;
            Ok(Cpu { received, ..r })
        }
        Kind::Iox => {
            let mut inst = Instance::new("")?;
            let rx = IoxReceiver::new(&inst, ClientConfig::default().buffer_size)?;
            let mti = current_exe()?;
            let relay = inst.spawn(&mti, &role_args("iox-relay", Wake::Event, &[]))?;
            wait_subscribers(&rx.hop1.data, 1, &mut inst, relay)?;
            rx.attach(&mut inst, relay)?;
            let publisher = inst.spawn(
                &mti,
                &role_args("iox-pub", Wake::Event, &["--rate", &rate_s]),
            )?;
            let pids = (inst.proc(publisher).pid(), inst.proc(relay).pid());
            let mut received = 0u64;
            let r = measure(pids, settle, window, || {
                while rx.try_receive()?.is_some() {
                    received += 1;
                }
                rx.wait(Duration::from_millis(50))?;
                Ok(())
            })?;
            inst.proc(publisher).ensure_running()?;
            inst.proc(relay).ensure_running()?;
            Ok(Cpu { received, ..r })
        }
        Kind::Uds => Err(PipelineError::NoSocketCpu),
    }
}

/// Runs `step` (which receives) for `settle`, then reads both processes' CPU time, runs it
/// for `window`, reads again, and reads the resident memory.
fn measure(
    (p, r): (u32, u32),
    settle: Duration,
    window: Duration,
    mut step: impl FnMut() -> Result<(), PipelineError>,
) -> Result<Cpu, PipelineError> {
    let until = Instant::now() + settle;
    while Instant::now() < until {
        step()?;
    }
    let (p0, r0, t0) = (cpu_ns(p)?, cpu_ns(r)?, Instant::now());
    while t0.elapsed() < window {
        step()?;
    }
    let (p1, r1, el) = (cpu_ns(p)?, cpu_ns(r)?, t0.elapsed().as_secs_f64());
    let pct = |a: u64, b: u64| (b.saturating_sub(a)) as f64 / 1e9 / el * 100.0;
    Ok(Cpu {
        pub_pct: pct(p0, p1),
        relay_pct: pct(r0, r1),
        pub_rss: rss_mib(p)?,
        relay_rss: rss_mib(r)?,
        received: 0,
    })
}

/// One replay run: how many arrived, and when.
#[derive(Debug, Clone, Copy)]
pub(super) struct Replay {
    /// Samples received.
    pub received: u64,
    /// Samples the subscription knows it missed (mti only).
    pub missed: u64,
    /// First to last sample received, s.
    pub span_s: f64,
    /// Start of the publisher process to the last sample received, s.
    pub wall_s: f64,
}

/// Writes a simulator recording of `seconds` at 100 Hz into `inst`'s folder.
pub(super) fn make_recording(
    inst: &mut Instance,
    seconds: u64,
) -> Result<std::path::PathBuf, PipelineError> {
    let path = inst.dir().join("sim-100hz.mcap");
    let (p, d) = (path.display().to_string(), seconds.to_string());
    let child = inst.spawn(
        &sibling("mti-driver")?,
        &[
            "-q",
            "--rate",
            "100",
            "--seed",
            "5",
            "simulate",
            "--output",
            &p,
            "--duration",
            &d,
        ],
    )?;
    inst.proc(child).wait_success(Duration::from_secs(120))?;
    Ok(path)
}

/// Replays `expected` samples at full speed through the pipeline `kind` (the mti pipeline
/// from the recording `file`), lossless, and times the arrivals.
pub(super) fn replay(
    kind: Kind,
    file: &std::path::Path,
    expected: u64,
) -> Result<Replay, PipelineError> {
    let timeout = Duration::from_secs(120);
    match kind {
        Kind::Mti => {
            let mut p = MtiPipeline::start(Wake::Event, Delivery::Lossless)?;
            let f = file.display().to_string();
            let t_spawn = Instant::now();
            let driver = p.inst.spawn(
                &sibling("mti-driver")?,
                &["-q", "--source", "replay", "--replay", &f, "--speed", "max"],
            )?;
            let (mut received, mut first, mut last) = (0u64, None, t_spawn);
            while received < expected && t_spawn.elapsed() < timeout {
                match p.sub.recv_timeout(Duration::from_millis(100))? {
                    Some(_) => {
                        received += 1;
                        last = Instant::now();
                        first.get_or_insert(last);
                    }
                    None if first.is_some() && last.elapsed() > IDLE => break,
                    None => p.inst.proc(driver).ensure_running()?,
                }
            }
            let missed = p.sub.stats().missed;
            let (dpid, fpid) = (p.inst.proc(driver).pid(), p.inst.proc(p.filter).pid());
            tracing::info!(
                driver_cpu_s = cpu_ns(dpid).unwrap_or(0) as f64 / 1e9,
                filter_cpu_s = cpu_ns(fpid).unwrap_or(0) as f64 / 1e9,
                "replay: CPU time of the driver and the filter (the driver's includes loading the recording)"
            );
            p.inst.proc(driver).wait_success(Duration::from_secs(10))?;
            Ok(Replay {
                received,
                missed,
                span_s: first.map_or(0.0, |f| (last - f).as_secs_f64()),
                wall_s: (last - t_spawn).as_secs_f64(),
            })
        }
        Kind::Iox => {
            let mut inst = Instance::new("")?;
            let rx = IoxReceiver::new(&inst, REPLAY_BUFFER)?;
            let mti = current_exe()?;
            let buffer = REPLAY_BUFFER.to_string();
            let relay = inst.spawn(
                &mti,
                &role_args(
                    "iox-relay",
                    Wake::Event,
                    &["--lossless", "--buffer", &buffer],
                ),
            )?;
            wait_subscribers(&rx.hop1.data, 1, &mut inst, relay)?;
            rx.attach(&mut inst, relay)?;
            let count_s = expected.to_string();
            let t_spawn = Instant::now();
            let publisher = inst.spawn(
                &mti,
                &role_args(
                    "iox-pub",
                    Wake::Event,
                    &["--rate", "0", "--count", &count_s, "--lossless"],
                ),
            )?;
            let (mut received, mut first, mut last) = (0u64, None, t_spawn);
            let mut seq_ok = true;
            while received < expected && t_spawn.elapsed() < timeout {
                let mut any = false;
                while let Some(s) = rx.try_receive()? {
                    seq_ok &= s.payload().seq == received;
                    received += 1;
                    any = true;
                }
                if any {
                    last = Instant::now();
                    first.get_or_insert(last);
                } else {
                    if last.elapsed() > IDLE && first.is_some() {
                        break;
                    }
                    rx.wait(Duration::from_millis(50))?;
                }
            }
            inst.proc(publisher).wait_success(Duration::from_secs(10))?;
            Ok(Replay {
                received,
                missed: if seq_ok { 0 } else { 1 },
                span_s: first.map_or(0.0, |f| (last - f).as_secs_f64()),
                wall_s: (last - t_spawn).as_secs_f64(),
            })
        }
        Kind::Uds => Err(PipelineError::NoSocketReplay),
    }
}
