//! `mti-dev bench`: the performance figures of DESIGN.md, each beside a baseline measured in the
//! same run.
//!
//! - Latency, driver publish → client receive of the filtered sample, event-driven and
//!   busy-poll: the real `mti-driver` (simulator at a steady rate) and `mti-filter` (found
//!   beside `mti-dev`) on an isolated iceoryx2 instance, received here with `mti-client`; against
//!   bare iceoryx2 doing the same two hops (publisher → relay → this process, the same payload
//!   types, service settings and wake-up: event + WaitSet in the relay, the event in the
//!   receiver — or spinning in both) and the same shape over Unix datagram sockets. The
//!   baseline processes are `mti-dev bench-role` (hidden). In busy-poll mode both pipelines spin
//!   in two processes (relay/filter and receiver); the publisher/driver sleeps until each
//!   sample's instant in both.
//! - Per hop: publish → relay's publish (for mti: driver → filter, filtering included), and
//!   relay's publish → receive.
//! - Replay at full speed (`--speed max`, lossless) of a simulator recording through the three
//!   processes, against the bare iceoryx2 pipeline publishing as fast as it can, lossless.
//! - CPU (% of one core, from `/proc/<pid>/task/*/schedstat`) and resident memory
//!   (`VmRSS`) of the driver and the filter at 100 Hz and 2000 Hz, against the bare
//!   publisher and relay at the same rate.
//! - In process: filter update per algorithm, Xbus decode, Allan analysis.
//! - The bridge: driver → export `mti-bridge` → zenoh (loopback) → import `mti-bridge` → a
//!   consumer in a second instance; the latency it adds over a local consumer of the same
//!   samples, and its losses at the rate, against a bare zenoh publisher → subscriber pair.
//!
//! `--json` prints one object per figure: `name`, `value`, `unit`, `baseline`,
//! `baseline_value`, `ratio` (= value / baseline_value).

mod bridge;
mod inproc;
pub mod iso;
mod pipeline;
pub mod roles;

pub use bridge::BridgeError;
pub use inproc::InprocError;
pub use pipeline::PipelineError;

use clap::{Args, ValueEnum};
use mti_logging::Common;
use mti_schemas::config::ConfigError;
use pipeline::{Kind, Latency, Wake, pct};
use serde::Serialize;
use std::io::Write;
use std::time::Duration;
use thiserror::Error;

