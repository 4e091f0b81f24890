//! The bridge figures: `mti-driver` in one isolated iceoryx2 instance, an export
//! `mti-bridge` there and an import `mti-bridge` in a second instance, joined only by zenoh
//! on loopback (peer mode, explicit endpoints, no scouting); this process reads `raw` in both
//! instances (a thread each), so every sample's far reception is set against its local one.
//! The baseline, in the same run: a bare zenoh publisher and subscriber process
//! (`mti-bridge bench-zenoh pub|sub`) with the same payload and publication settings.

use super::iso::{Instance, InstanceError, ProcessError, SiblingError, SpawnError, sibling};
use mti_client::ClientError;
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::time::monotonic_ns;
use mti_transport::MAX_BUFFER_SIZE;
use serde::Deserialize;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;
use thiserror::Error;

/// Why the bridge figures could not be measured.
#[derive(Debug, Error)]
pub enum BridgeError {
    /// No free TCP port on loopback for zenoh.
    #[error("finding a free TCP port on 127.0.0.1: {0}")]
    FreePort(#[source] std::io::Error),
    /// An isolated instance could not be made.
    #[error(transparent)]
    Instance(#[from] InstanceError),
    /// `mti-bridge` or `mti-driver` is not beside `mti-dev`.
    #[error(transparent)]
    Sibling(#[from] SiblingError),
    /// A process could not be started.
    #[error(transparent)]
    Spawn(#[from] SpawnError),
    /// A process failed or did not exit in time.
    #[error(transparent)]
    Process(#[from] ProcessError),
    /// A consumer's client failed.
    #[error("the {side} consumer: {source}")]
    Consumer {
        /// `local` or `far`.
        side: &'static str,
        /// Why.
        source: ClientError,
    },
    /// A consumer thread panicked.
    #[error("{side} consumer panicked")]
    Panicked {
        /// `local` or `far`.
        side: &'static str,
    },
    /// Nothing crossed the bridge.
    #[error("the far consumer received nothing")]
    NothingReceived,
    /// The bare zenoh subscriber's results could not be read.
    #[error("reading {path}: {source}")]
    ReadResults {
        /// The results file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The bare zenoh subscriber's results are not a `ZenohRun`.
    #[error("parsing {path}: {source}")]
    ParseResults {
        /// The results file.
        path: PathBuf,
        /// What serde said.
        source: serde_json::Error,
    },
}

/// What the bare zenoh subscriber writes (`mti_bridge::bench::ZenohRun`).
#[derive(Debug, Default, Deserialize)]
pub(super) struct ZenohRun {
    /// Publish → reception, ns.
    pub latency_ns: Vec<u64>,
    /// Samples received.
    pub received: u64,
    /// Gaps in `seq`.
    pub missed: u64,
    /// First to last reception, s.
    pub span_s: f64,
}

/// One consumer's receptions: seq → (reception, driver publish) ns; and its counts.
#[derive(Debug, Default)]
struct Side {
    at: HashMap<u64, (u64, u64)>,
    missed: u64,
    sessions: u64,
    first_ns: u64,
    last_ns: u64,
}

/// The bridge run and its baseline.
#[derive(Debug, Default)]
pub(super) struct BridgeRun {
    /// Driver publish → far consumer, ns.
    pub far_e2e: Vec<u64>,
    /// Far reception − local reception of the same sample, ns.
    pub added: Vec<u64>,
    /// Samples the driver published.
    pub sent: u64,
    /// Samples the far consumer received.
    pub far_received: u64,
    /// Samples the far consumer counted missed.
    pub far_missed: u64,
    /// Samples the local consumer counted missed.
    pub local_missed: u64,
    /// Far receptions per second, first to last.
    pub far_rate: f64,
    /// The bare zenoh pair.
    pub zenoh: ZenohRun,
}

fn free_port() -> Result<u16, BridgeError> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(BridgeError::FreePort)
}

fn peer(role: &str, listen: u16, connect: u16) -> String {
    format!(
        "[bridge]\nrole = \"{role}\"\nlisten = [\"tcp/127.0.0.1:{listen}\"]\nconnect = [\"tcp/127.0.0.1:{connect}\"]\nmulticast_scouting = false\n"
    )
}

/// Reads `raw` in `transport` until `count` samples or a second without one (after the
/// first, which may take up to 30 s).
fn consume(transport: TransportConfig, count: u64) -> Result<Side, ClientError> {
    let deep = ClientConfig {
        buffer_size: MAX_BUFFER_SIZE,
        ..Default::default()
    };
    let client = mti_client::Client::with_config("imu0", &transport, &deep)?;
    let mut raw = client.subscribe_raw()?;
    let mut side = Side::default();
    let mut wait = Duration::from_secs(30);
    while (side.at.len() as u64) < count {
        let Some(s) = raw.recv_timeout(wait)? else {
            break;
        };
        let now = monotonic_ns();
        wait = Duration::from_secs(1);
        if side.first_ns == 0 {
            side.first_ns = now;
        }
        side.last_ns = now;
        side.at.insert(s.seq, (now, s.publish_ns));
    }
    let st = raw.stats();
    (side.missed, side.sessions) = (st.missed, st.sessions);
    Ok(side)
}

/// Runs both at `rate` Hz for `count` samples each.
pub(super) fn run(rate: f64, count: u64) -> Result<BridgeRun, BridgeError> {
    let (pa, pb, pz) = (free_port()?, free_port()?, free_port()?);
    let mut near = Instance::new(&peer("export", pa, pb))?;
    let mut far = Instance::new(&peer("import", pb, pa))?;
    let bridge = sibling("mti-bridge")?;
    let export = near.spawn(&bridge, &["-q"])?;
    let import = far.spawn(&bridge, &["-q"])?;
    let (nt, ft) = (near.transport.clone(), far.transport.clone());
    let local = std::thread::spawn(move || consume(nt, count));
    let remote = std::thread::spawn(move || consume(ft, count));
    // the bridges' links and subscriptions first, then the stream
    std::thread::sleep(Duration::from_secs(2));
    let (rate_s, count_s) = (rate.to_string(), count.to_string());
    let driver = near.spawn(
        &sibling("mti-driver")?,
        &["-q", "--rate", &rate_s, "--count", &count_s],
    )?;
    let timeout = Duration::from_secs_f64(count as f64 / rate + 30.0);
    near.proc(driver).wait_success(timeout)?;
    let joined = |t: std::thread::JoinHandle<Result<Side, ClientError>>, side| {
        t.join()
            .map_err(|_| BridgeError::Panicked { side })?
            .map_err(|source| BridgeError::Consumer { side, source })
    };
    let local = joined(local, "local")?;
    let remote = joined(remote, "far")?;
    near.proc(export).ensure_running()?;
    far.proc(import).ensure_running()?;
    if remote.at.is_empty() {
        return Err(BridgeError::NothingReceived);
    }

    let mut run = BridgeRun {
        sent: count,
        far_received: remote.at.len() as u64,
        far_missed: remote.missed,
        local_missed: local.missed,
        far_rate: (remote.at.len() as f64 - 1.0).max(0.0)
            / ((remote.last_ns - remote.first_ns) as f64 / 1e9).max(1e-9),
        ..Default::default()
    };
    for (seq, (far_ns, publish_ns)) in &remote.at {
        run.far_e2e.push(far_ns.saturating_sub(*publish_ns));
        if let Some((local_ns, _)) = local.at.get(seq) {
            run.added.push(far_ns.saturating_sub(*local_ns));
        }
    }

    let mut z = Instance::new(&format!(
        "[bridge]\nlisten = [\"tcp/127.0.0.1:{pz}\"]\nmulticast_scouting = false\n"
    ))?;
    let out = z.dir().join("zenoh.json");
    let out_s = out.display().to_string();
    let sub = z.spawn(
        &bridge,
        &[
            "-q",
            "bench-zenoh",
            "sub",
            "--count",
            &count_s,
            "--out",
            &out_s,
        ],
    )?;
    let mut zc = Instance::new(&format!(
        "[bridge]\nconnect = [\"tcp/127.0.0.1:{pz}\"]\nmulticast_scouting = false\n"
    ))?;
    let publisher = zc.spawn(
        &bridge,
        &[
            "-q",
            "bench-zenoh",
            "pub",
            "--count",
            &count_s,
            "--rate",
            &rate_s,
        ],
    )?;
    zc.proc(publisher).wait_success(timeout)?;
    z.proc(sub).wait_success(Duration::from_secs(10))?;
    let bytes = std::fs::read(&out).map_err(|source| BridgeError::ReadResults {
        path: out.clone(),
        source,
    })?;
    run.zenoh = serde_json::from_slice(&bytes)
        .map_err(|source| BridgeError::ParseResults { path: out, source })?;
    Ok(run)
}
