//! Tests for `wastar.rs` (kept apart so each file stays short).

use super::*;
use crate::cmd::planner_scenarios::{PathfindingGraph, r3_box_grid, unit};
use crate::planning::front_end::risk::{alpha_extents, bands};
use pathfinding::prelude::{astar, dijkstra};
use rand::SeedableRng;
use rand_xoshiro::SplitMix64;

/// Runs the R3 query; returns (cost, mean y in m of path cells within the box's x columns).
fn r3(grid: &Grid, k5: f64, k6: f64, k7: f64, vy: f64) -> (f64, f64) {
    let p = WaStarParams {
        k5,
        k6,
        k7,
        ..WaStarParams::default()
    };
    let mut risk = Risk::new();
    risk.compute(grid, [0.0, vy], &p).unwrap();
    let path = WaStar::new(p)
        .plan(grid, &risk, Vector3::new(2.0, 4.0, 0.0), Vector3::new(8.0, 5.0, 0.0))
        .unwrap();
    assert_eq!((path.cells[0], *path.cells.last().unwrap()), ([20, 40, 0], [80, 50, 0]));
    let cols: Vec<usize> = (0..grid.len())
        .filter(|&i| grid.occupancy()[i])
        .map(|i| grid.cell(i)[0])
        .collect();
    let (lo, hi) = (*cols.iter().min().unwrap(), *cols.iter().max().unwrap());
    let ys: Vec<f64> = path
        .cells
        .iter()
        .filter(|c| (lo..=hi).contains(&c[0]))
        .map(|c| c[1] as f64)
        .collect();
    (path.cost, ys.iter().sum::<f64>() / ys.len() as f64 * 0.1 + 0.05)
}

#[test]
fn alpha_extents_1_to_8() {
    let want = [
        (2, -1),
        (4, -1),
        (5, -2),
        (7, -2),
        (9, -2),
        (10, -3),
        (12, -3),
        (13, -3),
    ];
    for (v, w) in (1..=8).zip(want) {
        assert_eq!(alpha_extents(v as f64), w, "v = {v}");
        assert_eq!(alpha_extents(-(v as f64)), w);
    }
    assert_eq!(alpha_extents(0.0), (0, 0));
    assert_eq!(alpha_extents(f64::NAN), (0, 0));
}

#[test]
fn table_r3_matches_oracle() {
    // Oracle costs: wastar.py astar() on build_map(), 17 significant digits.
    for (w, h, lee, wind, calm) in [
        (2.0, 3.0, 83.74011537017756, 83.55557545226364, 69.11269837220806),
        (3.0, 2.0, 79.59797974644664, 79.41343982853269, 64.97056274847711),
    ] {
        let grid = r3_box_grid(w, h);
        for k5 in [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 29.9] {
            let (cost, y) = r3(&grid, k5, 0.4, 30.0 - k5, 8.0);
            assert!(y > 5.0, "{w}x{h} k5={k5}: expected lee, mean y {y}");
            assert!((cost - lee).abs() < 1e-6, "{w}x{h} k5={k5}: cost {cost} vs {lee}");
        }
        let (cost, y) = r3(&grid, 30.0, 0.4, 0.0, 8.0);
        assert!(y < 5.0 && (cost - wind).abs() < 1e-6, "k5=30: y {y} cost {cost}");
        let (cost, y) = r3(&grid, 5.0, 0.001, 25.0, 8.0);
        assert!(y > 5.0 && (cost - lee).abs() < 1e-6, "paper values: y {y} cost {cost}");
        let (cost, y) = r3(&grid, 5.0, 0.001, 25.0, 0.0);
        assert!(y < 5.0 && (cost - calm).abs() < 1e-6, "no wind: y {y} cost {cost}");
    }
    // docs/maths.md §5.3 rounded values.
    let g = r3_box_grid(2.0, 3.0);
    assert!((r3(&g, 0.0, 0.4, 30.0, 0.0).0 - 69.11).abs() < 0.01);
    assert!((r3(&g, 29.9, 0.4, 30.0 - 29.9, 8.0).0 - 83.74).abs() < 0.01);
    assert!((r3(&g, 0.0, 0.4, 30.0, 0.0).1 - 3.45).abs() < 1e-9);
}

