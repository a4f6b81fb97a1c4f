//! Planner timings for `wind-driver bench`: a W-A* query on the Table R3 map, W-A* on the 3D
//! pillar world against the `pathfinding` crate's A* on the same graph and costs, one back-end
//! solve, and a whole replan (front end + back end) on the Table R3 world. The planning modules
//! never read the clock; this application layer does.

use super::planner_scenarios::{LAYER_ALT_M, PathfindingGraph, TABLE_R3_WORLD, backend_r3, paper, pillars_3d};
use crate::planning::back_end::{EndState, plan};
use crate::planning::front_end::grid::Grid;
use crate::planning::front_end::risk::Risk;
use crate::planning::front_end::wastar::{WaStar, WaStarParams};
use crate::planning::planner::Planner;
use crate::planning::world::obstacle_map;
use nalgebra::Vector3;
use serde_json::{Value, json};
use std::hint::black_box;
use std::time::Instant;
use wind_common::config_file::parse_toml;
use wind_common::world::WorldFile;

type V3 = Vector3<f64>;

/// Planner altitude (NED z, m) of the R3 queries.
const ALT_Z: f64 = -LAYER_ALT_M;

/// Times `f` `n` times: `{"p50_ms", "p99_ms", "min_ms", "max_ms", "samples"}` (and `target_ms` if given)
/// with `f`'s last result.
fn time<T>(n: usize, target_ms: Option<f64>, mut f: impl FnMut() -> Result<T, String>) -> Result<(Value, T), String> {
    let mut ms = Vec::with_capacity(n);
    let mut last = None;
    for _ in 0..n.max(1) {
        let (r, t) = timed(&mut f)?;
        ms.push(t);
        last = Some(r);
    }
    Ok((summary(ms, target_ms), last.ok_or("no sample")?))
}

/// One call of `f`: its result and how long it took (ms).
fn timed<T>(mut f: impl FnMut() -> Result<T, String>) -> Result<(T, f64), String> {
    let t0 = Instant::now();
    let r = black_box(f()?);
    Ok((r, t0.elapsed().as_secs_f64() * 1e3))
}

/// `{"p50_ms", "p99_ms", "min_ms", "max_ms", "samples"}` of `ms` (not empty), with `target_ms`
/// and `meets_target` if a target is given.
fn summary(mut ms: Vec<f64>, target_ms: Option<f64>) -> Value {
    ms.sort_by(f64::total_cmp);
    let p99 = ms[((ms.len() as f64 * 0.99).ceil() as usize).clamp(1, ms.len()) - 1];
    let mut v = json!({
        "p50_ms": ms[(ms.len() - 1) / 2],
        "p99_ms": p99,
        "min_ms": ms[0],
        "max_ms": ms[ms.len() - 1],
        "samples": ms.len(),
    });
    if let Some(t) = target_ms {
        let p50 = ms[(ms.len() - 1) / 2];
        v = with(v, json!({ "target_ms": t, "meets_target": p50 <= t }));
    }
    v
}

/// Adds `extra`'s fields to the object `v`.
fn with(mut v: Value, extra: Value) -> Value {
    if let (Some(o), Value::Object(e)) = (v.as_object_mut(), extra) {
        o.extend(e);
    }
    v
}

