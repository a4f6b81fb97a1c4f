//! Stage 3, where to fly: the wind-aware planner.
//!
//! * `world` — the companion's map from a world file (ENU on disk, local NED here).
//! * `obstacles` — that map: boxes and vertical cylinders, exact distances and nearest points
//!   (parry3d), the flyable bounds.
//! * `front_end` — occupancy grid and W-A* with the wind's risk band (docs/maths.md §5).
//! * `back_end` — B-spline trajectory optimisation as convex cone programs solved by Clarabel,
//!   wind-aware feasibility, receding horizon, propulsion energy (docs/maths.md §6–7).
//!
//! Pure: values in, values out, no I/O and no clock. May use `frames` and `estimation`; must not
//! use `control`, `flight` or `cmd`.

pub mod back_end;
pub mod front_end;
pub mod obstacles;
pub mod planner;
pub mod world;

impl back_end::Clearance for obstacles::ObstacleMap {
    fn nearest_within(&self, p: &nalgebra::Vector3<f64>, max_m: f64) -> Option<(nalgebra::Vector3<f64>, f64)> {
        self.surface_point(p).filter(|(_, d)| *d <= max_m)
    }
}