/// Random occupancy with `fill` fraction occupied.
fn random_grid(dims: [usize; 3], fill: f64, s: &mut SplitMix64) -> Grid {
    let occ = (0..dims.iter().product()).map(|_| unit(s) < fill).collect();
    Grid::from_occupancy(Vector3::new(-1.0, 2.0, 0.5), 0.1, dims, occ).unwrap()
}

/// Cell-pair definition of the risk, straight from docs/maths.md §5.2.
fn brute_risk(grid: &Grid, wind: [f64; 2], p: &WaStarParams) -> Vec<f64> {
    let mut out = vec![0.0; grid.len()];
    for (idx, g) in out.iter_mut().enumerate() {
        let c = grid.cell(idx);
        if !grid.is_free(c) {
            continue;
        }
        for (a, &v) in wind.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            let (ap, am) = alpha_extents(v);
            let s = if v > 0.0 { -1 } else { 1 };
            let best = (0..grid.dims()[a])
                .filter(|&o| {
                    let mut oc = c;
                    oc[a] = o;
                    !grid.is_free(oc)
                })
                .map(|o| s * (c[a] as i64 - o as i64))
                .filter(|&al| al >= am && al <= ap && al != 0)
                .map(i64::abs)
                .min();
            if let Some(al) = best {
                *g += p.k5 * (-p.k6 * al as f64).exp() + p.k7;
            }
        }
    }
    out
}

#[test]
fn risk_sweep_matches_pairwise_definition() {
    let mut s = SplitMix64::seed_from_u64(11);
    let mut risk = Risk::new();
    for trial in 0..40 {
        let dims = if trial % 2 == 0 { [23, 19, 1] } else { [13, 17, 4] };
        let grid = random_grid(dims, 0.15, &mut s);
        let mut w = [unit(&mut s) * 18.0 - 9.0, unit(&mut s) * 18.0 - 9.0];
        if trial % 5 == 0 {
            w[trial % 2] = 0.0;
        }
        let p = WaStarParams {
            k5: unit(&mut s) * 25.0,
            k6: unit(&mut s) * 0.4,
            k7: 5.0,
            ..Default::default()
        };
        risk.compute(&grid, w, &p).unwrap();
        let want = brute_risk(&grid, w, &p);
        for (i, (a, b)) in risk.costs().iter().zip(&want).enumerate() {
            assert!(
                (a - b).abs() < 1e-12,
                "trial {trial} cell {:?}: {a} vs {b}",
                grid.cell(i)
            );
        }
    }
}

#[test]
fn optimal_like_pathfinding() {
    let mut s = SplitMix64::seed_from_u64(5);
    let mut exact = WaStar::new(WaStarParams {
        heuristic_weight: 1.0,
        ..Default::default()
    });
    let mut weighted = WaStar::default();
    let mut risk = Risk::new();
    let mut checked = 0;
    for trial in 0..60 {
        let dims = if trial % 2 == 0 { [40, 35, 1] } else { [14, 12, 9] };
        let grid = random_grid(dims, 0.25, &mut s);
        if trial % 3 == 0 {
            // Large costs spread f over many queue buckets and its overflow heap.
            let scale = if trial % 6 == 3 { 500.0 } else { 3.0 };
            let c = (0..grid.len()).map(|_| unit(&mut s) * scale).collect();
            risk = Risk::from_costs(&grid, c).unwrap();
        } else {
            let p = WaStarParams {
                k5: 5.0,
                k6: 0.2,
                k7: unit(&mut s) * 3.0,
                ..Default::default()
            };
            risk.compute(&grid, [unit(&mut s) * 16.0 - 8.0, unit(&mut s) * 16.0 - 8.0], &p)
                .unwrap();
        }
        let free: Vec<usize> = (0..grid.len()).filter(|&i| !grid.occupancy()[i]).collect();
        let pick = |s: &mut SplitMix64| free[(unit(s) * free.len() as f64) as usize];
        let (a, b) = (pick(&mut s), pick(&mut s));
        let (pa, pb) = (grid.center(grid.cell(a)), grid.center(grid.cell(b)));
        let graph = PathfindingGraph::new(&grid, &risk);
        let dj = dijkstra(&a, |&u| graph.successors(u), |&u| u == b);
        let target = grid.cell(b);
        let asr = astar(
            &a,
            |&u| graph.successors(u),
            |&u| graph.heuristic(u, target),
            |&u| u == b,
        );
        let mine = exact.plan(&grid, &risk, pa, pb);
        let mine_w = weighted.plan(&grid, &risk, pa, pb);
        match (dj, asr) {
            (Some((_, dc)), Some((_, ac))) => {
                assert_eq!(dc, ac);
                let (opt, m, w) = (dc as f64 / PathfindingGraph::SCALE, mine.unwrap(), mine_w.unwrap());
                assert!(
                    (m.cost - opt).abs() < 1e-6,
                    "trial {trial}: {} vs optimum {opt}",
                    m.cost
                );
                assert!(w.cost >= opt - 1e-6 && w.cost <= opt * (1.0 + 1e-4) + 1e-6);
                // The reported cost is the sum of the returned path's costs.
                let sum: f64 = m
                    .cells
                    .windows(2)
                    .map(|p| {
                        let d = (0..3).map(|i| p[0][i].abs_diff(p[1][i]).pow(2)).sum::<usize>() as f64;
                        d.sqrt() + risk.costs()[grid.index(p[1]).unwrap()]
                    })
                    .sum();
                assert!((sum - m.cost).abs() < 1e-9);
                checked += 1;
            }
            (None, None) => {
                assert!(mine.unwrap_err().contains("unreachable"));
                assert!(mine_w.is_err());
            }
            _ => panic!("dijkstra and astar disagree"),
        }
    }
    assert!(checked > 30, "only {checked} reachable pairs");
}

