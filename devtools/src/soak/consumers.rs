//! The soak's two consumers, threads of `mti-dev soak` that link `mti-client` like any
//! application: a fast one (one event-driven thread per topic, reading every sample of `raw`
//! and `filtered`; its `raw` samples feed the [`super::ledger`], its `filtered` ones the
//! latency) and a slow one (reads both topics in bursts, with pauses now and then longer than
//! its queue lasts, so it loses samples and is told how many).

use super::ledger::Published;
use hdrhistogram::Histogram;
use mti_client::{Client, ClientError, ImuSample, PublisherState, Received, Subscription};
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::time::monotonic_ns;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a consumer thread stopped with an error.
#[derive(Debug, Error)]
pub enum ConsumerError {
    /// Its client could not be created.
    #[error("the {consumer} consumer's client: {source}")]
    Client {
        /// The consumer (`fast raw`, `fast filtered`, `slow`).
        consumer: &'static str,
        /// Why.
        source: ClientError,
    },
    /// A subscription or a receive failed.
    #[error(transparent)]
    Receive(#[from] ClientError),
}

/// Why the consumers could not be started, or one of them failed.
#[derive(Debug, Error)]
pub enum ConsumersError {
    /// A latency histogram could not be created.
    #[error("creating a latency histogram: {0}")]
    Histogram(#[source] hdrhistogram::CreationError),
    /// A consumer thread could not be started.
    #[error("starting the {consumer} consumer: {source}")]
    Spawn {
        /// The consumer.
        consumer: &'static str,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A consumer thread failed.
    #[error("the {consumer} consumer: {source}")]
    Failed {
        /// The consumer.
        consumer: &'static str,
        /// Its error.
        source: Box<ConsumerError>,
    },
    /// A consumer thread panicked.
    #[error("the {consumer} consumer panicked")]
    Panicked {
        /// The consumer.
        consumer: &'static str,
    },
    /// A consumer did not get its subscriptions within 10 s (and ended without an error).
    #[error("a consumer did not start within 10 s")]
    NotStarted,
}

type Result<T, E = ConsumerError> = std::result::Result<T, E>;

/// How long a consumer keeps reading after the end was called with nothing arriving.
const QUIET_AT_END: Duration = Duration::from_millis(400);
/// The fast consumer's queue, samples: 1 s at 2000 Hz, so that the scheduler holding its
/// thread off a loaded 2-core machine for a moment is not taken for middleware loss (the
/// slow consumer keeps the default 256).
const FAST_BUFFER: usize = 2048;
/// The slow consumer's usual pause between bursts.
const SHORT_PAUSE: Duration = Duration::from_millis(20);
/// Its occasional long pause: at 2000 Hz 700 samples, more than the 256 its queue holds.
const LONG_PAUSE: Duration = Duration::from_millis(350);
/// Chance per burst of a long pause.
const LONG_PAUSE_P: f64 = 0.03;

/// One topic's counts in one driver session, as one consumer saw them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(super) struct SessionTally {
    /// Driver session.
    pub session: u64,
    /// Samples received (counted here, one per sample handed over).
    pub received: u64,
    /// Samples the client reported missed (`missed_before` summed).
    pub missed: u64,
    /// Last `seq` received.
    pub last_seq: u64,
}

/// One topic as one consumer saw it.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub(super) struct TopicTally {
    /// Per driver session, in the order they appeared.
    pub sessions: Vec<SessionTally>,
    /// The client's own totals (`Subscription::stats`): received.
    pub client_received: u64,
    /// The client's own totals: missed.
    pub client_missed: u64,
    /// The client's own totals: samples whose `seq` went backwards.
    pub client_backwards: u64,
}

impl TopicTally {
    fn observe<T: ImuSample>(&mut self, r: &Received<T>) {
        if r.new_session || self.sessions.is_empty() {
            self.sessions.push(SessionTally {
                session: r.session(),
                ..SessionTally::default()
            });
        }
        if let Some(s) = self.sessions.last_mut() {
            s.received += 1;
            s.missed += r.missed_before;
            s.last_seq = r.seq();
        }
    }

    fn sync<T: ImuSample>(&mut self, sub: &Subscription<T>) {
        let s = sub.stats();
        self.client_received = s.received;
        self.client_missed = s.missed;
        self.client_backwards = s.backwards;
    }

    /// Samples received over all sessions.
    pub(super) fn received(&self) -> u64 {
        self.sessions.iter().map(|s| s.received).sum()
    }

    /// Samples reported missed over all sessions.
    pub(super) fn missed(&self) -> u64 {
        self.sessions.iter().map(|s| s.missed).sum()
    }

