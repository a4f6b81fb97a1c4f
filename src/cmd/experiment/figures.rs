//! Each experiment's figure, standing alone: a title saying what is compared, notes on the
//! setup, named axes with units, and the paper's values (crosses) where the supplementary gives
//! them (Tables R1, R2, R4, R5, R6; Fig. R10 and the delays of Section VI.C have no numbers).

use crate::estimation::observer::{ObserverConfig, ObserverKind};
use crate::plots::figure::{FOURTH, OURS, PAPER, SECOND, THIRD};
use crate::plots::{Curve, Figure, Legend, Mark, Panel, Plot};
use serde_json::Value;

/// The paper's Table R6: lee-side rate (%) for v_w^y = 1..6 m/s.
pub const PAPER_R6_PERCENT: [f64; 6] = [50.0, 60.0, 80.0, 100.0, 100.0, 100.0];

/// (x, y) of two columns of the rows, scaled; rows without either are left out.
fn col(rows: &[Value], x: &str, y: &str, scale: f64) -> Vec<(f64, f64)> {
    rows.iter()
        .filter_map(|r| Some((r[x].as_f64()?, r[y].as_f64()? * scale)))
        .collect()
}

/// A panel of curves (column, label, colour, mark) against `x`.
fn panel(
    rows: &[Value],
    x: &str,
    caption: &str,
    y_desc: &str,
    curves: &[(&str, &str, plotters::style::RGBColor, Mark)],
) -> Plot {
    let curves = curves
        .iter()
        .map(|(key, label, colour, mark)| Curve::new(*label, col(rows, x, key, 1.0), *colour, *mark))
        .collect();
    let mut p = Plot::new(caption, y_desc, curves);
    p.include_zero = true;
    p.legend = Legend::UpperLeft;
    p
}

/// The observer in words: "IWSO, order 3, roots -0.5 /s, t_w = 3 s".
pub fn describe(o: &ObserverConfig) -> String {
    let kind = match o.kind {
        ObserverKind::None => return "no observer".into(),
        ObserverKind::Wso => "WSO".to_string(),
        ObserverKind::Iwso => format!("IWSO, order {}", o.order),
    };
    let gains = match &o.gains {
        Some(g) => format!("gains {g:?}"),
        None => format!("roots -{} /s", o.root_per_s),
    };
    let window = o.window_s.map_or("no window".to_string(), |w| format!("t_w = {w} s"));
    format!("{kind}, {gains}, {window}")
}

/// The figure of experiment `name` from its rows (`None`: drawn elsewhere, r3's map).
pub fn figure(name: &str, rows: &[Value], obs: &ObserverConfig, seed: u64, r7: Option<&[Panel]>) -> Option<Figure> {
    let fig = match name {
        "r4" => r4_figure(rows, obs, seed),
        "r10" => r10_figure(rows, obs, seed),
        "delay" => delay_figure(rows, seed),
        "r7" => r7_figure(rows, r7),
        "r1" => r1_figure(rows),
        "r2" => r2_figure(rows),
        "defaults" => defaults_figure(rows),
        "mismatch" => super::mismatch::figure(rows),
        "lossy" => super::lossy::figure(rows),
        "soak" => super::soak::figure(rows),
        "r5" => r5_figure(rows),
        "r6" => r6_figure(rows, seed),
        _ => return None,
    };
    Some(fig)
}

/// The x axis of the hover figures (r4, r10).
const VMAX: &str = "peak wind speed v_w^max of the R15 profile (m/s)";

/// `r4.png`: IWSO's force-estimate RMSE over the peak wind, against Table R4.
fn r4_figure(rows: &[Value], obs: &ObserverConfig, seed: u64) -> Figure {
    let mut p = panel(
        rows,
        "v_w_max",
        "east (paper x) disturbance force",
        "force-estimate RMSE (N)",
        &[
            (
                "rmse_force_n",
                "this run: against the simulator's force",
                OURS,
                Mark::LineDots,
            ),
            (
                "rmse_noise_free_n",
                "this run: against the noise-free force",
                THIRD,
                Mark::LineDots,
            ),
            (
                "rmse_force_estimator_n",
                "this run on an EKF's telemetry (gps): against the simulator's force",
                FOURTH,
                Mark::LineDots,
            ),
            (
                "noise_floor_n",
                "floor: the 0.05 m/s white noise's share",
                SECOND,
                Mark::Dashed,
            ),
            ("paper_rmse_n", "paper, Table R4", PAPER, Mark::Paper),
        ],
    );
    // The two exact-state curves lie within a few mN of each other: the first is drawn wide
    // underneath, the second thin on top, so both show.
    p.curves[0].width = 6;
    p.curves[1].width = 2;
    Figure::new(
        "Table R4: IWSO force-estimate RMSE hovering in R15 wind, this run against the paper",
        VMAX,
        vec![p],
    )
    .note(format!(
        "25 s hover per point, seed {seed}, feed-forward on; observer: {}. The noise is new every 10 ms, \
         too fast for any observer slow enough to feed forward: its share is a floor.",
        describe(obs)
    ))
}

