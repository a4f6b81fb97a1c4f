//! The back-end experiments of the supplementary, through the companion's own optimiser: r1
//! (Table R1, the jerk weight k_e) and r2 (Table R2, the feasibility weight k_f) on the lee path
//! W-A* finds in the Table R3 world, and r5 (Table R5, a tailwind along a straight mission flown
//! in receding horizons: faster, harder, cheaper with an open end; with a stop at the goal, as
//! far as braking against the tailwind allows).
//!
//! Paper frame x east, y north; the planner's NED is (y, x). The R1/R2 solves are wind-free at a
//! fixed nominal speed, as the oracle (`backend_socp2.py`, A/m = 0) and the back end's own tests.

use crate::cmd::planner_scenarios::{TABLE_R3_WORLD, paper, paper_grid};
use crate::frames::enu_to_ned;
use crate::planning::back_end::{
    BackendConfig, BoxObstacles, EndState, EnergyConfig, Plan, PlanRequest, RecedingConfig, TerminalCondition,
    TimeAllocation, Wind, plan, plan_receding, propulsion_energy, rest_to_rest_min_time,
};
use crate::planning::front_end::risk::Risk;
use crate::planning::front_end::wastar::{WaStar, WaStarParams};
use crate::planning::obstacles::ObstacleMap;
use nalgebra::Vector3;
use serde_json::json;
use std::time::Instant;

type V3 = Vector3<f64>;

/// The default vehicle's horizontal rotor drag over its mass, A/m (1/s).
const DRAG_PER_MASS: f64 = 0.41;
/// The jerk weight's scale in r1 and r2. With EGO's unscaled differences (scale 1, the flying
/// default) k_e hardly competes with the clearance term and Table R1's trend all but vanishes
/// (0.902 -> 0.898 m); weighing the physical jerk (scale 1/dt^6, about 9e5 here) drowns the
/// clearance term instead. The paper's scaling is unknown; at 120 the distance falls with k_e as
/// in Table R1 (0.81 -> 0.56 m against the paper's 0.78 -> 0.49) and max |a| with k_f as in R2.
const TABLE_JERK_SCALE: f64 = 120.0;

/// r2's fixed nominal speed (m/s): just fast enough that the R3 lee path needs more than a_max,
/// so k_f decides how much the soft limit gives. From 2.5 m/s on the hard clearance sets the
/// acceleration (3.64 m/s^2 at 2.5, 6.11 at 3) and k_f changes nothing.
const R2_SPEED_M_S: f64 = 2.2;

/// The paper's Table R1 distances (m) for k_e = 0, 0.5, ..., 3.5.
const PAPER_R1_DIST: [f64; 8] = [1.08, 0.78, 0.86, 0.67, 0.69, 0.79, 0.53, 0.49];

/// The paper's Table R2 (k_f, max |a|, max distance) rows.
const PAPER_R2: [(f64, f64, f64); 5] = [
    (0.5, 3.981, 0.774),
    (1.0, 3.735, 0.752),
    (1.5, 3.754, 0.639),
    (2.0, 3.635, 0.586),
    (2.5, 3.574, 0.502),
];

/// The paper's Table R5 (max vel, max acc, energy J) for v_w^x = 1..6 m/s.
const PAPER_R5: [(f64, f64, f64); 6] = [
    (2.69, 4.07, 256.47),
    (2.78, 4.33, 251.80),
    (2.96, 4.82, 251.37),
    (2.98, 5.31, 238.95),
    (3.23, 5.85, 235.56),
    (3.46, 6.11, 229.21),
];

