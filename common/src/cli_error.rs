//! What the binaries print: one-line command-line errors (clap's first line without its usage
//! block, that is for `--help`), and whether their log may be coloured.

/// The first non-empty line of a clap error, without the `error: ` prefix.
pub fn one_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text
        .lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("invalid arguments");
    first.trim_start_matches("error: ").to_string()
}

/// Colour the log only on a terminal, and never when `NO_COLOR` is set to anything non-empty
/// (no-color.org): a log written to a file, a pipe or journald stays plain text.
pub fn log_colour() -> bool {
    use std::io::IsTerminal;
    let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
    !no_color && std::io::stderr().is_terminal()
}
