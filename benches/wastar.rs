//! W-A* benchmarks: (a) the Table R3 query, (b) the 200×200×50 pillar world,
//! ours against `pathfinding::astar` on the same graph and costs.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use pathfinding::prelude::astar;
use wind_driver::cmd::planner_scenarios::pillars_3d;
use wind_driver::planning::front_end::grid::Grid;
use wind_driver::planning::front_end::wastar::{Risk, WaStar, WaStarParams};
use wind_driver::planning::obstacles::{ObstacleMap, Shape};

/// pathfinding needs `Ord` costs: scale cells by 1e9 (rounding error < 1e-6 per path).
const SCALE: f64 = 1e9;

fn r3_grid() -> Grid {
    let b = Shape::Box {
        center: Vector3::new(5.0, 5.0, 0.0),
        half: Vector3::new(1.0, 1.5, 5.0),
    };
    let bounds = (Vector3::new(0.0, 0.0, -1.0), Vector3::new(10.0, 10.0, 1.0));
    let map = ObstacleMap::new(vec![b], Some(bounds), 0.0).unwrap();
    Grid::build(&map, 0.1, 0.0, Some(0.0)).unwrap()
}

/// Octile / 3D-diagonal distance in cells (admissible; same as the planner's with weight 1).
fn diag(a: [usize; 3], b: [usize; 3]) -> f64 {
    let mut d = [a[0].abs_diff(b[0]), a[1].abs_diff(b[1]), a[2].abs_diff(b[2])].map(|x| x as f64);
    d.sort_by(f64::total_cmp);
    d[2] + (2f64.sqrt() - 1.0) * d[1] + (3f64.sqrt() - 2f64.sqrt()) * d[0]
}

/// Runs pathfinding's A* on the planner's graph; returns the cost in cells.
fn pathfinding_astar(grid: &Grid, risk: &Risk, start: Vector3<f64>, goal: Vector3<f64>) -> Option<f64> {
    let (s, t) = (grid.cell_of(&start)?, grid.cell_of(&goal)?);
    let (si, ti) = (grid.index(s)?, grid.index(t)?);
    let [nx, ny, nz] = grid.dims();
    let dk: &[i64] = if nz == 1 { &[0] } else { &[-1, 0, 1] };
    let mut nbrs = Vec::new();
    for di in -1..=1i64 {
        for dj in -1..=1i64 {
            for &k in dk {
                if (di, dj, k) != (0, 0, 0) {
                    nbrs.push((di, dj, k, ((di * di + dj * dj + k * k) as f64).sqrt()));
                }
            }
        }
    }
    let (occ, cost) = (grid.occupancy(), risk.costs());
    let successors = |&u: &usize| {
        let c = grid.cell(u);
        nbrs.iter().filter_map(move |&(di, dj, dk, step)| {
            let (i, j, k) = (c[0] as i64 + di, c[1] as i64 + dj, c[2] as i64 + dk);
            if i < 0 || j < 0 || k < 0 || i >= nx as i64 || j >= ny as i64 || k >= nz as i64 {
                return None;
            }
            let v = ((i as usize) * ny + j as usize) * nz + k as usize;
            (!occ[v]).then(|| (v, ((step + cost[v]) * SCALE).round() as u64))
        })
    };
    let h = |&u: &usize| (diag(grid.cell(u), t) * SCALE).floor() as u64;
    astar(&si, successors, h, |&u| u == ti).map(|(_, c)| c as f64 / SCALE)
}

fn bench_r3(c: &mut Criterion) {
    let grid = r3_grid();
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
    let theirs = pathfinding_astar(&grid, &risk, start, goal).unwrap();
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
        bn.iter(|| pathfinding_astar(&grid, &risk, black_box(start), goal).unwrap())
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
