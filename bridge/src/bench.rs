//! The bare zenoh baseline of `mti-dev bench`'s bridge figures: a publisher and a subscriber
//! process on loopback carrying the same payload the bridge carries (a `raw` sample as JSON,
//! its `publish_ns` stamped right before the put), with the same publication settings, and
//! nothing else: no iceoryx2 hop, no bridge process.

use crate::BridgeError;
use crate::config::BridgeConfig;
use crate::wire;
use mti_schemas::RawImuSample;
use mti_schemas::time::monotonic_ns;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::handlers::FifoChannel;
use zenoh::qos::CongestionControl;

/// The key of the baseline's samples.
pub const KEY: &str = "mti-bench/zenoh/raw";

/// What the baseline subscriber writes: its latencies and counts.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ZenohRun {
    /// Publish (stamp in the payload) → reception, ns, one per sample received.
    pub latency_ns: Vec<u64>,
    /// Samples received.
    pub received: u64,
    /// Gaps in `seq` among them.
    pub missed: u64,
    /// First to last reception, s.
    pub span_s: f64,
}

fn zerr(what: &'static str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh {
        what,
        key: KEY.to_owned(),
        detail: e.to_string(),
    }
}

/// Publishes `count` samples at `rate` Hz once a subscriber matches (up to 10 s).
pub fn publish(b: &BridgeConfig, rate: f64, count: u64) -> Result<(), BridgeError> {
    let session = crate::session::open(b)?;
    let publisher = session
        .declare_publisher(KEY)
        .encoding(wire::encoding::<RawImuSample>())
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| zerr("declare publisher", e))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    while !publisher
        .matching_status()
        .wait()
        .map_err(|e| zerr("matching status", e))?
        .matching()
    {
        if Instant::now() > deadline {
            return Err(zerr("wait for a subscriber", "none matched within 10 s"));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut buf = Vec::with_capacity(1024);
    let start = monotonic_ns();
    let period_ns = 1e9 / rate;
    let stop = std::sync::atomic::AtomicBool::new(false);
    for seq in 0..count {
        mti_driver::source::sim::sleep_until(start + (seq as f64 * period_ns) as u64, &stop);
        let s = RawImuSample {
            seq,
            publish_ns: monotonic_ns(),
            ..Default::default()
        };
        wire::encode(&s, &mut buf);
        publisher
            .put(buf.clone())
            .wait()
            .map_err(|e| zerr("put", e))?;
    }
    Ok(())
}

/// Receives until `count` samples arrived or none came for 2 s, then writes a [`ZenohRun`]
/// as JSON to `out`.
pub fn subscribe(b: &BridgeConfig, count: u64, out: &Path) -> Result<ZenohRun, BridgeError> {
    let session = crate::session::open(b)?;
    let sub = session
        .declare_subscriber(KEY)
        .with(FifoChannel::new(8192))
        .wait()
        .map_err(|e| zerr("declare subscriber", e))?;
    let mut run = ZenohRun::default();
    let (mut first, mut last_at) = (None, Instant::now());
    let mut last_seq: Option<u64> = None;
    let mut started = false;
    while run.received < count {
        // wait long for the first sample, then stop on a 2 s silence
        let wait = if started {
            Duration::from_secs(2)
        } else {
            Duration::from_secs(30)
        };
        let Some(sample) = sub.recv_timeout(wait).map_err(|e| zerr("receive", e))? else {
            break;
        };
        let now = monotonic_ns();
        started = true;
        let s: RawImuSample =
            match wire::decode(KEY, sample.encoding(), &sample.payload().to_bytes()) {
                Ok(s) => s,
                Err(_) => continue,
            };
        run.latency_ns.push(now.saturating_sub(s.publish_ns));
        run.received += 1;
        if let Some(l) = last_seq {
            run.missed += s.seq.saturating_sub(l + 1);
        }
        last_seq = Some(s.seq);
        first.get_or_insert_with(Instant::now);
        last_at = Instant::now();
    }
    run.span_s = first.map_or(0.0, |f| last_at.duration_since(f).as_secs_f64());
    let text = serde_json::to_vec(&run).unwrap_or_default();
    std::fs::write(out, text).map_err(|source| BridgeError::Io {
        path: out.to_owned(),
        source,
    })?;
    Ok(run)
}
