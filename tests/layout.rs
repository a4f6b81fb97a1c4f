//! The layout's rules, checked on the sources: every file under 600 lines; each top-level
//! module uses only modules of its own or an earlier stage; the pure stages use no runtime; and
//! no two files import each other through a circle (a folder's `mod.rs` declaring its own
//! children is not counted as an import); only the companion's `cmd` names the simulator or the
//! test equipment, and the shared crate names neither side.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const MAX_LINES: usize = 600;

/// Stages of the companion, in data-flow order.
const COMPANION: &[(&str, u32)] = &[
    ("frames", 0),
    ("link", 1),
    ("estimation", 2),
    ("planning", 3),
    ("control", 4),
    ("config", 5),
    ("flight", 6),
    ("replay", 6),
    ("plots", 7),
    ("cmd", 8),
    ("main", 9),
    ("lib", 9),
];

/// Layers of the simulator, bottom up.
const SIMULATOR: &[(&str, u32)] = &[
    ("physics", 1),
    ("autopilot", 2),
    ("vehicle", 3),
    ("server", 4),
    ("bench", 5),
    ("cli", 5),
    ("main", 6),
    ("lib", 6),
];

/// What a pure stage must not name.
const RUNTIME: &[&str] = &[
    "tokio::",
    "Instant::now",
    "SystemTime",
    "std::net",
    "std::fs",
    "link::connection",
    "link::Link",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).expect("source folder").flatten().collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file relative to `src`: `flight/mod.rs` -> [flight], `flight/fly.rs` ->
/// [flight, fly], `main.rs` -> [main].
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let last = parts.pop().unwrap_or_default();
    let stem = last.trim_end_matches(".rs").to_string();
    if stem != "mod" {
        parts.push(stem);
    }
    parts
}

/// The code of a file without its test module (tests may reach anywhere) and comments; a test
/// module kept in a file of its own (`tests.rs`, `*_tests.rs`) has none.
fn code(file: &Path) -> String {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    if stem == "tests" || stem.ends_with("_tests") {
        return String::new();
    }
    let text = std::fs::read_to_string(file).expect("readable source");
    let body = text.split("#[cfg(test)]").next().unwrap_or("");
    body.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Module paths named as `crate::a::b...` (and the items of `crate::{a, b}` groups).
fn crate_paths(code: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + 7..];
        let path: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
            .collect();
        let segs: Vec<String> = path.split("::").filter(|s| !s.is_empty()).map(String::from).collect();
        if !segs.is_empty() {
            out.push(segs);
        } else if let Some(group) = rest.strip_prefix('{') {
            let group: String = group.chars().take_while(|c| *c != '}').collect();
            for item in group.split(',') {
                let segs: Vec<String> = item
                    .trim()
                    .split("::")
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty() && s != "self")
                    .collect();
                if !segs.is_empty() {
                    out.push(segs);
                }
            }
        }
    }
    out
}

/// The longest prefix of `path` that is a module (file) of the crate.
fn resolve(modules: &BTreeSet<Vec<String>>, path: &[String]) -> Option<Vec<String>> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|p| modules.contains(p))
}

/// Crates a module may name only from the listed top-level modules (none: nowhere).
const GUARDED: &[(&str, &[&str])] = &[("wind_sitl", &["cmd"]), ("wind_testkit", &["cmd"])];

/// Whether `code` names the crate `krate` as a whole word (`krate::...`, `use krate;`).
fn names_crate(code: &str, krate: &str) -> bool {
    code.match_indices(krate).any(|(i, _)| {
        let before = code[..i].chars().next_back();
        let after = code[i + krate.len()..].chars().next();
        !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
            && !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
    })
}

fn check_crate(src: &Path, ranks: &[(&str, u32)], pure: &[&str]) -> Vec<String> {
    check_crate_guarded(src, ranks, pure, &[])
}

