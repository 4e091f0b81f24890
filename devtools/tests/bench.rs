//! `mti-dev bench --quick --json` runs end to end (real mti-driver and mti-filter beside `mti-dev`,
//! the baseline processes, isolated iceoryx2 instances) and reports every figure, finite and
//! positive, with nothing lost in the replay, and leaves no iceoryx2 files behind.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Every figure `mti-dev bench` reports (names are stable: BENCHMARKS.md lists them).
fn expected_names() -> Vec<String> {
    let mut v: Vec<String> = ["none", "kf", "shakf", "arkf", "msharkf"]
        .iter()
        .map(|a| format!("filter_update_{a}"))
        .collect();
    v.extend(
        [
            "xbus_decode",
            "allan_oadev_1h_6axes",
            "allan_analysis_1h_6axes",
            "replay_throughput",
            "replay_wall",
            "replay_received",
        ]
        .map(String::from),
    );
    for mode in ["event", "busy"] {
        for stat in ["p50", "p99", "p999", "max"] {
            v.push(format!("latency_{mode}_{stat}"));
            v.push(format!("latency_{mode}_vs_uds_{stat}"));
        }
        for stat in ["p50", "p99"] {
            v.push(format!("hop_driver_filter_{mode}_{stat}"));
            v.push(format!("hop_filter_client_{mode}_{stat}"));
        }
    }
    for stat in ["p50", "p99"] {
        v.push(format!("bridge_added_latency_{stat}"));
        v.push(format!("bridge_e2e_latency_{stat}"));
    }
    for what in [
        "bridge_missed",
        "bridge_received",
        "bridge_rate",
        "zenoh_missed",
    ] {
        v.push(format!("{what}_2000hz"));
    }
    for hz in [100, 2000] {
        for what in ["cpu", "rss"] {
            for p in ["driver", "filter"] {
                v.push(format!("{what}_{p}_{hz}hz"));
            }
        }
    }
    v
}

/// Generous bounds on ratios (value / baseline_value) that CI enforces: a regression past one
/// of them fails the test; no absolute times are checked here (the budgets themselves are
/// checked on the reference machine, see BENCHMARKS.md). Wide enough for debug builds and a
/// machine loaded by other builds.
const RATIO_BOUNDS: &[(&str, f64, f64)] = &[
    ("latency_event_p50", 0.0, 4.0),
    ("latency_busy_p50", 0.0, 20.0),
    ("replay_throughput", 0.05, f64::INFINITY),
    ("replay_received", 1.0, 1.0),
    ("cpu_driver_100hz", 0.0, 10.0),
    ("cpu_filter_100hz", 0.0, 10.0),
    ("rss_driver_100hz", 0.0, 5.0),
    ("rss_filter_100hz", 0.0, 5.0),
    ("filter_update_msharkf", 0.0, 1000.0),
    ("xbus_decode", 0.001, f64::INFINITY),
    ("allan_oadev_1h_6axes", 0.0, 20.0),
];

fn bench_prefix_files(pid: u32) -> Vec<String> {
    let prefix = format!("mtib{pid}x");
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn bench_quick_reports_every_figure() {
    let mti = Path::new(env!("CARGO_BIN_EXE_mti-dev"));
    let dir = mti.parent().expect("target dir");
    for sibling in ["mti-driver", "mti-filter"] {
        assert!(
            dir.join(sibling).exists(),
            "{sibling} must be built beside {} (cargo build -p mti-driver -p mti-filter, or cargo test --workspace)",
            mti.display()
        );
    }
    let child = Command::new(mti)
        .args(["bench", "--quick", "--json", "-q"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mti starts");
    let pid = child.id();
    let out = child.wait_with_output().expect("mti runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mti-dev bench failed: {stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut figures = BTreeMap::new();
    for line in stdout.lines() {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
        for key in [
            "name",
            "value",
            "unit",
            "baseline",
            "baseline_value",
            "ratio",
        ] {
            assert!(v.get(key).is_some(), "{key} missing in {line}");
        }
        let name = v["name"].as_str().expect("name is a string").to_owned();
        assert!(
            figures.insert(name.clone(), v).is_none(),
            "{name} reported twice"
        );
    }
    for name in expected_names() {
        let f = figures
            .get(&name)
            .unwrap_or_else(|| panic!("{name} missing; got {:?}", figures.keys()));
        if name.contains("_missed_") {
            // Counts of lost samples: zero is the good value, and their ratio may be 0/0.
            for key in ["value", "baseline_value"] {
                let x = f[key].as_f64().unwrap_or(f64::NAN);
                assert!(x.is_finite() && x >= 0.0, "{name}.{key} = {x}: {f}");
            }
            continue;
        }
        for key in ["value", "baseline_value", "ratio"] {
            let x = f[key].as_f64().unwrap_or(f64::NAN);
            assert!(x.is_finite() && x > 0.0, "{name}.{key} = {x}: {f}");
        }
    }
    assert_eq!(
        figures.len(),
        expected_names().len(),
        "unexpected figures: {:?}",
        figures.keys()
    );
    for (name, lo, hi) in RATIO_BOUNDS {
        let r = figures[*name]["ratio"].as_f64().unwrap_or(f64::NAN);
        assert!(
            r >= *lo && r <= *hi,
            "{name}: ratio {r} outside the bound [{lo}, {hi}]: {}",
            figures[*name]
        );
    }
    let received = &figures["replay_received"];
    assert_eq!(
        received["value"], received["baseline_value"],
        "the replay lost samples: {received}"
    );
    assert_eq!(received["ratio"].as_f64(), Some(1.0));
    assert!(
        bench_prefix_files(pid).is_empty(),
        "iceoryx2 files left in /dev/shm: {:?}",
        bench_prefix_files(pid)
    );
    let leftover: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&format!("mti-bench-{pid}-")))
                .collect()
        })
        .unwrap_or_default();
    assert!(leftover.is_empty(), "folders left: {leftover:?}");
}
