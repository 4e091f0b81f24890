//! What the package installs (issue 17): the udev rule parses as udev reads rules and sets
//! what `mti doctor` checks for; the systemd units pass `systemd-analyze verify` with the real
//! `mti` binary at the path the units name.

use anyhow::{Context, Result, bail, ensure};
use mti_tests::bin;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// One `KEY{attr} OP "value"` of a rule.
#[derive(Debug, PartialEq)]
struct Term {
    key: String,
    attr: Option<String>,
    op: String,
    value: String,
}

/// Splits a rule line into its terms as udev does: comma-separated `KEY[{attr}] OP "value"`.
fn parse_rule(line: &str) -> Result<Vec<Term>> {
    let mut terms = Vec::new();
    let mut rest = line.trim();
    while !rest.is_empty() {
        let key_end = rest
            .find(|c: char| !(c.is_ascii_uppercase() || c == '_'))
            .context("a key")?;
        let key = rest[..key_end].to_owned();
        ensure!(!key.is_empty(), "empty key at `{rest}`");
        rest = &rest[key_end..];
        let attr = if let Some(r) = rest.strip_prefix('{') {
            let end = r.find('}').context("an attribute's closing brace")?;
            let a = r[..end].to_owned();
            rest = &r[end + 1..];
            Some(a)
        } else {
            None
        };
        let op = ["==", "!=", "+=", "-=", ":=", "="]
            .into_iter()
            .find(|op| rest.starts_with(op))
            .with_context(|| format!("an operator after {key}"))?;
        rest = rest[op.len()..].trim_start();
        let r = rest
            .strip_prefix('"')
            .with_context(|| format!("a quoted value for {key}"))?;
        let end = r.find('"').context("a value's closing quote")?;
        terms.push(Term {
            key,
            attr,
            op: op.to_owned(),
            value: r[..end].to_owned(),
        });
        rest = r[end + 1..].trim_start();
        if let Some(r) = rest.strip_prefix(',') {
            rest = r.trim_start();
        } else {
            ensure!(rest.is_empty(), "junk after a term: `{rest}`");
        }
    }
    Ok(terms)
}

/// Checks a term's key and operator against udev(7).
fn check_term(t: &Term) -> Result<()> {
    const MATCH_ONLY: [&str; 9] = [
        "ACTION",
        "DEVPATH",
        "KERNEL",
        "KERNELS",
        "SUBSYSTEM",
        "SUBSYSTEMS",
        "DRIVER",
        "DRIVERS",
        "ATTRS",
    ];
    const ASSIGN_ONLY: [&str; 5] = ["GROUP", "MODE", "OWNER", "SYMLINK", "RUN"];
    const BOTH: [&str; 3] = ["ENV", "ATTR", "TAG"];
    let matching = matches!(t.op.as_str(), "==" | "!=");
    let known = MATCH_ONLY.contains(&t.key.as_str())
        || ASSIGN_ONLY.contains(&t.key.as_str())
        || BOTH.contains(&t.key.as_str());
    ensure!(known, "unknown key {}", t.key);
    ensure!(
        !MATCH_ONLY.contains(&t.key.as_str()) || matching,
        "{} can only be matched, not assigned",
        t.key
    );
    ensure!(
        !ASSIGN_ONLY.contains(&t.key.as_str()) || !matching,
        "{} can only be assigned",
        t.key
    );
    let needs_attr = matches!(t.key.as_str(), "ATTR" | "ATTRS" | "ENV");
    ensure!(
        needs_attr == t.attr.is_some(),
        "{}: attribute {:?}",
        t.key,
        t.attr
    );
    if t.key == "MODE" {
        ensure!(
            u32::from_str_radix(&t.value, 8).is_ok() && t.value.len() == 4,
            "MODE {}",
            t.value
        );
    }
    if t.attr.as_deref() == Some("idVendor") || t.attr.as_deref() == Some("idProduct") {
        for v in t.value.split('|') {
            ensure!(
                v.len() == 4 && v.bytes().all(|b| b.is_ascii_hexdigit()),
                "{} {}",
                t.key,
                t.value
            );
        }
    }
    Ok(())
}

