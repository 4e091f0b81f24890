//! The process side shared by every binary (never linked by a library a client uses): [`init`]
//! sets up `tracing` to stderr, filtered by `RUST_LOG` or by the `-v`/`-q` count, with
//! iceoryx2's own log routed into the same subscriber; [`parse_cli`], [`usage_error`] and
//! [`exit_code`] turn command lines and results into one-line errors and exit statuses;
//! [`options`]: the options every `mti` and `mti-dev` command takes ([`Common`]) and the
//! Ctrl-C [`stop_flag`].

pub mod options;

pub use options::{Common, StopHandlerError, stop_flag};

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

/// Turns a binary's result into its exit status: success, or the error logged and printed as
/// one line, `<program>: error: <cause>: <its causes>` (see [`one_line`]), with a failure status.
pub fn exit_code<E: AsRef<dyn std::error::Error + Send + Sync + 'static>>(
    program: &str,
    result: Result<(), E>,
) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let cause = one_line(e.as_ref());
            tracing::error!("{cause}");
            eprintln!("{program}: error: {cause}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Parses the process's command line as `T` for the binary `program`. Help and version
/// requests (and the help shown when no command is given) are printed by clap, which exits;
/// a refused command line is reported by [`usage_error`] and its status returned as `Err`.
pub fn parse_cli<T: clap::Parser>(program: &str) -> Result<T, std::process::ExitCode> {
    match T::try_parse() {
        Ok(cli) => Ok(cli),
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => Err(usage_error(program, &e.render().to_string())),
    }
}

/// Reports a command line that clap refused, from clap's rendered message, as one line
/// `<program>: error: <what clap said> (see --help)` and returns clap's usage status (2). Help
/// and version requests are not errors; print those with clap's own `exit`.
pub fn usage_error(program: &str, rendered: &str) -> std::process::ExitCode {
    eprintln!("{program}: error: {} (see --help)", clap_cause(rendered));
    std::process::ExitCode::from(2)
}

/// The first block of clap's message (up to the first blank line or `Usage:`) on one line.
fn clap_cause(rendered: &str) -> String {
    let mut parts = Vec::new();
    for line in rendered.lines().map(str::trim) {
        if line.is_empty() {
            if parts.is_empty() {
                continue;
            }
            break;
        }
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        parts.push(line.strip_prefix("error: ").unwrap_or(line));
    }
    parts.join(" ")
}

/// An error and its chain of causes on one line, joined by `: `: a cause whose text the line
/// already holds (an error that prints its source, as many do) is not repeated, and line
/// breaks inside a message (a parser's excerpt) become spaces.
pub fn one_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = String::new();
    let mut next = Some(e);
    while let Some(err) = next {
        let text = err.to_string();
        let text = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        if !text.is_empty() && !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
        next = err.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug)]
    struct E(&'static str, Option<Box<E>>);
    impl std::fmt::Display for E {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }
    impl std::error::Error for E {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            self.1.as_deref().map(|e| e as _)
        }
    }

    #[test]
    fn clap_messages_fold_to_their_first_block() {
        let text = "error: the following required arguments were not provided:\n  --output <OUTPUT>\n\nUsage: x\n\nFor more information, try '--help'.\n";
        assert_eq!(
            super::clap_cause(text),
            "the following required arguments were not provided: --output <OUTPUT>"
        );
        let text = "error: unexpected argument '--bogus' found\n\n  tip: to pass '--bogus' as a value, use '-- --bogus'\n\nUsage: x\n";
        assert_eq!(
            super::clap_cause(text),
            "unexpected argument '--bogus' found"
        );
    }

    #[test]
    fn causes_join_on_one_line_without_repeats() {
        let inner = E("No such file (os error 2)", None);
        let mid = E(
            "cannot read x.toml: No such file (os error 2)",
            Some(Box::new(inner)),
        );
        let top = E("loading\n  the config ", Some(Box::new(mid)));
        assert_eq!(
            one_line(&top),
            "loading the config: cannot read x.toml: No such file (os error 2)"
        );
    }
}
