//! A sweep's flights: each cell of the grid flown once, in lockstep (`demo::fly_lockstep`: the
//! same code as `demo`, deterministic per seed), on worker threads, its row kept as soon as it
//! lands so that a killed run loses only the flights in the air.

use super::spec::{Cell, Shard, Spec};
use crate::cmd::demo::{SimFlight, fly_lockstep, wind_truth};
use crate::plots::TrackingTruth;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

/// The table's columns: the flight's index, the axes, then what it measured.
pub const AXES: [&str; 6] = ["config", "world", "wind", "autopilot", "telemetry", "seed"];
pub const METRICS: [&str; 16] = [
    "completed",
    "crashed",
    "rmse_m",
    "rmse_truth_m",
    "estimator_rmse_m",
    "max_error_m",
    "true_surface_clearance_m",
    "flight_time_s",
    "path_length_m",
    "land_rmse_m",
    "touchdown_m",
    "energy_j",
    "replans",
    "plan_failures",
    "wind_rmse_ne_m_s",
    "reason",
];

/// The metrics a table always keeps, whatever the spec's `metrics` say: what became of the flight.
pub const ALWAYS: [&str; 3] = ["completed", "crashed", "reason"];

/// The header of a `runs.csv` that keeps `metrics`.
pub fn header(metrics: &[&str]) -> Vec<String> {
    std::iter::once("index")
        .chain(AXES)
        .chain(metrics.iter().copied())
        .map(String::from)
        .collect()
}

/// Whether `h` is the header of a sweep table: the index, the axes, then metrics in `METRICS`'s
/// order (a subset of them), the `ALWAYS` ones among them.
fn is_header(h: &[String]) -> bool {
    let fixed = 1 + AXES.len();
    if h.len() < fixed || h[..fixed] != header(&[])[..] {
        return false;
    }
    let kept: Vec<&str> = METRICS
        .iter()
        .copied()
        .filter(|m| h[fixed..].iter().any(|x| x == m))
        .collect();
    kept.len() == h.len() - fixed
        && kept.iter().zip(&h[fixed..]).all(|(a, b)| a == b)
        && ALWAYS.iter().all(|a| kept.contains(a))
}

/// One flight's row, as written (every float in Rust's shortest exact form: rereading it gives
/// the same bits, and two runs of the same flight give the same text).
pub type Row = Vec<String>;

fn num(x: Option<f64>) -> String {
    x.filter(|v| v.is_finite()).map_or(String::new(), |v| format!("{v}"))
}

/// The landing's figures from the log: RMSE against the reference while landing (m), and the
/// horizontal distance from the landing point at the last landing sample (m).
fn landing(log: &[crate::flight::summary::LogRow]) -> Option<(f64, f64)> {
    let land: Vec<_> = log.iter().filter(|r| r.phase == "land").collect();
    let last = land.last()?;
    let sq = |r: &&crate::flight::summary::LogRow| {
        (r.n - r.ref_n).powi(2) + (r.e - r.ref_e).powi(2) + (r.d - r.ref_d).powi(2)
    };
    let rmse = (land.iter().map(sq).sum::<f64>() / land.len() as f64).sqrt();
    Some((rmse, (last.n - last.ref_n).hypot(last.e - last.ref_e)))
}

/// Fly cell `c` and give its row; a flight that could not start is a row too, with its reason.
pub fn fly(spec: &Spec, c: &Cell) -> Row {
    let mut f = SimFlight::new(spec.autopilots[c.autopilot], &spec.winds[c.wind]);
    f.config = spec.config_for(c);
    let w = &spec.worlds[c.world];
    f.world = w.world.clone();
    f.mission = w.mission.clone();
    f.telemetry = spec.telemetry[c.telemetry].1;
    f.seed = spec.seeds[c.seed];
    let names = spec.names(c);
    let mut row: Row = std::iter::once(c.index.to_string()).chain(names).collect();
    // A loopback port taken between being chosen and bound (flights run side by side) fails
    // the start, not the flight: try again.
    let mut flown = fly_lockstep(&f);
    for _ in 0..2 {
        if flown.is_ok() {
            break;
        }
        flown = fly_lockstep(&f);
    }
    match flown {
        Ok((flight, sim)) => {
            let s = &flight.summary;
            let truth = wind_truth(&sim);
            let t = TrackingTruth::of(&flight.log, &truth);
            let wind = crate::plots::WindErrors::of(&flight.log, &truth)
                .map(|w| w.wind_rmse_m_s.iter().fold(0.0f64, |a, b| a.max(*b)));
            let crashed = s.crashed || sim.crash.is_some();
            let land = landing(&flight.log);
            let reason = s
                .reason
                .clone()
                .or(sim.crash.clone())
                .unwrap_or_default()
                .replace(['\n', '\r'], " ");
            let all = [
                s.completed.to_string(),
                crashed.to_string(),
                num(s.rmse_m),
                num(t.as_ref().map(|t| t.rmse_truth_m)),
                num(t.as_ref().map(|t| t.estimator_rmse_m)),
                num(s.max_error_m),
                num(sim.min_clearance_m),
                num(s.flight_time_s),
                num(Some(s.path_length_m)),
                num(land.map(|l| l.0)),
                num(land.map(|l| l.1)),
                // The flight log's own total: the commanded thrust's power while airborne.
                num(Some(s.energy_j)),
                s.replans.to_string(),
                s.plan_failures.to_string(),
                num(wind),
                reason,
            ];
            keep(&mut row, &spec.metrics, all);
        }
        Err(e) => {
            let mut all: [String; METRICS.len()] = Default::default();
            all[0] = "false".into();
            all[1] = "false".into();
            all[METRICS.len() - 1] = format!("not flown: {e}");
            keep(&mut row, &spec.metrics, all);
        }
    }
    row
}

