//! The planner's benchmark and test fixtures, kept beside the `bench` command and the criterion
//! benches that time them (and the planner tests that check them): the Table R3 lee path and box,
//! one back-end solve on it, and the 3D pillar world.

use crate::planning::back_end::{
    BackendConfig, BoxObstacles, EndState, PlanRequest, TerminalCondition, TimeAllocation, Wind,
};
use crate::planning::front_end::grid::Grid;
use crate::planning::obstacles::{ObstacleMap, Shape};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// W-A* lee path of the Table R3 scenario (`wastar.py`, cell centres, collinear cells pruned;
/// paper x, y in m).
pub const R3_LEE_PATH: [(f64, f64); 9] = [
    (2.05, 4.05),
    (3.85, 5.85),
    (3.85, 6.55),
    (3.95, 6.65),
    (3.95, 6.75),
    (4.05, 6.85),
    (5.95, 6.85),
    (7.75, 5.05),
    (8.05, 5.05),
];

/// The Table R3 obstacle, a 2 m × 3 m box centred at (5, 5), tall enough for any altitude.
pub fn r3_box() -> BoxObstacles {
    BoxObstacles::new([(Vector3::new(4.0, 3.5, -10.0), Vector3::new(6.0, 6.5, 10.0))])
}

/// The Table R3 scenario (lee path round the box) at ds = 0.4 m: 26 control points, one
/// Clarabel solve (fixed speed, no re-linearisation). For benches: `plan(&req, &cfg, &map)`.
pub fn backend_r3() -> (PlanRequest, BoxObstacles, BackendConfig) {
    let path = R3_LEE_PATH
        .iter()
        .map(|&(x, y)| Vector3::new(x, y, 0.0))
        .collect::<Vec<_>>();
    let req = PlanRequest {
        start: EndState::rest(path[0]),
        path,
        terminal: TerminalCondition::Rest,
        time: TimeAllocation::FixedSpeed(2.0),
        wind: Wind::default(),
        initial_yaw: 0.0,
    };
    let cfg = BackendConfig {
        ds: 0.4,
        relinearise: 0,
        ..BackendConfig::default()
    };
    (req, r3_box(), cfg)
}

/// A planning problem: `(grid, wind_xy m/s, start, goal)`.
pub type Scenario = (Grid, [f64; 2], Vector3<f64>, Vector3<f64>);

/// Benchmark scenario: 20 m × 20 m × 5 m at 0.1 m (200×200×50 cells), 60 seeded full-height
/// pillars of radius 0.3 m inflated by 0.3 m, wind 8 m/s at 30° from +x, start and goal in
/// opposite corners.
pub fn pillars_3d(seed: u64) -> Result<Scenario, String> {
    let mut rng = StdRng::seed_from_u64(seed);
    let (start, goal) = (Vector3::new(0.25, 0.25, 0.25), Vector3::new(19.75, 19.75, 4.75));
    let mut shapes = Vec::with_capacity(60);
    while shapes.len() < 60 {
        let xy = [rng.random_range(0.5..19.5), rng.random_range(0.5..19.5)];
        let clear = |p: &Vector3<f64>| (xy[0] - p.x).hypot(xy[1] - p.y) > 1.5;
        if clear(&start) && clear(&goal) {
            shapes.push(Shape::Cylinder {
                center_xy: xy,
                radius: 0.3,
                z_min: 0.0,
                z_max: 5.0,
            });
        }
    }
    let bounds = (Vector3::zeros(), Vector3::new(20.0, 20.0, 5.0));
    let map = ObstacleMap::new(shapes, Some(bounds), 0.0)?;
    let grid = Grid::build(&map, 0.1, 0.3, None)?;
    let a = 30f64.to_radians();
    Ok((grid, [8.0 * a.cos(), 8.0 * a.sin()], start, goal))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::back_end::plan;
    use crate::planning::front_end::wastar::{Risk, WaStar, WaStarParams, prune};

    #[test]
    fn the_backend_scenario_is_one_solve() {
        let (req, map, cfg) = backend_r3();
        let p = plan(&req, &cfg, &map).unwrap();
        assert_eq!(p.stats.solves, 1);
        assert!((20..=30).contains(&p.control_points().len()));
    }

    #[test]
    fn the_pillar_world_is_solvable_corner_to_corner() {
        let (grid, wind, start, goal) = pillars_3d(7).unwrap();
        assert_eq!(grid.dims(), [200, 200, 50]);
        let mut risk = Risk::new();
        risk.compute(&grid, wind, &WaStarParams::default()).unwrap();
        let mut w = WaStar::new(WaStarParams::default());
        let path = w.plan(&grid, &risk, start, goal).unwrap();
        // Dearer than the obstacle-free octile path between the corner cells (2, 2, 2) and
        // (197, 197, 47), in cells: the pillars and the risk are in the way.
        let diagonal = (3f64.sqrt() - 2f64.sqrt()) * 45.0 + (2f64.sqrt() - 1.0) * 195.0 + 195.0;
        assert!(path.cost > diagonal, "{} <= {diagonal}", path.cost);
        let pts = prune(&grid, &path);
        assert_eq!((pts[0], *pts.last().unwrap()), (start, goal));
    }
}