/// Why `mti-dev bench` stopped without its figures.
#[derive(Debug, Error)]
pub enum BenchError {
    /// `--rate` is out of range.
    #[error(transparent)]
    Range(#[from] ConfigError),
    /// `--samples` is below 100.
    #[error("--samples must be at least 100")]
    TooFewSamples {
        /// The value given.
        samples: u64,
    },
    /// An in-process figure failed.
    #[error(transparent)]
    Inproc(#[from] InprocError),
    /// A multi-process run failed.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// The bridge run failed.
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    /// The recording's instance could not be made.
    #[error(transparent)]
    Instance(#[from] iso::InstanceError),
    /// A latency run lost more than 1 % of its samples.
    #[error("{pipeline} {wake}: only {received} of {sent} samples arrived")]
    TooFewArrived {
        /// The pipeline (`Mti`, `Iox`, `Uds`).
        pipeline: &'static str,
        /// How it woke (`Event`, `Spin`).
        wake: &'static str,
        /// Samples received.
        received: u64,
        /// Samples published.
        sent: u64,
    },
    /// No filtered sample arrived during a CPU run.
    #[error("no filtered sample arrived at {rate_hz} Hz")]
    NoSamples {
        /// The driver's rate, Hz.
        rate_hz: f64,
    },
    /// The mti pipeline lost samples of the lossless replay.
    #[error("replay lost samples: received {received} of {expected}, {missed} missed")]
    ReplayLost {
        /// Samples received.
        received: u64,
        /// Samples recorded.
        expected: u64,
        /// Samples the subscription counted missed.
        missed: u64,
    },
    /// The bare iceoryx2 pipeline lost samples of the lossless replay.
    #[error("bare replay lost samples: received {received} of {expected}")]
    BareReplayLost {
        /// Samples received.
        received: u64,
        /// Samples sent.
        expected: u64,
    },
}

type Result<T, E = BenchError> = std::result::Result<T, E>;

/// `mti-dev bench` options.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// One JSON object per figure on stdout.
    #[arg(long)]
    pub json: bool,
    /// Fewer samples and shorter windows (under a minute), for CI smoke runs.
    #[arg(long)]
    pub quick: bool,
    /// Latency samples per pipeline and mode (default 100000, quick 4000).
    #[arg(long)]
    pub samples: Option<u64>,
    /// Driver rate of the latency runs, Hz (1–2000).
    #[arg(long, default_value_t = 2000.0)]
    pub rate: f64,
    /// Only these groups (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub only: Vec<Group>,
}

/// Groups of figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Group {
    /// Filter update, Xbus decode, Allan analysis.
    Inproc,
    /// End-to-end and per-hop latency.
    Latency,
    /// CPU and memory at 100 Hz and 2000 Hz.
    Cpu,
    /// Replay at full speed.
    Replay,
    /// mti-bridge over zenoh on loopback against a bare zenoh publisher and subscriber.
    Bridge,
}

/// One figure beside its baseline.
#[derive(Debug, Clone, Serialize)]
pub struct Figure {
    /// Stable name.
    pub name: String,
    /// The measured value.
    pub value: f64,
    /// Its unit.
    pub unit: &'static str,
    /// What the baseline is.
    pub baseline: String,
    /// The baseline's value, same unit.
    pub baseline_value: f64,
    /// value / baseline_value.
    pub ratio: f64,
}

struct Out {
    json: bool,
    figures: Vec<Figure>,
}

impl Out {
    fn add(&mut self, name: &str, value: f64, unit: &'static str, baseline: &str, base: f64) {
        let f = Figure {
            name: name.to_owned(),
            value,
            unit,
            baseline: baseline.to_owned(),
            baseline_value: base,
            ratio: if base != 0.0 { value / base } else { f64::NAN },
        };
        let mut stdout = std::io::stdout().lock();
        let _ = if self.json {
            serde_json::to_writer(&mut stdout, &f)
                .map_err(std::io::Error::other)
                .and_then(|_| writeln!(stdout))
        } else {
            writeln!(
                stdout,
                "{:<34} {:>12} {:<9} {:<30} {:>12}  ×{:.3}",
                f.name,
                fmt(f.value),
                f.unit,
                f.baseline,
                fmt(f.baseline_value),
                f.ratio
            )
        };
        let _ = stdout.flush();
        self.figures.push(f);
    }
}

fn fmt(v: f64) -> String {
    if v.abs() >= 1000.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.4}")
    }
}

/// Runs `mti-dev bench`.
pub fn run(_common: &Common, args: BenchArgs) -> Result<()> {
    mti_schemas::config::check_range("command line", "--rate", args.rate, 1.0, 2000.0)?;
    let want = |g: Group| args.only.is_empty() || args.only.contains(&g);
    let mut out = Out {
        json: args.json,
        figures: Vec::new(),
    };
    if !args.json {
        println!(
            "{:<34} {:>12} {:<9} {:<30} {:>12}  ratio",
            "figure", "value", "unit", "baseline", "baseline"
        );
    }
    if want(Group::Inproc) {
        inproc_figures(&mut out, args.quick)?;
    }
    if want(Group::Latency) {
        let count = args
            .samples
            .unwrap_or(if args.quick { 4_000 } else { 100_000 });
        if count < 100 {
            return Err(BenchError::TooFewSamples { samples: count });
        }
        latency_figures(&mut out, args.rate, count)?;
    }
    if want(Group::Cpu) {
        cpu_figures(&mut out, args.quick)?;
    }
    if want(Group::Replay) {
        replay_figures(&mut out, args.quick)?;
    }
    if want(Group::Bridge) {
        let count = args
            .samples
            .unwrap_or(if args.quick { 4_000 } else { 60_000 });
        if count < 100 {
            return Err(BenchError::TooFewSamples { samples: count });
        }
        bridge_figures(&mut out, args.rate, count)?;
    }
    tracing::info!(figures = out.figures.len(), "bench done");
    Ok(())
}

