//! What the binaries share at their start: one-line command-line errors (clap's first line
//! without its usage block, that is for `--help`), and a log on standard error that is coloured
//! only on a terminal.

/// The first non-empty line of a clap error, without the `error: ` prefix.
pub fn one_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text
        .lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("invalid arguments");
    first.trim_start_matches("error: ").to_string()
}

/// Why the command line gave no command to run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Stop {
    /// A usage error, in one line, for the caller to print and exit 2.
    Error(String),
    /// Help or the version was printed: exit with this code (2 when no subcommand was given, so
    /// a script that forgot one does not read success).
    Printed(u8),
}

/// The parsed command line, or why there is nothing to run.
pub fn parse<C: clap::Parser>() -> Result<C, Stop> {
    match C::try_parse() {
        Ok(c) => Ok(c),
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            Err(Stop::Printed(2))
        }
        Err(e) if e.use_stderr() => Err(Stop::Error(one_line(&e))),
        Err(e) => {
            let _ = e.print();
            Err(Stop::Printed(0))
        }
    }
}

/// Colour the log only on a terminal, and never when `NO_COLOR` is set to anything non-empty
/// (no-color.org): a log written to a file, a pipe or journald stays plain text.
pub fn log_colour() -> bool {
    use std::io::IsTerminal;
    let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
    !no_color && std::io::stderr().is_terminal()
}

/// The log on standard error, at `RUST_LOG` or else `info`.
pub fn init_log() {
    init_log_at(0, 0);
}

/// The log level `-v` and `-q` give from `info`: each `-v` one more (`debug`, `trace`), each
/// `-q` one less (`warn`, `error`, `off`). `RUST_LOG`, when set, wins (`RUST_LOG=wind_driver=debug`).
pub fn log_level(verbose: u8, quiet: u8) -> &'static str {
    const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
    let i = (3 + i32::from(verbose) - i32::from(quiet)).clamp(0, 5) as usize;
    LEVELS[i]
}

/// `init_log` at the level of `verbose` and `quiet` (`log_level`).
pub fn init_log_at(verbose: u8, quiet: u8) {
    init_log_filtered(verbose, quiet, "");
}

/// `init_log_at`, with `quieter` (comma-separated `target=level` directives, e.g.
/// `wind_driver::flight=warn`) applied at the default level only: a command that flies many
/// flights keeps each flight's own lines out of its log unless `-v` asks for them.
pub fn init_log_filtered(verbose: u8, quiet: u8, quieter: &str) {
    let level = log_level(verbose, quiet);
    let directives = if verbose == 0 && quiet == 0 && !quieter.is_empty() {
        format!("{level},{quieter}")
    } else {
        level.to_string()
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(directives)),
        )
        .with_writer(std::io::stderr)
        .with_ansi(log_colour())
        .init();
}

#[cfg(test)]
mod log_tests {
    #[test]
    fn levels_follow_v_and_q() {
        assert_eq!(super::log_level(0, 0), "info");
        assert_eq!(
            (super::log_level(1, 0), super::log_level(2, 0), super::log_level(9, 0)),
            ("debug", "trace", "trace")
        );
        assert_eq!(
            (super::log_level(0, 1), super::log_level(0, 2), super::log_level(0, 9)),
            ("warn", "error", "off")
        );
    }
}
