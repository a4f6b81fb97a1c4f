//! Back-end timing: one Clarabel solve of the Table R3 scenario (26 control points, target ≤ 3 ms)
//! and a full min-time plan (bisection with re-linearisation) of the same scenario.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use wind_driver::planning::back_end::{BackendConfig, TimeAllocation, bench_scenario, plan};

fn single_solve(c: &mut Criterion) {
    let (req, map, cfg) = bench_scenario();
    let n = plan(&req, &cfg, &map).map(|p| p.control_points().len()).unwrap_or(0);
    c.bench_function(&format!("backend single solve ({n} control points)"), |b| {
        b.iter(|| plan(black_box(&req), &cfg, &map))
    });
}

fn min_time_plan(c: &mut Criterion) {
    let (mut req, map, _) = bench_scenario();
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

criterion_group!(benches, single_solve, min_time_plan);
criterion_main!(benches);
