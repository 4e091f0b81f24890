//! `mti-emulator`: an Xsens MTi-10 on a pseudo-terminal. The command line and what it does
//! are in the library ([`mti_emulator::cmd`]).

use mti_emulator::cmd::{Cli, run};

fn main() -> std::process::ExitCode {
    let cli: Cli = match mti_logging::parse_cli("mti-emulator") {
        Ok(cli) => cli,
        Err(status) => return status,
    };
    mti_logging::init(cli.verbose as i8 - cli.quiet as i8);
    mti_logging::exit_code::<Box<dyn std::error::Error + Send + Sync>>(
        "mti-emulator",
        run(cli).map_err(Into::into),
    )
}