/// The Table R3 world's map and the W-A* path from (2, 4) to (8, 5) with the paper's k5, k6, k7
/// = 5, 0.001, 25 in 8 m/s toward +y (0.1 m cells, no inflation: the lee path).
fn r3_lee_path() -> Result<(ObstacleMap, Vec<V3>), String> {
    let (map, grid) = paper_grid("config/worlds/table_r3.toml", TABLE_R3_WORLD)?;
    let params = WaStarParams::default();
    let mut risk = Risk::new();
    risk.compute(&grid, [8.0, 0.0], &params)?;
    let path = WaStar::new(params).plan(&grid, &risk, paper(2.0, 4.0), paper(8.0, 5.0))?;
    // The cell centres with collinear runs merged (`planner_scenarios::R3_LEE_PATH`, with the exact
    // start and goal): the oracle's input. Line-of-sight pruning would cut the corners.
    let mut cells = vec![path.start];
    cells.extend_from_slice(&path.positions);
    cells.push(path.goal);
    cells.dedup();
    let mut out = vec![cells[0]];
    out.extend(
        cells
            .windows(3)
            .filter(|w| (w[1] - w[0]).cross(&(w[2] - w[1])).norm() > 1e-9)
            .map(|w| w[1]),
    );
    out.extend(cells.last().copied());
    Ok((map, out))
}

