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
use crate::flight::engage::AutopilotKind;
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

/// The median RMSE of the default mission in R15 wind at 6 m/s on `autopilot`, per configuration,
/// seeds 1..=repeats: a grid flown as `sweep` flies one (lockstep, on the machine's cores).
fn flight_rmse(
    autopilot: AutopilotKind,
    configs: Vec<(String, CompanionConfig)>,
    repeats: usize,
) -> Result<Vec<f64>, String> {
    let n = configs.len();
    let spec = Spec::in_code(
        configs,
        &["r15:6"],
        &[autopilot],
        &[("ideal", Telemetry::Ideal)],
        (1..=repeats as u64).collect(),
    );
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows = fly_grid(&spec, jobs, || {})?;
    let cols = header(&spec.metrics);
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap_or(0);
    (0..n)
        .map(|k| {
            let mut rmse = Vec::new();
            for seed in 0..repeats {
                let r = &rows[&(k * repeats + seed)];
                if r[col("completed")] != "true" || r[col("crashed")] != "false" {
                    return Err(format!(
                        "mismatch: the R15 flight of case `{}` on {} (seed {}) did not complete: {}",
                        r[col("config")],
                        crate::cmd::autopilot_name(autopilot),
                        seed + 1,
                        r[col("reason")]
                    ));
                }
                rmse.push(r[col("rmse_m")].parse().unwrap_or(f64::NAN));
            }
            rmse.sort_by(f64::total_cmp);
            Ok(rmse[rmse.len() / 2])
        })
        .collect()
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
    for (p, kind, key) in [
        (Personality::Px4, AutopilotKind::Px4, "flight_px4_m"),
        (Personality::ArduPilot, AutopilotKind::ArduPilot, "flight_ardupilot_m"),
    ] {
        let configs = CASES
            .iter()
            .map(|c| (c.name.to_string(), mismatched(base, c, p)))
            .collect();
        for (row, rmse) in figures.iter_mut().zip(flight_rmse(kind, configs, repeats)?) {
            row.push((key.into(), rmse));
        }
        b.inc(1);
    }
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
