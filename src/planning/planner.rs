//! The whole planner, front end to back end, as the companion uses it: W-A* over the map with the
//! wind estimate's risk band, pruned to a few waypoints, then the B-spline optimiser (min time,
//! wind-aware feasibility, hard thrust limit), sampled for the controller. One `Planner` keeps its
//! grid, risk and search buffers between replans, so a replan allocates nothing grid-sized.

use super::back_end::{
    self, BackendConfig, EndState, Plan, PlanRequest, RecedingConfig, TerminalCondition, TimeAllocation, Wind,
};
use super::front_end::grid::Grid;
use super::front_end::risk::{Bands, Risk, bands};
use super::front_end::wastar::{WaStar, WaStarParams, prune};
use super::obstacles::{ObstacleMap, fmt_p};
use nalgebra::Vector3;
use serde::Deserialize;

type V3 = Vector3<f64>;

/// `[planner]` of the companion's configuration.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Grid cell size (m).
    pub resolution_m: f64,
    /// The vehicle's radius (m): cells closer than radius + margin + tube to an obstacle are
    /// occupied.
    pub vehicle_radius_m: f64,
    /// The clearance to keep between the vehicle's surface and an obstacle (m), beyond the
    /// tube: the plan's curve never comes closer than radius + margin + the measured tracking
    /// error (hard; the position uncertainty is held softly).
    pub margin_m: f64,
    /// What the autopilot's position estimate may be off by, which the companion cannot see (m):
    /// added to the measured tracking error to make the tube.
    pub position_uncertainty_m: f64,
    /// The tracking error assumed before one is measured (m): the first plans' tube is this
    /// plus the position uncertainty.
    pub tube_initial_m: f64,
    /// The tracking error's p99 over this much of the latest flight makes the tube (s).
    pub tube_window_s: f64,
    /// Margin around the obstacles of a world without bounds (m).
    pub world_margin_m: f64,
    /// Risk weights G1 = k5 e^(-k6 |alpha|) + k7 (cells of cost).
    pub k5: f64,
    pub k6: f64,
    pub k7: f64,
    /// Back-end weights: jerk, feasibility slack, clearance slack.
    pub k_e: f64,
    pub k_f: f64,
    pub k_c: f64,
    /// Soft limit on the thrust-produced acceleration |a - F_w/m| (m/s^2).
    pub a_max_m_s2: f64,
    /// Fastest nominal speed the time allocation tries (m/s): where it starts, not a limit on
    /// the flown speed (`v_max_m_s` in files written before the rename).
    #[serde(alias = "v_max_m_s")]
    pub nominal_speed_max_m_s: f64,
    /// Length of one receding-horizon piece (m); its end velocity is free except at the goal.
    pub horizon_m: f64,
    /// Replan at most this often (Hz).
    pub replan_hz: f64,
    /// Replan when the wind estimate has moved this far from the one planned with (m/s).
    pub replan_wind_change_m_s: f64,
    /// Replan from the measured state when tracking is worse than this (m).
    pub replan_tracking_error_m: f64,
    /// A new plan replaces the flown one only if its W-A* cost under the new wind is lower by
    /// this share (or the flown one became unsafe or is no longer followed): no flipping
    /// between two sides.
    pub switch_margin: f64,
    /// Clarabel's iteration limit per solve. There is no time limit: a plan is a function of its
    /// inputs, whatever the computer's speed or load.
    pub solver_max_iterations: u32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            resolution_m: 0.1,
            vehicle_radius_m: 0.35,
            margin_m: 0.3,
            position_uncertainty_m: 0.3,
            tube_initial_m: 0.2,
            tube_window_s: 10.0,
            world_margin_m: 1.0,
            k5: 5.0,
            k6: 0.001,
            k7: 25.0,
            k_e: 2.5,
            k_f: 2.0,
            k_c: 1.0,
            a_max_m_s2: 3.0,
            nominal_speed_max_m_s: 3.0,
            horizon_m: 50.0,
            replan_hz: 2.0,
            replan_wind_change_m_s: 1.0,
            replan_tracking_error_m: 0.5,
            switch_margin: 0.1,
            solver_max_iterations: 100,
        }
    }
}

