//! The bridge figures: `mti-driver` in one isolated iceoryx2 instance, an export
//! `mti-bridge` there and an import `mti-bridge` in a second instance, joined only by zenoh
//! on loopback (peer mode, explicit endpoints, no scouting); this process reads `raw` in both
//! instances (a thread each), so every sample's far reception is set against its local one.
//! The baseline, in the same run: a bare zenoh publisher and subscriber process
//! (`mti-bridge bench-zenoh pub|sub`) with the same payload and publication settings.

use super::iso::{Instance, sibling};
use anyhow::{Context, Result, ensure};
use mti_schemas::config::{ClientConfig, TransportConfig};
use mti_schemas::time::monotonic_ns;
use mti_transport::MAX_BUFFER_SIZE;
use serde::Deserialize;
use std::collections::HashMap;
use std::time::Duration;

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

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn peer(role: &str, listen: u16, connect: u16) -> String {
    format!(
        "[bridge]\nrole = \"{role}\"\nlisten = [\"tcp/127.0.0.1:{listen}\"]\nconnect = [\"tcp/127.0.0.1:{connect}\"]\nmulticast_scouting = false\n"
    )
}

/// Reads `raw` in `transport` until `count` samples or a second without one (after the
/// first, which may take up to 30 s).
fn consume(transport: TransportConfig, count: u64) -> Result<Side> {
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
pub(super) fn run(rate: f64, count: u64) -> Result<BridgeRun> {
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
    let local = local
        .join()
        .map_err(|_| anyhow::anyhow!("local consumer panicked"))??;
    let remote = remote
        .join()
        .map_err(|_| anyhow::anyhow!("far consumer panicked"))??;
    near.proc(export).ensure_running()?;
    far.proc(import).ensure_running()?;
    ensure!(!remote.at.is_empty(), "the far consumer received nothing");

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
    run.zenoh = serde_json::from_slice(
        &std::fs::read(&out).with_context(|| format!("reading {}", out.display()))?,
    )
    .with_context(|| format!("parsing {}", out.display()))?;
    Ok(run)
}
