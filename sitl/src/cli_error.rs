//! One-line command-line errors: clap's first line without its usage block (that is for `--help`).

/// The first non-empty line of a clap error, without the `error: ` prefix.
pub fn one_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text
        .lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("invalid arguments");
    first.trim_start_matches("error: ").to_string()
}
