//! `experiment mismatch`: how much the companion's tracking depends on knowing the vehicle. A
//! real vehicle's mass, rotor drag and hover throttle are never known exactly, so the
//! companion's model (the default configuration) is put wrong on purpose against the
//! simulator's truth, one quantity at a time and in the worst combination:
//! - mass ±10 % (`vehicle.mass_kg`),
//! - rotor drag ±30 % (`vehicle.drag_*`),
//! - hover throttle ±10 % (`vehicle.hover_throttle`, set instead of read from the autopilot,
//!   which models an MPC_THR_HOVER that does not match the thrust really needed).
//!
//! Each case is flown twice: the r10 hover (IWSO feed-forward, R15 wind at 4 and 8 m/s, ideal
//! and estimator telemetry, headless and seeded) and the default mission in R15 wind at 6 m/s
//! against both personalities over loopback UDP (the e2e flight, median of seeds 1..=repeats,
//! flown as `sweep` flies a grid: lockstep, on the machine's cores).
//! Every figure is also given as a ratio to the matched case.

use super::bar;
use super::observer::{HoverSetup, hover};
use crate::cmd::sweep::flights::{fly_grid, header};
use crate::cmd::sweep::spec::Spec;
use crate::config::CompanionConfig;
use serde_json::{Value, json};
use wind_sitl::autopilot::Personality;
use wind_sitl::vehicle::estimator::Telemetry;
use wind_sitl::vehicle::{SimConfig, SimVehicle};

/// A wrong model: scale factors on the companion's mass, drag and hover throttle.
#[derive(Debug, Clone, Copy)]
pub struct Mismatch {
    pub name: &'static str,
    pub mass: f64,
    pub drag: f64,
    /// `None`: read the hover throttle from the autopilot (exact in the simulator).
    pub hover: Option<f64>,
}

/// The cases of the table, the matched one first.
pub const CASES: [Mismatch; 8] = [
    Mismatch {
        name: "matched",
        mass: 1.0,
        drag: 1.0,
        hover: None,
    },
    Mismatch {
        name: "mass -10%",
        mass: 0.9,
        drag: 1.0,
        hover: None,
    },
    Mismatch {
        name: "mass +10%",
        mass: 1.1,
        drag: 1.0,
        hover: None,
    },
    Mismatch {
        name: "drag -30%",
        mass: 1.0,
        drag: 0.7,
        hover: None,
    },
    Mismatch {
        name: "drag +30%",
        mass: 1.0,
        drag: 1.3,
        hover: None,
    },
    Mismatch {
        name: "hover thr -10%",
        mass: 1.0,
        drag: 1.0,
        hover: Some(0.9),
    },
    Mismatch {
        name: "hover thr +10%",
        mass: 1.0,
        drag: 1.0,
        hover: Some(1.1),
    },
    Mismatch {
        name: "mass +10%, drag -30%, thr -10%",
        mass: 1.1,
        drag: 0.7,
        hover: Some(0.9),
    },
];

/// The simulator's own hover throttle parameter for a personality.
fn true_hover_throttle(p: Personality) -> f64 {
    let v = SimVehicle::new(SimConfig::new(p));
    v.autopilot.params.value(match p {
        Personality::Px4 => "MPC_THR_HOVER",
        Personality::ArduPilot => "MOT_THST_HOVER",
    })
}

/// `base` with the companion's model put wrong by `m` (for the personality `p`).
pub fn mismatched(base: &CompanionConfig, m: &Mismatch, p: Personality) -> CompanionConfig {
    let mut c = base.clone();
    c.vehicle.mass_kg *= m.mass;
    c.vehicle.drag_xy_n_s_per_m *= m.drag;
    c.vehicle.drag_z_n_s_per_m *= m.drag;
    c.vehicle.hover_throttle = m.hover.map(|s| s * true_hover_throttle(p));
    c.observer.observer = c.vehicle.observer_with_drag(&c.observer.observer);
    c
}

/// Position RMSE of the r10 hover (IWSO feed-forward) in R15 wind of `vmax` (m).
pub fn hover_rmse(config: &CompanionConfig, vmax: f64, telemetry: Telemetry, seed: u64) -> Result<f64, String> {
    let s = HoverSetup::r15(vmax, seed, config.observer.observer.clone(), true, config, telemetry);
    Ok(hover(&s)?.position_rmse())
}

/// The flights' spec: `config/sweeps/mismatch.toml`, built in, its cases `CASES`.
const SPEC: &str = include_str!("../../../config/sweeps/mismatch.toml");

