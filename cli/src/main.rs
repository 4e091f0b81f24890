//! `mti`: the operator's tool for mti-shm (the developer tooling, bench and soak, is `mti-dev`
//! in `mti-devtools`).

mod allan;
mod cmd;
mod common;
mod eval;

use clap::{Parser, Subcommand};
use common::Common;

/// Launch, inspect and measure the mti-shm pipeline (driver → filter → clients).
#[derive(Debug, Parser)]
#[command(name = "mti", version, about)]
struct Cli {
    #[command(flatten)]
    common: Common,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Start mti-driver and mti-filter, restart a child that dies, show a live status line.
    Up(cmd::up::UpArgs),
    /// Print samples of a live topic.
    Echo(cmd::echo::EchoArgs),
    /// Measure a live topic's rate, gaps and latency.
    Hz(cmd::hz::HzArgs),
    /// Score every filter against the simulator's truth (the paper's tables).
    Eval(cmd::eval::EvalArgs),
    /// Record the live topics (and imu) into an MCAP file.
    Record(cmd::record::RecordArgs),
    /// Check this host's set-up for a serial MTi (port, permissions, ModemManager, module,
    /// latency timer, udev rule) and whether the device answers; print the fix for each problem.
    Doctor(cmd::doctor::DoctorArgs),
    /// Allan deviation of a static recording: noise terms per axis, plot, filter config.
    Allan(cmd::allan::AllanArgs),
    /// Serve the live topics to Foxglove (its WebSocket protocol) until Ctrl-C.
    View(cmd::view::ViewArgs),
}

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.common.verbosity());
    let result = match cli.command {
        Command::Up(a) => cmd::up::run(&cli.common, a),
        Command::Echo(a) => cmd::echo::run(&cli.common, a),
        Command::Hz(a) => cmd::hz::run(&cli.common, a),
        Command::Eval(a) => cmd::eval::run(&cli.common, a),
        Command::Record(a) => cmd::record::run(&cli.common, a),
        Command::Allan(a) => cmd::allan::run(&cli.common, a),
        Command::Doctor(a) => cmd::doctor::run(&cli.common, a),
        Command::View(a) => cmd::view::run(&cli.common, a),
    };
    mti_logging::exit_code("mti", result)
}