/// The time allocation's tolerance in flight: a plan up to 2 % slower than the fastest, for
/// about two solves fewer a replan (the paper's experiments keep the back end's 0.5 %).
pub const FLIGHT_SPEED_REL_TOL: f64 = 0.02;
/// The soft acceleration excess a flight's plan may keep (m/s², 0.25 % of the shipped a_max of
/// 4). The knots' soft cones trade a little slack against jerk, so near the fastest speed the
/// excess grows slowly and smoothly with it (forest replan: 0.0006 m/s² at 2.35 m/s, 0.0017 at
/// 2.44, 0.0075 at 2.51, 0.026 at 2.54). At the back end's 1e-3 the search spent half its solves
/// on that slope and stopped at 2.35; at this it stops at 2.51, in four solves instead of nine.
/// The hard thrust and tilt limits are separate and exact. The paper's experiments keep 1e-3.
pub const FLIGHT_SLACK_TOL: f64 = 0.01;

/// Re-linearisations of the chosen speed's plan in flight: one solve on the planes of its own
/// solution, not up to three until they stop moving (the paper's experiments keep the back
/// end's 2). The hard clearance is post-checked on the sampled curve either way. Measured with
/// this change alone (2026-12-25, before the time allocation's square-root secant): forest
/// sweep of 40 flights, the same completions and worst clearance (0.399 against 0.398 m);
/// replans' p50 over 12 forest flights 27.1 -> 21.2 ms; the bench's replan 11 -> 9 solves.
pub const FLIGHT_RELINEARISE: usize = 0;

impl PlannerConfig {
    /// The tube before any tracking error is measured (m).
    pub fn initial_tube_m(&self) -> f64 {
        self.tube_initial_m + self.position_uncertainty_m
    }

    /// The tube for a measured tracking error (its p99 over the window, m).
    pub fn tube_for(&self, tracking_p99_m: f64) -> f64 {
        tracking_p99_m.max(0.0) + self.position_uncertainty_m
    }

    /// The back end's settings for a vehicle with these thrust and tilt limits.
    pub fn backend(&self, thrust_max_weights: f64, tilt_max_deg: f64) -> BackendConfig {
        BackendConfig {
            k_e: self.k_e,
            k_f: self.k_f,
            k_c: self.k_c,
            a_max: self.a_max_m_s2,
            vehicle_radius_m: self.vehicle_radius_m,
            hard_clearance_m: hard_clearance_m(
                self.vehicle_radius_m,
                self.margin_m,
                self.position_uncertainty_m,
                self.initial_tube_m(),
            ),
            soft_clearance_m: self.vehicle_radius_m + self.margin_m + self.initial_tube_m(),
            thrust_max_weights,
            tilt_max_deg,
            v_nom_max: self.nominal_speed_max_m_s,
            solver_max_iter: self.solver_max_iterations,
            speed_rel_tol: FLIGHT_SPEED_REL_TOL,
            slack_tol: FLIGHT_SLACK_TOL,
            relinearise: FLIGHT_RELINEARISE,
            ..BackendConfig::default()
        }
    }
}

/// A planned trajectory with what it came from.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The W-A* path's pruned waypoints (NED, m).
    pub waypoints: Vec<V3>,
    /// The W-A* path's cost (cells, risk included).
    pub search_cost: f64,
    /// Cells the W-A* expanded for it: 0 when the last search's tree held the path, a few when
    /// that search was resumed toward the new start.
    pub search_expansions: usize,
    /// The optimised trajectory (samples at the back end's rate, t from 0).
    pub plan: Plan,
    /// The wind it was planned for (NED, m/s).
    pub wind: V3,
}

/// The planner over one map, at one flight altitude.
pub struct Planner {
    map: ObstacleMap,
    grid: Grid,
    risk: Risk,
    /// The wind bands `risk` was computed for: replans and costs whose wind estimate moved
    /// within them reuse it, and the search tree with it.
    risk_bands: Option<Bands>,
    search: WaStar,
    params: WaStarParams,
    backend: BackendConfig,
    receding: RecedingConfig,
    /// The rotor-drag model over the mass, A/m (1/s), for the wind's force.
    drag_per_mass: f64,
    altitude_z: f64,
    vehicle_radius_m: f64,
    margin_m: f64,
    /// The part of the tube that is the estimate's own error, not the tracking's (m).
    position_uncertainty_m: f64,
    /// The tube the grid and the back end are inflated by now (m).
    tube_m: f64,
}

