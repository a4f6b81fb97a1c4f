//! The planner experiments of the supplementary, on the shipped worlds, through the companion's
//! own planner: r3 (Table R3, which side of one obstacle W-A* takes as k5 varies) and r6 (Table R6,
//! how often the path passes two columns of prisms on their lee side as the lateral wind grows).
//!
//! The paper's axes are the world file's: x east, y north. The planner works in local NED, so a
//! paper point (x, y) is NED (y, x) and the paper's lateral wind v_w^y is the NED north component.

use crate::cmd::planner_scenarios::{TABLE_R3_WORLD, TABLE_R6_WORLD, paper, paper_grid, unit};
use crate::planning::front_end::risk::Risk;
use crate::planning::front_end::wastar::{Path, WaStar, WaStarParams};
use crate::planning::obstacles::Shape;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_xoshiro::SplitMix64;
use serde_json::json;
use std::time::Instant;

type V3 = Vector3<f64>;

/// Mean paper y (m) of the path where it runs alongside paper x in [x0, x1].
fn mean_y_alongside(path: &Path, x0: f64, x1: f64) -> Option<f64> {
    // NED y is paper x, NED x is paper y.
    let ys: Vec<f64> = path
        .positions
        .iter()
        .filter(|p| p.y >= x0 && p.y <= x1)
        .map(|p| p.x)
        .collect();
    (!ys.is_empty()).then(|| ys.iter().sum::<f64>() / ys.len() as f64)
}

/// Table R3: start (2, 4), goal (8, 5), one 2 m x 3 m box at (5, 5); wind 8 m/s toward +y, so the
/// windward side is y < 3.5 and the lee side y > 6.5. k6 = 0.4, k7 = 30 - k5 as in the paper, and
/// one row without wind (the paper's k5, k6, k7 = 5, 0.001, 25).
pub fn r3() -> Result<Vec<serde_json::Value>, String> {
    let (_, grid) = paper_grid("config/worlds/table_r3.toml", TABLE_R3_WORLD)?;
    let (start, goal) = (paper(2.0, 4.0), paper(8.0, 5.0));
    let mut risk = Risk::new();
    let mut rows = Vec::new();
    let mut cases: Vec<(f64, f64, f64, f64)> = (0..=6)
        .map(|i| (5.0 * i as f64, 0.4, 30.0 - 5.0 * i as f64, 8.0))
        .collect();
    cases.push((5.0, 0.001, 25.0, 8.0));
    cases.push((5.0, 0.001, 25.0, 0.0));
    for (k5, k6, k7, v) in cases {
        let params = WaStarParams {
            k5,
            k6,
            k7,
            ..WaStarParams::default()
        };
        let t0 = Instant::now();
        risk.compute(&grid, [v, 0.0], &params)?;
        let path = WaStar::new(params).plan(&grid, &risk, start, goal)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let y = mean_y_alongside(&path, 4.0, 6.0).ok_or("r3: the path never passes the obstacle")?;
        rows.push(json!({
            "k5": k5,
            "k6": k6,
            "k7": k7,
            "v_w_y": v,
            "side": if y > 5.0 { "lee" } else { "windward" },
            "mean_y_m": y,
            "cost_cells": path.cost,
            "plan_ms": ms,
        }));
    }
    Ok(rows)
}

/// How one path passed the prisms: (lee, windward) counts. A prism is passed where the path runs
/// alongside it (paper x within its extent) within `NEAR_M` of its side; the lee side is the
/// downwind one (away from the corridor: +y for the y > 0 column, -y for the other).
fn sides(path: &Path, prisms: &[(f64, f64, f64, f64)]) -> (usize, usize) {
    const NEAR_M: f64 = 1.5;
    let (mut lee, mut windward) = (0, 0);
    for &(cx, cy, hx, hy) in prisms {
        let near: Vec<f64> = path
            .positions
            .iter()
            .filter(|p| (p.y - cx).abs() <= hx && (p.x - cy).abs() <= hy + NEAR_M)
            .map(|p| p.x - cy)
            .collect();
        if near.is_empty() {
            continue;
        }
        let offset = near.iter().sum::<f64>() / near.len() as f64;
        if offset * cy.signum() > 0.0 {
            lee += 1;
        } else {
            windward += 1;
        }
    }
    (lee, windward)
}

/// Number of seeded start/goal pairs per wind speed in r6.
pub const R6_PAIRS: usize = 40;

