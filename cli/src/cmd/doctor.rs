//! `mti doctor [--root DIR] [--port PATH] [--json]`: checks what a real device needs (port,
//! permissions and group, ModemManager, kernel module, the converter's latency timer) and
//! prints the fix for each problem; exits with an error when there is one.

use crate::common::Common;
use anyhow::{Result, bail};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `mti doctor`.
#[derive(Debug, Args)]
pub struct DoctorArgs {
    /// The filesystem root the checks read `sys`, `dev`, `proc` and `etc` under (another one
    /// than `/` for a fake tree or a mounted image).
    #[arg(long, default_value = "/")]
    root: PathBuf,
    /// Check only this port (`/dev/ttyUSB0`).
    #[arg(long)]
    port: Option<String>,
    /// One JSON object per finding: check, problem (null when it passed), message, fix.
    #[arg(long)]
    json: bool,
    /// Also ask each port's device what it is (GoToConfig, device id, product code): it is
    /// left in its config state, so stop a driver that uses the port first.
    #[arg(long)]
    probe: bool,
}

/// Whether the device on `path` answers, as a finding.
fn probe(path: &str) -> mti_doctor::Finding {
    use mti_driver::device::{Connection, port};
    let answer = Connection::open(path, port::PROBE_BAUDS[0])
        .and_then(|mut c| c.identify().map(|id| (id, c.baud())));
    match answer {
        Ok(((id, product), baud)) => mti_doctor::Finding {
            check: "answers",
            problem: None,
            message: format!("{path}: device {id} ({product}) answers at {baud} Bd"),
            fix: String::new(),
        },
        Err(e) => mti_doctor::Finding {
            check: "answers",
            problem: Some(mti_doctor::Problem::NoAnswer {
                port: path.to_owned(),
                error: e.to_string(),
            }),
            message: format!("{path}: {e}"),
            fix: format!(
                "check that the device is powered and its cable seated; that no other program \
                 holds the port (`fuser -v {path}`: stop a running mti-driver first); and, on \
                 a converter, that it is an Xsens cable (RS-232 or RS-422 as the device)"
            ),
        },
    }
}

/// Runs `mti doctor`.
pub fn run(_common: &Common, args: DoctorArgs) -> Result<()> {
    let mut findings = mti_doctor::diagnose(&args.root, args.port.as_deref());
    if args.probe {
        let ports: Vec<String> = match &args.port {
            Some(p) => vec![p.clone()],
            None => mti_doctor::xsens_ports(&args.root)
                .into_iter()
                .map(|p| format!("/dev/{}", p.name))
                .collect(),
        };
        let probed: Vec<mti_doctor::Finding> = ports.iter().map(|p| probe(p)).collect();
        // a port given by path that sysfs does not list as USB (a pty, an on-board UART) is
        // fine once the device on it answers
        if args.port.is_some() && probed.iter().all(|f| f.problem.is_none()) {
            findings.retain(|f| f.problem != Some(mti_doctor::Problem::NoDevice));
        }
        findings.extend(probed);
    }
    for f in &findings {
        if args.json {
            let line = serde_json::json!({
                "check": f.check,
                "problem": f.problem.as_ref().map(|p| format!("{p:?}")),
                "message": f.message,
                "fix": f.fix,
            });
            println!("{line}");
        } else {
            println!("{f}");
        }
    }
    let problems = findings.iter().filter(|f| f.problem.is_some()).count();
    if problems > 0 {
        bail!("{problems} problem(s) found under {}", args.root.display());
    }
    Ok(())
}