    /// The tally of `session`.
    pub(super) fn session(&self, session: u64) -> Option<&SessionTally> {
        self.sessions.iter().find(|s| s.session == session)
    }
}

/// Everything the consumers counted, behind one lock.
#[derive(Debug)]
pub(super) struct Tallies {
    /// Fast consumer, `raw`.
    pub fast_raw: TopicTally,
    /// Fast consumer, `filtered`.
    pub fast_filtered: TopicTally,
    /// Slow consumer, `raw`.
    pub slow_raw: TopicTally,
    /// Slow consumer, `filtered`.
    pub slow_filtered: TopicTally,
    /// Latency of the fast consumer's filtered samples since the last interval, ns
    /// (reception − the raw sample's publish).
    pub latency: Histogram<u64>,
    /// The same over the whole run.
    pub latency_all: Histogram<u64>,
    /// Frames missing by PacketCounter between consecutive raw samples of a session.
    pub counter_gaps: u64,
    last_pc: Option<(u64, u64)>,
    /// Long pauses the slow consumer took.
    pub slow_long_pauses: u64,
}

/// The consumer threads and what they share.
pub(super) struct Consumers {
    tallies: Arc<Mutex<Tallies>>,
    finish: Arc<AtomicBool>,
    filtered_up: Arc<AtomicBool>,
    threads: Vec<(&'static str, JoinHandle<Result<()>>)>,
}

fn lock(t: &Mutex<Tallies>) -> MutexGuard<'_, Tallies> {
    t.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Consumers {
    /// Starts the fast (`raw`, `filtered`; queue [`FAST_BUFFER`]) and slow (default queue)
    /// threads on `transport`; returns once every subscription exists. Published raw samples
    /// go to `ledger`.
    pub(super) fn start(
        device: &str,
        transport: &TransportConfig,
        seed: u64,
        ledger: Sender<Published>,
    ) -> Result<Self, ConsumersError> {
        let histogram =
            || Histogram::new_with_bounds(1, 60_000_000_000, 3).map_err(ConsumersError::Histogram);
        let tallies = Arc::new(Mutex::new(Tallies {
            fast_raw: TopicTally::default(),
            fast_filtered: TopicTally::default(),
            slow_raw: TopicTally::default(),
            slow_filtered: TopicTally::default(),
            latency: histogram()?,
            latency_all: histogram()?,
            counter_gaps: 0,
            last_pc: None,
            slow_long_pauses: 0,
        }));
        let finish = Arc::new(AtomicBool::new(false));
        let filtered_up = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
        let mut threads = Vec::new();
        let ctx = |name: &'static str, buffer_size: usize| Ctx {
            device: device.to_owned(),
            transport: transport.clone(),
            client: ClientConfig {
                buffer_size,
                ..ClientConfig::default()
            },
            tallies: tallies.clone(),
            finish: finish.clone(),
            ready: ready_tx.clone(),
            name,
        };
        let c = ctx("fast raw", FAST_BUFFER);
        threads.push(("fast raw", spawn(c.name, move || fast_raw(c, ledger))?));
        let c = ctx("fast filtered", FAST_BUFFER);
        let up = filtered_up.clone();
        threads.push((
            "fast filtered",
            spawn(c.name, move || fast_filtered(c, up))?,
        ));
        let c = ctx("slow", ClientConfig::default().buffer_size);
        threads.push(("slow", spawn(c.name, move || slow(c, seed))?));
        drop(ready_tx);
        for _ in 0..threads.len() {
            if ready_rx.recv_timeout(Duration::from_secs(10)).is_err() {
                // a thread failed before it was ready: its error is the cause
                finish.store(true, Ordering::Relaxed);
                let mut me = Self {
                    tallies,
                    finish,
                    filtered_up,
                    threads,
                };
                me.join()?;
                return Err(ConsumersError::NotStarted);
            }
        }
        Ok(Self {
            tallies,
            finish,
            filtered_up,
            threads,
        })
    }

    /// The counts (locked; keep briefly).
    pub(super) fn tallies(&self) -> MutexGuard<'_, Tallies> {
        lock(&self.tallies)
    }

    /// Whether the filter's `filtered` publisher has been seen up.
    pub(super) fn filtered_up(&self) -> bool {
        self.filtered_up.load(Ordering::Relaxed)
    }

    /// Whether a consumer thread has ended (only at the end, or on an error).
    pub(super) fn any_ended(&self) -> bool {
        self.threads.iter().any(|(_, t)| t.is_finished())
    }

    /// Lets the consumers read what is still queued (until nothing arrived for 400 ms) and
    /// waits for them; the first error of a thread is returned.
    pub(super) fn join(&mut self) -> Result<(), ConsumersError> {
        self.finish.store(true, Ordering::Relaxed);
        let mut result = Ok(());
        for (consumer, t) in self.threads.drain(..) {
            let r = match t.join() {
                Ok(r) => r.map_err(|e| ConsumersError::Failed {
                    consumer,
                    source: Box::new(e),
                }),
                Err(_) => Err(ConsumersError::Panicked { consumer }),
            };
            if result.is_ok() {
                result = r;
            }
        }
        result
    }
}

impl Drop for Consumers {
    fn drop(&mut self) {
        let _ = self.join();
    }
}