/// Table R6: lateral wind v_w^y = 1..6 m/s, toward +y where y > 0 and toward -y where y < 0, on
/// two columns of prisms; `R6_PAIRS` seeded start/goal pairs (start x = 0.5, goal x = 14.5, y in
/// [-3, 3]); the lee rate is the share of prism passes on the lee side. The paper's planner values
/// k5, k6, k7 = 5, 0.001, 25.
pub fn r6(seed: u64) -> Result<Vec<serde_json::Value>, String> {
    let (map, grid) = paper_grid("config/worlds/table_r6.toml", TABLE_R6_WORLD)?;
    // Prisms as (paper centre x, paper centre y, half x, half y).
    let prisms: Vec<(f64, f64, f64, f64)> = map
        .shapes()
        .iter()
        .filter_map(|s| match s {
            Shape::Box { center, half } => Some((center.y, center.x, half.y, half.x)),
            _ => None,
        })
        .collect();
    let mut rng = SplitMix64::seed_from_u64(seed);
    let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * unit(&mut rng);
    let pairs: Vec<(V3, V3)> = (0..R6_PAIRS)
        .map(|_| (paper(0.5, uniform(-3.0, 3.0)), paper(14.5, uniform(-3.0, 3.0))))
        .collect();
    let params = WaStarParams::default();
    let (mut up, mut down) = (Risk::new(), Risk::new());
    let mut planner = WaStar::new(params);
    let mut rows = Vec::new();
    for v in 1..=6 {
        let v = f64::from(v);
        let t0 = Instant::now();
        // The wind differs by half-plane: each cell takes the risk of its own half (the bands reach
        // 1.3 m at most, and both columns stand 0.5 m or more from y = 0).
        up.compute(&grid, [v, 0.0], &params)?;
        down.compute(&grid, [-v, 0.0], &params)?;
        let costs: Vec<f64> = (0..grid.len())
            .map(|i| {
                let north = grid.center(grid.cell(i)).x;
                if north > 0.0 { up.costs()[i] } else { down.costs()[i] }
            })
            .collect();
        let risk = Risk::from_costs(&grid, costs).map_err(|e| format!("r6: {e}"))?;
        let (mut lee, mut windward) = (0, 0);
        for (s, g) in &pairs {
            let path = planner.plan(&grid, &risk, *s, *g)?;
            let (l, w) = sides(&path, &prisms);
            lee += l;
            windward += w;
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / R6_PAIRS as f64;
        rows.push(json!({
            "v_w_y": v,
            "lee_rate": lee as f64 / (lee + windward).max(1) as f64,
            "passes": lee + windward,
            "plan_ms": ms,
        }));
    }
    Ok(rows)
}

/// The top view of r3 in 8 m/s wind: the obstacle, the risk cells and the paths of k5 = 5
/// (lee) and k5 = 30 (windward), with k6 = 0.4, k7 = 30 - k5.
pub fn r3_top_view(png: &std::path::Path) -> Result<(), String> {
    let (map, grid) = paper_grid("config/worlds/table_r3.toml", TABLE_R3_WORLD)?;
    let mut plans = Vec::new();
    let mut risk = Risk::new();
    let mut cells = Vec::new();
    for k5 in [5.0, 30.0] {
        let params = WaStarParams {
            k5,
            k6: 0.4,
            k7: 30.0 - k5,
            ..WaStarParams::default()
        };
        risk.compute(&grid, [8.0, 0.0], &params)?;
        let path = WaStar::new(params).plan(&grid, &risk, paper(2.0, 4.0), paper(8.0, 5.0))?;
        plans.push((format!("k5 = {k5}"), path.positions));
        if cells.is_empty() {
            cells = (0..grid.len())
                .filter(|&i| risk.costs()[i] > 0.0)
                .map(|i| grid.center(grid.cell(i)))
                .collect();
        }
    }
    let view = crate::plots::TopView {
        shapes: map.shapes().to_vec(),
        bounds: map.bounds(),
        risk_cells: cells,
        cell_m: grid.res(),
        plans,
        track: Vec::new(),
        waypoints: Vec::new(),
    };
    crate::plots::write_top_view(
        &view,
        png,
        "Table R3: W-A* around one obstacle in 8 m/s wind toward north (paper +y): k5 = 5 lee, k5 = 30 windward",
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r3_matches_the_paper_and_goes_windward_without_wind() {
        let rows = r3().unwrap();
        let side = |i: usize| rows[i]["side"].as_str().unwrap().to_string();
        for (i, row) in rows.iter().enumerate().take(6) {
            assert_eq!(side(i), "lee", "k5 = {}", row["k5"]);
        }
        assert_eq!(side(6), "windward", "k5 = 30");
        assert_eq!(side(7), "lee", "the paper's values in 8 m/s");
        assert_eq!(side(8), "windward", "no wind");
        // The oracle's costs (wastar.py): lee 83.740, no wind 69.113 cells.
        assert!((rows[0]["cost_cells"].as_f64().unwrap() - 83.740_115).abs() < 1e-5);
        assert!((rows[8]["cost_cells"].as_f64().unwrap() - 69.112_698).abs() < 1e-5);
    }
}