/// Append to `row` the values of `all` (in `METRICS`'s order) that the spec keeps.
fn keep(row: &mut Row, metrics: &[&str], all: [String; METRICS.len()]) {
    row.extend(
        METRICS
            .iter()
            .zip(all)
            .filter(|(m, _)| metrics.contains(m))
            .map(|(_, v)| v),
    );
}

/// The header and the rows of the table at `path`, by flight index (none if there is no file);
/// `want`: the header it must have (a rerun of this spec). A last line cut short by a kill is
/// dropped, to be flown again.
pub fn read_rows(path: &Path, want: Option<&[String]>) -> Result<(Vec<String>, BTreeMap<usize, Row>), String> {
    let mut out = BTreeMap::new();
    if !path.exists() {
        return Ok((want.map(<[String]>::to_vec).unwrap_or_default(), out));
    }
    let mut r = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let got: Vec<String> = r
        .headers()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .iter()
        .map(str::to_string)
        .collect();
    if want.is_some_and(|w| w != got) || !is_header(&got) {
        return Err(format!(
            "{}: not a table of this sweep (its columns: {})",
            path.display(),
            got.join(",")
        ));
    }
    for rec in r.records() {
        let Ok(rec) = rec else { continue };
        if rec.len() != got.len() {
            continue;
        }
        let row: Row = rec.iter().map(str::to_string).collect();
        if let Ok(i) = row[0].parse::<usize>() {
            out.insert(i, row);
        }
    }
    Ok((got, out))
}

/// Write `rows` (sorted by index) to `path` whole, through a temporary file: a reader never sees
/// half a table.
pub fn write_rows(path: &Path, header: &[String], rows: &BTreeMap<usize, Row>) -> Result<(), String> {
    let tmp = path.with_extension("csv.tmp");
    let mut w = csv::Writer::from_path(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    w.write_record(header).map_err(|e| e.to_string())?;
    for r in rows.values() {
        w.write_record(r).map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| format!("{}: {e}", tmp.display()))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Fly the shard's flights not yet in `done` on `jobs` threads, appending each row to `path` as
/// it lands; `tick` is called after each. Returns every row, old and new.
pub fn fly_all(
    spec: &Spec,
    shard: Shard,
    jobs: usize,
    path: &Path,
    mut done: BTreeMap<usize, Row>,
    tick: impl Fn(&Row),
) -> Result<BTreeMap<usize, Row>, String> {
    let todo: Vec<usize> = (0..spec.flights())
        .filter(|i| shard.holds(*i) && !done.contains_key(i))
        .collect();
    // The table as it stands, then each new row appended: a kill keeps what has landed.
    let cols = header(&spec.metrics);
    write_rows(path, &cols, &done)?;
    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    fly_each(spec, &todo, jobs, |row| {
        let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        w.write_record(&row).map_err(|e| e.to_string())?;
        let bytes = w.into_inner().map_err(|e| e.to_string())?;
        file.write_all(&bytes)
            .and_then(|()| file.flush())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        tick(&row);
        if let Ok(i) = row[0].parse::<usize>() {
            done.insert(i, row);
        }
        Ok(())
    })?;
    // Sorted by index: the same table whatever order the workers finished in.
    write_rows(path, &cols, &done)?;
    Ok(done)
}

/// Fly the whole grid in memory (an experiment built on a spec): the rows by index.
pub fn fly_grid(spec: &Spec, jobs: usize, tick: impl Fn()) -> Result<BTreeMap<usize, Row>, String> {
    let todo: Vec<usize> = (0..spec.flights()).collect();
    let mut rows = BTreeMap::new();
    fly_each(spec, &todo, jobs, |row| {
        tick();
        rows.insert(row[0].parse::<usize>().unwrap_or(usize::MAX), row);
        Ok(())
    })?;
    Ok(rows)
}

/// Fly the flights `todo` on `jobs` threads; `landed` takes each row, in the order they land.
fn fly_each(
    spec: &Spec,
    todo: &[usize],
    jobs: usize,
    mut landed: impl FnMut(Row) -> Result<(), String>,
) -> Result<(), String> {
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<Row>();
    std::thread::scope(|s| -> Result<(), String> {
        for _ in 0..jobs.max(1).min(todo.len().max(1)) {
            let tx = tx.clone();
            let next = &next;
            s.spawn(move || {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&i) = todo.get(k) else { break };
                    if tx.send(fly(spec, &spec.cell(i))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for row in rx {
            landed(row)?;
        }
        Ok(())
    })
}
