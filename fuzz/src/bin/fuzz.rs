//! A seeded mutation fuzzer on stable Rust for the targets of `wind_fuzz`.
//!
//! ```sh
//! cargo run --release -p wind-driver-fuzz -- all --execs 10000000    # each target, JSON a line
//! cargo run --release -p wind-driver-fuzz -- frame --execs 1000000 --seed 7
//! cargo run --release -p wind-driver-fuzz -- --write-seeds           # regenerate fuzz/corpus
//! ```
//!
//! Each execution takes a corpus entry, applies 1-8 random mutations (bit flips, random and
//! boundary bytes, inserted and deleted runs, splices with another entry, dictionary tokens) and
//! runs the target under `catch_unwind`. A panic or a broken property is a crash: the input is
//! written to `fuzz/crashes/`. A watchdog ends the run if one execution takes over 10 s (a
//! hang). A counting allocator reports the largest single allocation and the peak of live
//! memory, and stops the run at any allocation over 1 GiB (unbounded), saving the input.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use wind_fuzz::seeds;
use wind_fuzz::{TARGETS, run};

struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);

/// One allocation above this is unbounded: the input that asked is saved and the run stops.
const ALLOC_LIMIT: usize = 1 << 30;
static CURRENT: Mutex<(String, Vec<u8>)> = Mutex::new((String::new(), Vec::new()));

fn oversized(size: usize) -> ! {
    let (target, input) = CURRENT.lock().map(|c| c.clone()).unwrap_or_default();
    let p = save_crash(&target, "alloc", &input);
    eprintln!(
        "{target}: an allocation of {size} bytes (unbounded); input in {}",
        p.display()
    );
    std::process::exit(4);
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if l.size() > ALLOC_LIMIT {
            oversized(l.size());
        }
        let live = LIVE.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Tokens the text targets are built of, and boundary values for the binary ones.
const TOKENS: [&[u8]; 22] = [
    b"=",
    b"[",
    b"]",
    b"[[waypoint]]",
    b"\"",
    b"\n",
    b",",
    b"nan",
    b"inf",
    b"-inf",
    b"1e308",
    b"-1e309",
    b"0",
    b"-1",
    b"4294967296",
    b"true",
    b"[[box]]",
    b"[bounds]",
    b"{",
    b"}",
    b"\xfd",
    b"\xfe",
];
const BOUNDARY: [u8; 8] = [0, 1, 0x7f, 0x80, 0xff, 0xfd, 0xfe, 0x55];

fn mutate(rng: &mut StdRng, corpus: &[Vec<u8>], input: &mut Vec<u8>) {
    for _ in 0..rng.random_range(1..=8) {
        let n = input.len();
        match rng.random_range(0..8) {
            0 if n > 0 => {
                let i = rng.random_range(0..n);
                input[i] ^= 1 << rng.random_range(0..8);
            }
            1 if n > 0 => {
                let i = rng.random_range(0..n);
                input[i] = if rng.random_bool(0.5) {
                    rng.random()
                } else {
                    BOUNDARY[rng.random_range(0..BOUNDARY.len())]
                };
            }
            2 => {
                let at = rng.random_range(0..=n);
                let k = rng.random_range(1..=16);
                let bytes: Vec<u8> = (0..k).map(|_| rng.random()).collect();
                input.splice(at..at, bytes);
            }
            3 if n > 0 => {
                let a = rng.random_range(0..n);
                let b = (a + rng.random_range(1..=32)).min(n);
                input.drain(a..b);
            }
            4 if n > 0 => {
                // Repeat a run (a length field's worth of trouble).
                let a = rng.random_range(0..n);
                let b = (a + rng.random_range(1..=64)).min(n);
                let run = input[a..b].to_vec();
                input.splice(b..b, run);
            }
            5 => {
                let other = &corpus[rng.random_range(0..corpus.len())];
                if !other.is_empty() {
                    let a = rng.random_range(0..other.len());
                    let b = (a + rng.random_range(1..=128)).min(other.len());
                    let at = rng.random_range(0..=n);
                    input.splice(at..at, other[a..b].iter().copied());
                }
            }
            6 => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                let at = rng.random_range(0..=n);
                input.splice(at..at, t.iter().copied());
            }
            _ if n >= 4 => {
                // A 32-bit field set to a boundary float or integer.
                let at = rng.random_range(0..n - 3);
                let v: [u8; 4] = match rng.random_range(0..4) {
                    0 => f32::NAN.to_le_bytes(),
                    1 => f32::INFINITY.to_le_bytes(),
                    2 => f32::MAX.to_le_bytes(),
                    _ => u32::MAX.to_le_bytes(),
                };
                input[at..at + 4].copy_from_slice(&v);
            }
            _ => {}
        }
        input.truncate(1 << 16);
    }
}

fn load_corpus(dir: &Path) -> std::io::Result<Vec<Vec<u8>>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    files.iter().map(std::fs::read).collect()
}

