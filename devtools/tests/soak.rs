//! `mti-dev soak --duration 20 --rate 2000 --json` end to end: the MTi-10 emulator with its
//! default faults (corruption, drops, deleted bytes, false preambles, garbage, 16 ms
//! bursts, an unplug at 8 s), `mti-driver --source serial` and `mti-filter` (beside `mti-dev`,
//! build them with `cargo build --workspace --bins`), the fast and the slow consumer. Checks
//! the summary's values, not just its shape: no unexplained loss, the fast consumer missed
//! nothing that was published, the slow one was told exactly what it lost, the driver's own counters agree with
//! the frame-by-frame ledger, the unplug happened and was explained, no restart, memory
//! figures present and plausible, nothing left in /dev/shm.

use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn u(v: &Value, path: &str) -> u64 {
    let mut x = v;
    for k in path.split('.') {
        x = &x[k];
    }
    x.as_u64()
        .unwrap_or_else(|| panic!("{path} is not a count: {x}"))
}

fn f(v: &Value, path: &str) -> f64 {
    let mut x = v;
    for k in path.split('.') {
        x = &x[k];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path} is not a number: {x}"))
}

#[test]
fn a_short_soak_explains_every_lost_frame_and_counts_exactly() {
    let mti = Path::new(env!("CARGO_BIN_EXE_mti-dev"));
    let child = Command::new(mti)
        .args([
            "soak",
            "--duration",
            "20",
            "--rate",
            "2000",
            "--interval",
            "5",
            "--json",
            "--seed",
            "11",
            // memory growth is judged by the 30-minute soak, not in 20 s
            "--rss-limit-mib",
            "64",
        ])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("starting mti-dev soak");
    let pid = child.id();
    let out = child.wait_with_output().expect("waiting for mti-dev soak");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}\n{stderr}")))
        .collect();
    let s = lines
        .last()
        .filter(|v| v["kind"] == "summary")
        .unwrap_or_else(|| panic!("no summary:\n{stdout}\n{stderr}"));
    eprintln!("{}", serde_json::to_string_pretty(s).unwrap_or_default());
    assert!(out.status.success(), "mti-dev soak failed:\n{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");

    // the intervals: one every 5 s, published growing
    let rows: Vec<&Value> = lines.iter().filter(|v| v["kind"] == "interval").collect();
    assert!(rows.len() >= 4, "{} interval rows", rows.len());
    for w in rows.windows(2) {
        assert!(u(w[1], "published") > u(w[0], "published"));
        assert!(f(w[1], "elapsed_s") > f(w[0], "elapsed_s"));
    }

    // nothing unexplained, whatever the source
    assert_eq!(u(s, "unexplained_loss"), 0);
    for k in [
        "frames",
        "unmatched_published",
        "counter_mismatch",
        "overflow",
        "fast_missed",
        "accounting",
    ] {
        assert_eq!(u(s, &format!("unexplained.{k}")), 0, "unexplained.{k}");
    }

    // one driver session, no restart
    assert_eq!(u(s, "restarts.driver"), 0);
    assert_eq!(u(s, "restarts.filter"), 0);
    assert_eq!(u(s, "sessions"), 1);

    // what was published: at 2000 Hz for 20 s less the unplug, as the driver counted it
    let published = u(s, "published");
    assert!(published > 15_000, "published {published}");
    assert_eq!(u(s, "driver_published"), published);
    assert_eq!(u(s, "ledger.matched"), published);

    // the fast consumer got every sample published on both topics; on `filtered` the only
    // gaps are raw samples the filter itself missed (its queue overflowed under load: it
    // counts them), and those samples were never published
    assert_eq!(u(s, "consumers.fast_raw.reported_missed"), 0);
    assert_eq!(u(s, "consumers.fast_raw.received"), published);
    let filter_missed = u(s, "filter_missed");
    assert_eq!(u(s, "filter_published") + filter_missed, published);
    assert_eq!(
        u(s, "consumers.fast_filtered.received"),
        u(s, "filter_published")
    );
    assert_eq!(
        u(s, "consumers.fast_filtered.reported_missed"),
        filter_missed
    );
    for t in ["fast_raw", "fast_filtered"] {
        assert_eq!(u(s, &format!("consumers.{t}.mismatch")), 0, "{t}");
    }
    // the slow consumer lost samples and was told exactly how many
    for t in ["slow_raw", "slow_filtered"] {
        let lost = u(s, &format!("consumers.{t}.true_loss"));
        assert!(lost > 0, "{t}: the slow consumer lost nothing");
        assert_eq!(u(s, &format!("consumers.{t}.reported_missed")), lost, "{t}");
        assert_eq!(u(s, &format!("consumers.{t}.client_missed")), lost, "{t}");
        assert_eq!(
            u(s, &format!("consumers.{t}.received")) + lost,
            published,
            "{t}"
        );
    }

    // faults were injected, and the driver's counters agree with the ledger
    for k in ["corrupted", "dropped", "unplugged"] {
        assert!(u(s, &format!("ledger.faulted.{k}")) > 0, "no {k} frames");
    }
    assert_eq!(u(s, "ledger.unexplained"), 0);
    assert_eq!(
        s["ledger"]["published_faulted"],
        serde_json::json!({}),
        "published frames that the emulator logged as lost"
    );
    assert_eq!(u(s, "ledger.consumer_gap"), 0);
    assert_eq!(
        u(s, "driver.lost_frames"),
        u(s, "ledger.lost_in_session"),
        "the driver's PacketCounter gaps vs the frames the emulator's log lacks"
    );
    assert!(u(s, "driver.bad_checksums") > 0);

    // the unplug happened, the driver reconnected, and its frames are explained
    assert!(u(s, "ledger.unplugs") >= 1);
    assert!(u(s, "driver.reconnects") >= 1);
    assert!(u(s, "ledger.explained.unplugged") > 1000);

    // latency of the fast consumer
    assert_eq!(u(s, "latency_us.n"), u(s, "filter_published"));
    let (p50, max) = (f(s, "latency_us.p50"), f(s, "latency_us.max"));
    assert!(p50 > 1.0 && p50 <= max, "p50 {p50} µs, max {max} µs");

    // memory figures of each process, plausible
    let rss = s["rss"].as_array().expect("rss is a list");
    for name in ["driver", "filter", "emulator", "mti"] {
        let r = rss
            .iter()
            .find(|r| r["process"] == name)
            .unwrap_or_else(|| panic!("no rss of {name}"));
        for k in ["warm_mib", "end_mib", "max_mib"] {
            let v = f(r, k);
            assert!((1.0..500.0).contains(&v), "{name} {k} {v} MiB");
        }
        assert!(f(r, "growth_mib").abs() < 64.0, "{name}");
    }
    for row in &rows {
        for name in ["driver", "filter", "emulator"] {
            let v = f(row, &format!("rss_mib.{name}"));
            assert!((1.0..500.0).contains(&v), "{name} {v} MiB");
        }
    }

    // nothing left behind
    let prefix = format!("mtib{pid}x");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    let dir = std::env::temp_dir().join(format!("mti-bench-{pid}-0"));
    assert!(!dir.exists(), "{} left", dir.display());
}
