//! Fault injection (issue 8, acceptance 1 and 2).
//!
//! - `random_kill_rounds_recover_within_2_s_and_accounting_is_exact`: `mti up` (simulator at
//!   400 Hz) and a client process (`mti-fault-client`, which records every sample as the client
//!   library reported it, typed: [`mti_tests::fault_client::FaultRecord`]); `FAULT_ROUNDS` rounds (default 8; `FAULT_SEED` fixes the schedule)
//!   each `kill -9` one random role (driver, filter, client) at a random moment. Each round must
//!   recover (new samples reach the client) within 2 s, no log may show a stale-resource or
//!   other iceoryx2 error, and every client's per-session received + missed must equal what the
//!   driver published in its window. What the driver published is witnessed by a subscriber in
//!   this process that is never killed (queue 4096, read continuously): per session it must see
//!   `seq` 0, 1, 2, … without a gap, so it holds every sample the driver published, with its
//!   `publish_ns`; the driver's own counters (`mti/imu0/stats`, read by the witness) must
//!   agree: the sessions it announced, and its final `published` count when it stops.
//! - `a_stuck_consumer_changes_no_rate_and_is_told_its_exact_loss`: driver + filter at 400 Hz,
//!   a normal client, one that holds the 16 samples of each topic it may borrow and reads
//!   nothing for 4 s, and one that just reads nothing for 4 s.

use anyhow::{Context, Result, bail, ensure};
use mti_client::Client;
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::names::Topic;
use mti_schemas::time::monotonic_ns;
use mti_tests::fault_client::{FaultRecord, RecordTail, StallPhase, read_records};
use mti_tests::{Instance, Proc, Rng, alive, child_named};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const RATE_HZ: f64 = 400.0;
const CLIENT: &str = "mti-fault-client";

/// One sample as a client process recorded it.
#[derive(Debug, Clone, Copy)]
struct Rec {
    topic: Topic,
    session: u64,
    seq: u64,
    missed_before: u64,
    new_session: bool,
    stamp_ns: u64,
    origin_publish_ns: u64,
    recv_ns: u64,
}

impl Rec {
    /// The sample of a `sample` record.
    fn of(r: &FaultRecord) -> Option<Rec> {
        match *r {
            FaultRecord::Sample {
                topic,
                session,
                seq,
                missed_before,
                new_session,
                stamp_ns,
                origin_publish_ns,
                recv_ns,
            } => Some(Rec {
                topic,
                session,
                seq,
                missed_before,
                new_session,
                stamp_ns,
                origin_publish_ns,
                recv_ns,
            }),
            _ => None,
        }
    }
}

/// A fault client process and the file of its typed records.
struct FaultClient {
    proc: Proc,
    records: PathBuf,
}

impl std::ops::Deref for FaultClient {
    type Target = Proc;
    fn deref(&self) -> &Proc {
        &self.proc
    }
}

impl std::ops::DerefMut for FaultClient {
    fn deref_mut(&mut self) -> &mut Proc {
        &mut self.proc
    }
}

