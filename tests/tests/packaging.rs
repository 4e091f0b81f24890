//! Installing as a system service (issue 17): the Debian package metadata lists the three
//! binaries, the udev rule and the systemd units; the units pass `systemd-analyze verify`
//! where it exists; the udev rule passes `udevadm verify` where it exists, and a syntax check
//! everywhere.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

fn deb_assets() -> Vec<(String, String)> {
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
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let cli = meta["packages"]
        .as_array()
        .and_then(|p| p.iter().find(|p| p["name"] == "mti-cli"))
        .expect("the mti-cli package")
        .clone();
    cli["metadata"]["deb"]["assets"]
        .as_array()
        .expect("[package.metadata.deb] assets in cli/Cargo.toml")
        .iter()
        .map(|a| {
            (
                a[0].as_str().unwrap_or_default().to_owned(),
                a[1].as_str().unwrap_or_default().to_owned(),
            )
        })
        .collect()
}

#[test]
fn the_package_lists_the_binaries_the_udev_rule_and_the_units() {
    let assets = deb_assets();
    let has = |src: &str, dest: &str| assets.iter().any(|(s, d)| s == src && d.starts_with(dest));
    for bin in ["mti", "mti-driver", "mti-filter"] {
        assert!(
            has(&format!("target/release/{bin}"), "usr/bin/"),
            "{bin} not in {assets:?}"
        );
    }
    assert!(has(
        "../packaging/udev/60-mti-shm.rules",
        "usr/lib/udev/rules.d/"
    ));
    assert!(has(
        "../packaging/systemd/mti@.service",
        "usr/lib/systemd/system/"
    ));
    assert!(has(
        "../packaging/systemd/mti-user.service",
        "usr/lib/systemd/user/mti.service"
    ));
    assert!(has("../mti.toml", "etc/mti/mti.toml"));
    // every file that is not a build output exists
    for (src, _) in &assets {
        if !src.starts_with("target/") {
            let p = root().join("cli").join(src);
            assert!(p.is_file(), "{} missing", p.display());
        }
    }
}

/// The units with `/usr/bin/<binary>` pointed at the freshly built binaries (they are not
/// installed here), in a temporary folder.
fn units_for_verify(dir: &Path) -> Vec<PathBuf> {
    let bins = mti_tests::bin("");
    let mut out = Vec::new();
    for (file, instance) in [
        ("mti@.service", "mti@root.service"),
        ("mti-user.service", "mti.service"),
    ] {
        let text = std::fs::read_to_string(root().join("packaging/systemd").join(file))
            .expect("unit file");
        assert!(
            text.contains("ExecStart=/usr/bin/mti up --config "),
            "{file}"
        );
        let text = text.replace("/usr/bin/mti", &bins.join("mti").display().to_string());
        let template = dir.join(if file == "mti-user.service" {
            "mti.service"
        } else {
            file
        });
        std::fs::write(&template, text).expect("write unit");
        out.push(dir.join(instance));
    }
    out
}

#[test]
fn the_units_pass_systemd_analyze_verify() {
    let Ok(version) = Command::new("systemd-analyze").arg("--version").output() else {
        eprintln!("systemd-analyze is not installed here: only the syntax was read");
        return;
    };
    assert!(version.status.success());
    let dir = tempfile::tempdir().expect("tempdir");
    for unit in units_for_verify(dir.path()) {
        let out = Command::new("systemd-analyze")
            .arg("verify")
            .arg(&unit)
            .output()
            .expect("systemd-analyze runs");
        let text = String::from_utf8_lossy(&out.stderr).into_owned()
            + &String::from_utf8_lossy(&out.stdout);
        // in a container without systemd as PID 1 some targets of the default dependencies
        // are missing; anything about our unit's own lines is a failure
        let ours: Vec<&str> = text
            .lines()
            .filter(|l| !l.contains("sysinit.target") && !l.contains("Failed to create"))
            .filter(|l| !l.trim().is_empty())
            .collect();
        assert!(ours.is_empty(), "{}: {text}", unit.display());
    }
}

/// Keys udev knows, for the syntax check.
const UDEV_MATCH: &[&str] = &[
    "ACTION",
    "SUBSYSTEM",
    "SUBSYSTEMS",
    "KERNEL",
    "DRIVER",
    "DRIVERS",
    "ATTR",
    "ATTRS",
    "ENV",
];
const UDEV_ASSIGN: &[&str] = &[
    "GROUP", "MODE", "OWNER", "SYMLINK", "ENV", "ATTR", "TAG", "RUN",
];

#[test]
fn the_udev_rule_is_well_formed() {
    let rule = root().join("packaging/udev/60-mti-shm.rules");
    let text = std::fs::read_to_string(&rule).expect("the rule file");
    let mut rules = 0;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        rules += 1;
        let mut matches = 0;
        let mut assigns = 0;
        for part in line.split(", ") {
            let (key, op, value) = ["==", "!=", "+=", ":=", "="]
                .iter()
                .find_map(|op| part.split_once(op).map(|(k, v)| (k, *op, v)))
                .unwrap_or_else(|| panic!("line {}: no operator in `{part}`", n + 1));
            let base = key.split('{').next().unwrap_or(key);
            if key.contains('{') {
                assert!(key.ends_with('}'), "line {}: `{key}`", n + 1);
            }
            assert!(
                value.len() >= 2 && value.starts_with('"') && value.ends_with('"'),
                "line {}: value of {key} not quoted: {value}",
                n + 1
            );
            if op == "==" || op == "!=" {
                assert!(
                    UDEV_MATCH.contains(&base),
                    "line {}: unknown match key {key}",
                    n + 1
                );
                matches += 1;
            } else {
                assert!(
                    UDEV_ASSIGN.contains(&base),
                    "line {}: unknown assignment {key}",
                    n + 1
                );
                assigns += 1;
            }
        }
        assert!(matches > 0 && assigns > 0, "line {}: `{line}`", n + 1);
    }
    assert_eq!(rules, 4, "the rule's four lines");
    for needle in [
        "ATTRS{idVendor}==\"2639\"",
        "ATTRS{idVendor}==\"0403\"",
        "GROUP=\"dialout\"",
        "ENV{ID_MM_DEVICE_IGNORE}=\"1\"",
        "ATTR{latency_timer}=\"1\"",
        "SYMLINK+=\"xsens/mti-$attr{serial}\"",
    ] {
        assert!(text.contains(needle), "the rule lacks {needle}");
    }
    // `udevadm verify` exists from systemd 254 on (Debian 12 ships 252)
    let has_verify = Command::new("udevadm")
        .args(["verify", "--help"])
        .output()
        .is_ok_and(|o| o.status.success());
    if has_verify {
        let out = Command::new("udevadm")
            .arg("verify")
            .arg(&rule)
            .output()
            .expect("udevadm runs");
        assert!(
            out.status.success(),
            "udevadm verify: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