/// The five planner benchmarks as `{"wastar_r3", "wastar_3d", "pathfinding_3d", "backend",
/// "replan"}`, each with `p50_ms` and `samples`. Errs if the two 3D costs disagree.
pub fn planner_benches() -> Result<Value, String> {
    let w: WorldFile = parse_toml("config/worlds/table_r3.toml", TABLE_R3_WORLD).map_err(|e| e.to_string())?;
    let map = obstacle_map(&w, 1.0, 4.0)?;
    let (start, goal) = (paper(2.0, 4.0), paper(8.0, 5.0));
    let wind = V3::new(8.0, 0.0, 0.0); // toward paper +y (NED north)

    // W-A* on the R3 grid (0.1 m, no inflation), the risk computed once.
    let grid = Grid::build(&map, 0.1, 0.0, Some(ALT_Z))?;
    let params = WaStarParams::default();
    let mut risk = Risk::new();
    risk.compute(&grid, [wind.x, wind.y], &params)?;
    let mut search = WaStar::new(params);
    let (wastar_r3, path) = time(200, Some(0.5), || search.plan(&grid, &risk, start, goal))?;
    let wastar_r3 = with(
        wastar_r3,
        json!({ "cost_cells": path.cost, "expansions": path.expansions }),
    );

    // The pillar world: our optimal W-A* (heuristic weight 1) and pathfinding's A*, same costs.
    let (grid3, wind3, s3, g3) = pillars_3d(7)?;
    risk.compute(&grid3, wind3, &params)?;
    let mut exact = WaStar::new(WaStarParams {
        heuristic_weight: 1.0,
        ..params
    });
    // Warmed up, then interleaved (two of ours, one of theirs, three times), so that the ratio
    // compares runs made while the shared machine ran at the same speed.
    let graph = PathfindingGraph::new(&grid3, &risk);
    let mut path3 = exact.plan(&grid3, &risk, s3, g3)?;
    let mut cost3 = graph.astar_cost(s3, g3)?;
    let (mut ours_ms, mut theirs_ms) = (vec![], vec![]);
    for _ in 0..3 {
        for _ in 0..2 {
            let t;
            (path3, t) = timed(|| exact.plan(&grid3, &risk, s3, g3))?;
            ours_ms.push(t);
        }
        let t;
        (cost3, t) = timed(|| graph.astar_cost(s3, g3))?;
        theirs_ms.push(t);
    }
    let (ours, theirs) = (summary(ours_ms, Some(60.0)), summary(theirs_ms, None));
    if (path3.cost - cost3).abs() > 1e-6 * cost3.abs().max(1.0) {
        return Err(format!(
            "bench: W-A* cost {:.9} and pathfinding cost {cost3:.9} cells disagree",
            path3.cost
        ));
    }
    let mut weighted = WaStar::new(params);
    let (tb, _) = time(2, None, || weighted.plan(&grid3, &risk, s3, g3))?;
    let ratio = theirs["p50_ms"].as_f64().unwrap_or(f64::NAN) / ours["p50_ms"].as_f64().unwrap_or(f64::NAN);
    let dims = grid3.dims();
    let wastar_3d = with(
        ours,
        json!({
            "cost_cells": path3.cost,
            "pathfinding_cost_cells": cost3,
            "speedup_vs_pathfinding": ratio,
            "expansions": path3.expansions,
            "heuristic_weight_default_p50_ms": tb["p50_ms"],
            "cells": dims,
        }),
    );
    let pathfinding_3d = with(theirs, json!({ "cost_cells": cost3 }));

    // One Clarabel solve of the bench scenario.
    let (req, boxes, cfg) = backend_r3();
    let (backend, p) = time(50, Some(2.0), || plan(&req, &cfg, &boxes).map_err(|e| e.to_string()))?;
    let backend = with(
        backend,
        json!({ "control_points": p.control_points().len(), "solves": p.stats.solves }),
    );

    // A whole replan from rest at (2, 4) to (8, 5) in the R3 world, on the shipped planner
    // settings (`config/companion.toml`: a_max 4 m/s², so 8 m/s of wind, 3.3 m/s² to hold
    // still, leaves room to fly; the paper's 3.0 leaves none and no plan is soft-feasible).
    let shipped = crate::config::CompanionConfig::bundled();
    let k = shipped.vehicle.drag_xy_n_s_per_m / shipped.vehicle.mass_kg;
    let mut planner = Planner::new(map, &shipped.planner, ALT_Z, k, 1.8, 35.0)?;
    // Each sample searches afresh: the same query would otherwise be answered by the tree.
    let (replan, planned) = time(21, Some(20.0), || {
        planner.forget_search();
        planner.plan(EndState::rest(start), goal, wind)
    })?;
    let replan = with(
        replan,
        plan_figures(&planned, start, goal, wind, k, shipped.planner.a_max_m_s2)?,
    );

    // The replan a flight makes: 1 s into that plan, the wind estimate moved by 1 m/s, searched
    // from the flown plan's speed.
    let moving = state_at(&planned, 1.0)?;
    let wind2 = wind + V3::new(0.6, 0.8, 0.0);
    let hint = Some(planned.plan.stats.v_nom);
    let (warm, warm_plan) = time(21, None, || {
        planner.forget_search();
        planner.plan_from_speed(moving, goal, wind2, hint)
    })?;
    let warm = with(
        warm,
        plan_figures(&warm_plan, moving.p, goal, wind2, k, shipped.planner.a_max_m_s2)?,
    );
    // The replan after that one, 0.5 s on, the estimate moved by 0.07 m/s within the same
    // risk bands (14 and 2 cells windward): the front end reads the last search's tree.
    let later_state = state_at(&warm_plan, 0.5)?;
    let wind3 = wind2 - V3::new(0.05, 0.05, 0.0);
    let hint = Some(warm_plan.plan.stats.v_nom);
    let (mut ms, mut same_plan) = (vec![], None);
    for _ in 0..21 {
        planner.forget_search();
        planner.plan_from_speed(moving, goal, wind2, hint)?;
        let (p, t) = timed(|| planner.plan_from_speed(later_state, goal, wind3, hint))?;
        ms.push(t);
        same_plan = Some(p);
    }
    let same_plan = same_plan.ok_or("bench: no same-band replan")?;
    let same = with(
        summary(ms, None),
        plan_figures(&same_plan, later_state.p, goal, wind3, k, shipped.planner.a_max_m_s2)?,
    );
    Ok(json!({
        "wastar_r3": wastar_r3,
        "wastar_3d": wastar_3d,
        "pathfinding_3d": pathfinding_3d,
        "backend": backend,
        "replan": replan,
        "replan_in_flight": warm,
        "replan_same_bands": same,
    }))
}