/// The sum of a path's step lengths and the risks of the cells it enters (cells of cost).
fn path_cost(grid: &Grid, risk: &Risk, cells: &[Cell]) -> f64 {
    cells
        .windows(2)
        .map(|p| {
            let d = (0..3).map(|i| p[0][i].abs_diff(p[1][i]).pow(2)).sum::<usize>() as f64;
            d.sqrt() + risk.costs()[grid.index(p[1]).unwrap()]
        })
        .sum()
}

#[test]
fn a_tree_rooted_at_the_goal_answers_later_starts_optimally() {
    let mut s = SplitMix64::seed_from_u64(11);
    let mut toward = WaStar::new(WaStarParams {
        heuristic_weight: 1.0,
        ..Default::default()
    });
    let p = WaStarParams {
        k5: 5.0,
        k6: 0.2,
        k7: 2.0,
        ..Default::default()
    };
    let mut risk = Risk::new();
    let (mut checked, mut read_off, mut resumed) = (0, 0, 0);
    for trial in 0..40 {
        let dims = if trial % 2 == 0 { [40, 35, 1] } else { [14, 12, 9] };
        let grid = random_grid(dims, 0.2, &mut s);
        risk.compute(&grid, [unit(&mut s) * 16.0 - 8.0, unit(&mut s) * 16.0 - 8.0], &p)
            .unwrap();
        let free: Vec<usize> = (0..grid.len()).filter(|&i| !grid.occupancy()[i]).collect();
        let pick = |s: &mut SplitMix64| free[(unit(s) * free.len() as f64) as usize];
        let (a, b) = (pick(&mut s), pick(&mut s));
        let at = |i: usize| grid.center(grid.cell(i));
        let graph = PathfindingGraph::new(&grid, &risk);
        let optimum = |from: usize| {
            dijkstra(&from, |&u| graph.successors(u), |&u| u == b).map(|(_, c)| c as f64 / PathfindingGraph::SCALE)
        };
        let Some(opt) = optimum(a) else {
            assert!(toward.plan_toward(&grid, &risk, at(a), at(b)).is_err());
            continue;
        };
        let first = toward.plan_toward(&grid, &risk, at(a), at(b)).unwrap();
        assert!(
            (first.cost - opt).abs() < 1e-6,
            "trial {trial}: {} vs {opt}",
            first.cost
        );
        assert!((path_cost(&grid, &risk, &first.cells) - first.cost).abs() < 1e-9);
        assert_eq!(
            (first.cells[0], *first.cells.last().unwrap()),
            (grid.cell(a), grid.cell(b))
        );
        // The vehicle flew on along the path (a cell the tree closed: read off it), or was
        // pushed off it (the search resumed toward the new start): the optimal path either way.
        let along = first.cells[first.cells.len() / 2];
        for (n, from) in [grid.index(along).unwrap(), pick(&mut s), pick(&mut s)]
            .into_iter()
            .enumerate()
        {
            match (toward.reuse(&grid, &risk, at(from), at(b)).unwrap(), optimum(from)) {
                (Ok(r), Some(opt)) => {
                    assert!((r.cost - opt).abs() < 1e-6, "trial {trial}: {} vs {opt}", r.cost);
                    assert!((path_cost(&grid, &risk, &r.cells) - r.cost).abs() < 1e-9);
                    assert_eq!((r.cells[0], *r.cells.last().unwrap()), (grid.cell(from), grid.cell(b)));
                    if n == 0 {
                        assert_eq!(r.expansions, 0, "trial {trial}: a cell on the path is closed");
                    }
                    if r.expansions == 0 {
                        read_off += 1;
                    } else {
                        resumed += 1;
                    }
                }
                (Err(e), None) => assert!(e.contains("unreachable"), "{e}"),
                (r, opt) => panic!("trial {trial}: {:?} against the optimum {opt:?}", r.map(|p| p.cost)),
            }
        }
        // Another goal is searched again.
        if let Some(&other) = free.iter().find(|&&i| i != b) {
            assert!(toward.reuse(&grid, &risk, at(a), at(other)).is_none());
        }
        checked += 1;
    }
    toward.forget_tree();
    let grid = random_grid([40, 35, 1], 0.0, &mut s);
    let flat = Risk::from_costs(&grid, vec![0.0; grid.len()]).unwrap();
    let (p, q) = (Vector3::new(0.5, 0.5, 0.0), Vector3::new(1.5, 1.5, 0.0));
    assert!(toward.reuse(&grid, &flat, p, q).is_none());
    assert!(
        checked > 25 && read_off > 25 && resumed > 10,
        "{checked} {read_off} {resumed}"
    );
}