#[test]
fn the_udev_rule_parses_and_sets_what_the_doctor_checks() -> Result<()> {
    let path = repo().join("packaging/udev/99-mti-shm.rules");
    let text = std::fs::read_to_string(&path).with_context(|| path.display().to_string())?;
    let mut rules = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let body = line.trim();
        // Commented rules are checked too: a user uncomments them.
        let body = body
            .strip_prefix('#')
            .filter(|b| b.starts_with("ACTION"))
            .unwrap_or(body);
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        let terms = parse_rule(body).with_context(|| format!("line {}: {line}", n + 1))?;
        for t in &terms {
            check_term(t).with_context(|| format!("line {}", n + 1))?;
        }
        let matches = terms
            .iter()
            .filter(|t| matches!(t.op.as_str(), "==" | "!="))
            .count();
        ensure!(
            matches > 0 && matches < terms.len(),
            "line {}: a rule needs a match and an assignment",
            n + 1
        );
        rules.push(terms);
    }
    ensure!(rules.len() >= 4, "{} rules", rules.len());
    let has = |key: &str, attr: Option<&str>, value: &str| {
        rules
            .iter()
            .flatten()
            .any(|t| t.key == key && t.attr.as_deref() == attr && t.value == value && t.op != "==")
    };
    ensure!(
        has("ENV", Some("ID_MM_DEVICE_IGNORE"), "1"),
        "ModemManager ignore"
    );
    ensure!(
        has("GROUP", None, "dialout") && has("MODE", None, "0660"),
        "group access"
    );
    ensure!(has("ATTR", Some("latency_timer"), "1"), "latency timer");
    ensure!(
        rules
            .iter()
            .flatten()
            .any(|t| t.key == "SYMLINK" && t.value.contains("ID_SERIAL_SHORT")),
        "a stable name per serial number"
    );
    ensure!(
        rules
            .iter()
            .flatten()
            .any(|t| t.attr.as_deref() == Some("idVendor") && t.value == "2639"),
        "Xsens' vendor id"
    );
    // A broken line is refused.
    ensure!(parse_rule(r#"SUBSYSTEM=="tty", GROUP=dialout"#).is_err());
    ensure!(check_term(&parse_rule(r#"ACTION="add""#)?[0]).is_err());
    // Where udevadm can verify rules (systemd 254 and later), it must agree.
    if let Ok(out) = Command::new("udevadm").args(["verify", "--help"]).output() // text-ok: a system tool's exit status
        && out.status.success()
    {
        let v = Command::new("udevadm").arg("verify").arg(&path).output()?;
        ensure!(
            v.status.success(),
            "udevadm verify: {}",
            String::from_utf8_lossy(&v.stderr)
        );
    }
    Ok(())
}

/// `systemd-analyze verify` of `unit` (installed in a root of its own as `name`, beside the
/// host's own units and the real `mti` binary at `/usr/bin/mti`); its complaints.
fn verify_unit(unit: &Path, name: &str, instance: &str) -> Result<String> {
    let root = tempfile::tempdir()?;
    let r = root.path();
    std::fs::create_dir_all(r.join("usr/bin"))?;
    std::fs::create_dir_all(r.join("etc/systemd/system"))?;
    std::fs::create_dir_all(r.join("usr/lib/systemd"))?;
    let units = Path::new("/usr/lib/systemd/system");
    let copy = Command::new("cp")
        .arg("-r")
        .arg(units)
        .arg(r.join("usr/lib/systemd/"))
        .status()?;
    ensure!(copy.success(), "copying the host's units");
    std::fs::copy(bin("mti"), r.join("usr/bin/mti"))?;
    std::fs::copy(unit, r.join("etc/systemd/system").join(name))?;
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(format!("--root={}", r.display()))
        .arg(instance)
        .output()?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    if !out.status.success() {
        bail!("systemd-analyze verify {instance}: {stderr}");
    }
    Ok(stderr)
}

#[test]
fn the_systemd_units_pass_systemd_analyze_verify() -> Result<()> {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("systemd-analyze is not installed here: the units are not verified");
        return Ok(());
    }
    let dir = repo().join("packaging/systemd");
    let complaints = verify_unit(
        &dir.join("mti@.service"),
        "mti@.service",
        "mti@alice.service",
    )?;
    ensure!(complaints.trim().is_empty(), "mti@.service: {complaints}");
    // The user unit, verified as a system unit of the same content (a user manager cannot
    // start here).
    let complaints = verify_unit(&dir.join("user/mti.service"), "mti.service", "mti.service")?;
    ensure!(
        complaints.trim().is_empty(),
        "user/mti.service: {complaints}"
    );
    // A unit with a mistake is caught.
    let bad = tempfile::NamedTempFile::new()?;
    let text = std::fs::read_to_string(dir.join("mti@.service"))?.replace("Restart=", "Restrt=");
    std::fs::write(bad.path(), text)?;
    let complaints = verify_unit(bad.path(), "mti@.service", "mti@alice.service")?;
    ensure!(
        complaints.contains("Restrt"),
        "a misspelt key is reported: {complaints}"
    );
    Ok(())
}
