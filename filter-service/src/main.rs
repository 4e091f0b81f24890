//! `mti-filter`: the filter service, subscribing `raw` and publishing `filtered`. The command
//! line and what it does are in the library ([`mti_filter::cmd`]).

use mti_filter::cmd::{Cli, run};

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-filter") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_logging::exit_code::<Box<dyn std::error::Error + Send + Sync>>(
        "mti-filter",
        run(cli).map_err(Into::into),
    )
}
