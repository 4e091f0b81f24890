//! `mti-bridge`: one device's topics between hosts over zenoh, and as ROS 2 topics.

use clap::Parser;
use mti_bridge::app::Settings;
use mti_bridge::config::Role;
use mti_config::ConfigFile;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Carries a device's raw, filtered and device-information topics between the local iceoryx2
/// instance and zenoh: `export` (to zenoh, also as ROS 2 topics) or `import` (from zenoh);
/// with `[view] enabled` it also serves them to Foxglove.
#[derive(Debug, Parser)]
#[command(name = "mti-bridge", version, about)]
struct Cli {
    /// The configuration file (TOML; sections [bridge], [view], [transport], [client], [driver]).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Device name: the topics are mti/<device>/raw, …/filtered and …/device.
    #[arg(long, default_value = mti_schemas::names::DEFAULT_DEVICE)]
    device: String,
    /// Direction, overriding `[bridge] role`.
    #[arg(long)]
    role: Option<Role>,
    /// zenoh endpoint to connect to (repeatable), overriding `[bridge] connect`.
    #[arg(long)]
    connect: Vec<String>,
    /// zenoh endpoint to listen on (repeatable), overriding `[bridge] listen`.
    #[arg(long)]
    listen: Vec<String>,
    /// More log output (-v debug, -vv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Less log output.
    #[arg(short, long, action = clap::ArgAction::Count)]
    quiet: u8,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// The bare zenoh baseline of `mti-dev bench` (publisher or subscriber, same payload).
    #[command(hide = true)]
    BenchZenoh {
        /// `pub` or `sub`.
        role: BenchRole,
        /// Samples to send or receive.
        #[arg(long)]
        count: u64,
        /// Publisher rate, Hz.
        #[arg(long, default_value_t = 2000.0)]
        rate: f64,
        /// Subscriber: where to write the results (JSON).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum BenchRole {
    Pub,
    Sub,
}

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-bridge") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_logging::exit_code("mti-bridge", run(cli))
}

/// What the command failed with: any of the libraries' typed errors, or a message naming the
/// option at fault.
type Failure = Box<dyn std::error::Error + Send + Sync>;

fn run(cli: Cli) -> Result<(), Failure> {
    let mut s = Settings::load(&ConfigFile::load(cli.config.as_deref())?)?;
    if let Some(role) = cli.role {
        s.bridge.role = role;
    }
    if !cli.connect.is_empty() {
        s.bridge.connect = cli.connect;
    }
    if !cli.listen.is_empty() {
        s.bridge.listen = cli.listen;
    }
    s.validate()?;
    if let Some(Command::BenchZenoh {
        role,
        count,
        rate,
        out,
    }) = cli.command
    {
        mti_schemas::config::check_range("command line", "--rate", rate, 1.0, 100_000.0)?;
        return match role {
            BenchRole::Pub => Ok(mti_bridge::bench::publish(&s.bridge, rate, count)?),
            BenchRole::Sub => {
                let out = out.ok_or("bench-zenoh sub needs --out FILE")?;
                mti_bridge::bench::subscribe(&s.bridge, count, &out)?;
                Ok(())
            }
        };
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .map_err(|e| format!("installing the Ctrl-C / SIGTERM handler: {e}"))?;
    mti_bridge::app::run(&s, &cli.device, &stop)?;
    Ok(())
}
