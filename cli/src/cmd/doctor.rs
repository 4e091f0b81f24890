//! `mti doctor [--port PATH] [--root DIR] [--json]`: checks this host's set-up for a serial
//! MTi (device, kernel module, node, permissions, ModemManager, latency timer, udev rule,
//! stable names) and whether the device answers; each problem with its fix.

use crate::common::Common;
use anyhow::{Result, bail};
use clap::Args;
use mti_driver::device::doctor::{self, Finding, Status, User};
use std::path::PathBuf;

/// Arguments of `mti doctor`.
#[derive(Debug, Args)]
pub(crate) struct DoctorArgs {
    /// The port to check (default: every Xsens USB port found).
    #[arg(long)]
    port: Option<String>,
    /// Baud rate to ask the device at first (default: probe the usual rates).
    #[arg(long)]
    baud: Option<u32>,
    /// Read sysfs, /dev, /proc and /etc under this folder instead of `/` (a copy or a test
    /// tree); the device is then asked only on an explicit --port.
    #[arg(long, default_value = "/")]
    root: PathBuf,
    /// Check the access of this user (from the root's /etc/passwd and /etc/group) instead of
    /// the caller's, e.g. `sudo mti doctor --user alice`.
    #[arg(long)]
    user: Option<String>,
    /// Do not talk to the device.
    #[arg(long)]
    no_probe: bool,
    /// One JSON object per finding and line: check, status, port, what, fix.
    #[arg(long)]
    json: bool,
}

/// Runs `mti doctor`; fails (exit status 1) when a finding is a problem.
pub(crate) fn run(_common: &Common, args: DoctorArgs) -> Result<()> {
    let user = match &args.user {
        Some(name) => match User::named(&args.root, name) {
            Some(u) => u,
            None => bail!(
                "--user {name}: no such user in {}",
                args.root.join("etc/passwd").display()
            ),
        },
        None => User::current(),
    };
    let (mut findings, openable) = doctor::examine(&args.root, &user, args.port.as_deref());
    let real_root = args.root == std::path::Path::new("/");
    if !args.no_probe {
        let ask: Vec<String> = match &args.port {
            Some(p) if openable.contains(p) => vec![p.clone()],
            Some(_) => Vec::new(),
            None if real_root => openable,
            None => Vec::new(),
        };
        findings.extend(ask.iter().map(|p| doctor::probe(p, args.baud)));
    }
    if args.json {
        for f in &findings {
            println!("{}", serde_json::to_string(f)?);
        }
    } else {
        print_findings(&findings);
    }
    let problems = findings
        .iter()
        .filter(|f| f.status == Status::Problem)
        .count();
    if problems > 0 {
        bail!("{problems} problem(s) found");
    }
    Ok(())
}

fn print_findings(findings: &[Finding]) {
    for f in findings {
        let mark = match f.status {
            Status::Ok => "ok     ",
            Status::Warn => "WARN   ",
            Status::Problem => "PROBLEM",
        };
        let check = serde_json::to_value(f.check)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        println!("{mark} {check:<14} {}", f.what);
        if let Some(fix) = &f.fix {
            println!("        fix: {fix}");
        }
    }
}