/// The median RMSE of the default mission in R15 wind at 6 m/s, per case of `CASES` and per
/// personality (PX4, ArduPilot), seeds 1..=repeats: the spec's grid on `base`, flown as `sweep`
/// flies it (lockstep, on the machine's cores).
fn flight_rmse(base: &CompanionConfig, repeats: usize) -> Result<Vec<[f64; 2]>, String> {
    let mut spec = Spec::parse(
        "config/sweeps/mismatch.toml",
        SPEC,
        std::path::Path::new("config/sweeps"),
    )?;
    spec.rebase(base);
    spec.seeds = (1..=repeats as u64).collect();
    let names: Vec<&str> = spec.configs.iter().map(|(n, _)| n.as_str()).collect();
    // The hovers fly `CASES`, the missions the spec's models: the two must be the same cases.
    let same = spec
        .models
        .iter()
        .zip(&CASES)
        .all(|(m, c)| m.is_some_and(|m| (m.mass, m.drag, m.hover) == (c.mass, c.drag, c.hover)));
    if names != CASES.map(|c| c.name) || !same {
        return Err(format!(
            "config/sweeps/mismatch.toml: its cases {names:?} are not the table's"
        ));
    }
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows = fly_grid(&spec, jobs, || {})?;
    let cols = header(&spec.metrics);
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap_or(0);
    let mut out = vec![[f64::NAN; 2]; CASES.len()];
    for (k, case) in out.iter_mut().enumerate() {
        for (a, median) in case.iter_mut().enumerate() {
            let mut rmse = Vec::new();
            for r in rows.values().filter(|r| {
                let c = spec.cell(r[0].parse().unwrap_or(usize::MAX));
                (c.config, c.autopilot) == (k, a)
            }) {
                if r[col("completed")] != "true" || r[col("crashed")] != "false" {
                    return Err(format!(
                        "mismatch: the R15 flight of case `{}` on {} (seed {}) did not complete: {}",
                        r[col("config")],
                        r[col("autopilot")],
                        r[col("seed")],
                        r[col("reason")]
                    ));
                }
                rmse.push(r[col("rmse_m")].parse().unwrap_or(f64::NAN));
            }
            rmse.sort_by(f64::total_cmp);
            *median = rmse.get(rmse.len() / 2).copied().unwrap_or(f64::NAN);
        }
    }
    Ok(out)
}

fn round(x: f64) -> Value {
    if x.is_finite() {
        json!(crate::cmd::round_sig(x, 3))
    } else {
        Value::Null
    }
}

/// The columns of a row: (key, hover wind v_max or 0 for a flight, telemetry, personality).
const HOVERS: [(&str, f64, bool); 4] = [
    ("hover_r15_4_m", 4.0, false),
    ("hover_r15_8_m", 8.0, false),
    ("hover_r15_4_estimator_m", 4.0, true),
    ("hover_r15_8_estimator_m", 8.0, true),
];

/// One row a case: every figure and its ratio to the matched case (`*_x`); `worst_ratio` the
/// largest of them.
pub fn mismatch(base: &CompanionConfig, repeats: usize, seed: u64) -> Result<Vec<Value>, String> {
    let b = bar(CASES.len() * HOVERS.len() + 2, "mismatch");
    let mut figures: Vec<Vec<(String, f64)>> = Vec::new();
    for case in &CASES {
        let px4 = mismatched(base, case, Personality::Px4);
        let mut row = Vec::new();
        for (key, vmax, est) in HOVERS {
            let t = if est {
                super::observer::estimator_telemetry()
            } else {
                Telemetry::Ideal
            };
            row.push((key.to_string(), hover_rmse(&px4, vmax, t, seed)?));
            b.inc(1);
        }
        figures.push(row);
    }
    for (row, [px4, apm]) in figures.iter_mut().zip(flight_rmse(base, repeats)?) {
        row.push(("flight_px4_m".into(), px4));
        row.push(("flight_ardupilot_m".into(), apm));
    }
    b.inc(2);
    b.finish_and_clear();
    let matched = figures[0].clone();
    Ok(CASES
        .iter()
        .zip(&figures)
        .map(|(case, row)| {
            let mut o = serde_json::Map::new();
            o.insert("case".into(), json!(case.name));
            let mut worst = 0.0f64;
            for ((k, v), (_, m)) in row.iter().zip(&matched) {
                o.insert(k.clone(), round(*v));
                o.insert(format!("{}_x", k.trim_end_matches("_m")), round(v / m));
                worst = worst.max(v / m);
            }
            o.insert("worst_ratio".into(), round(worst));
            Value::Object(o)
        })
        .collect())
}

/// The figure: each case's ratios to the matched case, with the 1.5x bound of the tests.
pub fn figure(rows: &[Value]) -> crate::plots::Figure {
    use crate::plots::figure::{FOURTH, OURS, PAPER, SECOND, THIRD};
    use crate::plots::{Curve, Figure, Legend, Mark, Plot};
    let series = [
        ("hover_r15_8_x", "hover, R15 8 m/s, ideal telemetry", OURS),
        (
            "hover_r15_8_estimator_x",
            "hover, R15 8 m/s, estimator telemetry",
            SECOND,
        ),
        ("flight_px4_x", "mission, R15 6 m/s, PX4", THIRD),
        ("flight_ardupilot_x", "mission, R15 6 m/s, ArduPilot", FOURTH),
    ];
    let mut curves: Vec<Curve> = series
        .iter()
        .map(|(key, label, colour)| {
            let pts = rows
                .iter()
                .enumerate()
                .filter_map(|(i, r)| Some(((i + 1) as f64, r[*key].as_f64()?)))
                .collect();
            Curve::new(*label, pts, *colour, Mark::LineDots)
        })
        .collect();
    curves.push(Curve::new(
        "1.5x: the bound",
        vec![(1.0, 1.5), (rows.len().max(1) as f64, 1.5)],
        PAPER,
        Mark::Dashed,
    ));
    let mut p = Plot::new(
        "position RMSE against the matched model",
        "ratio to matched (-)",
        curves,
    );
    p.include_zero = true;
    p.legend = Legend::UpperLeft;
    let numbered: Vec<String> = rows
        .iter()
        .enumerate()
        .map(|(i, r)| format!("{} {}", i + 1, r["case"].as_str().unwrap_or("?")))
        .collect();
    Figure::new(
        "A wrong vehicle model: the companion's mass, drag and hover throttle against the simulator's truth",
        "case",
        vec![p],
    )
    .note(format!(
        "Cases: {}. The default configuration; the absolute figures are in mismatch.csv.",
        numbered.join(", ")
    ))
}
