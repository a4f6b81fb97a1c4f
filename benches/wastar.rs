//! W-A* benchmarks: (a) the Table R3 query, (b) the 200×200×50 pillar world,
//! ours against `pathfinding::astar` on the same graph and costs.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use wind_driver::cmd::planner_scenarios::{PathfindingGraph, pillars_3d, r3_box_grid};
use wind_driver::planning::front_end::risk::Risk;
use wind_driver::planning::front_end::wastar::{WaStar, WaStarParams};

fn bench_r3(c: &mut Criterion) {
    let grid = r3_box_grid(2.0, 3.0);
    let p = WaStarParams {
        k5: 20.0,
        k6: 0.4,
        k7: 10.0,
        ..Default::default()
    };
    let (a, b) = (Vector3::new(2.0, 4.0, 0.0), Vector3::new(8.0, 5.0, 0.0));
    let mut risk = Risk::new();
    let mut planner = WaStar::new(p);
    risk.compute(&grid, [0.0, 8.0], &p).unwrap();
    let path = planner.plan(&grid, &risk, a, b).unwrap();
    println!("R3: cost {:.6} cells, {} expansions", path.cost, path.expansions);
    c.bench_function("r3_plan", |bn| {
        bn.iter(|| planner.plan(&grid, &risk, black_box(a), black_box(b)).unwrap())
    });
    c.bench_function("r3_risk_and_plan", |bn| {
        bn.iter(|| {
            risk.compute(&grid, black_box([0.0, 8.0]), &p).unwrap();
            planner.plan(&grid, &risk, a, b).unwrap()
        })
    });
}

fn bench_pillars(c: &mut Criterion) {
    let (grid, wind, start, goal) = pillars_3d(7).unwrap();
    let p = WaStarParams::default();
    let mut risk = Risk::new();
    risk.compute(&grid, wind, &p).unwrap();
    let mut planner = WaStar::new(p);
    let ours = planner.plan(&grid, &risk, start, goal).unwrap();
    let mut exact = WaStar::new(WaStarParams {
        heuristic_weight: 1.0,
        ..p
    });
    let optimal = exact.plan(&grid, &risk, start, goal).unwrap();
    let theirs = PathfindingGraph::new(&grid, &risk).astar_cost(start, goal).unwrap();
    println!(
        "pillars: ours {:.6} cells ({} expansions, {} cells), ours tb=1 {:.6} ({} expansions), pathfinding {:.6}",
        ours.cost,
        ours.expansions,
        ours.cells.len(),
        optimal.cost,
        optimal.expansions,
        theirs
    );
    assert!((optimal.cost - theirs).abs() < 1e-6, "costs disagree");
    assert!(ours.cost <= theirs * (1.0 + 1e-4) + 1e-6);

    let mut g = c.benchmark_group("pillars_3d");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("grid_build", |bn| bn.iter(|| pillars_3d(black_box(7)).unwrap()));
    g.bench_function("risk", |bn| {
        bn.iter(|| risk.compute(&grid, black_box(wind), &p).unwrap())
    });
    g.bench_function("wastar", |bn| {
        bn.iter(|| planner.plan(&grid, &risk, black_box(start), goal).unwrap())
    });
    g.bench_function("wastar_tb1", |bn| {
        bn.iter(|| exact.plan(&grid, &risk, black_box(start), goal).unwrap())
    });
    g.bench_function("pathfinding_astar", |bn| {
        let graph = PathfindingGraph::new(&grid, &risk);
        bn.iter(|| graph.astar_cost(black_box(start), goal).unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: criterion's charts need system fonts this project does not require.
    config = Criterion::default().without_plots();
    targets = bench_r3, bench_pillars
}
criterion_main!(benches);
