//! `wind-driver experiment NAME`: the paper's experiments, headless and seeded, each printing a
//! table (or JSON) of its rows and writing NAME.csv and NAME.png. `observer` holds the observer
//! experiments (r4, r10, r7, delay), flown on the simulator through the companion's own path;
//! `planner` the planner experiments (r3, r6).
//! `backend` holds the back-end experiments (r1, r2, r5), on the Table R3 lee path and a tailwind.

mod backend;
mod defaults;
pub mod figures;
mod lossy;
mod mismatch;
mod observer;
mod planner;
mod soak;

pub use super::planner_scenarios::TABLE_R3_WORLD;
pub use backend::{r1, r2, r5};
pub use defaults::{SCENARIOS, defaults};
pub use lossy::{cases as lossy_cases, lossy};
pub use mismatch::{CASES, Mismatch, hover_rmse, mismatch, mismatched};
pub use observer::*;
pub use planner::{R6_PAIRS, r3, r3_top_view, r6};
pub use soak::{repeated_mission, soak};

use super::{fail, load_config};
use crate::config::CompanionConfig;
use crate::estimation::observer::ObserverConfig;
use crate::plots::{self, Panel};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// r4 | r10 | r7 | delay (observers); r3 | r6 (planner); r1 | r2 | r5 (back end);
    /// defaults (the default configuration against the paper's gains, flown); mismatch (a
    /// wrong vehicle model in the companion: mass, drag, hover throttle); lossy (a bad link,
    /// real time); soak (an hour of simulated flight: memory, tracking, clocks)
    name: String,
    /// Print one JSON object {"experiment": NAME, "rows": [...]}.
    #[arg(long)]
    json: bool,
    /// Where to write NAME.csv (the rows) and NAME.png (the figure).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Companion configuration whose [observer] and gains are used (default: the paper's,
    /// config/companion-paper.toml; for `defaults`, the candidate compared with it, default the
    /// bundled config/companion.toml; for `mismatch`, the model put wrong, default the bundled).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of the wind noise.
    #[arg(long, default_value_t = 3)]
    seed: u64,
    /// `defaults`: flights a scenario, personality and configuration (seeds 1..=N; the rows
    /// give the median and the worst).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// `soak`: simulated minutes of flight.
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// `soak`: simulated seconds per wall second (10: at 20 a host stall once tripped the
    /// altitude geofence, see docs/companion.md).
    #[arg(long, default_value_t = 10.0)]
    speed: f64,
}

/// Run one experiment, write its CSV and PNG, print its rows.
pub fn run(a: Args) -> ExitCode {
    let Args {
        name,
        json,
        out,
        config,
        seed,
        repeats,
        minutes,
        speed,
    } = a;
    if !(1..=20).contains(&repeats) {
        return fail(format!("--repeats {repeats}: must be 1..=20"), 2);
    }
    let config = match experiment_config(config, &name) {
        Ok(c) => c,
        Err(e) => return fail(e, 2),
    };
    let obs = config.observer.observer.clone();
    if name == "soak" && !(speed.is_finite() && (1.0..=100.0).contains(&speed)) {
        return fail(format!("--speed {speed}: must be 1..=100"), 2);
    }
    let mut panels = None;
    let rows = observer_experiment(&name, &obs, &config, seed, &mut panels)
        .or_else(|| planner_experiment(&name, seed))
        .or_else(|| backend_experiment(&name))
        .or_else(|| flown_experiment(&name, &config, repeats, seed, minutes, speed, &out));
    let rows = match rows {
        Some(Ok(r)) => r,
        Some(Err(e)) => return fail(e, 1),
        None => {
            return fail(
                format!("experiment `{name}`: unknown (r1 .. r7, r10, delay, defaults, mismatch, lossy, soak)"),
                2,
            );
        }
    };
    if let Err(code) = write_csv_and_png(&name, &rows, &out, &obs, seed, panels.as_deref()) {
        return code;
    }
    if json {
        println!("{}", serde_json::json!({ "experiment": name, "rows": rows }));
    } else {
        println!("{}", table(&rows, x_key(&name)));
    }
    ExitCode::SUCCESS
}

/// An experiment's rows, or why it failed.
type Rows = Result<Vec<Value>, String>;

/// The configuration `name` runs with: `--config`, else the paper's (the bundled for the flown ones).
fn experiment_config(path: Option<PathBuf>, name: &str) -> Result<CompanionConfig, String> {
    // The paper's reproductions use the paper's gains unless told otherwise; `defaults`
    // compares a candidate (the bundled default unless told otherwise) with them.
    match (path, name) {
        (None, "defaults" | "mismatch" | "lossy" | "soak") => Ok(CompanionConfig::bundled()),
        (None, _) => Ok(CompanionConfig::paper()),
        (path, _) => load_config(path),
    }
}

