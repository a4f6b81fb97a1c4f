//! The planner's scenarios, shared by the paper's planner experiments, the `bench` command, the
//! criterion benches and the planner tests: the Table R3 and R6 worlds and the paper's planning
//! layer, the Table R3 lee path and box, one back-end solve on it, and the 3D pillar world.

use crate::frames::enu_to_ned;
use crate::planning::back_end::{
    BackendConfig, BoxObstacles, EndState, PlanRequest, TerminalCondition, TimeAllocation, Wind,
};
use crate::planning::front_end::grid::Grid;
use crate::planning::obstacles::{ObstacleMap, Shape};
use crate::planning::world::obstacle_map;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_xoshiro::SplitMix64;
use wind_common::config_file::parse_toml;
use wind_common::world::WorldFile;

/// The shipped worlds, embedded so the experiments and benches run from any directory.
pub const TABLE_R3_WORLD: &str = include_str!("../../config/worlds/table_r3.toml");
pub const TABLE_R6_WORLD: &str = include_str!("../../config/worlds/table_r6.toml");

/// Height of the planning layer above the ground (m).
pub const LAYER_ALT_M: f64 = 1.0;

/// A paper (x, y) point (ENU metres) at the planning layer, in NED.
pub fn paper(x: f64, y: f64) -> Vector3<f64> {
    enu_to_ned(&Vector3::new(x, y, LAYER_ALT_M))
}

/// The obstacle map (a 1 m margin round a world without bounds, a 4 m ceiling) and the 2D grid
/// of the planning layer (0.1 m cells, no inflation: the paper's cells) of a world file's text.
pub fn paper_grid(name: &str, text: &str) -> Result<(ObstacleMap, Grid), String> {
    let w: WorldFile = parse_toml(name, text).map_err(|e| e.to_string())?;
    let map = obstacle_map(&w, 1.0, 4.0)?;
    let grid = Grid::build(&map, 0.1, 0.0, Some(-LAYER_ALT_M))?;
    Ok((map, grid))
}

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

/// The Table R3 map in the planner's own frame: 10 m × 10 m (z from -1 to 1 m), one box of
/// `w` × `h` m centred at (5, 5), no inflation.
pub fn r3_box_map(w: f64, h: f64) -> ObstacleMap {
    let b = Shape::Box {
        center: Vector3::new(5.0, 5.0, 0.0),
        half: Vector3::new(w / 2.0, h / 2.0, 5.0),
    };
    let bounds = (Vector3::new(0.0, 0.0, -1.0), Vector3::new(10.0, 10.0, 1.0));
    ObstacleMap::new(vec![b], Some(bounds), 0.0).expect("a valid map")
}

/// `r3_box_map`'s 2D grid at 0.1 m on the layer z = 0.
pub fn r3_box_grid(w: f64, h: f64) -> Grid {
    Grid::build(&r3_box_map(w, h), 0.1, 0.0, Some(0.0)).expect("a valid grid")
}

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

/// A uniform draw in [0, 1) from the top 53 bits: the seeded scenarios' numbers.
pub fn unit(rng: &mut SplitMix64) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// A planning problem: `(grid, wind_xy m/s, start, goal)`.
pub type Scenario = (Grid, [f64; 2], Vector3<f64>, Vector3<f64>);