/// Figures of one plan: (max distance from the lee face y = 6.5 while alongside, paper x in
/// [4, 6]; mean squared jerk over the knot spans).
fn lee_figures(p: &Plan) -> Result<(f64, f64), String> {
    // NED y is paper x, NED x is paper y.
    let d = p
        .samples
        .iter()
        .filter(|s| (4.0..=6.0).contains(&s.p.y))
        .map(|s| s.p.x - 6.5)
        .fold(f64::NEG_INFINITY, f64::max);
    if !d.is_finite() {
        return Err("the trajectory never passes the obstacle".into());
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for s in &p.segments {
        for j in 0..s.control_points.len().saturating_sub(3) {
            sum += s.eval((j as f64 + 0.5) * s.dt).jerk.norm_squared();
            n += 1;
        }
    }
    Ok((d, sum / n.max(1) as f64))
}

/// One back-end solve of the R3 lee path at fixed nominal speed `v_nom` with weights k_e, k_f.
fn r3_solve(map: &ObstacleMap, path: &[V3], k_e: f64, k_f: f64, v_nom: f64) -> Result<(Plan, f64), String> {
    let cfg = BackendConfig {
        k_e,
        k_f,
        k_c: 1.0,
        relinearise: 0,
        jerk_scale: TABLE_JERK_SCALE,
        ..BackendConfig::default()
    };
    let req = PlanRequest {
        path: path.to_vec(),
        start: EndState::rest(path[0]),
        terminal: TerminalCondition::Rest,
        time: TimeAllocation::FixedSpeed(v_nom),
        wind: Wind::default(),
        initial_yaw: 0.0,
    };
    let t0 = Instant::now();
    let p = plan(&req, &cfg, map).map_err(|e| format!("k_e {k_e}, k_f {k_f}: {e}"))?;
    Ok((p, t0.elapsed().as_secs_f64() * 1e3))
}

/// Table R1: k_f = 0, k_c = 1, k_e = 0, 0.5, ..., 3.5 at v_nom = 2 m/s.
pub fn r1() -> Result<Vec<serde_json::Value>, String> {
    let (map, path) = r3_lee_path()?;
    let mut rows = Vec::new();
    for (k, paper_d) in PAPER_R1_DIST.iter().enumerate() {
        let k_e = 0.5 * k as f64;
        let (p, ms) = r3_solve(&map, &path, k_e, 0.0, 2.0)?;
        let (d, jerk) = lee_figures(&p)?;
        rows.push(json!({
            "k_e": k_e,
            "max_distance_m": d,
            "max_acc": p.max_acc,
            "mean_sq_jerk": jerk,
            "min_clearance_m": p.min_clearance,
            "paper_max_distance_m": paper_d,
            "solves": p.stats.solves,
            "solve_ms": ms,
        }));
    }
    Ok(rows)
}

/// Table R2: k_e = 2.5, k_c = 1, k_f = 0.5, ..., 2.5 at `R2_SPEED_M_S` (a_max = 3 is soft, so
/// max |a| stays above it and falls as k_f grows).
pub fn r2() -> Result<Vec<serde_json::Value>, String> {
    let (map, path) = r3_lee_path()?;
    let mut rows = Vec::new();
    for (k_f, paper_a, paper_d) in PAPER_R2 {
        let (p, ms) = r3_solve(&map, &path, 2.5, k_f, R2_SPEED_M_S)?;
        let (d, _) = lee_figures(&p)?;
        rows.push(json!({
            "k_f": k_f,
            "max_distance_m": d,
            "max_acc": p.max_acc,
            "max_excess": p.max_excess,
            "paper_max_acc": paper_a,
            "paper_max_distance_m": paper_d,
            "solves": p.stats.solves,
            "solve_ms": ms,
        }));
    }
    Ok(rows)
}

/// Table R5: a 20 m straight mission toward paper +x with a tailwind v_w^x = 1..6 m/s, min time
/// in 7.5 m receding horizons; the full rotor-drag model (A/m = 0.41); energy by momentum theory.
/// Two missions per wind. The main columns end with a free velocity (the goal is a gate passed at
/// speed, as the back end's own R5 test): the paper's trends. The `rest_` columns stop at the
/// goal, every horizon's end speed leaving room to stop: the tailwind helps up to 2-3 m/s and
/// then costs, because braking against it leaves only a_max − (A/m)·v_w at low speed; the
/// time-optimal bound (`bound_duration_s`, one switch from full thrust to full braking) has the
/// same shape, so that is the physics of this vehicle, not the planner (spec §7).
pub fn r5() -> Result<Vec<serde_json::Value>, String> {
    let path = vec![paper(0.0, 0.0), paper(20.0, 0.0)];
    let cfg = BackendConfig {
        v_nom_max: 12.0,
        ..BackendConfig::default()
    };
    let ecfg = EnergyConfig::default();
    let mut rows = Vec::new();
    for (i, (pv, pa, pe)) in PAPER_R5.into_iter().enumerate() {
        let vw = (i + 1) as f64;
        let wind = Wind::with_self_drag(enu_to_ned(&V3::new(vw, 0.0, 0.0)), DRAG_PER_MASS);
        let fly = |terminal| {
            let req = PlanRequest {
                path: path.clone(),
                start: EndState::rest(path[0]),
                terminal,
                time: TimeAllocation::MinTime,
                wind,
                initial_yaw: 0.0,
            };
            let t0 = Instant::now();
            let p = plan_receding(&req, &cfg, &RecedingConfig::default(), &BoxObstacles::default())
                .map_err(|e| format!("v_w {vw}: {e}"))?;
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            let e = propulsion_energy(&p.samples, &wind, &ecfg).map_err(|e| e.to_string())?;
            Ok::<_, String>((p, e.energy_j, ms))
        };
        let (p, energy, ms) = fly(TerminalCondition::Free)?;
        let (rest, rest_energy, rest_ms) = fly(TerminalCondition::Rest)?;
        let bound = rest_to_rest_min_time(20.0, cfg.a_max, DRAG_PER_MASS, vw);
        rows.push(json!({
            "v_w_x": vw,
            "max_vel": p.max_speed,
            "max_acc": p.max_acc,
            "max_ctrl_acc": p.max_ctrl_acc,
            "energy_j": energy,
            "duration_s": p.duration,
            "end_speed_m_s": p.samples.last().map_or(0.0, |s| s.v.norm()),
            "paper_max_vel": pv,
            "paper_max_acc": pa,
            "paper_energy_j": pe,
            "horizons": p.segments.len(),
            "solves": p.stats.solves,
            "plan_ms": ms,
            "rest_max_vel": rest.max_speed,
            "rest_max_acc": rest.max_acc,
            "rest_energy_j": rest_energy,
            "rest_duration_s": rest.duration,
            "rest_soft_feasible": rest.soft_feasible,
            "rest_plan_ms": rest_ms,
            "bound_duration_s": bound,
        }));
    }
    Ok(rows)
}