/// `r10.png`: position RMSE, baseline against IWSO feed-forward, and their ratio.
fn r10_figure(rows: &[Value], obs: &ObserverConfig, seed: u64) -> Figure {
    let ratio: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            Some((
                r["v_w_max"].as_f64()?,
                r["rmse_baseline_m"].as_f64()? / r["rmse_iwso_m"].as_f64()?,
            ))
        })
        .collect();
    let mut r = Plot::new(
        "improvement: baseline RMSE / IWSO feed-forward RMSE",
        "ratio (x)",
        vec![Curve::new("baseline / IWSO", ratio, FOURTH, Mark::LineDots)],
    );
    r.include_zero = true;
    r.legend = Legend::LowerRight;
    Figure::new(
        "Figs. R9/R10: position RMSE hovering in R15 wind, baseline controller against IWSO feed-forward",
        VMAX,
        vec![
            panel(
                rows,
                "v_w_max",
                "position tracking error, Eq. R17",
                "position RMSE (m)",
                &[
                    ("rmse_baseline_m", "baseline controller", SECOND, Mark::LineDots),
                    (
                        "rmse_iwso_m",
                        "with IWSO feed-forward (same gains)",
                        OURS,
                        Mark::LineDots,
                    ),
                ],
            ),
            r,
        ],
    )
    .note(format!(
        "25 s hover per point, seed {seed}; observer: {}. The paper shows this only as a figure \
         (Fig. R10, no numbers): no paper values are drawn.",
        describe(obs)
    ))
}

/// `r7.png`: the error of IWSO of order 6, 7 and 8 on the degree-7 disturbance, with each run's verdict.
fn r7_figure(rows: &[Value], r7: Option<&[Panel]>) -> Figure {
    let plots = r7
        .unwrap_or_default()
        .iter()
        .map(|(caption, curves)| {
            let colours = [PAPER, SECOND, OURS];
            let curves = curves
                .iter()
                .zip(colours)
                .map(|((label, pts), c)| {
                    let label = if label == "order 8" {
                        "order 8 (exact for degree 7)".into()
                    } else {
                        label.clone()
                    };
                    Curve::new(label, pts.clone(), c, Mark::Line)
                })
                .collect();
            let caption = if caption.starts_with("idealised") {
                "idealised plant m v' = u + F, F = R3(t) N"
            } else {
                "simulator hovering in calm air, pushed east by 0.3 R3(t) N"
            };
            let mut p = Plot::new(caption, "error F - F^ (N)", curves);
            p.legend = Legend::LowerLeft;
            p
        })
        .collect();
    let verdict: Vec<String> = rows
        .iter()
        .filter_map(|r| {
            Some(format!(
                "{} order {}: {}",
                if r["plant"] == "sitl" {
                    "simulator"
                } else {
                    r["plant"].as_str()?
                },
                r["order"].as_u64()?,
                if r["diverged"].as_bool()? { "diverges" } else { "holds" }
            ))
        })
        .collect();
    Figure::new(
        "Figs. R6/R7: the 7th-degree disturbance R3 seen by IWSO of order 6, 7 and 8",
        "time (s)",
        plots,
    )
    .note(
        "Roots -1 /s, started at F(0), from 5 s on; on the simulator the observer is in force coordinates, \
         no feed-forward. Diverges: the excess error over order 8 still grows from 20 s to 25 s (x1.5).",
    )
    .note(verdict.join("; "))
}

/// `r1.png`: the jerk weight k_e against the lee-face distance and smoothness, against Table R1.
fn r1_figure(rows: &[Value]) -> Figure {
    Figure::new(
        "Table R1: the jerk weight k_e against the greatest distance from the obstacle's lee face (k_f = 0, k_c = 1)",
        "jerk weight k_e",
        vec![
            panel(
                rows,
                "k_e",
                "distance from the lee face (y = 6.5 m) while alongside the obstacle",
                "distance (m)",
                &[
                    ("max_distance_m", "this run: greatest distance", OURS, Mark::LineDots),
                    (
                        "min_clearance_m",
                        "this run: least clearance to the obstacle",
                        THIRD,
                        Mark::LineDots,
                    ),
                    ("paper_max_distance_m", "paper, Table R1", PAPER, Mark::Paper),
                ],
            ),
            panel(
                rows,
                "k_e",
                "smoothness (Fig. R1: the acceleration smooths as k_e grows)",
                "mean squared jerk (m^2/s^6)",
                &[("mean_sq_jerk", "this run", OURS, Mark::LineDots)],
            ),
        ],
    )
    .note(
        "The companion's back end on the W-A* lee path of the Table R3 world at 2 m/s nominal speed, jerk scale 120 \
         (the paper's scaling is not given).",
    )
}