/// Where a plan puts the vehicle `t` seconds in, as the start of a replan.
fn state_at(p: &crate::planning::planner::Planned, t: f64) -> Result<EndState, String> {
    let s = p
        .plan
        .samples
        .iter()
        .find(|s| s.t >= t)
        .ok_or_else(|| format!("bench: a plan is shorter than {t} s"))?;
    Ok(EndState { p: s.p, v: s.v, a: s.a })
}

/// A plan's figures for the bench: waypoints, solves, whether it is soft-feasible, its duration
/// against the fastest timing of its own path and against the time-optimal rest-to-rest flight
/// along the straight line (a lower bound: it ignores the detour round the obstacles). The wind's component along the line pushes or
/// brakes; its cross component takes k·w_cross of the control acceleration to hold the line,
/// which leaves sqrt(a_max² − (k·w_cross)²) along it. A soft-infeasible plan is a bench failure.
fn plan_figures(
    p: &crate::planning::planner::Planned,
    from: V3,
    to: V3,
    wind: V3,
    k: f64,
    a_max: f64,
) -> Result<Value, String> {
    if !p.plan.soft_feasible {
        return Err(format!(
            "bench: the planner's plan is soft-infeasible (excess {:.3} m/s² over a_max, v_nom {:.2} m/s)",
            p.plan.max_excess, p.plan.stats.v_nom
        ));
    }
    let line = to - from;
    let dir = line / line.norm();
    let along = wind.dot(&dir);
    let cross = (wind - dir * along).xy().norm();
    let budget = a_max * a_max - (k * cross).powi(2);
    let bound = (budget > 0.0)
        .then(|| crate::planning::back_end::rest_to_rest_min_time(line.norm(), budget.sqrt(), k, along))
        .flatten();
    // The same kind of bound on the plan's own path (round the obstacle, its turns included):
    // what the time allocation costs on the geometry it chose.
    let path_bound = crate::planning::back_end::timed_path_min_time(&p.plan.samples, a_max, k, &wind);
    let st = &p.plan.stats;
    Ok(json!({
        "waypoints": p.waypoints.len(),
        "search_expansions": p.search_expansions,
        "solves": st.solves,
        "candidates": st.candidates,
        "iterations": st.iterations,
        "solver_ms": st.solver_ms,
        "iteration_limited": st.iteration_limited,
        "duration_s": p.plan.duration,
        "bound_duration_s": bound,
        "bound_cross_wind_m_s": cross,
        "duration_over_bound": bound.map(|b| p.plan.duration / b),
        "path_bound_duration_s": path_bound,
        "duration_over_path_bound": path_bound.map(|b| p.plan.duration / b),
        "soft_feasible": p.plan.soft_feasible,
        "v_nom": st.v_nom,
    }))
}