/// The back end's hard clearance (m, from the vehicle's centre) for a tube of `tube_m`: radius +
/// margin + the tube's tracking part, so that the surface keeps the margin on the truth when the
/// vehicle strays as far as it was seen to toward an obstacle. The position uncertainty, the rest
/// of the tube, stays soft: a gap the estimate makes doubtful is avoided, not closed outright.
fn hard_clearance_m(radius_m: f64, margin_m: f64, position_uncertainty_m: f64, tube_m: f64) -> f64 {
    radius_m + margin_m + (tube_m - position_uncertainty_m.max(0.0)).max(0.0)
}

/// How far outside the world's bounds (m) a start is still searched from inside them.
const BACK_INSIDE_M: f64 = 1.0;

/// A tube change smaller than this (m) does not rebuild the grid.
const TUBE_STEP_M: f64 = 0.02;

impl Planner {
    /// A planner at NED height `altitude_z` (negative up) with the vehicle's limits.
    pub fn new(
        map: ObstacleMap,
        cfg: &PlannerConfig,
        altitude_z: f64,
        drag_per_mass: f64,
        thrust_max_weights: f64,
        tilt_max_deg: f64,
    ) -> Result<Self, String> {
        let (lo, hi) = map.bounds();
        if !(altitude_z > lo.z && altitude_z < hi.z) {
            return Err(format!(
                "flight altitude {:.2} m (NED z {altitude_z:.2}) is outside the world's bounds z {:.2} .. {:.2}",
                -altitude_z, lo.z, hi.z
            ));
        }
        let tube_m = cfg.initial_tube_m();
        let grid = Grid::build(
            &map,
            cfg.resolution_m,
            cfg.vehicle_radius_m + cfg.margin_m + tube_m,
            Some(altitude_z),
        )?;
        let params = WaStarParams {
            k5: cfg.k5,
            k6: cfg.k6,
            k7: cfg.k7,
            ..WaStarParams::default()
        };
        Ok(Planner {
            map,
            grid,
            risk: Risk::new(),
            risk_bands: None,
            search: WaStar::new(params),
            params,
            backend: cfg.backend(thrust_max_weights, tilt_max_deg),
            receding: RecedingConfig {
                horizon_m: cfg.horizon_m,
                ..RecedingConfig::default()
            },
            drag_per_mass,
            altitude_z,
            vehicle_radius_m: cfg.vehicle_radius_m,
            margin_m: cfg.margin_m,
            position_uncertainty_m: cfg.position_uncertainty_m.max(0.0),
            tube_m,
        })
    }

    /// Plan with this hard thrust limit (weights): the companion's one limit, once the
    /// autopilot's hover throttle is known (`control::position::thrust_limit_weights`).
    pub fn set_thrust_limit(&mut self, weights: f64) -> Result<(), String> {
        if !(weights.is_finite() && weights > 1.0) {
            return Err(format!("thrust limit {weights} weights: must be finite and > 1"));
        }
        self.backend.thrust_max_weights = weights;
        Ok(())
    }

    /// The hard thrust limit the plans keep (weights).
    pub fn thrust_limit(&self) -> f64 {
        self.backend.thrust_max_weights
    }

    /// The tube (m) the plans now keep beyond radius + margin.
    pub fn tube_m(&self) -> f64 {
        self.tube_m
    }

    /// Plan with a tube of `tube_m` beyond radius + margin: the grid is inflated by all three
    /// (rebuilt when the tube moved), and the back end prefers that clearance (soft) and never
    /// goes below radius + margin (hard). A start nearer an obstacle than that (the vehicle
    /// was pushed in) shrinks the grid's inflation to what lets it leave: a replan that
    /// cannot start is worse than one with a thin tube.
    pub fn set_tube(&mut self, tube_m: f64, start: &V3) -> Result<(), String> {
        let room = self.map.distance(&V3::new(start.x, start.y, self.altitude_z)) - self.grid.res();
        let floor = self.vehicle_radius_m + 0.05;
        let want = self.vehicle_radius_m + self.margin_m + tube_m.max(0.0);
        let inflate = want.min(room).max(floor);
        let tube = inflate - self.vehicle_radius_m - self.margin_m;
        if (tube - self.tube_m).abs() < TUBE_STEP_M {
            return Ok(());
        }
        self.grid.rebuild(&self.map, inflate)?;
        self.risk_bands = None;
        self.search.forget_tree();
        self.tube_m = tube;
        let hard = hard_clearance_m(self.vehicle_radius_m, self.margin_m, self.position_uncertainty_m, tube);
        self.backend.hard_clearance_m = hard.min(inflate);
        self.backend.soft_clearance_m = inflate;
        Ok(())
    }