/// `r2.png`: the feasibility weight k_f against peak acceleration and lee-face distance, against Table R2.
fn r2_figure(rows: &[Value]) -> Figure {
    Figure::new(
            "Table R2: the feasibility weight k_f against the peak acceleration and the lee-face distance (k_e = 2.5, k_c = 1)",
            "feasibility weight k_f",
            vec![
                panel(
                    rows,
                    "k_f",
                    "peak acceleration (the soft limit a_max = 3 m/s^2)",
                    "max |acceleration| (m/s^2)",
                    &[
                        ("max_acc", "this run", OURS, Mark::LineDots),
                        ("paper_max_acc", "paper, Table R2", PAPER, Mark::Paper),
                    ],
                ),
                panel(
                    rows,
                    "k_f",
                    "greatest distance from the lee face (y = 6.5 m) while alongside the obstacle",
                    "distance (m)",
                    &[
                        ("max_distance_m", "this run", OURS, Mark::LineDots),
                        ("paper_max_distance_m", "paper, Table R2", PAPER, Mark::Paper),
                    ],
                ),
            ],
        )
        .note("The companion's back end on the W-A* lee path of the Table R3 world at 2.2 m/s nominal speed.")
}

/// `r5.png`: peak speed, peak acceleration and energy in a tailwind, against Table R5.
fn r5_figure(rows: &[Value]) -> Figure {
    Figure::new(
            "Table R5: a tailwind along a straight mission: peak speed, peak acceleration and energy, this run against the paper",
            "tailwind v_w^x (m/s)",
            vec![
                panel(
                    rows,
                    "v_w_x",
                    "peak speed",
                    "max speed (m/s)",
                    &[
                        ("max_vel", "this run: goal passed at speed", OURS, Mark::LineDots),
                        ("rest_max_vel", "this run: at rest at the goal", THIRD, Mark::LineDots),
                        ("paper_max_vel", "paper, Table R5", PAPER, Mark::Paper),
                    ],
                ),
                panel(
                    rows,
                    "v_w_x",
                    "peak acceleration",
                    "max |acceleration| (m/s^2)",
                    &[
                        ("max_acc", "this run: of the trajectory", OURS, Mark::LineDots),
                        ("max_ctrl_acc", "this run: commanded (less the wind's)", THIRD, Mark::LineDots),
                        ("paper_max_acc", "paper, Table R5", PAPER, Mark::Paper),
                    ],
                ),
                Plot {
                    legend: Legend::UpperRight,
                    ..panel(
                        rows,
                        "v_w_x",
                        "propulsion energy over the flight (momentum theory)",
                        "energy (J)",
                        &[
                            ("energy_j", "this run: goal passed at speed", OURS, Mark::LineDots),
                            ("rest_energy_j", "this run: at rest at the goal", THIRD, Mark::LineDots),
                            ("paper_energy_j", "paper, Table R5", PAPER, Mark::Paper),
                        ],
                    )
                },
            ],
        )
        .note(
            "20 m toward paper +x, minimum time in 7.5 m receding horizons. Goal passed at speed: a free end velocity. \
             At rest at the goal: braking against the tailwind (a_max - 0.41 v_w at low speed) makes it dearer from \
             3 m/s on, as the time-optimal bound does. The paper's flight is not the same mission (its length and \
             vehicle are not given): compare the trends, not the levels.",
        )
}

/// `r6.png`: the lee-side rate over the lateral wind, against Table R6.
fn r6_figure(rows: &[Value], seed: u64) -> Figure {
    let mut p = Plot::new(
        "prism passes on the lee side",
        "lee-side rate (%)",
        vec![
            Curve::new("this run", col(rows, "v_w_y", "lee_rate", 100.0), OURS, Mark::LineDots),
            Curve::new(
                "paper, Table R6",
                PAPER_R6_PERCENT
                    .iter()
                    .enumerate()
                    .map(|(i, p)| ((i + 1) as f64, *p))
                    .collect(),
                PAPER,
                Mark::Paper,
            ),
        ],
    );
    p.include_zero = true;
    p.legend = Legend::LowerRight;
    Figure::new(
                "Table R6: how often W-A* passes the prisms on their lee side as the lateral wind grows, this run against the paper",
                "lateral wind v_w^y (m/s)",
                vec![p],
            )
            .note(format!(
                "{} seeded start/goal pairs (seed {seed}) across two columns of prisms (config/worlds/table_r6.toml); \
                 k5, k6, k7 = 5, 0.001, 25; the wind blows toward +y where y > 0 and toward -y where y < 0.",
                super::R6_PAIRS
            ))
}