/// Benchmark scenario: 20 m × 20 m × 5 m at 0.1 m (200×200×50 cells), 60 seeded full-height
/// pillars of radius 0.3 m inflated by 0.3 m, wind 8 m/s at 30° from +x, start and goal in
/// opposite corners.
pub fn pillars_3d(seed: u64) -> Result<Scenario, String> {
    let mut rng = SplitMix64::seed_from_u64(seed);
    let (start, goal) = (Vector3::new(0.25, 0.25, 0.25), Vector3::new(19.75, 19.75, 4.75));
    let mut shapes = Vec::with_capacity(60);
    while shapes.len() < 60 {
        let xy = [0.5 + 19.0 * unit(&mut rng), 0.5 + 19.0 * unit(&mut rng)];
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

/// The planner's graph as the `pathfinding` crate takes it, to check and time W-A* against an
/// independent A*: 26 neighbours (8 on a single layer), a step costs its length in cells plus
/// the entered cell's risk, scaled to integers (`pathfinding` needs `Ord` costs).
pub struct PathfindingGraph<'a> {
    grid: &'a Grid,
    risk: &'a crate::planning::front_end::risk::Risk,
    steps: Vec<([i64; 3], f64)>,
}

impl<'a> PathfindingGraph<'a> {
    /// Cost units per cell.
    pub const SCALE: f64 = 1e9;

    pub fn new(grid: &'a Grid, risk: &'a crate::planning::front_end::risk::Risk) -> Self {
        let layers: &[i64] = if grid.dims()[2] == 1 { &[0] } else { &[-1, 0, 1] };
        let mut steps = Vec::with_capacity(26);
        for di in -1..=1i64 {
            for dj in -1..=1i64 {
                for &dk in layers {
                    if (di, dj, dk) != (0, 0, 0) {
                        steps.push(([di, dj, dk], ((di * di + dj * dj + dk * dk) as f64).sqrt()));
                    }
                }
            }
        }
        PathfindingGraph { grid, risk, steps }
    }

    /// The free neighbours of cell index `u` and the scaled cost of stepping into each.
    pub fn successors(&self, u: usize) -> impl Iterator<Item = (usize, u64)> + '_ {
        let c = self.grid.cell(u);
        let dims = self.grid.dims().map(|d| d as i64);
        let (occ, cost) = (self.grid.occupancy(), self.risk.costs());
        self.steps.iter().filter_map(move |&(d, len)| {
            let n = [0, 1, 2].map(|k| c[k] as i64 + d[k]);
            if (0..3).any(|k| n[k] < 0 || n[k] >= dims[k]) {
                return None;
            }
            let v = ((n[0] * dims[1] + n[1]) * dims[2] + n[2]) as usize;
            (!occ[v]).then(|| (v, ((len + cost[v]) * Self::SCALE).round() as u64))
        })
    }

    /// The octile (3D diagonal) distance from cell index `u` to `target`, scaled: admissible.
    pub fn heuristic(&self, u: usize, target: [usize; 3]) -> u64 {
        (octile(self.grid.cell(u), target) * Self::SCALE).floor() as u64
    }

    /// `pathfinding`'s A* from `start` to `goal`; the path cost in cells.
    pub fn astar_cost(&self, start: Vector3<f64>, goal: Vector3<f64>) -> Result<f64, String> {
        let cell = |p: &Vector3<f64>| self.grid.cell_of(p).and_then(|c| self.grid.index(c).map(|i| (c, i)));
        let ((_, si), (tc, ti)) = cell(&start).zip(cell(&goal)).ok_or("start or goal off the grid")?;
        pathfinding::prelude::astar(&si, |&u| self.successors(u), |&u| self.heuristic(u, tc), |&u| u == ti)
            .map(|(_, c)| c as f64 / Self::SCALE)
            .ok_or_else(|| "pathfinding found no path".into())
    }
}

/// Octile (3D diagonal) distance in cells between two cells.
pub fn octile(a: [usize; 3], b: [usize; 3]) -> f64 {
    let mut d = [0, 1, 2].map(|k| a[k].abs_diff(b[k]) as f64);
    d.sort_by(f64::total_cmp);
    d[2] + (2f64.sqrt() - 1.0) * d[1] + (3f64.sqrt() - 2f64.sqrt()) * d[0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::back_end::plan;
    use crate::planning::front_end::risk::Risk;
    use crate::planning::front_end::wastar::{WaStar, WaStarParams, prune};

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
        // Dearer than the obstacle-free octile path between the corner cells, in cells: the
        // pillars and the risk are in the way.
        let diagonal = octile([2, 2, 2], [197, 197, 47]);
        assert!(path.cost > diagonal, "{} <= {diagonal}", path.cost);
        let pts = prune(&grid, &path);
        assert_eq!((pts[0], *pts.last().unwrap()), (start, goal));
    }
}
