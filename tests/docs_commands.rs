//! Every `wind-driver` and `wind-sitl` command the README and `docs/` show in a shell block
//! parses: a renamed or removed flag breaks this test, not a user following the docs. Parsing
//! only (nothing runs): `cargo run --release -- ARGS` and `wind-driver ARGS` lines, `cargo run
//! --release -p wind-driver-sitl -- ARGS` and `wind-sitl ARGS` ones, with their `\`
//! continuations, leading `VAR=value` settings and trailing `# comments` taken off.

use clap::Parser;
use wind_driver::cmd::cli::Cli;

/// Which program a documented command runs.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Program {
    Companion,
    Simulator,
}

impl Program {
    fn name(self) -> &'static str {
        match self {
            Program::Companion => "wind-driver",
            Program::Simulator => "wind-sitl",
        }
    }

    fn parse(self, args: &[String]) -> Result<(), clap::Error> {
        let argv = std::iter::once(self.name().to_string()).chain(args.iter().cloned());
        match self {
            Program::Companion => Cli::try_parse_from(argv).map(|_| ()),
            Program::Simulator => wind_sitl::cli::Cli::try_parse_from(argv).map(|_| ()),
        }
    }
}

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Split a shell line into words: blanks separate, '...' and "..." quote, `#` after a blank
/// starts a comment.
fn words(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut any) = (Vec::new(), String::new(), None, false);
    let mut prev_blank = true;
    for ch in line.chars() {
        match (quote, ch) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, '\'' | '"') => {
                quote = Some(ch);
                any = true;
            }
            (None, '#') if prev_blank => break,
            (None, c) if c.is_whitespace() => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            (None, c) => cur.push(c),
        }
        prev_blank = ch.is_whitespace();
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The commands of the shell blocks of `text`: (line number, program, arguments).
fn commands(text: &str) -> Vec<(usize, Program, Vec<String>)> {
    let mut out = Vec::new();
    // Inside a fence: whether it is a shell block (a bare fence counts as one).
    let mut fence: Option<bool> = None;
    let mut pending: Option<(usize, String)> = None;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with("```") {
            fence = match fence {
                Some(_) => None,
                None => Some(t == "```" || t.starts_with("```sh") || t.starts_with("```bash")),
            };
            continue;
        }
        if fence != Some(true) {
            continue;
        }
        let (n, joined) = match pending.take() {
            Some((n, mut acc)) => {
                acc.push(' ');
                acc.push_str(t);
                (n, acc)
            }
            None => (i + 1, t.to_string()),
        };
        if let Some(head) = joined.strip_suffix('\\') {
            pending = Some((n, head.to_string()));
            continue;
        }
        let mut w = words(&joined);
        // Settings before the command: `RUST_LOG=... wind-driver ...`.
        while w.first().is_some_and(|x| x.contains('=') && !x.starts_with('-')) {
            w.remove(0);
        }
        let sitl: Vec<String> = ["cargo", "run", "--release", "-p", "wind-driver-sitl", "--"]
            .map(String::from)
            .to_vec();
        let (program, args) = if w.starts_with(&["cargo".into(), "run".into(), "--release".into(), "--".into()]) {
            (Program::Companion, w[4..].to_vec())
        } else if w.first().is_some_and(|x| x == "wind-driver") {
            (Program::Companion, w[1..].to_vec())
        } else if w.starts_with(&sitl) {
            (Program::Simulator, w[sitl.len()..].to_vec())
        } else if w.first().is_some_and(|x| x == "wind-sitl") {
            (Program::Simulator, w[1..].to_vec())
        } else {
            continue;
        };
        out.push((n, program, args));
    }
    out
}

#[test]
fn every_documented_command_parses() {
    let mut files = vec![root().join("README.md")];
    let mut docs: Vec<_> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    let (mut checked, mut simulator, mut failed) = (0, 0, Vec::new());
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (line, program, args) in commands(&text) {
            checked += 1;
            simulator += usize::from(program == Program::Simulator);
            if let Err(e) = program.parse(&args) {
                use clap::error::ErrorKind::*;
                if !matches!(e.kind(), DisplayHelp | DisplayVersion) {
                    let name = f.strip_prefix(root()).unwrap_or(f).display().to_string();
                    let first = e.to_string().lines().next().unwrap_or_default().to_string();
                    failed.push(format!("{name}:{line}: {} {}: {first}", program.name(), args.join(" ")));
                }
            }
        }
    }
    println!("{checked} documented commands parsed, {simulator} of them the simulator's");
    assert!(checked >= 30, "only {checked} commands found: the extraction broke");
    assert!(
        simulator >= 5,
        "only {simulator} simulator commands found: the extraction broke"
    );
    assert!(
        failed.is_empty(),
        "{} of {checked} do not parse:\n{}",
        failed.len(),
        failed.join("\n")
    );
}

#[test]
fn the_shell_splitter_keeps_quotes_and_drops_comments() {
    assert_eq!(
        words("demo --wind 'const:0,5,0' --out \"a b\"  # the demo"),
        ["demo", "--wind", "const:0,5,0", "--out", "a b"]
    );
    assert_eq!(
        words("fly --connect udpin:0.0.0.0:14540#x"),
        ["fly", "--connect", "udpin:0.0.0.0:14540#x"]
    );
    let block = "```sh\nRUST_LOG=debug cargo run --release -- demo \\\n    --seed 3\nls\n\
                 cargo run --release -p wind-driver-sitl -- --speed 10\n```\n";
    assert_eq!(
        commands(block),
        [
            (
                2,
                Program::Companion,
                vec!["demo".to_string(), "--seed".into(), "3".into()]
            ),
            (5, Program::Simulator, vec!["--speed".to_string(), "10".into()])
        ]
    );
    // A command after a non-shell block is still found.
    let after_toml = "```toml\na = 1\n```\n\n```sh\ncargo run --release -- demo\n```\n";
    assert_eq!(
        commands(after_toml),
        [(6, Program::Companion, vec!["demo".to_string()])]
    );
    // A simulator flag the companion does not have is refused by the companion's parser.
    assert!(Program::Companion.parse(&["--sysid".into(), "2".into()]).is_err());
    assert!(Program::Simulator.parse(&["--sysid".into(), "2".into()]).is_ok());
}
