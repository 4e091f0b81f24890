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
}

/// Runs `mti doctor`.
pub fn run(_common: &Common, args: DoctorArgs) -> Result<()> {
    let findings = mti_doctor::diagnose(&args.root, args.port.as_deref());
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