struct Ctx {
    device: String,
    transport: TransportConfig,
    client: ClientConfig,
    tallies: Arc<Mutex<Tallies>>,
    finish: Arc<AtomicBool>,
    ready: Sender<()>,
    name: &'static str,
}

impl Ctx {
    fn client(&self) -> Result<Client> {
        Client::with_config(&self.device, &self.transport, &self.client).map_err(|source| {
            ConsumerError::Client {
                consumer: self.name,
                source,
            }
        })
    }

    /// Whether to stop: the end was called and nothing arrived for [`QUIET_AT_END`].
    fn done(&self, last_sample: Instant) -> bool {
        self.finish.load(Ordering::Relaxed) && last_sample.elapsed() >= QUIET_AT_END
    }
}

fn spawn(
    name: &'static str,
    f: impl FnOnce() -> Result<()> + Send + 'static,
) -> Result<JoinHandle<Result<()>>, ConsumersError> {
    std::thread::Builder::new()
        .name(format!("soak {name}"))
        .spawn(f)
        .map_err(|source| ConsumersError::Spawn {
            consumer: name,
            source,
        })
}

fn fast_raw(c: Ctx, ledger: Sender<Published>) -> Result<()> {
    let client = c.client()?;
    let mut sub = client.subscribe_raw()?;
    let _ = c.ready.send(());
    let mut last = Instant::now();
    while !c.done(last) {
        let Some(s) = sub.recv_timeout(Duration::from_millis(50))? else {
            continue;
        };
        last = Instant::now();
        let p = Published {
            session: s.session,
            seq: s.seq,
            packet_counter: s.packet_counter,
            sample_time_fine: s.sample_time_fine,
            stamp_ns: s.stamp_ns,
            missed_before: s.missed_before,
        };
        {
            let mut t = lock(&c.tallies);
            t.fast_raw.observe(&s);
            t.fast_raw.sync(&sub);
            if let Some((session, pc)) = t.last_pc
                && session == s.session
            {
                t.counter_gaps += s.packet_counter.saturating_sub(pc + 1);
            }
            t.last_pc = Some((s.session, s.packet_counter));
        }
        drop(s);
        // the ledger ends only with the run; a send error means it is gone already
        let _ = ledger.send(p);
    }
    Ok(())
}

fn fast_filtered(c: Ctx, up: Arc<AtomicBool>) -> Result<()> {
    let client = c.client()?;
    let mut sub = client.subscribe_filtered()?;
    let _ = c.ready.send(());
    let mut last = Instant::now();
    while !c.done(last) {
        if !up.load(Ordering::Relaxed) && sub.publisher_state()? == PublisherState::Up {
            up.store(true, Ordering::Relaxed);
        }
        let Some(s) = sub.recv_timeout(Duration::from_millis(50))? else {
            continue;
        };
        let latency = monotonic_ns().saturating_sub(s.raw_publish_ns).max(1);
        last = Instant::now();
        up.store(true, Ordering::Relaxed);
        let mut t = lock(&c.tallies);
        t.fast_filtered.observe(&s);
        t.fast_filtered.sync(&sub);
        let _ = t.latency.record(latency);
        let _ = t.latency_all.record(latency);
    }
    Ok(())
}

/// splitmix64: the slow consumer's pauses, reproducible from the seed.
fn next_random(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

fn slow(c: Ctx, seed: u64) -> Result<()> {
    let client = c.client()?;
    let mut raw = client.subscribe_raw()?;
    let mut filtered = client.subscribe_filtered()?;
    let _ = c.ready.send(());
    let mut rng = seed ^ 0x5EED_51A0;
    let (mut raw_t, mut filtered_t) = (TopicTally::default(), TopicTally::default());
    let mut last = Instant::now();
    while !c.done(last) {
        let long = !c.finish.load(Ordering::Relaxed) && next_random(&mut rng) < LONG_PAUSE_P;
        let pause = if c.finish.load(Ordering::Relaxed) {
            Duration::from_millis(20)
        } else if long {
            LONG_PAUSE
        } else {
            SHORT_PAUSE
        };
        std::thread::sleep(pause);
        // counted outside the lock: a burst of hundreds must not delay the fast consumer
        for s in raw.drain() {
            raw_t.observe(&s?);
            last = Instant::now();
        }
        for s in filtered.drain() {
            filtered_t.observe(&s?);
            last = Instant::now();
        }
        raw_t.sync(&raw);
        filtered_t.sync(&filtered);
        let mut t = lock(&c.tallies);
        t.slow_long_pauses += u64::from(long);
        t.slow_raw.clone_from(&raw_t);
        t.slow_filtered.clone_from(&filtered_t);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::next_random;

    #[test]
    fn the_pause_draws_are_uniform_and_reproducible() {
        let (mut a, mut b) = (7u64, 7u64);
        let xs: Vec<f64> = (0..10_000).map(|_| next_random(&mut a)).collect();
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
        assert_eq!(next_random(&mut b), xs[0]);
    }
}
