//! `mti-driver`: publishes raw MTi-10 samples into shared memory. The command line and what
//! each command does are in the library ([`mti_driver::cmd`]).

use mti_driver::cmd::{Cli, run};

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-driver") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_logging::exit_code::<Box<dyn std::error::Error + Send + Sync>>(
        "mti-driver",
        run(cli).map_err(Into::into),
    )
}
