//! Library-first binaries (issue 15, acceptance line 2): the `main.rs` of every binary of the
//! workspace (as `cargo metadata` lists the bin targets) is at most 120 lines; it parses the
//! command line and calls a library, which holds the work (`mti_driver::cmd`,
//! `mti_filter::cmd`; the driver loop runs in-process in `driver/tests/driver_loop.rs`).

use std::path::{Path, PathBuf};
use std::process::Command;

/// Lines a `main.rs` may have.
const MAX_LINES: usize = 120;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// The source file of every bin target of the workspace's packages.
fn bin_sources() -> Vec<PathBuf> {
    let out = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--no-deps",
            "--format-version",
            "1",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .expect("running cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata JSON");
    let mut v: Vec<PathBuf> = meta["packages"]
        .as_array()
        .into_iter()
        .flatten()
        .flat_map(|p| p["targets"].as_array().into_iter().flatten())
        .filter(|t| {
            t["kind"]
                .as_array()
                .is_some_and(|k| k.iter().any(|k| k == "bin"))
        })
        .filter_map(|t| t["src_path"].as_str().map(PathBuf::from))
        .collect();
    v.sort();
    v
}

#[test]
fn every_main_rs_is_at_most_120_lines() {
    let root = root();
    let mains: Vec<PathBuf> = bin_sources()
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|n| n == "main.rs"))
        .collect();
    // mti-driver, mti-filter, mti, mti-bridge at least
    assert!(mains.len() >= 4, "bin targets: {mains:?}");
    let mut long = Vec::new();
    for path in &mains {
        let rel = path.strip_prefix(&root).unwrap_or(path);
        let text = std::fs::read_to_string(path).expect("reading a main.rs");
        let lines = text.lines().count();
        eprintln!("{}: {lines} lines", rel.display());
        if lines > MAX_LINES {
            long.push(format!("{}: {lines} lines", rel.display()));
        }
    }
    assert!(
        long.is_empty(),
        "main.rs over {MAX_LINES} lines (move the work into the library): {long:#?}"
    );
}
