//! Back-end timing: one Clarabel solve of the Table R3 scenario (26 control points, target ≤ 2 ms)
//! and a full min-time plan (`time_allocation`) of the same scenario; and whole replans (W-A* +
//! back end) with the companion's `Planner` on the Table R3 world and the shipped planner
//! settings, from rest and, as in flight, from a moving state searched from the flown speed: the
//! rows of `wind-driver bench --json` (`replan`, `replan_in_flight`).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use std::hint::black_box;
use wind_common::config_file::parse_toml;
use wind_common::world::WorldFile;
use wind_driver::cmd::experiment::TABLE_R3_WORLD;
use wind_driver::cmd::planner_scenarios::backend_r3;
use wind_driver::config::CompanionConfig;
use wind_driver::planning::back_end::{BackendConfig, EndState, TimeAllocation, plan};
use wind_driver::planning::planner::Planner;
use wind_driver::planning::world::obstacle_map;

fn single_solve(c: &mut Criterion) {
    let (req, map, cfg) = backend_r3();
    let n = plan(&req, &cfg, &map).map(|p| p.control_points().len()).unwrap_or(0);
    c.bench_function(&format!("backend single solve ({n} control points)"), |b| {
        b.iter(|| plan(black_box(&req), &cfg, &map))
    });
}

fn min_time_plan(c: &mut Criterion) {
    let (mut req, map, _) = backend_r3();
    req.time = TimeAllocation::MinTime;
    let cfg = BackendConfig {
        ds: 0.4,
        ..BackendConfig::default()
    };
    let solves = plan(&req, &cfg, &map).map(|p| p.stats.solves).unwrap_or(0);
    let mut g = c.benchmark_group("backend");
    g.sample_size(20);
    g.bench_function(format!("min-time plan ({solves} solves)"), |b| {
        b.iter(|| plan(black_box(&req), &cfg, &map))
    });
    g.finish();
}

/// From rest at paper (2, 4) to (8, 5) (NED (4, 2) to (5, 8)) at NED z = −1, 8 m/s toward paper
/// +y; then 1 s into that plan with the wind estimate 1 m/s off, from the flown plan's speed.
fn replan(c: &mut Criterion) {
    let w: WorldFile = parse_toml("table_r3.toml", TABLE_R3_WORLD).unwrap();
    let map = obstacle_map(&w, 1.0, 4.0).unwrap();
    let shipped = CompanionConfig::bundled();
    let k = shipped.vehicle.drag_xy_n_s_per_m / shipped.vehicle.mass_kg;
    let mut planner = Planner::new(map, &shipped.planner, -1.0, k, 1.8, 35.0).unwrap();
    let (start, goal) = (Vector3::new(4.0, 2.0, -1.0), Vector3::new(5.0, 8.0, -1.0));
    let wind = Vector3::new(8.0, 0.0, 0.0);
    let p = planner.plan(EndState::rest(start), goal, wind).unwrap();
    let at = p.plan.samples.iter().find(|s| s.t >= 1.0).copied().unwrap();
    let moving = EndState {
        p: at.p,
        v: at.v,
        a: at.a,
    };
    let (wind2, hint) = (wind + Vector3::new(0.6, 0.8, 0.0), Some(p.plan.stats.v_nom));
    let q = planner.plan_from_speed(moving, goal, wind2, hint).unwrap();
    let mut g = c.benchmark_group("planner");
    g.sample_size(20);
    g.bench_function(format!("replan R3 ({} solves)", p.plan.stats.solves), |b| {
        b.iter(|| {
            planner.forget_search(); // a whole replan, its search included
            planner.plan(black_box(EndState::rest(start)), goal, wind).unwrap()
        })
    });
    g.bench_function(format!("replan R3 in flight ({} solves)", q.plan.stats.solves), |b| {
        b.iter(|| {
            planner.forget_search();
            planner.plan_from_speed(black_box(moving), goal, wind2, hint).unwrap()
        })
    });
    // 0.5 s later, the estimate 0.07 m/s off within the same risk bands: the front end resumes
    // the last search's tree (set up by the replan before it, which is not timed).
    let at = q.plan.samples.iter().find(|s| s.t >= 0.5).copied().unwrap();
    let later = EndState {
        p: at.p,
        v: at.v,
        a: at.a,
    };
    let (wind3, hint3) = (wind2 - Vector3::new(0.05, 0.05, 0.0), Some(q.plan.stats.v_nom));
    g.bench_function("replan R3 in flight in the same bands", |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for _ in 0..iters {
                planner.forget_search();
                planner.plan_from_speed(moving, goal, wind2, hint).unwrap();
                let t0 = std::time::Instant::now();
                black_box(planner.plan_from_speed(black_box(later), goal, wind3, hint3).unwrap());
                total += t0.elapsed();
            }
            total
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: criterion's charts need system fonts this project does not require.
    config = Criterion::default().without_plots();
    targets = single_solve, min_time_plan, replan
}
criterion_main!(benches);
