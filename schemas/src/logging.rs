//! Logging setup shared by every binary: `tracing` to stderr, filtered by `RUST_LOG` or by
//! the `-v`/`-q` count, with iceoryx2's own log routed into the same subscriber.

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber. `verbosity` 0 is `info`, 1 `debug`, 2+ `trace`, −1 `warn`,
/// −2 or less `error`; `RUST_LOG`, when set, wins. iceoryx2's log level follows, so its
/// messages reach `tracing` at the same threshold.
pub fn init(verbosity: i8) {
    let level = match verbosity {
        i8::MIN..=-2 => "error",
        -1 => "warn",
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(level));
    use iceoryx2::prelude::LogLevel;
    // With RUST_LOG set, let the EnvFilter decide; otherwise match the verbosity.
    let iox_level = if std::env::var_os("RUST_LOG").is_some() {
        LogLevel::Trace
    } else {
        match verbosity {
            i8::MIN..=-1 => LogLevel::Error,
            0 => LogLevel::Warn,
            1 => LogLevel::Debug,
            _ => LogLevel::Trace,
        }
    };
    iceoryx2::prelude::set_log_level(iox_level);
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(true)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// Turns a binary's result into its exit status: success, or the error (with its causes,
/// `{:#}`) logged and printed as `<program>: error: …` with a failure status.
pub fn exit_code<E: std::fmt::Display>(
    program: &str,
    result: Result<(), E>,
) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("{program}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
