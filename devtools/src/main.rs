//! `mti-dev`: the developer tooling of mti-shm (bench, soak). The commands are in the library
//! ([`mti_devtools::bench`], [`mti_devtools::soak`]).

use clap::{Parser, Subcommand};
use mti_devtools::{bench, soak};
use mti_logging::Common;

/// Measure the mti-shm pipeline against baselines, and soak it with faults.
#[derive(Debug, Parser)]
#[command(name = "mti-dev", version, about)]
struct Cli {
    #[command(flatten)]
    common: Common,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Measure latency, throughput, CPU and per-stage costs, each beside a baseline.
    Bench(bench::BenchArgs),
    /// Run the serial pipeline for a long time with faults; report loss, restarts, latency, memory.
    Soak(soak::SoakArgs),
    /// One process of a `mti-dev bench` baseline pipeline (internal).
    #[command(hide = true)]
    BenchRole(bench::roles::RoleArgs),
}

/// What a command failed with: the library's typed error of that command (`BenchError`,
/// `SoakError`, `RoleError`), boxed for [`mti_logging::exit_code`].
type Failure = Box<dyn std::error::Error + Send + Sync>;

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-dev") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.common.verbosity());
    let result: Result<(), Failure> = match cli.command {
        Command::Bench(a) => bench::run(&cli.common, a).map_err(Failure::from),
        Command::Soak(a) => soak::run(&cli.common, a).map_err(Failure::from),
        Command::BenchRole(a) => bench::roles::run(&cli.common, a).map_err(Failure::from),
    };
    mti_logging::exit_code("mti-dev", result)
}