/// Starts `mti-fault-client` with `args`, recording into a file of the instance's folder.
fn spawn_client(inst: &Instance, args: &[&str]) -> Result<FaultClient> {
    static N: AtomicU64 = AtomicU64::new(0);
    let records = inst.dir().join(format!(
        "fault-client-{}.jsonl",
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let path = records
        .to_str()
        .context("a records path that is not UTF-8")?;
    let mut all = vec!["--records", path];
    all.extend_from_slice(args);
    Ok(FaultClient {
        proc: inst.spawn(CLIENT, &all)?,
        records,
    })
}

/// Everything a client process wrote, read after it ended.
#[derive(Debug, Default)]
struct ClientLog {
    ready_ns: Option<u64>,
    recs: Vec<Rec>,
    /// `stats` lines that disagree with the samples logged before them.
    stats_mismatches: Vec<String>,
    /// The last `stats` record per topic: received, missed, sessions, backwards.
    last_stats: HashMap<Topic, [u64; 4]>,
    stall: Vec<(StallPhase, u64, u64)>,
    ended: bool,
}

fn read_client_log(path: &Path) -> Result<ClientLog> {
    let mut log = ClientLog::default();
    // per topic: received, missed, sessions seen
    let mut counts: HashMap<Topic, (u64, u64, HashSet<u64>)> = HashMap::new();
    for record in read_records(path)? {
        match record {
            FaultRecord::Sample { .. } => {
                let Some(r) = Rec::of(&record) else { continue };
                let c = counts.entry(r.topic).or_default();
                c.0 += 1;
                c.1 += r.missed_before;
                c.2.insert(r.session);
                log.recs.push(r);
            }
            FaultRecord::Stats {
                topic,
                received,
                missed,
                sessions,
                backwards,
            } => {
                let st = [received, missed, sessions, backwards];
                let c = counts.entry(topic).or_default();
                let logged = [c.0, c.1, c.2.len() as u64, 0];
                if st != logged {
                    log.stats_mismatches.push(format!(
                        "{record:?} but the samples recorded say {logged:?}"
                    ));
                }
                log.last_stats.insert(topic, st);
            }
            FaultRecord::Ready { ns } => log.ready_ns = Some(ns),
            FaultRecord::Stall { phase, ns, held } => log.stall.push((phase, ns, held)),
            FaultRecord::End { .. } => log.ended = true,
        }
    }
    Ok(log)
}

/// What the witness saw of one driver session: `publish_ns` by `seq`.
#[derive(Debug, Default)]
struct SessionTruth {
    publish_ns: Vec<u64>,
}

#[derive(Debug, Default)]
struct Witness {
    /// Sessions in the order they started.
    order: Vec<u64>,
    sessions: HashMap<u64, SessionTruth>,
    /// Anything that makes the witness not a complete record.
    anomalies: Vec<String>,
    /// The sessions of the driver's counters (`mti/imu0/stats`), in the order they came.
    stats_sessions: Vec<u64>,
    /// The driver's last counters.
    last_stats: Option<mti_schemas::stats::DriverStats>,
}

impl Witness {
    fn see_stats(&mut self, s: mti_schemas::stats::DriverStats) {
        if self.stats_sessions.last() != Some(&s.session) {
            self.stats_sessions.push(s.session);
        }
        self.last_stats = Some(s);
    }
}

/// Subscribes to `raw` with the largest queue and records every sample until `stop`.
fn run_witness(
    transport: TransportConfig,
    stop: Arc<AtomicBool>,
    current: Arc<AtomicU64>,
    up: std::sync::mpsc::Sender<()>,
) -> Result<Witness> {
    let config = ClientConfig {
        buffer_size: mti_transport::MAX_BUFFER_SIZE,
        ..ClientConfig::default()
    };
    let client = Client::with_config("imu0", &transport, &config)?;
    let mut raw = client.subscribe_raw()?;
    let stats = client.subscribe_stats()?;
    let _ = up.send(());
    let mut w = Witness::default();
    while !stop.load(Ordering::Relaxed) {
        // each driver sends its counters as it starts, once a second and as it stops
        if let Some(s) = stats.latest()? {
            w.see_stats(s);
        }
        let Some(s) = raw.recv_timeout(Duration::from_millis(20))? else {
            continue;
        };
        if s.missed_before > 0 {
            w.anomalies.push(format!(
                "witness missed {} before session {:016x} seq {}",
                s.missed_before, s.session, s.seq
            ));
        }
        let t = w.sessions.entry(s.session).or_insert_with(|| {
            w.order.push(s.session);
            SessionTruth::default()
        });
        if s.seq != t.publish_ns.len() as u64 {
            w.anomalies.push(format!(
                "witness got seq {} of session {:016x} after {} samples",
                s.seq,
                s.session,
                t.publish_ns.len()
            ));
        }
        t.publish_ns.push(s.publish_ns);
        current.store(s.session, Ordering::Relaxed);
    }
    if let Some(s) = stats.latest()? {
        w.see_stats(s);
    }
    ensure!(
        raw.stats().backwards == 0,
        "witness saw seq going backwards"
    );
    Ok(w)
}

/// The result of checking one client's accounting against the witness.
#[derive(Debug, Default)]
struct Accounting {
    /// (client, topic, session) segments checked.
    segments: usize,
    /// Segments whose session ended while the client read on (the tail must be complete).
    outlived: usize,
    received: u64,
    missed: u64,
    failures: Vec<String>,
}

/// Checks one client's samples of one topic against the witness's record of what the driver
/// published:
///
/// - every received `(session, seq)` was published (and, on `raw`, is that very sample: same
///   `publish_ns`);
/// - per session, received + reported missed = the samples published in the client's window:
///   from `seq` 0 when the client followed the session from its start (it had seen an earlier
///   session, or it subscribed before `seq` 0 was published), otherwise from the first
///   sample it got, which must not be later than the first sample published after it
///   subscribed; up to the end of the session when the client read on past it (it saw the
///   next session, or the test stopped it cleanly after the driver had stopped), otherwise
///   up to its last read (samples published after that are not a loss);
/// - the client's own `stats` lines agree with the samples it logged.
fn check_client(
    name: &str,
    log: &ClientLog,
    topic: Topic,
    truth: &Witness,
    final_session_done: bool,
    acc: &mut Accounting,
) {
    let recs: Vec<&Rec> = log.recs.iter().filter(|r| r.topic == topic).collect();
    let ready = log.ready_ns.unwrap_or(u64::MAX);
    let mut segments: Vec<Vec<&Rec>> = Vec::new();
    for r in &recs {
        match segments.last_mut() {
            Some(seg) if seg[0].session == r.session => seg.push(r),
            _ => segments.push(vec![r]),
        }
    }
    let mut seen = HashSet::new();
    let n_segments = segments.len();
    for (i, seg) in segments.iter().enumerate() {
        let session = seg[0].session;
        let tag = format!("{name} {topic:?} session {session:016x}");
        acc.segments += 1;
        if !seen.insert(session) {
            acc.failures
                .push(format!("{tag}: the session came back after another one"));
            continue;
        }
        let Some(t) = truth.sessions.get(&session) else {
            acc.failures
                .push(format!("{tag}: a session the driver never published"));
            continue;
        };
        let published = t.publish_ns.len() as u64;
        let (f, l) = (seg[0].seq, seg[seg.len() - 1].seq);
        let received = seg.len() as u64;
        let missed: u64 = seg.iter().map(|r| r.missed_before).sum();
        acc.received += received;
        acc.missed += missed;
        for (k, r) in seg.iter().enumerate() {
            if r.new_session != (k == 0) {
                acc.failures.push(format!(
                    "{tag}: seq {} says new_session = {}",
                    r.seq, r.new_session
                ));
            }
            match t.publish_ns.get(r.seq as usize) {
                None => acc.failures.push(format!(
                    "{tag}: seq {} received, but only {published} published",
                    r.seq
                )),
                Some(&p) if topic == Topic::Raw && p != r.origin_publish_ns => {
                    acc.failures.push(format!(
                        "{tag}: seq {} is not the sample the driver published",
                        r.seq
                    ))
                }
                _ => {}
            }
        }
        // Where the client's window starts in this session.
        let followed = i > 0 || t.publish_ns.first().is_some_and(|&p0| p0 > ready);
        let start = if followed {
            0
        } else {
            // joined mid-stream: nothing published after it subscribed may be missing
            let first_after = t.publish_ns.iter().position(|&p| p > ready).unwrap_or(0) as u64;
            if f > first_after {
                acc.failures.push(format!(
                    "{tag}: first sample seq {f}, but seq {first_after} was published after the client subscribed"
                ));
            }
            f
        };
        if i == 0 && !followed && seg[0].missed_before != 0 {
            acc.failures.push(format!(
                "{tag}: first sample of the subscription reports {} missed",
                seg[0].missed_before
            ));
        }
        // Where it ends.
        let is_final_session = truth.order.last() == Some(&session);
        let outlived = i + 1 < n_segments || (final_session_done && is_final_session);
        let end = if outlived {
            acc.outlived += 1;
            published
        } else {
            l + 1
        };
        if received + missed != end - start {
            acc.failures.push(format!(
                "{tag}: received {received} + missed {missed} = {}, but the driver published {} in the client's window (seq {start}..{end}; client saw {f}..={l}, session has {published})",
                received + missed,
                end - start
            ));
        }
    }
    if let Some(st) = log.last_stats.get(&topic)
        && st[3] != 0
    {
        acc.failures.push(format!(
            "{name} {topic:?}: {} samples went backwards",
            st[3]
        ));
    }
    for m in &log.stats_mismatches {
        acc.failures.push(format!("{name}: {m}"));
    }
}

/// Log lines that mean a stale resource or another iceoryx2 failure blocked something.
fn bad_lines(text: &str) -> Vec<String> {
    const BAD: [&str; 12] = [
        "ERROR",
        "panicked",
        "stale",
        "already exists",
        "AlreadyExists",
        "failed to cleanup",
        "might block",
        "ExceedsMax",
        "AnotherInstance",
        "Unable to",
        "corrupt",
        "error:",
    ];
    text.lines()
        .filter(|l| BAD.iter().any(|b| l.contains(b)))
        .map(str::to_owned)
        .collect()
}

fn env_u64(name: &str) -> Option<u64> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Role {
    Driver,
    Filter,
    Client,
}

/// The UTC wall-clock time as the logs print it (`2026-12-13T15:35:13.131854Z`).
fn log_time(t: std::time::SystemTime) -> String {
    let d = t.duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let (days, secs) = (d.as_secs() / 86_400, d.as_secs() % 86_400);
    // civil date from days since 1970-01-01 (H. Hinnant's algorithm)
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:06}Z",
        secs / 3600,
        secs / 60 % 60,
        secs % 60,
        d.subsec_micros()
    )
}