fn fuzz(target: &str, execs: u64, seed: u64, corpus_root: &Path) -> Result<serde_json::Value, String> {
    let corpus = load_corpus(&corpus_root.join(target)).map_err(|e| format!("corpus of {target}: {e}"))?;
    if corpus.is_empty() {
        return Err(format!("corpus of {target} is empty"));
    }
    let started_ms = Arc::new(AtomicU64::new(0));
    let t0 = Instant::now();
    {
        let (started_ms, target) = (started_ms.clone(), target.to_string());
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_secs(1));
                let s = started_ms.load(Ordering::Relaxed);
                let now = t0.elapsed().as_millis() as u64;
                if s > 0 && now.saturating_sub(s) > 10_000 {
                    let input = CURRENT.lock().map(|c| c.1.clone()).unwrap_or_default();
                    let p = save_crash(&target, "hang", &input);
                    eprintln!("{target}: an execution hangs (> 10 s); input in {}", p.display());
                    std::process::exit(3);
                }
            }
        });
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut crashes, mut broken, mut max_exec) = (0u64, 0u64, Duration::ZERO);
    let live_before = LIVE.load(Ordering::Relaxed);
    PEAK.store(live_before, Ordering::Relaxed);
    LARGEST.store(0, Ordering::Relaxed);
    let start = Instant::now();
    let mut input = Vec::new();
    for _ in 0..execs {
        input.clear();
        input.extend_from_slice(&corpus[rng.random_range(0..corpus.len())]);
        mutate(&mut rng, &corpus, &mut input);
        if let Ok(mut c) = CURRENT.lock() {
            if c.0 != target {
                c.0 = target.to_string();
            }
            c.1.clone_from(&input);
        }
        started_ms.store(t0.elapsed().as_millis() as u64 + 1, Ordering::Relaxed);
        let t = Instant::now();
        let r = std::panic::catch_unwind(|| run(target, &input));
        max_exec = max_exec.max(t.elapsed());
        started_ms.store(0, Ordering::Relaxed);
        match r {
            Ok(Ok(())) => {}
            Ok(Err(why)) => {
                broken += 1;
                let p = save_crash(target, "property", &input);
                eprintln!("{target}: {why}; input in {}", p.display());
            }
            Err(_) => {
                crashes += 1;
                let p = save_crash(target, "panic", &input);
                eprintln!("{target}: panic; input in {}", p.display());
            }
        }
    }
    let secs = start.elapsed().as_secs_f64();
    Ok(serde_json::json!({
        "target": target,
        "execs": execs,
        "seed": seed,
        "corpus": corpus.len(),
        "seconds": (secs * 10.0).round() / 10.0,
        "execs_per_s": (execs as f64 / secs).round(),
        "crashes": crashes,
        "property_failures": broken,
        "hangs": 0,
        "max_exec_ms": max_exec.as_secs_f64() * 1e3,
        "largest_alloc_bytes": LARGEST.load(Ordering::Relaxed),
        "peak_live_bytes_over_start": PEAK.load(Ordering::Relaxed).saturating_sub(live_before),
        "live_bytes_after_over_start": LIVE.load(Ordering::Relaxed).saturating_sub(live_before) as i64,
    }))
}

fn save_crash(target: &str, kind: &str, input: &[u8]) -> PathBuf {
    let dir = Path::new("fuzz/crashes");
    let _ = std::fs::create_dir_all(dir);
    let h = input.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3)
    });
    let p = dir.join(format!("{target}-{kind}-{h:016x}.bin"));
    let _ = std::fs::write(&p, input);
    p
}

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let corpus = PathBuf::from(flag("--corpus").unwrap_or_else(|| "fuzz/corpus".into()));
    if args.iter().any(|a| a == "--write-seeds") {
        return match seeds::write(&corpus) {
            Ok(n) => {
                println!("wrote {n} seed files under {}", corpus.display());
                std::process::ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("--write-seeds: {e}");
                std::process::ExitCode::from(1)
            }
        };
    }
    let parse = |name: &str, default: u64| match flag(name) {
        None => Ok(default),
        Some(v) => v.parse::<u64>().map_err(|e| format!("{name} {v}: {e}")),
    };
    let (execs, seed) = match (parse("--execs", 10_000_000), parse("--seed", 1)) {
        (Ok(e), Ok(s)) => (e, s),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("{e}");
            return std::process::ExitCode::from(2);
        }
    };
    let which = args.first().map(String::as_str).unwrap_or("all");
    let targets: Vec<&str> = if which == "all" { TARGETS.to_vec() } else { vec![which] };
    if let Some(bad) = targets.iter().find(|t| !TARGETS.contains(t)) {
        eprintln!("no fuzz target `{bad}` ({}, all)", TARGETS.join(", "));
        return std::process::ExitCode::from(2);
    }
    // Panics are expected findings: keep their messages short.
    std::panic::set_hook(Box::new(|i| eprintln!("panic: {i}")));
    let mut failed = false;
    for t in targets {
        match fuzz(t, execs, seed, &corpus) {
            Ok(v) => {
                failed |= v["crashes"] != 0 || v["property_failures"] != 0;
                println!("{v}");
            }
            Err(e) => {
                eprintln!("{e}");
                return std::process::ExitCode::from(2);
            }
        }
    }
    if failed {
        std::process::ExitCode::from(1)
    } else {
        std::process::ExitCode::SUCCESS
    }
}
