//! Back-end configuration: plain fields with defaults from docs/maths.md (§6, §8 "Gains"), so the
//! project can fill it from TOML (`serde(default)`: missing keys keep their default).

use super::{PlanError, invalid};

/// Back-end tuning. Plain fields so the project can fill it from TOML.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct BackendConfig {
    /// Smoothness weight on unscaled third differences of Q (paper default 2.5).
    pub k_e: f64,
    /// Weight on the acceleration-feasibility slack s (paper default 2).
    pub k_f: f64,
    /// Weight on the clearance slack σ (paper default 1).
    pub k_c: f64,
    /// ε of ε‖Q−Q⁰‖² (and on the slacks): keeps k_e = 0 bounded.
    pub regulariser: f64,
    /// Multiplies the jerk term: 1 weighs EGO's unscaled third differences; Δt⁻⁶ would weigh the
    /// physical jerk (m/s³) and drown the clearance term.
    pub jerk_scale: f64,
    /// Soft limit on the thrust-produced acceleration ‖a − F̂_w/m‖, m/s².
    pub a_max: f64,
    /// Control-point spacing of the initial guess, m (Δt = ds / v_nom).
    pub ds: f64,
    /// s_f: clearance the soft term asks for, m (EGO dist0).
    pub soft_clearance_m: f64,
    /// r_hard: hard clearance of the curve points that carry a plane, m (≥ vehicle_radius_m).
    pub hard_clearance_m: f64,
    /// Vehicle radius: a sampled trajectory closer than this to an obstacle is rejected, m.
    pub vehicle_radius_m: f64,
    /// Curve points per knot span that carry a hard-clearance plane.
    pub clearance_samples_per_span: usize,
    /// Obstacles farther than this from a (control or curve) point get no half-space, m.
    pub clearance_query_m: f64,
    /// Extra solves with half-spaces re-linearised about the previous solution.
    pub relinearise: usize,
    /// Gravity, m/s² (acts along +z, NED down).
    pub gravity: f64,
    /// Maximum collective thrust in multiples of the weight (hard limit).
    pub thrust_max_weights: f64,
    /// Maximum tilt of the thrust vector from vertical, degrees (hard limit).
    pub tilt_max_deg: f64,
    /// Fraction by which the hard limits are tightened inside the solver (numerical margin).
    pub hard_margin: f64,
    /// Optional hard ground-speed limit on the velocity control points, m/s.
    pub v_max: Option<f64>,
    /// Plan in the horizontal plane at the start altitude (z not a variable).
    pub planar: bool,
    /// Bisection bracket for the nominal speed ds/Δt, m/s.
    pub v_nom_min: f64,
    pub v_nom_max: f64,
    /// Min-time search (`time_allocation`): the largest step down while no speed is accepted
    /// (a factor in (0, 1)); the search stops when the fastest accepted and the slowest rejected
    /// speed are within `speed_rel_tol` of each other, or after `max_time_candidates` speeds.
    pub scan_ratio: f64,
    pub speed_rel_tol: f64,
    pub max_time_candidates: usize,
    /// A plan is soft-feasible when max(‖a_c‖ − a_max) < this, m/s².
    pub slack_tol: f64,
    /// When no speed in the bracket is soft-feasible, return the fastest safe plan whose excess
    /// is within slack_tol of the least-exceeding one (`soft_feasible = false`), not an error.
    pub soft_fallback: bool,
    /// Clarabel's iteration limit per solve. There is no time limit: the same inputs give the
    /// same plan on a slow or busy computer.
    pub solver_max_iter: u32,
    /// Output sample rate, Hz.
    pub sample_rate_hz: f64,
}

impl Default for BackendConfig {
    fn default() -> Self {
        BackendConfig {
            k_e: 2.5,
            k_f: 2.0,
            k_c: 1.0,
            regulariser: 1e-6,
            jerk_scale: 1.0,
            a_max: 3.0,
            ds: 0.3,
            soft_clearance_m: 0.5,
            hard_clearance_m: 0.15,
            vehicle_radius_m: 0.1,
            clearance_query_m: 1.5,
            clearance_samples_per_span: 4,
            relinearise: 2,
            gravity: 9.81,
            thrust_max_weights: 1.8,
            tilt_max_deg: 35.0,
            hard_margin: 1e-3,
            v_max: None,
            planar: true,
            v_nom_min: 0.3,
            v_nom_max: 8.0,
            scan_ratio: 0.7,
            speed_rel_tol: 0.005,
            max_time_candidates: 24,
            slack_tol: 1e-3,
            soft_fallback: true,
            solver_max_iter: 100,
            sample_rate_hz: 100.0,
        }
    }
}

impl BackendConfig {
    pub(crate) fn validate(&self) -> Result<(), PlanError> {
        #[rustfmt::skip]
        let pos = [("ds", self.ds), ("a_max", self.a_max), ("gravity", self.gravity), ("v_nom_min", self.v_nom_min),
            ("speed_rel_tol", self.speed_rel_tol), ("sample_rate_hz", self.sample_rate_hz),
            ("tilt_max_deg", self.tilt_max_deg), ("clearance_query_m", self.clearance_query_m),
            ("soft_clearance_m", self.soft_clearance_m), ("jerk_scale", self.jerk_scale)];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return invalid(format!("{name} must be finite and > 0, got {v}"));
            }
        }
        #[rustfmt::skip]
        let nonneg = [("k_e", self.k_e), ("k_f", self.k_f), ("k_c", self.k_c), ("regulariser", self.regulariser),
            ("vehicle_radius_m", self.vehicle_radius_m), ("slack_tol", self.slack_tol),
            ("hard_margin", self.hard_margin)];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(format!("{name} must be finite and ≥ 0, got {v}"));
            }
        }
        if self.k_e + self.regulariser <= 0.0 {
            return invalid("k_e = 0 needs regulariser > 0 (problem unbounded otherwise)");
        }
        if !(self.hard_clearance_m.is_finite() && self.hard_clearance_m >= self.vehicle_radius_m) {
            return invalid(format!(
                "hard_clearance_m {} < vehicle_radius_m {}",
                self.hard_clearance_m, self.vehicle_radius_m
            ));
        }
        if !(self.v_nom_max.is_finite() && self.v_nom_max >= self.v_nom_min) {
            return invalid("v_nom_max must be finite and ≥ v_nom_min");
        }
        if !(2..=64).contains(&self.max_time_candidates)
            || self.relinearise > 20
            || !(1..=64).contains(&self.clearance_samples_per_span)
            || !(1..=10_000).contains(&self.solver_max_iter)
        {
            return invalid(
                "need max_time_candidates in 2..=64, relinearise ≤ 20, clearance_samples_per_span in 1..=64, solver_max_iter in 1..=10000",
            );
        }
        if !(self.scan_ratio > 0.05 && self.scan_ratio < 1.0) {
            return invalid(format!("scan_ratio must be in (0.05, 1), got {}", self.scan_ratio));
        }
        if !(self.thrust_max_weights.is_finite() && self.thrust_max_weights > 1.0) || self.tilt_max_deg >= 90.0 {
            return invalid("need thrust_max_weights > 1 and tilt_max_deg < 90");
        }
        if self.v_max.is_some_and(|v| !(v.is_finite() && v > 0.0)) || self.hard_margin >= 0.5 {
            return invalid("v_max must be finite and > 0; hard_margin < 0.5");
        }
        Ok(())
    }
}
