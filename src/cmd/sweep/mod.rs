//! `wind-driver sweep SPEC.toml --out DIR`: many seeded flights from one spec, on this machine's
//! cores or as one shard of a batch job (Slurm array, Kubernetes Indexed Job), and
//! `wind-driver sweep merge DIR...` to join the shards. Every flight is `demo --lockstep`: the same
//! code, deterministic per seed, so a merged table equals the single-process one byte for byte.
//!
//! Files: `DIR/runs.csv` (one row per flight, sorted by index), `DIR/sweep.json` (the spec's
//! fingerprint, the grid's size and the shard), and once the grid is whole, `DIR/summary.csv`
//! and `DIR/summary.png`. A shard K of N writes `DIR/shard-K-of-N/` instead.

pub mod flights;
pub mod spec;
mod summary;

use super::fail;
use flights::Row;
use spec::{Shard, Spec};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    merge: Option<SweepCommand>,
    /// The sweep's spec (see config/sweeps/): the axes whose every combination is one flight.
    spec: Option<PathBuf>,
    /// Where the table, the summary and the figure go.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Fly shard K of N (K from 0): the flights whose index is K modulo N. Without it, a Slurm
    /// array task (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT) or a Kubernetes Indexed Job
    /// (JOB_COMPLETION_INDEX of JOB_COMPLETIONS) flies its own shard; otherwise the whole grid.
    #[arg(long)]
    shard: Option<String>,
    /// Flights in the air at once (default: the machine's cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Print the grid's size and this shard's share, fly nothing.
    #[arg(long)]
    dry_run: bool,
}

#[derive(clap::Subcommand)]
enum SweepCommand {
    /// Join shards (their folders, or a folder holding shard-K-of-N folders) into one table,
    /// with the summary and the figure; refuses shards of other specs and a grid with holes.
    Merge {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where the merged table goes (default: the first folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// The log directives a sweep adds at the default level: each flight's own lines (phases,
/// replans, the simulator's notices) stay out unless `-v` asks for them.
pub const QUIETER_LOG: &str = "wind_driver::flight=warn,wind_driver::link=warn,wind_sitl=warn";

/// What `sweep.json` records.
#[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
struct Meta {
    spec: String,
    fingerprint: String,
    flights: usize,
    shard: String,
}

pub fn run(a: Args) -> ExitCode {
    match a.merge {
        Some(SweepCommand::Merge { dirs, out }) => {
            let out = out.unwrap_or_else(|| dirs[0].clone());
            match merge(&dirs, &out) {
                Ok(code) => code,
                Err(e) => fail(e, 2),
            }
        }
        None => {
            let Some(spec) = a.spec.clone() else {
                return fail("sweep: give a spec (config/sweeps/*.toml) or `sweep merge DIR...`", 2);
            };
            sweep(&spec, &a)
        }
    }
}

fn which_shard(a: &Args) -> Result<Shard, String> {
    match &a.shard {
        Some(s) => Shard::parse(s),
        None => Ok(Shard::from_env(|k| std::env::var(k).ok())?.unwrap_or(Shard::WHOLE)),
    }
}

fn sweep(spec_path: &Path, a: &Args) -> ExitCode {
    let spec = match Spec::load(spec_path) {
        Ok(s) => s,
        Err(e) => return fail(e, 2),
    };
    let shard = match which_shard(a) {
        Ok(s) => s,
        Err(e) => return fail(e, 2),
    };
    let jobs = match a.jobs {
        Some(0) => return fail("--jobs 0: give at least 1", 2),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let dir = if shard == Shard::WHOLE {
        a.out.clone()
    } else {
        a.out.join(format!("shard-{}-of-{}", shard.k, shard.n))
    };
    let mine = (0..spec.flights()).filter(|i| shard.holds(*i)).count();
    if a.dry_run {
        println!(
            "{} flights in the grid; shard {}/{} flies {mine}, into {}",
            spec.flights(),
            shard.k,
            shard.n,
            dir.display()
        );
        return ExitCode::SUCCESS;
    }
    match fly_shard(&spec, spec_path, shard, jobs, &dir, mine) {
        Ok(code) => code,
        Err(e) => fail(e, 1),
    }
}

fn meta_of(spec: &Spec, spec_path: &Path, shard: Shard) -> Meta {
    Meta {
        spec: spec_path.display().to_string(),
        fingerprint: spec.fingerprint.clone(),
        flights: spec.flights(),
        shard: format!("{}/{}", shard.k, shard.n),
    }
}

fn read_meta(dir: &Path) -> Result<Option<Meta>, String> {
    let p = dir.join("sweep.json");
    if !p.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| format!("{}: {e}", p.display()))
}

fn fly_shard(
    spec: &Spec,
    spec_path: &Path,
    shard: Shard,
    jobs: usize,
    dir: &Path,
    mine: usize,
) -> Result<ExitCode, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("--out {}: {e}", dir.display()))?;
    let meta = meta_of(spec, spec_path, shard);
    if let Some(old) = read_meta(dir)? {
        // Resuming: only the same spec (text and files) and the same shard may add to a table.
        if (old.fingerprint.as_str(), old.shard.as_str()) != (meta.fingerprint.as_str(), meta.shard.as_str()) {
            return Err(format!(
                "{}: holds shard {} of spec {} ({}), not shard {} of this one ({}): use another --out",
                dir.display(),
                old.shard,
                old.spec,
                old.fingerprint,
                meta.shard,
                meta.fingerprint
            ));
        }
    }
    let text = serde_json::to_string_pretty(&meta).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("sweep.json"), text + "\n").map_err(|e| format!("{}: {e}", dir.display()))?;
    let runs = dir.join("runs.csv");
    let cols = flights::header(&spec.metrics);
    let (_, done) = flights::read_rows(&runs, Some(&cols))?;
    let skipped = done.keys().filter(|i| shard.holds(**i)).count();
    tracing::info!(
        "sweep: {} flights in the grid, {mine} in shard {}/{}, {skipped} already flown, {jobs} at a time",
        spec.flights(),
        shard.k,
        shard.n
    );
    let bar = super::experiment::bar(mine, "sweep");
    bar.inc(skipped as u64);
    let t0 = std::time::Instant::now();
    let rows = flights::fly_all(spec, shard, jobs, &runs, done, |_| bar.inc(1))?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let flown = mine - skipped;
    tracing::info!(
        "sweep: {flown} flights in {wall:.1} s ({:.2} s a flight, {jobs} at a time) -> {}",
        wall / flown.max(1) as f64,
        runs.display()
    );
    if shard == Shard::WHOLE {
        write_summary(&cols, &rows, dir, &meta.spec)?;
    } else {
        println!(
            "shard {}/{}: {} rows in {}; join the shards with `wind-driver sweep merge {}`",
            shard.k,
            shard.n,
            rows.len(),
            runs.display(),
            dir.parent().unwrap_or(dir).display()
        );
    }
    Ok(outcome(&cols, &rows))
}