    /// Forgets the last search's tree, so the next plan searches afresh (benchmarks time a
    /// whole replan with it).
    pub fn forget_search(&mut self) {
        self.search.forget_tree();
    }

    pub fn map(&self) -> &ObstacleMap {
        &self.map
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The risk layer for `wind`, computed only when its bands differ from the last one's
    /// (the same bands give the same costs).
    fn risk_for(&mut self, wind: V3) -> Result<(), String> {
        let w = [wind.x, wind.y];
        if self.risk_bands != Some(bands(w)) {
            self.risk_bands = None;
            self.search.forget_tree();
            self.risk.compute(&self.grid, w, &self.params)?;
            self.risk_bands = Some(bands(w));
        }
        Ok(())
    }

    /// Cells with a risk in the wind `wind` (NED centres), for plots.
    pub fn risk_cells(&mut self, wind: V3) -> Result<Vec<V3>, String> {
        self.risk_for(wind)?;
        Ok(self
            .risk
            .costs()
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0.0)
            .map(|(i, _)| self.grid.center(self.grid.cell(i)))
            .collect())
    }

    /// The W-A* cost (cells, risk included) of flying through `points` (at the planner's
    /// altitude) in the wind `wind`: a step per change of cell plus the risk of each cell entered.
    /// Infinite if a point is outside the grid or closer to an obstacle than the vehicle's radius. Both the flown plan and
    /// a candidate are measured this way, so the two compare like with like.
    pub fn trajectory_cost(&mut self, points: &[V3], wind: V3) -> Result<f64, String> {
        self.risk_for(wind)?;
        let mut cost = 0.0;
        let mut last: Option<[usize; 3]> = None;
        for p in points {
            let Some(c) = self.grid.cell_of(&V3::new(p.x, p.y, self.altitude_z)) else {
                return Ok(f64::INFINITY);
            };
            if self.map.distance(p) < self.vehicle_radius_m {
                return Ok(f64::INFINITY);
            }
            if let Some(l) = last.filter(|l| *l != c) {
                let step = (0..3).map(|a| (l[a] as f64 - c[a] as f64).powi(2)).sum::<f64>().sqrt();
                cost += step + self.grid.index(c).map_or(0.0, |i| self.risk.costs()[i]);
            }
            last = Some(c);
        }
        Ok(cost)
    }

    /// `p`, or where it is outside the world's horizontal bounds by at most `BACK_INSIDE_M`,
    /// the nearest point half a cell inside them.
    fn back_inside(&self, p: V3) -> V3 {
        let (lo, hi) = self.map.bounds();
        let inset = 0.5 * self.grid.res();
        let mut q = p;
        for a in 0..2 {
            let (l, h) = (lo[a] + inset, hi[a] - inset);
            let outside = p[a] < lo[a] || p[a] > hi[a];
            if outside && l < h && p[a] >= lo[a] - BACK_INSIDE_M && p[a] <= hi[a] + BACK_INSIDE_M {
                q[a] = p[a].clamp(l, h);
            }
        }
        q
    }

    /// Plan from `start` to rest at `goal` (both at the planner's altitude) in the wind `wind`
    /// (NED, m/s). Errors say what was wrong in one line.
    pub fn plan(&mut self, start: EndState, goal: V3, wind: V3) -> Result<Planned, String> {
        self.plan_from_speed(start, goal, wind, None)
    }