#[test]
fn winds_in_the_same_bands_give_the_same_risk() {
    let grid = r3_box_grid(3.0, 2.0);
    let p = WaStarParams::default();
    let (mut a, mut b) = (Risk::new(), Risk::new());
    // alpha+ = ceil(13|v|/8): 14 cells at 8.1 and 8.3 m/s, 13 at 8.0; 5 at 3.0 and 3.05.
    // A wind turned round swaps the windward and lee bands (2 and 1 cells at 1 m/s).
    for (w1, w2, same) in [
        ([8.1, -3.0], [8.3, -3.05], true),
        ([8.0, -3.0], [8.3, -3.0], false),
        ([1.0, 0.0], [-1.0, 0.0], false),
    ] {
        a.compute(&grid, w1, &p).unwrap();
        b.compute(&grid, w2, &p).unwrap();
        assert_eq!(bands(w1) == bands(w2), same, "{w1:?} {w2:?}");
        assert_eq!(a.costs() == b.costs(), same, "{w1:?} {w2:?}");
    }
}

#[test]
fn errors_name_the_problem() {
    let grid = r3_box_grid(2.0, 3.0);
    let risk = Risk::from_costs(&grid, vec![0.0; grid.len()]).unwrap();
    let mut w = WaStar::default();
    let p = |x, y| Vector3::new(x, y, 0.0);
    let e = w.plan(&grid, &risk, p(5.0, 5.0), p(8.0, 5.0)).unwrap_err();
    assert!(e.starts_with("start (5.00, 5.00, 0.00) m is inside an obstacle"), "{e}");
    let e = w.plan(&grid, &risk, p(2.0, 4.0), p(10.5, 5.0)).unwrap_err();
    assert!(e.starts_with("goal (10.50, 5.00, 0.00) m is outside the grid"), "{e}");
    let e = w.plan(&grid, &risk, p(f64::NAN, 4.0), p(8.0, 5.0)).unwrap_err();
    assert!(e.contains("start (NaN"), "{e}");
    // Wall the goal in with a hollow square ring of occupied cells.
    let ring = |c: usize| {
        let (i, j) = (c / 100, c % 100);
        (70..=90).contains(&i) && (40..=60).contains(&j) && !((72..=88).contains(&i) && (42..=58).contains(&j))
    };
    let occ = (0..10_000).map(ring).collect();
    let walled = Grid::from_occupancy(Vector3::new(0.0, 0.0, -0.05), 0.1, [100, 100, 1], occ).unwrap();
    let risk = Risk::from_costs(&walled, vec![0.0; walled.len()]).unwrap();
    let e = w.plan(&walled, &risk, p(2.0, 4.0), p(8.0, 5.0)).unwrap_err();
    assert!(
        e.starts_with("goal (8.00, 5.00, 0.00) m is unreachable from start (2.00, 4.00, 0.00) m"),
        "{e}"
    );
    // Mismatched risk and bad parameters.
    let small = random_grid([5, 5, 1], 0.0, &mut SplitMix64::seed_from_u64(1));
    let e = w.plan(&small, &risk, p(-0.9, 2.1), p(-0.7, 2.3)).unwrap_err();
    assert!(e.contains("risk was computed for"), "{e}");
    let mut r = Risk::new();
    assert!(
        r.compute(&small, [f64::INFINITY, 0.0], &WaStarParams::default())
            .is_err()
    );
    let bad = WaStarParams {
        heuristic_weight: 0.5,
        ..Default::default()
    };
    assert!(r.compute(&small, [1.0, 0.0], &bad).is_err());
    assert!(Risk::from_costs(&small, vec![-1.0; 25]).is_err());
}