fn inproc_figures(out: &mut Out, quick: bool) -> Result<()> {
    let (samples, runs) = if quick { (20_000, 3) } else { (200_000, 7) };
    tracing::info!("filter update cost");
    let f = inproc::filter_cost(samples, runs)?;
    for (alg, ns) in &f.algorithms {
        out.add(
            &format!("filter_update_{alg}"),
            *ns,
            "ns",
            "fixed_gain_scalar_6axis",
            f.baseline_ns,
        );
    }
    tracing::info!("Xbus decode");
    let (frames, runs) = if quick { (50_000, 3) } else { (250_000, 15) };
    let (decode, copy) = inproc::decode_mbps(frames, runs)?;
    out.add("xbus_decode", decode, "MB/s", "memcpy_same_bytes", copy);
    tracing::info!("Allan analysis");
    let a = inproc::allan(360_000, if quick { 1 } else { 3 })?;
    out.add(
        "allan_oadev_1h_6axes",
        a.curve_s,
        "s",
        "naive_oadev_m_le_10_6axes",
        a.naive_s,
    );
    out.add(
        "allan_analysis_1h_6axes",
        a.analysis_s,
        "s",
        "naive_oadev_m_le_10_6axes",
        a.naive_s,
    );
    Ok(())
}

/// Rounds per pipeline: the runs alternate mti, bare iceoryx2, sockets in this many rounds, so
/// a change of the machine's load (other builds) falls on all three alike.
const ROUNDS: u64 = 5;

fn latency_figures(out: &mut Out, rate: f64, count: u64) -> Result<()> {
    let per_round = count.div_ceil(ROUNDS);
    let warm = (per_round / 20).clamp(50, 1_000);
    let total = per_round + warm;
    let run = |kind, wake, round| -> Result<Latency> {
        tracing::info!(?kind, ?wake, rate, samples = total, round, "latency run");
        let lat = pipeline::latency(kind, wake, rate, total, warm)?;
        if (lat.e2e.len() as f64) < per_round as f64 * 0.99 {
            return Err(BenchError::TooFewArrived {
                pipeline: kind.name(),
                wake: wake.name(),
                received: lat.received,
                sent: lat.sent,
            });
        }
        if lat.received < lat.sent {
            tracing::warn!(
                ?kind,
                ?wake,
                lost = lat.sent - lat.received,
                "samples lost in real time"
            );
        }
        Ok(lat)
    };
    let add = |all: &mut Latency, mut one: Latency| {
        all.e2e.append(&mut one.e2e);
        all.hop1.append(&mut one.hop1);
        all.hop2.append(&mut one.hop2);
        all.sent += one.sent;
        all.received += one.received;
    };
    for (wake, tag, uds_name) in [
        (Wake::Event, "event", "uds_blocking_two_hops"),
        (Wake::Spin, "busy", "uds_spin_two_hops"),
    ] {
        let (mut mti, mut iox, mut uds) =
            (Latency::default(), Latency::default(), Latency::default());
        for round in 0..ROUNDS {
            add(&mut mti, run(Kind::Mti, wake, round)?);
            add(&mut iox, run(Kind::Iox, wake, round)?);
            add(&mut uds, run(Kind::Uds, wake, round)?);
        }
        let (m, i, u) = (pct(&mut mti.e2e), pct(&mut iox.e2e), pct(&mut uds.e2e));
        let iox_name = format!("iox2_{tag}_two_hops");
        for (stat, mv, iv, uv) in [
            ("p50", m.p50, i.p50, u.p50),
            ("p99", m.p99, i.p99, u.p99),
            ("p999", m.p999, i.p999, u.p999),
            ("max", m.max, i.max, u.max),
        ] {
            out.add(&format!("latency_{tag}_{stat}"), mv, "ns", &iox_name, iv);
            out.add(
                &format!("latency_{tag}_vs_uds_{stat}"),
                mv,
                "ns",
                uds_name,
                uv,
            );
        }
        let (mh1, ih1) = (pct(&mut mti.hop1), pct(&mut iox.hop1));
        let (mh2, ih2) = (pct(&mut mti.hop2), pct(&mut iox.hop2));
        for (stat, a, b, c, d) in [
            ("p50", mh1.p50, ih1.p50, mh2.p50, ih2.p50),
            ("p99", mh1.p99, ih1.p99, mh2.p99, ih2.p99),
        ] {
            out.add(
                &format!("hop_driver_filter_{tag}_{stat}"),
                a,
                "ns",
                &format!("iox2_{tag}_hop1"),
                b,
            );
            out.add(
                &format!("hop_filter_client_{tag}_{stat}"),
                c,
                "ns",
                &format!("iox2_{tag}_hop2"),
                d,
            );
        }
    }
    Ok(())
}