/// Waits until `pid` is gone (reaped or a zombie).
fn wait_gone(pid: u32, timeout: Duration) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while alive(pid) {
        ensure!(Instant::now() < deadline, "pid {pid} survived SIGKILL");
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

fn sigkill(pid: u32) {
    // SAFETY: kill only sends a signal to a pid the test started (directly or via `mti up`).
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGKILL);
    }
}

/// Follows the current client's log until a sample shows the pipeline recovered from `role`
/// killed at `kill_ns` (session `killed_session` was current). Returns the recovery time.
fn await_recovery(
    tail: &mut RecordTail,
    role: Role,
    kill_ns: u64,
    killed_session: u64,
    timeout: Duration,
) -> Result<Duration> {
    let deadline = Instant::now() + timeout;
    let (mut raw_at, mut filtered_at) = (None::<u64>, None::<u64>);
    loop {
        for record in tail.records()? {
            let Some(r) = Rec::of(&record) else { continue };
            if r.recv_ns <= kill_ns {
                continue;
            }
            let fresh = match role {
                // a sample of the new driver session
                Role::Driver => r.session != killed_session,
                // a sample the driver published after the kill, filtered by the new filter
                Role::Filter => r.origin_publish_ns > kill_ns,
                // anything the new client receives
                Role::Client => true,
            };
            if fresh {
                let slot = if r.topic == Topic::Raw {
                    &mut raw_at
                } else {
                    &mut filtered_at
                };
                slot.get_or_insert(r.recv_ns);
            }
        }
        let done = match role {
            Role::Driver => raw_at.zip(filtered_at).map(|(a, b)| a.max(b)),
            Role::Filter | Role::Client => filtered_at,
        };
        if let Some(t) = done {
            return Ok(Duration::from_nanos(t - kill_ns));
        }
        ensure!(
            Instant::now() < deadline,
            "{role:?} killed: no fresh sample within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn random_kill_rounds_recover_within_2_s_and_accounting_is_exact() -> Result<()> {
    let rounds = env_u64("FAULT_ROUNDS").unwrap_or(8);
    let seed =
        env_u64("FAULT_SEED").unwrap_or_else(|| monotonic_ns() ^ u64::from(std::process::id()));
    eprintln!("faults: {rounds} rounds, FAULT_SEED={seed}");
    let mut rng = Rng::new(seed);
    let inst = Instance::new("")?;

    let stop_witness = Arc::new(AtomicBool::new(false));
    let current = Arc::new(AtomicU64::new(0));
    let (up_tx, up_rx) = std::sync::mpsc::channel();
    let witness = {
        let (t, s, c) = (
            inst.transport.clone(),
            stop_witness.clone(),
            current.clone(),
        );
        std::thread::spawn(move || run_witness(t, s, c, up_tx))
    };
    up_rx
        .recv_timeout(Duration::from_secs(10))
        .context("the witness did not subscribe")?;

    let mut up = inst.spawn("mti", &["up", "--rate", "400", "--status-every", "0"])?;
    let mut clients: Vec<FaultClient> = vec![spawn_client(&inst, &[])?];
    let mut tail = RecordTail::new(&clients[0].records);
    // the pipeline runs when the client gets filtered samples
    await_recovery(&mut tail, Role::Client, 0, 0, Duration::from_secs(20))
        .context("the pipeline did not start")?;

    let mut recoveries: Vec<(Role, Duration)> = Vec::new();
    let mut kills: BTreeMap<Role, u64> = BTreeMap::new();
    // Each child exit must be one of our kills: the pids of the children (from /proc) change
    // only for the role killed.
    let children = || {
        (
            child_named(up.pid(), "mti-driver"),
            child_named(up.pid(), "mti-filter"),
        )
    };
    let mut pids = children();
    let mut other_exits: Vec<String> = Vec::new();
    let result = (|| -> Result<()> {
        for round in 0..rounds {
            std::thread::sleep(
                rng.duration(Duration::from_millis(200), Duration::from_millis(1500)),
            );
            let role = match rng.below(3) {
                0 => Role::Driver,
                1 => Role::Filter,
                _ => Role::Client,
            };
            if children() != pids {
                other_exits.push(format!(
                    "round {round}: before the kill, children {:?} != {pids:?}",
                    children()
                ));
            }
            let killed_session = current.load(Ordering::Relaxed);
            let kill_wall = std::time::SystemTime::now();
            let kill_ns = monotonic_ns();
            match role {
                Role::Driver | Role::Filter => {
                    let name = if role == Role::Driver {
                        "mti-driver"
                    } else {
                        "mti-filter"
                    };
                    let pid = child_named(up.pid(), name)
                        .with_context(|| format!("round {round}: no {name} under mti up"))?;
                    sigkill(pid);
                    wait_gone(pid, Duration::from_secs(2))?;
                }
                Role::Client => {
                    let c = clients.last_mut().context("no client")?;
                    c.signal(libc::SIGKILL);
                    c.wait_exit(Duration::from_secs(2))?;
                    let new = spawn_client(&inst, &[])?;
                    tail = RecordTail::new(&new.records);
                    clients.push(new);
                }
            }
            *kills.entry(role).or_default() += 1;
            let took = await_recovery(
                &mut tail,
                role,
                kill_ns,
                killed_session,
                Duration::from_secs(10),
            )
            .with_context(|| format!("round {round}"))?;
            eprintln!(
                "round {round:2}: killed {role:?}, recovered in {:.1} ms",
                took.as_secs_f64() * 1e3
            );
            recoveries.push((role, took));
            if took >= Duration::from_secs(1) {
                // what the supervisor and its children logged meanwhile
                let (from, to) = (
                    log_time(kill_wall - Duration::from_millis(50)),
                    log_time(kill_wall + took + Duration::from_millis(100)),
                );
                let lines: Vec<String> = up.log_text().lines().map(str::to_owned).collect(); // text-ok: printed on a slow round, not read
                for l in lines {
                    if l.len() > 27 && l[..27] >= *from && l[..27] <= *to {
                        eprintln!("    | {l}");
                    }
                }
            }
            ensure!(
                child_named(up.pid(), "mti-driver").is_some()
                    && child_named(up.pid(), "mti-filter").is_some(),
                "round {round}: mti up does not run both children"
            );
            let now = children();
            let (driver_new, filter_new) = (now.0 != pids.0, now.1 != pids.1);
            if (driver_new, filter_new) != (role == Role::Driver, role == Role::Filter) {
                other_exits.push(format!(
                    "round {round}: killed {role:?}, children {pids:?} became {now:?}"
                ));
            }
            pids = now;
        }
        if children() != pids {
            other_exits.push(format!("at the end, children {:?} != {pids:?}", children()));
        }
        Ok(())
    })();

    // Stop: the client first (its window ends at its last read), then the pipeline (the
    // driver logs its count), then the witness.
    let last = clients.last_mut().context("no client")?;
    last.signal(libc::SIGINT);
    let client_code = last.wait_exit(Duration::from_secs(5))?;
    up.signal(libc::SIGINT);
    let up_code = up.wait_exit(Duration::from_secs(5))?;
    std::thread::sleep(Duration::from_millis(100));
    stop_witness.store(true, Ordering::Relaxed);
    let truth = witness
        .join()
        .map_err(|_| anyhow::anyhow!("witness panicked"))??;
    result?;
    ensure!(
        client_code == Some(0),
        "the last client exited with {client_code:?}"
    );
    ensure!(up_code == Some(0), "mti up exited with {up_code:?}");

    // The witness is a complete record of what the driver published.
    ensure!(
        truth.anomalies.is_empty(),
        "witness: {:#?}",
        truth.anomalies
    );
    let driver_sessions = &truth.stats_sessions;
    ensure!(
        *driver_sessions == truth.order,
        "driver sessions {driver_sessions:x?} != witnessed {:x?}",
        truth.order
    );
    let last_session = *truth.order.last().context("no session")?;
    let last = truth.last_stats.context("the driver sent no counters")?;
    ensure!(
        last.stopped == 1 && last.session == last_session,
        "the driver's last counters are not the final ones of the last session: {last:?}"
    );
    ensure!(
        last.published == truth.sessions[&last_session].publish_ns.len() as u64,
        "the last driver says published {}, the witness saw {}",
        last.published,
        truth.sessions[&last_session].publish_ns.len()
    );
    ensure!(
        truth.order.len() as u64 == 1 + kills.get(&Role::Driver).copied().unwrap_or(0),
        "{} driver sessions for {:?} driver kills",
        truth.order.len(),
        kills.get(&Role::Driver)
    );

    // Accounting of every client process.
    let mut acc = Accounting::default();
    let mut warnings = Vec::new();
    for (k, c) in clients.iter().enumerate() {
        let log = read_client_log(&c.records)?;
        let is_last = k + 1 == clients.len();
        ensure!(log.ready_ns.is_some(), "client {k} never got ready");
        ensure!(
            !is_last || log.ended,
            "the last client did not finish cleanly"
        );
        for topic in [Topic::Raw, Topic::Filtered] {
            check_client(&format!("client {k}"), &log, topic, &truth, false, &mut acc);
        }
        warnings.extend(bad_lines(&c.log_text()));
    }
    // mti up's own log holds the driver's and the filter's: nothing stale, no error.
    let up_log = up.log_text();
    warnings.extend(bad_lines(&up_log));

    let mut times: Vec<Duration> = recoveries.iter().map(|r| r.1).collect();
    times.sort();
    let by_role = |role: Role| {
        let mut v: Vec<Duration> = recoveries
            .iter()
            .filter(|r| r.0 == role)
            .map(|r| r.1)
            .collect();
        v.sort();
        v
    };
    eprintln!(
        "faults: seed {seed}, {} rounds (kills {kills:?}), recovery p50 {:.1} ms max {:.1} ms",
        recoveries.len(),
        percentile(&times, 0.5).as_secs_f64() * 1e3,
        times.last().copied().unwrap_or_default().as_secs_f64() * 1e3
    );
    for role in [Role::Driver, Role::Filter, Role::Client] {
        let v = by_role(role);
        eprintln!(
            "  {role:?}: {} rounds, p50 {:.1} ms, max {:.1} ms",
            v.len(),
            percentile(&v, 0.5).as_secs_f64() * 1e3,
            v.last().copied().unwrap_or_default().as_secs_f64() * 1e3
        );
    }
    eprintln!(
        "  accounting: {} client processes, {} (client, topic, session) windows ({} outlived their session), received {} + missed {}; driver sessions {}, published {}",
        clients.len(),
        acc.segments,
        acc.outlived,
        acc.received,
        acc.missed,
        truth.order.len(),
        truth
            .sessions
            .values()
            .map(|t| t.publish_ns.len())
            .sum::<usize>()
    );
    for l in up_log
        .lines()
        .filter(|l| l.contains("WARN") && !l.contains("exited"))
    {
        eprintln!("  warning: {l}");
    }

    ensure!(acc.failures.is_empty(), "accounting: {:#?}", acc.failures);
    ensure!(warnings.is_empty(), "bad log lines: {warnings:#?}");
    ensure!(
        other_exits.is_empty(),
        "child exits other than our kills: {other_exits:#?}"
    );
    let slow: Vec<_> = recoveries
        .iter()
        .enumerate()
        .filter(|(_, r)| r.1 >= Duration::from_secs(2))
        .collect();
    ensure!(slow.is_empty(), "rounds that took 2 s or more: {slow:?}");
    ensure!(recoveries.len() as u64 == rounds);
    drop(clients);
    drop(up);
    std::thread::sleep(Duration::from_millis(50));
    ensure!(
        inst.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        inst.shm_files()
    );
    ensure!(
        inst.root_files().is_empty(),
        "left under the root path: {:?}",
        inst.root_files()
    );
    Ok(())
}

/// The rate of the stamps (`ns` values) that fall in `[from, to)`, Hz.
fn rate_in(stamps: impl Iterator<Item = u64>, from: u64, to: u64) -> f64 {
    let n = stamps.filter(|&t| t >= from && t < to).count();
    n as f64 / ((to - from) as f64 * 1e-9)
}

#[test]
fn a_stuck_consumer_changes_no_rate_and_is_told_its_exact_loss() -> Result<()> {
    let inst = Instance::new("")?;
    let mut normal = spawn_client(&inst, &[])?;
    // one holds all it may borrow (16 of each topic) while it reads nothing, one just stops
    let stall = |hold: &'static str| {
        [
            "--stall-after-ms",
            "3000",
            "--stall-for-ms",
            "4000",
            "--hold",
            hold,
        ]
    };
    let mut holder = spawn_client(&inst, &stall("16"))?;
    let mut stopper = spawn_client(&inst, &stall("0"))?;
    // all three subscribed before the filter and the driver start: each sees the whole session
    let deadline = Instant::now() + Duration::from_secs(20);
    // (the client creates its records file as it starts)
    let ready = |c: &FaultClient| -> Result<bool> {
        Ok(c.records.exists()
            && read_records(&c.records)?
                .iter()
                .any(|r| matches!(r, FaultRecord::Ready { .. })))
    };
    for c in [&normal, &holder, &stopper] {
        while !ready(c)? {
            ensure!(Instant::now() < deadline, "a client did not get ready");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    // the filter sends its first counters once its topics are up
    let watcher = inst.client()?;
    let filter_stats = watcher.subscribe_filter_stats()?;
    let mut filter = inst.spawn("mti-filter", &[])?;
    while filter_stats.latest()?.is_none() {
        ensure!(Instant::now() < deadline, "the filter did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut driver = inst.spawn("mti-driver", &["--rate", "400", "--seed", "3"])?;
    // run until the stall is over and 2 s more
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut tails = [
        RecordTail::new(&holder.records),
        RecordTail::new(&stopper.records),
    ];
    let mut over = [false, false];
    while over != [true, true] {
        ensure!(
            Instant::now() < deadline,
            "the stuck clients did not finish their stall"
        );
        for (t, o) in tails.iter_mut().zip(over.iter_mut()) {
            *o |= t.records()?.iter().any(|r| {
                matches!(
                    r,
                    FaultRecord::Stall {
                        phase: StallPhase::End,
                        ..
                    }
                )
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs(2));
    for c in [&normal, &holder, &stopper] {
        c.signal(libc::SIGINT);
    }
    for c in [&mut normal, &mut holder, &mut stopper] {
        ensure!(c.wait_exit(Duration::from_secs(5))? == Some(0));
    }
    driver.signal(libc::SIGINT);
    filter.signal(libc::SIGINT);
    ensure!(driver.wait_exit(Duration::from_secs(5))? == Some(0));
    ensure!(filter.wait_exit(Duration::from_secs(5))? == Some(0));

    let n = read_client_log(&normal.records)?;
    let stuck = [
        ("holder", read_client_log(&holder.records)?, 32),
        ("stopper", read_client_log(&stopper.records)?, 0),
    ];
    // the window in which both are stuck
    let (mut start, mut end) = (0u64, u64::MAX);
    for (name, s, held) in &stuck {
        let (from, held_start) = s
            .stall
            .iter()
            .find(|x| x.0 == StallPhase::Start)
            .map(|x| (x.1, x.2))
            .with_context(|| format!("{name}: no stall start"))?;
        let to = s
            .stall
            .iter()
            .find(|x| x.0 == StallPhase::End)
            .map(|x| x.1)
            .with_context(|| format!("{name}: no stall end"))?;
        ensure!(
            held_start == *held,
            "the {name} held {held_start} samples, not {held}"
        );
        start = start.max(from);
        end = end.min(to);
    }
    ensure!(end > start + 3_000_000_000, "the stalls overlap too little");
    eprintln!(
        "both stuck consumers stalled for {:.3} s together",
        (end - start) as f64 * 1e-9
    );
    let first_recv = n.recs.first().context("normal client got nothing")?.recv_ns;
    // baseline: from 0.5 s after the first sample to the stall; stuck: the stall
    let base_from = first_recv + 500_000_000;
    ensure!(
        start > base_from + 1_000_000_000,
        "baseline window too short"
    );

    let of = |log: &ClientLog, topic: Topic| -> Vec<Rec> {
        log.recs
            .iter()
            .filter(|r| r.topic == topic)
            .copied()
            .collect()
    };
    let (nr, nf) = (of(&n, Topic::Raw), of(&n, Topic::Filtered));
    // the driver's rate: its samples' publish stamps; the filter's and the normal client's:
    // what the normal client received, by its receive stamps; the device clock: stamp_ns
    let rates = [
        (
            "driver publish",
            nr.iter().map(|r| r.origin_publish_ns).collect::<Vec<_>>(),
        ),
        ("driver stamp_ns", nr.iter().map(|r| r.stamp_ns).collect()),
        ("normal client raw", nr.iter().map(|r| r.recv_ns).collect()),
        (
            "normal client filtered",
            nf.iter().map(|r| r.recv_ns).collect(),
        ),
    ];
    let mut failures = Vec::new();
    for (what, stamps) in &rates {
        let base = rate_in(stamps.iter().copied(), base_from, start);
        let during = rate_in(stamps.iter().copied(), start, end);
        eprintln!(
            "{what:24}: baseline {base:8.2} Hz, while the other consumer is stuck {during:8.2} Hz ({:+.3} % of nominal, {:+.3} % of baseline)",
            (during / RATE_HZ - 1.0) * 100.0,
            (during / base - 1.0) * 100.0
        );
        if (during / RATE_HZ - 1.0).abs() > 0.01 || (during / base - 1.0).abs() > 0.01 {
            failures.push(format!(
                "{what}: {during:.2} Hz while stuck, {base:.2} Hz before"
            ));
        }
    }
    // the largest spacing of the driver's publishes while the other consumer is stuck
    let gaps: Vec<u64> = nr
        .windows(2)
        .filter(|w| w[0].origin_publish_ns >= start && w[1].origin_publish_ns < end)
        .map(|w| w[1].origin_publish_ns - w[0].origin_publish_ns)
        .collect();
    let max_gap = gaps.iter().max().copied().unwrap_or(0);
    let base_gap = nr
        .windows(2)
        .filter(|w| w[0].origin_publish_ns >= base_from && w[1].origin_publish_ns < start)
        .map(|w| w[1].origin_publish_ns - w[0].origin_publish_ns)
        .max()
        .unwrap_or(0);
    eprintln!(
        "driver publish spacing: max {:.2} ms before, {:.2} ms while the other consumer is stuck",
        base_gap as f64 / 1e6,
        max_gap as f64 / 1e6
    );

    for ((name, s, _), topic) in stuck
        .iter()
        .flat_map(|x| [(x, Topic::Raw), (x, Topic::Filtered)])
    {
        let normal_recs = of(&n, topic);
        let stuck_recs = of(s, topic);
        ensure!(!stuck_recs.is_empty(), "{name} got no {topic:?}");
        let session = normal_recs[0].session;
        ensure!(
            normal_recs
                .iter()
                .chain(&stuck_recs)
                .all(|r| r.session == session),
            "more than one session"
        );
        // the normal consumer got everything: it is the independent record of the truth
        let normal_missed: u64 = normal_recs.iter().map(|r| r.missed_before).sum();
        ensure!(
            normal_missed == 0,
            "normal client missed {normal_missed} {topic:?} samples"
        );
        let normal_set: HashSet<u64> = normal_recs.iter().map(|r| r.seq).collect();
        // all three are stopped together, so either may have read a last sample the other
        // did not: compare up to the last seq both reached
        let normal_last = normal_recs.last().map_or(0, |r| r.seq);
        let (f, l) = (
            stuck_recs[0].seq,
            stuck_recs[stuck_recs.len() - 1].seq.min(normal_last),
        );
        let stuck_recs: Vec<Rec> = stuck_recs.into_iter().filter(|r| r.seq <= l).collect();
        let stuck_set: HashSet<u64> = stuck_recs.iter().map(|r| r.seq).collect();
        let uncovered: Vec<u64> = (f..=l).filter(|q| !normal_set.contains(q)).collect();
        ensure!(
            uncovered.is_empty(),
            "the normal client does not cover {f}..={l}: it lacks {} seq values, first {:?}; its {topic:?} seq run {:?}..={:?}",
            uncovered.len(),
            &uncovered[..uncovered.len().min(12)],
            normal_recs.first().map(|r| r.seq),
            normal_recs.last().map(|r| r.seq)
        );
        let true_loss = (f..=l).filter(|q| !stuck_set.contains(q)).count() as u64;
        let reported: u64 = stuck_recs.iter().map(|r| r.missed_before).sum();
        let stats_missed = s.last_stats.get(&topic).map(|st| st[1]);
        eprintln!(
            "{name} {topic:?}: received {} of seq {f}..={l}; true loss {true_loss}, reported missed {reported} (stats {stats_missed:?})",
            stuck_recs.len()
        );
        ensure!(
            true_loss > 0,
            "{name}: the stall lost nothing: not a stuck consumer"
        );
        if reported != true_loss || stats_missed != Some(true_loss) {
            failures.push(format!(
                "{name} {topic:?}: true loss {true_loss}, reported {reported}, stats {stats_missed:?}"
            ));
        }
        failures.extend(
            n.stats_mismatches
                .iter()
                .chain(&s.stats_mismatches)
                .cloned(),
        );
    }
    for log in [&normal, &holder, &stopper, &driver, &filter] {
        failures.extend(bad_lines(&log.log_text()));
    }
    ensure!(failures.is_empty(), "{failures:#?}");
    drop((filter_stats, watcher));
    drop((normal, holder, stopper, driver, filter));
    std::thread::sleep(Duration::from_millis(50));
    if !inst.shm_files().is_empty() {
        bail!("left in /dev/shm: {:?}", inst.shm_files());
    }
    Ok(())
}

/// The nodes of the instance, (alive, dead), as iceoryx2 lists them (listing cleans nothing).
fn node_states(inst: &Instance) -> Result<(usize, usize)> {
    use iceoryx2::prelude::*;
    let config = mti_transport::iceoryx_config(&inst.transport)?;
    let (mut alive_n, mut dead_n) = (0, 0);
    Node::<mti_transport::Ipc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive_n += 1,
            NodeState::Dead(_) => dead_n += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .context("listing nodes")?;
    Ok((alive_n, dead_n))
}

/// Waits for `n` filtered samples of a session other than `not`, with a client dropped before
/// returning; returns the session.
fn filtered_session(inst: &Instance, not: u64, timeout: Duration) -> Result<u64> {
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let deadline = Instant::now() + timeout;
    let mut got = 0;
    loop {
        ensure!(
            Instant::now() < deadline,
            "no filtered samples within {timeout:?}"
        );
        if let Some(s) = sub.recv_timeout(Duration::from_millis(100))?
            && s.session != not
        {
            got += 1;
            if got == 50 {
                return Ok(s.session);
            }
        }
    }
}

#[test]
fn a_killed_pipeline_leaves_nothing_that_blocks_an_unsupervised_restart() -> Result<()> {
    let inst = Instance::new("")?;
    let mut driver = inst.spawn("mti-driver", &["--rate", "400"])?;
    let mut filter = inst.spawn("mti-filter", &[])?;
    let first = filtered_session(&inst, 0, Duration::from_secs(20))?;
    // kill both; no process of the instance is left to clean up
    driver.signal(libc::SIGKILL);
    filter.signal(libc::SIGKILL);
    driver.wait_exit(Duration::from_secs(2))?;
    filter.wait_exit(Duration::from_secs(2))?;
    let before = node_states(&inst)?;
    let stale = inst.shm_files();
    eprintln!(
        "after kill -9 of driver and filter: nodes (alive, dead) {before:?}, {} files in /dev/shm",
        stale.len()
    );
    ensure!(
        before == (0, 2),
        "expected the two dead nodes, found {before:?}"
    );
    // a plain restart, nobody supervising: the first node created cleans up
    let started = Instant::now();
    let driver2 = inst.spawn("mti-driver", &["--rate", "400"])?;
    let filter2 = inst.spawn("mti-filter", &[])?;
    let second = filtered_session(&inst, first, Duration::from_secs(10))?;
    let took = started.elapsed();
    ensure!(second != first);
    let after = node_states(&inst)?;
    // what each new process cleaned up, from the counters they send as they stop (the count
    // is final once their node exists); subscribed now, after their cleanup
    let watcher = inst.client()?;
    let (driver_stats, filter_stats) = (
        watcher.subscribe_stats()?,
        watcher.subscribe_filter_stats()?,
    );
    let left: Vec<&String> = stale
        .iter()
        .filter(|f| inst.shm_files().contains(f))
        .collect();
    eprintln!(
        "restart: samples of a new session after {:.0} ms; nodes (alive, dead) {after:?}; {} of the {} old files in /dev/shm still exist",
        took.as_secs_f64() * 1e3,
        left.len(),
        stale.len()
    );
    ensure!(
        after == (2, 0),
        "nodes (alive, dead) after the restart: {after:?}"
    );
    let mut bad = Vec::new();
    for p in [&driver2, &filter2] {
        bad.extend(bad_lines(&p.log_text()));
    }
    ensure!(bad.is_empty(), "{bad:#?}");
    for p in [&driver2, &filter2] {
        p.signal(libc::SIGINT);
    }
    let (mut d, mut f) = (driver2, filter2);
    ensure!(d.wait_exit(Duration::from_secs(5))? == Some(0));
    ensure!(f.wait_exit(Duration::from_secs(5))? == Some(0));
    let (mut driver_final, mut filter_final) = (None, None);
    let deadline = Instant::now() + Duration::from_secs(5);
    while driver_final.is_none() || filter_final.is_none() {
        ensure!(
            Instant::now() < deadline,
            "no final counters from the new driver ({driver_final:?}) and filter ({filter_final:?})"
        );
        driver_final = driver_stats.latest()?.or(driver_final);
        filter_final = filter_stats.latest()?.or(filter_final);
        std::thread::sleep(Duration::from_millis(10));
    }
    drop((driver_stats, filter_stats, watcher));
    let (driver_cleaned, filter_cleaned) = (
        driver_final.map_or(0, |s| s.dead_nodes_cleaned),
        filter_final.map_or(0, |s| s.dead_nodes_cleaned),
    );
    let cleaned = driver_cleaned + filter_cleaned;
    eprintln!(
        "the new processes report {cleaned} dead nodes cleaned up (driver {driver_cleaned}, filter {filter_cleaned})"
    );
    // each new process reports the dead nodes it removed or waited for another to remove
    ensure!(
        (2..=4).contains(&cleaned) && driver_cleaned <= 2 && filter_cleaned <= 2,
        "the new processes report {cleaned} dead nodes cleaned up (driver {driver_cleaned}, filter {filter_cleaned}): not 2 in all at least and 2 each at most"
    );
    std::thread::sleep(Duration::from_millis(50));
    ensure!(inst.shm_files().is_empty(), "left: {:?}", inst.shm_files());
    ensure!(
        inst.root_files().is_empty(),
        "left: {:?}",
        inst.root_files()
    );
    Ok(())
}