/// Exit 0 once the table is whole, whatever the flights did: a flight that crashed or did not
/// complete is a result of the sweep (its row says why), not a failure of the job, which would
/// keep a batch scheduler's dependent merge from running. A warning counts them.
fn outcome(cols: &[String], rows: &BTreeMap<usize, Row>) -> ExitCode {
    let col = cols.iter().position(|c| c == "completed").unwrap_or(0);
    let failed = rows.values().filter(|r| r[col] != "true").count();
    if failed > 0 {
        tracing::warn!(
            "sweep: {failed} of {} flights did not complete (see the reason column)",
            rows.len()
        );
    }
    ExitCode::SUCCESS
}

fn write_summary(cols: &[String], rows: &BTreeMap<usize, Row>, dir: &Path, spec: &str) -> Result<(), String> {
    let s = summary::summarise(cols, rows);
    std::fs::write(dir.join("summary.csv"), summary::csv_text(&s)?).map_err(|e| format!("{}: {e}", dir.display()))?;
    let png = dir.join("summary.png");
    crate::plots::write_figure(&summary::figure(&s, &format!("sweep {spec}")), &png)
        .map_err(|e| format!("{}: {e}", png.display()))?;
    println!("{}", summary::table(&s));
    println!(
        "{} flights: {}, {}, {}",
        rows.len(),
        dir.join("runs.csv").display(),
        dir.join("summary.csv").display(),
        png.display()
    );
    Ok(())
}

/// The shard folders under `dirs`: each given folder, or the shard-K-of-N folders it holds.
fn shard_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join("sweep.json").exists() && d.join("runs.csv").exists() {
            out.push(d.clone());
            continue;
        }
        let mut found: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|e| format!("{}: {e}", d.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("shard-")))
            .filter(|p| p.join("runs.csv").exists())
            .collect();
        if found.is_empty() {
            return Err(format!(
                "{}: neither a sweep's folder nor one holding shard-K-of-N folders",
                d.display()
            ));
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
}

/// Join the shards into `out`: refused (exit 2) when they come from different specs or leave a
/// flight out; a flight in two shards must have the same row in both.
fn merge(dirs: &[PathBuf], out: &Path) -> Result<ExitCode, String> {
    let shards = shard_dirs(dirs)?;
    let mut rows: BTreeMap<usize, Row> = BTreeMap::new();
    let mut first: Option<Meta> = None;
    let mut cols: Option<Vec<String>> = None;
    for d in &shards {
        let meta = read_meta(d)?.ok_or_else(|| format!("{}: no sweep.json", d.display()))?;
        if let Some(f) = &first
            && (f.fingerprint != meta.fingerprint || f.flights != meta.flights)
        {
            return Err(format!(
                "{}: shard of spec {} ({}), the others of {} ({})",
                d.display(),
                meta.spec,
                meta.fingerprint,
                f.spec,
                f.fingerprint
            ));
        }
        let (h, shard_rows) = flights::read_rows(&d.join("runs.csv"), cols.as_deref())?;
        cols.get_or_insert(h);
        for (i, r) in shard_rows {
            if let Some(old) = rows.get(&i)
                && *old != r
            {
                return Err(format!("flight {i}: two shards hold different rows for it"));
            }
            rows.insert(i, r);
        }
        first.get_or_insert(meta);
    }
    let meta = first.ok_or("no shards found")?;
    let missing: Vec<usize> = (0..meta.flights).filter(|i| !rows.contains_key(i)).collect();
    if !missing.is_empty() {
        let some: Vec<String> = missing.iter().take(8).map(usize::to_string).collect();
        return Err(format!(
            "{} of {} flights are in no shard (flights {}{}): run the missing shards first",
            missing.len(),
            meta.flights,
            some.join(", "),
            if missing.len() > 8 { ", ..." } else { "" }
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let cols = cols.unwrap_or_default();
    flights::write_rows(&out.join("runs.csv"), &cols, &rows)?;
    let whole = Meta {
        shard: "0/1".into(),
        ..meta
    };
    let text = serde_json::to_string_pretty(&whole).map_err(|e| e.to_string())?;
    std::fs::write(out.join("sweep.json"), text + "\n").map_err(|e| format!("{}: {e}", out.display()))?;
    println!("merged {} shards: {} flights", shards.len(), rows.len());
    write_summary(&cols, &rows, out, &whole.spec)?;
    Ok(outcome(&cols, &rows))
}