fn check_crate_guarded(src: &Path, ranks: &[(&str, u32)], pure: &[&str], guarded: &[(&str, &[&str])]) -> Vec<String> {
    let rank: BTreeMap<&str, u32> = ranks.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(src, f)).collect();
    let mut problems = Vec::new();
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for f in &files {
        let lines = std::fs::read_to_string(f).map(|t| t.lines().count()).unwrap_or(0);
        if lines > MAX_LINES {
            problems.push(format!("{}: {lines} lines (over {MAX_LINES})", f.display()));
        }
        let me = module_of(src, f);
        let top = me.first().cloned().unwrap_or_default();
        let Some(&my_rank) = rank.get(top.as_str()) else {
            problems.push(format!("{}: top-level module `{top}` has no stage", f.display()));
            continue;
        };
        let body = code(f);
        for (krate, allowed) in guarded {
            if !allowed.contains(&top.as_str()) && names_crate(&body, krate) {
                problems.push(format!(
                    "{}: `{top}` names `{krate}`, which only {allowed:?} may use",
                    f.display()
                ));
            }
        }
        if pure.contains(&top.as_str()) {
            for word in RUNTIME {
                if body.contains(word) {
                    problems.push(format!("{}: pure stage `{top}` names `{word}`", f.display()));
                }
            }
        }
        for p in crate_paths(&body) {
            let Some(target) = resolve(&modules, &p) else { continue };
            let their = target.first().cloned().unwrap_or_default();
            if let Some(&r) = rank.get(their.as_str())
                && r > my_rank
            {
                problems.push(format!(
                    "{}: `{top}` (stage {my_rank}) uses `crate::{}` of the later stage `{their}` ({r})",
                    f.display(),
                    p.join("::")
                ));
            }
            // A folder's mod.rs naming its own children is declaration, not a dependency.
            let is_child = target.len() > me.len() && target[..me.len()] == me[..];
            if target != me && !is_child {
                edges.entry(me.clone()).or_default().insert(target);
            }
        }
    }
    // Circles: depth-first search with colours.
    fn visit(
        n: &Vec<String>,
        edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        colour: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
        problems: &mut Vec<String>,
    ) {
        colour.insert(n.clone(), 1);
        stack.push(n.clone());
        for m in edges.get(n).into_iter().flatten() {
            match colour.get(m).copied().unwrap_or(0) {
                0 => visit(m, edges, colour, stack, problems),
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap_or(0);
                    let circle: Vec<String> = stack[at..].iter().map(|s| s.join("::")).collect();
                    problems.push(format!("import circle: {} -> {}", circle.join(" -> "), m.join("::")));
                }
                _ => {}
            }
        }
        stack.pop();
        colour.insert(n.clone(), 2);
    }
    let mut colour = BTreeMap::new();
    for n in edges.keys() {
        if colour.get(n).copied().unwrap_or(0) == 0 {
            visit(n, &edges, &mut colour, &mut Vec::new(), &mut problems);
        }
    }
    problems
}

#[test]
fn companion_stages_import_only_earlier_stages() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let problems = check_crate_guarded(&src, COMPANION, &["estimation", "planning", "control"], GUARDED);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn simulator_layers_import_only_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("sitl/src");
    let problems = check_crate(&src, SIMULATOR, &["physics"]);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_checker_sees_a_later_stage_and_a_circle() {
    let dir = std::env::temp_dir().join(format!("wd-layout-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("link")).expect("temp dir");
    std::fs::write(dir.join("link/mod.rs"), "pub mod a;\npub mod b;\n").expect("write");
    std::fs::write(dir.join("link/a.rs"), "use crate::link::b::X;\nuse crate::flight::Y;\n").expect("write");
    std::fs::write(dir.join("link/b.rs"), "use crate::link::a::Z;\n").expect("write");
    std::fs::write(dir.join("flight.rs"), "pub struct Y;\n").expect("write");
    let problems = check_crate(&dir, COMPANION, &[]);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        problems.iter().any(|p| p.contains("later stage `flight`")),
        "{problems:?}"
    );
    assert!(problems.iter().any(|p| p.contains("import circle")), "{problems:?}");
}

#[test]
fn the_shared_crate_names_neither_side() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("common/src");
    let ranks: Vec<(&str, u32)> = ["config_file", "framing", "frames", "world", "cli", "lib"]
        .iter()
        .map(|m| (*m, 0))
        .collect();
    let sides: &[(&str, &[&str])] = &[("wind_sitl", &[]), ("wind_driver", &[]), ("wind_testkit", &[])];
    // The loaders read the file they are named; framing and frames are pure.
    let problems = check_crate_guarded(&src, &ranks, &["framing", "frames"], sides);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_checker_sees_a_simulator_import_outside_cmd() {
    let dir = std::env::temp_dir().join(format!("wd-layout-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("link")).expect("temp dir");
    std::fs::create_dir_all(dir.join("cmd")).expect("temp dir");
    std::fs::write(dir.join("link/mod.rs"), "pub mod connection;\n").expect("write");
    // A planted import in the link layer, and one in a comment that must not count.
    std::fs::write(
        dir.join("link/connection.rs"),
        "// wind_sitl::server is not used here\nuse wind_sitl::server::link::encode;\n",
    )
    .expect("write");
    std::fs::write(
        dir.join("cmd/mod.rs"),
        "use wind_sitl::vehicle::SimVehicle;\nuse wind_testkit::relay;\n",
    )
    .expect("write");
    std::fs::write(dir.join("frames.rs"), "pub fn wind_sitl_free() {}\n").expect("write");
    let problems = check_crate_guarded(&dir, COMPANION, &[], GUARDED);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].contains("connection.rs") && problems[0].contains("`wind_sitl`"),
        "{problems:?}"
    );
}