/// The observer experiments (r4, r10, r7 with its figure's `panels`, delay); None for another name.
fn observer_experiment(
    name: &str,
    obs: &ObserverConfig,
    config: &CompanionConfig,
    seed: u64,
    panels: &mut Option<Vec<Panel>>,
) -> Option<Rows> {
    Some(match name {
        "r4" => r4(obs, config, seed),
        "r10" => r10(obs, config, seed),
        "r7" => r7_with_series(config, seed).map(|(rows, p)| {
            *panels = Some(p);
            rows
        }),
        "delay" => delay(config, seed),
        _ => return None,
    })
}

/// The planner experiments (r3, r6); None for another name.
fn planner_experiment(name: &str, seed: u64) -> Option<Rows> {
    Some(match name {
        "r3" => r3(),
        "r6" => r6(seed),
        _ => return None,
    })
}

/// The back-end experiments (r1, r2, r5); None for another name.
fn backend_experiment(name: &str) -> Option<Rows> {
    Some(match name {
        "r1" => r1(),
        "r2" => r2(),
        "r5" => r5(),
        _ => return None,
    })
}

/// The flown experiments (defaults, mismatch, lossy, soak recorded under `out`); None for another name.
fn flown_experiment(
    name: &str,
    config: &CompanionConfig,
    repeats: usize,
    seed: u64,
    minutes: f64,
    speed: f64,
    out: &Path,
) -> Option<Rows> {
    Some(match name {
        "defaults" => defaults(
            &[("paper", CompanionConfig::paper()), ("default", config.clone())],
            repeats,
        ),
        "mismatch" => mismatch(config, repeats, seed),
        "lossy" => lossy(
            config,
            &[
                crate::flight::engage::AutopilotKind::Px4,
                crate::flight::engage::AutopilotKind::ArduPilot,
            ],
            repeats,
        ),
        "soak" => soak::soak(config, minutes, speed, seed, Some(out.join("soak.tlog"))),
        _ => return None,
    })
}

/// Write NAME.csv and NAME.png (r3's is its top view) under `out`; on failure, the exit code.
fn write_csv_and_png(
    name: &str,
    rows: &[Value],
    out: &Path,
    obs: &ObserverConfig,
    seed: u64,
    panels: Option<&[Panel]>,
) -> Result<(), ExitCode> {
    if let Err(e) = std::fs::create_dir_all(out)
        .map_err(|e| e.to_string())
        .and_then(|_| plots::write_rows_csv(rows, &out.join(format!("{name}.csv"))))
    {
        return Err(fail(format!("--out {}: {e}", out.display()), 1));
    }
    let png = out.join(format!("{name}.png"));
    let plotted = match figures::figure(name, rows, obs, seed, panels) {
        Some(fig) => plots::write_figure(&fig, &png),
        // r3's picture is the map: the obstacle, the risk band and both sides' paths.
        None => r3_top_view(&png),
    };
    if let Err(e) = plotted {
        return Err(fail(format!("plot {}: {e}", png.display()), 1));
    }
    Ok(())
}

/// The column an experiment's table starts with (its x axis).
fn x_key(name: &str) -> &'static str {
    match name {
        "r7" => "order",
        "delay" => "t_w_s",
        "r3" => "k5",
        "r6" => "v_w_y",
        "r1" => "k_e",
        "r2" => "k_f",
        "r5" => "v_w_x",
        "defaults" => "scenario",
        "mismatch" | "lossy" => "case",
        "soak" => "minute",
        _ => "v_w_max",
    }
}

/// The rows as a text table: `x_key` first, then the other columns in name order.
pub fn table(rows: &[serde_json::Value], x_key: &str) -> String {
    let mut keys: Vec<String> = vec![x_key.to_string()];
    if let Some(obj) = rows.first().and_then(|r| r.as_object()) {
        keys.extend(obj.keys().filter(|k| *k != x_key).cloned());
    }
    let cell = |v: &serde_json::Value| match v {
        serde_json::Value::Number(n) if n.is_f64() => format!("{:.4}", n.as_f64().unwrap_or(f64::NAN)),
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Null => "-".into(),
        other => other.to_string(),
    };
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| keys.iter().map(|k| cell(&r[k.as_str()])).collect())
        .collect();
    let widths: Vec<usize> = keys
        .iter()
        .enumerate()
        .map(|(i, k)| cells.iter().map(|c| c[i].len()).chain([k.len()]).max().unwrap_or(0))
        .collect();
    let line = |c: &[String]| {
        c.iter()
            .zip(&widths)
            .map(|(s, w)| format!("{s:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut out = line(&keys);
    for c in &cells {
        out.push('\n');
        out.push_str(&line(c));
    }
    out
}

pub(super) fn bar(n: usize, name: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(n as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_message(name.to_string());
    b
}