/// `delay.png`: IWSO's delay over t_w, and the WSO's (which has no window) as a level.
fn delay_figure(rows: &[Value], seed: u64) -> Figure {
    let iwso: Vec<&Value> = rows.iter().filter(|r| r["observer"] == "iwso").collect();
    let iwso: Vec<Value> = iwso.into_iter().cloned().collect();
    let pts = col(&iwso, "t_w_s", "delay_s", 1.0);
    let (x0, x1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let mut curves = vec![Curve::new("IWSO, order 3, roots -0.5 /s", pts, OURS, Mark::LineDots)];
    if let Some(w) = rows
        .iter()
        .find(|r| r["observer"] == "wso")
        .and_then(|r| r["delay_s"].as_f64())
        && x0 <= x1
    {
        curves.insert(
            0,
            Curve::new(
                format!("WSO, L = 0.5 (no window): {w:.2} s"),
                vec![(x0, w), (x1, w)],
                SECOND,
                Mark::Dashed,
            ),
        );
    }
    let mut p = Plot::new("delay of the east force estimate", "delay (s)", curves);
    p.include_zero = true;
    Figure::new(
        "Section VI.C: time delay of the force estimate, WSO against IWSO over the sliding window t_w",
        "sliding window t_w (s)",
        vec![p],
    )
    .note(format!(
        "R15 wind at 5 m/s, 25 s hover, no feed-forward, seed {seed}. Delay: the lag minimising the RMS of F^(t + lag) - F(t), \
         searched 0..3 s. At t_w = 0 the integrals vanish and IWSO is a WSO of gain L2 = 1.5 (three times the WSO's). \
         Tables R1-R6 of the supplementary hold no delay values."
    ))
}

/// `defaults`: a panel a personality, the median RMSE of each configuration per scenario
/// (numbered as in the note); the headless hovers with a command delay are in the table only.
fn defaults_figure(rows: &[Value]) -> Figure {
    let scenarios = super::SCENARIOS;
    // The estimate's telemetry (where the defaults are chosen) solid, the exact state dashed.
    let configs = [
        ("paper", "gps", "paper's gains, estimate", SECOND, Mark::LineDots),
        ("default", "gps", "the default, estimate", OURS, Mark::LineDots),
        ("paper", "ideal", "paper's gains, exact state", SECOND, Mark::Dashed),
        ("default", "ideal", "the default, exact state", OURS, Mark::Dashed),
    ];
    let plots: Vec<Plot> = ["px4", "ardupilot"]
        .iter()
        .map(|ap| {
            let curves = configs
                .iter()
                .map(|(name, telemetry, label, colour, mark)| {
                    let pts = scenarios
                        .iter()
                        .enumerate()
                        .filter_map(|(i, (sc, _))| {
                            let r = rows.iter().find(|r| {
                                r["scenario"] == *sc
                                    && r["autopilot"] == *ap
                                    && r["config"] == *name
                                    && r["telemetry"] == *telemetry
                            })?;
                            Some(((i + 1) as f64, r["rmse_m"].as_f64()?))
                        })
                        .collect();
                    Curve::new(*label, pts, *colour, *mark)
                })
                .collect();
            let mut p = Plot::new(
                format!("{ap}: the default mission, median of the seeds"),
                "position RMSE (m)",
                curves,
            );
            p.include_zero = true;
            p.legend = Legend::UpperLeft;
            p
        })
        .collect();
    let numbered: Vec<String> = scenarios
        .iter()
        .enumerate()
        .map(|(i, (sc, _))| format!("{} {sc}", i + 1))
        .collect();
    Figure::new(
        "The default configuration against the paper's gains: the default mission in each bundled scenario",
        "scenario",
        plots,
    )
    .note(format!(
        "Scenarios: {}. Flown over loopback UDP as `demo` flies it; the headless hovers with a command delay \
         are in defaults.csv.",
        numbered.join(", ")
    ))
}

#[cfg(test)]
#[path = "figures_tests.rs"]
mod tests;