fn bridge_figures(out: &mut Out, rate: f64, count: u64) -> Result<()> {
    tracing::info!(rate, samples = count, "bridge over zenoh, and bare zenoh");
    let mut r = bridge::run(rate, count)?;
    let (e2e, added, bare) = (
        pct(&mut r.far_e2e),
        pct(&mut r.added),
        pct(&mut r.zenoh.latency_ns),
    );
    for (stat, e, a, b) in [
        ("p50", e2e.p50, added.p50, bare.p50),
        ("p99", e2e.p99, added.p99, bare.p99),
    ] {
        out.add(
            &format!("bridge_added_latency_{stat}"),
            a,
            "ns",
            "zenoh_pub_sub",
            b,
        );
        out.add(
            &format!("bridge_e2e_latency_{stat}"),
            e,
            "ns",
            "zenoh_pub_sub",
            b,
        );
    }
    let hz = rate as u32;
    out.add(
        &format!("bridge_missed_{hz}hz"),
        r.far_missed as f64,
        "samples",
        "local_consumer_missed",
        r.local_missed as f64,
    );
    out.add(
        &format!("bridge_received_{hz}hz"),
        r.far_received as f64,
        "samples",
        "driver_published",
        r.sent as f64,
    );
    out.add(
        &format!("bridge_rate_{hz}hz"),
        r.far_rate,
        "samples/s",
        "zenoh_pub_sub_rate",
        (r.zenoh.received as f64 - 1.0).max(0.0) / r.zenoh.span_s.max(1e-9),
    );
    out.add(
        &format!("zenoh_missed_{hz}hz"),
        r.zenoh.missed as f64,
        "samples",
        "zenoh_received",
        r.zenoh.received as f64,
    );
    Ok(())
}

fn cpu_figures(out: &mut Out, quick: bool) -> Result<()> {
    for (rate, window) in [
        (100.0, if quick { 3 } else { 20 }),
        (2000.0, if quick { 2 } else { 10 }),
    ] {
        let window = Duration::from_secs(window);
        tracing::info!(rate, ?window, "CPU and memory");
        let m = pipeline::cpu(Kind::Mti, rate, window)?;
        let b = pipeline::cpu(Kind::Iox, rate, window)?;
        if m.received == 0 {
            return Err(BenchError::NoSamples { rate_hz: rate });
        }
        let hz = rate as u32;
        out.add(
            &format!("cpu_driver_{hz}hz"),
            m.pub_pct,
            "%core",
            &format!("iox2_publisher_{hz}hz"),
            b.pub_pct,
        );
        out.add(
            &format!("cpu_filter_{hz}hz"),
            m.relay_pct,
            "%core",
            &format!("iox2_relay_{hz}hz"),
            b.relay_pct,
        );
        out.add(
            &format!("rss_driver_{hz}hz"),
            m.pub_rss,
            "MiB",
            &format!("iox2_publisher_{hz}hz"),
            b.pub_rss,
        );
        out.add(
            &format!("rss_filter_{hz}hz"),
            m.relay_rss,
            "MiB",
            &format!("iox2_relay_{hz}hz"),
            b.relay_rss,
        );
    }
    Ok(())
}

fn replay_figures(out: &mut Out, quick: bool) -> Result<()> {
    let seconds: u64 = if quick { 360 } else { 3600 };
    let expected = seconds * 100;
    let mut rec_inst = iso::Instance::new("")?;
    tracing::info!(seconds, "writing the simulator recording");
    let file = pipeline::make_recording(&mut rec_inst, seconds)?;
    tracing::info!(samples = expected, "replay at full speed");
    let m = pipeline::replay(Kind::Mti, &file, expected)?;
    let b = pipeline::replay(Kind::Iox, &file, expected)?;
    if m.received != expected || m.missed != 0 {
        return Err(BenchError::ReplayLost {
            received: m.received,
            expected,
            missed: m.missed,
        });
    }
    if b.received != expected || b.missed != 0 {
        return Err(BenchError::BareReplayLost {
            received: b.received,
            expected,
        });
    }
    let rate = |r: &pipeline::Replay| (r.received.saturating_sub(1)) as f64 / r.span_s.max(1e-9);
    out.add(
        "replay_throughput",
        rate(&m),
        "samples/s",
        "iox2_two_hops_lossless",
        rate(&b),
    );
    out.add(
        "replay_wall",
        m.wall_s,
        "s",
        "iox2_two_hops_lossless",
        b.wall_s,
    );
    out.add(
        "replay_received",
        m.received as f64,
        "samples",
        "recorded",
        expected as f64,
    );
    Ok(())
}