/// True if some sample of a→b lies strictly inside an occupied cell.
fn crosses_occupied(grid: &Grid, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    let (lo, _) = grid.extent();
    (0..=4000).any(|s| {
        let q = (a + (b - a) * (s as f64 / 4000.0) - lo) / grid.res();
        let axes = if grid.is_2d() { 2 } else { 3 };
        let interior = (0..axes).all(|i| (q[i] - q[i].floor()) > 1e-6 && (q[i] - q[i].floor()) < 1.0 - 1e-6);
        let c = [
            q.x.floor() as usize,
            q.y.floor() as usize,
            if axes == 2 { 0 } else { q.z.floor() as usize },
        ];
        interior && !grid.is_free(c)
    })
}

#[test]
fn pruned_paths_stay_clear() {
    let grid = r3_box_grid(2.0, 3.0);
    let p = WaStarParams::default();
    let mut risk = Risk::new();
    risk.compute(&grid, [0.0, 8.0], &p).unwrap();
    let mut w = WaStar::new(p);
    let (a, b) = (Vector3::new(2.03, 4.01, 0.0), Vector3::new(8.0, 5.0, 0.0));
    let path = w.plan(&grid, &risk, a, b).unwrap();
    let pts = prune(&grid, &path);
    assert!(pts.len() >= 3 && pts.len() < 10, "{} waypoints", pts.len());
    assert_eq!((pts[0], *pts.last().unwrap()), (a, b));
    for s in pts.windows(2) {
        assert!(!crosses_occupied(&grid, &s[0], &s[1]));
    }
    // Random 3D clutter: pruned segments never cross occupied cells either.
    let mut s = SplitMix64::seed_from_u64(99);
    let mut risk = Risk::new();
    let mut done = 0;
    for _ in 0..20 {
        let grid = random_grid([20, 20, 6], 0.2, &mut s);
        risk.compute(&grid, [3.0, -5.0], &p).unwrap();
        let (a, b) = (grid.center([0, 0, 0]), grid.center([19, 19, 5]));
        if !grid.is_free([0, 0, 0]) || !grid.is_free([19, 19, 5]) {
            continue;
        }
        let Ok(path) = w.plan(&grid, &risk, a, b) else { continue };
        let pts = prune(&grid, &path);
        assert_eq!((pts[0], *pts.last().unwrap()), (a, b));
        assert!(pts.len() <= path.cells.len());
        for seg in pts.windows(2) {
            assert!(!crosses_occupied(&grid, &seg[0], &seg[1]), "{seg:?}");
        }
        done += 1;
    }
    assert!(done > 5);
}

#[test]
fn buffers_are_reused_and_results_repeat() {
    let grid = r3_box_grid(3.0, 2.0);
    let mut risk = Risk::new();
    risk.compute(&grid, [-3.0, 8.0], &WaStarParams::default()).unwrap();
    let mut w = WaStar::default();
    let (a, b) = (Vector3::new(2.0, 4.0, 0.0), Vector3::new(8.0, 5.0, 0.0));
    let first = w.plan(&grid, &risk, a, b).unwrap();
    let ptrs = (w.state.as_ptr(), w.g.as_ptr(), w.parent.as_ptr());
    for _ in 0..3 {
        let again = w.plan(&grid, &risk, a, b).unwrap();
        assert_eq!(
            (again.cells.clone(), again.cost, again.expansions),
            (first.cells.clone(), first.cost, first.expansions)
        );
    }
    assert_eq!(ptrs, (w.state.as_ptr(), w.g.as_ptr(), w.parent.as_ptr()));
    let same = w.plan(&grid, &risk, a, a).unwrap();
    assert_eq!((same.cells.len(), same.cost), (1, 0.0));
}