    /// `plan` with the time allocation searched from `speed_hint` (m/s, a plan's `v_nom`, for
    /// example the flown one's) instead of the fastest speed: a replan whose speed barely moved
    /// then takes a few solves. Its speed can differ from `plan`'s by the search's tolerance
    /// (`speed_rel_tol`); the same inputs and hint give the same plan.
    pub fn plan_from_speed(
        &mut self,
        start: EndState,
        goal: V3,
        wind: V3,
        speed_hint: Option<f64>,
    ) -> Result<Planned, String> {
        let flat = |p: V3| V3::new(p.x, p.y, self.altitude_z);
        let (from, to) = (flat(start.p), flat(goal));
        if !self.map.inside_bounds(&to) {
            return Err(format!("goal {} m is outside the world's bounds", fmt_p(&goal)));
        }
        self.risk_for(wind)?;
        // A vehicle a gust pushed just past the world's bounds is searched from the nearest
        // point inside them (the curve still starts where it is): a replan that fails there
        // leaves it on a plan it has already left.
        let search_from = self.back_inside(from);
        // When only the vehicle and the wind within its bands moved, the last search's tree
        // answers (resumed toward the new start if it had not reached it); otherwise a search
        // rooted at the goal, which the next replans can reuse.
        let path = match self.search.reuse(&self.grid, &self.risk, search_from, to) {
            Some(p) => p?,
            None => self.search.plan_toward(&self.grid, &self.risk, search_from, to)?,
        };
        let mut waypoints = prune(&self.grid, &path);
        if let Some(first) = waypoints.first_mut() {
            *first = from;
        }
        if waypoints.len() < 2 || (to - from).norm() < 1e-3 {
            return Err(format!(
                "start {} and goal {} m are the same point",
                fmt_p(&from),
                fmt_p(&to)
            ));
        }
        let flat_wind = V3::new(wind.x, wind.y, 0.0);
        let req = PlanRequest {
            path: waypoints.clone(),
            start: EndState {
                p: from,
                v: V3::new(start.v.x, start.v.y, 0.0),
                a: V3::new(start.a.x, start.a.y, 0.0),
            },
            terminal: TerminalCondition::Rest,
            time: speed_hint
                .filter(|v| v.is_finite() && *v > 0.0)
                .map_or(TimeAllocation::MinTime, TimeAllocation::MinTimeFrom),
            wind: Wind::with_self_drag(flat_wind, self.drag_per_mass),
            initial_yaw: 0.0,
        };
        let plan =
            back_end::plan_receding(&req, &self.backend, &self.receding, &self.map).map_err(|e| e.to_string())?;
        Ok(Planned {
            waypoints,
            search_cost: path.cost,
            search_expansions: path.expansions,
            plan,
            wind,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::obstacles::Shape;

    fn planner() -> Planner {
        let tree = Shape::Cylinder {
            center_xy: [5.0, 0.0],
            radius: 0.3,
            z_min: -5.0,
            z_max: 0.0,
        };
        let bounds = (V3::new(0.0, -3.0, -5.0), V3::new(10.0, 3.0, 0.0));
        let map = ObstacleMap::new(vec![tree], Some(bounds), 0.0).unwrap();
        Planner::new(map, &PlannerConfig::default(), -2.0, 0.4, 1.8, 35.0).unwrap()
    }

    /// A start a gust pushed just past the bounds plans back in, its curve starting where the
    /// vehicle is; one far outside is still refused.
    #[test]
    fn a_start_just_outside_the_bounds_plans_back_in() {
        let mut p = planner();
        let at = |y: f64| EndState {
            p: V3::new(1.0, y, -2.0),
            v: V3::zeros(),
            a: V3::zeros(),
        };
        let goal = V3::new(9.0, 0.0, -2.0);
        let planned = p.plan(at(3.3), goal, V3::zeros()).expect("0.3 m outside");
        assert_eq!(planned.waypoints[0], V3::new(1.0, 3.3, -2.0));
        assert!(planned.waypoints[1].y < 3.0, "{:?}", planned.waypoints);
        let e = p.plan(at(4.5), goal, V3::zeros()).unwrap_err();
        assert!(e.contains("outside the grid"), "{e}");
    }

    /// The measured tracking error is held hard beyond radius + margin, the position
    /// uncertainty only softly; the start's room caps both.
    #[test]
    fn the_tracking_error_is_held_hard_and_the_uncertainty_softly() {
        let mut p = planner();
        let cfg = PlannerConfig::default();
        let (r, m, u) = (cfg.vehicle_radius_m, cfg.margin_m, cfg.position_uncertainty_m);
        assert!((p.backend.hard_clearance_m - (r + m + cfg.tube_initial_m)).abs() < 1e-12);
        p.set_tube(cfg.tube_for(0.4), &V3::new(1.0, 0.0, -2.0)).unwrap();
        assert!(
            (p.backend.hard_clearance_m - (r + m + 0.4)).abs() < 1e-9,
            "{}",
            p.backend.hard_clearance_m
        );
        assert!((p.backend.soft_clearance_m - (r + m + 0.4 + u)).abs() < 1e-9);
        // 0.9 m from the tree's axis: the inflation shrinks to what lets the vehicle leave.
        p.set_tube(cfg.tube_for(0.4), &V3::new(4.1, 0.0, -2.0)).unwrap();
        assert!(p.backend.hard_clearance_m <= p.backend.soft_clearance_m);
        assert!(
            p.backend.soft_clearance_m < 0.6 + 1e-9,
            "{}",
            p.backend.soft_clearance_m
        );
    }
}
