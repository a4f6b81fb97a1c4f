//! Types shared by the back-end modules: the error, the obstacle-map trait, the wind model and a
//! small analytic obstacle map for tests and simulation.

use nalgebra::Vector3;
use std::fmt;

/// Everything the back end can refuse. The message is a single line.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanError {
    /// Empty/degenerate path, non-finite numbers or an inconsistent configuration.
    InvalidInput(String),
    /// Clarabel did not report `Solved`, or no knot span in the search bracket was acceptable.
    Solver(String),
    /// A solved trajectory failed the post-check (clearance or the hard thrust limit).
    Unsafe(String),
    /// Clarabel stopped at its iteration limit (this many) before converging: deterministic,
    /// but a sign that the problem is badly scaled, so it is counted apart (`SolveStats`).
    IterationLimit(u32),
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanError::InvalidInput(m) => write!(f, "invalid input: {m}"),
            PlanError::Solver(m) => write!(f, "solver: {m}"),
            PlanError::Unsafe(m) => write!(f, "unsafe plan: {m}"),
            PlanError::IterationLimit(n) => write!(f, "solver: Clarabel stopped at its iteration limit ({n})"),
        }
    }
}

impl std::error::Error for PlanError {}

/// Shorthand used throughout the module.
pub(crate) fn invalid<T>(msg: impl Into<String>) -> Result<T, PlanError> {
    Err(PlanError::InvalidInput(msg.into()))
}

pub(crate) fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// The obstacle map as the planner sees it.
pub trait Clearance {
    /// Nearest obstacle surface point to `p` and the distance to it (None: no obstacle within `max_m`).
    ///
    /// Maps with a signed distance may report a negative distance for a `p` inside an obstacle:
    /// the back end then takes the outward normal `o − p` (and rejects such a trajectory).
    fn nearest_within(&self, p: &Vector3<f64>, max_m: f64) -> Option<(Vector3<f64>, f64)>;
}

/// Wind as the planner models it: the disturbance acceleration `F̂_w/m` seen by the vehicle.
///
/// `accel_at(v) = acc − self_drag_per_mass · v`. With `acc = (A/m)·v̂_w` and
/// `self_drag_per_mass = A/m` this is the full linear rotor-drag model `(A/m)(v̂_w − v)` of the
/// oracle; with `self_drag_per_mass = 0` it is the pure-wind form (docs/maths.md §6.2).
/// (No serde derive: nalgebra is used without its serde feature; wind is a runtime input anyway.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wind {
    /// `F̂_w/m` at zero ground speed, m/s² (e.g. IWSO estimate divided by mass).
    pub acc: Vector3<f64>,
    /// `A/m` of the self-induced drag term, 1/s (0 disables it).
    pub self_drag_per_mass: f64,
}

impl Default for Wind {
    fn default() -> Self {
        Wind {
            acc: Vector3::zeros(),
            self_drag_per_mass: 0.0,
        }
    }
}

impl Wind {
    /// Wind of ground speed `v_w` on a vehicle with drag-per-mass `a_over_m` (pure-wind form).
    pub fn from_velocity(v_w: Vector3<f64>, a_over_m: f64) -> Self {
        Wind {
            acc: v_w * a_over_m,
            self_drag_per_mass: 0.0,
        }
    }

    /// Full linear rotor-drag model `(A/m)(v̂_w − v)`: the wind helps only while it is faster
    /// than the vehicle, and airspeed costs thrust.
    pub fn with_self_drag(v_w: Vector3<f64>, a_over_m: f64) -> Self {
        Wind {
            acc: v_w * a_over_m,
            self_drag_per_mass: a_over_m,
        }
    }

    /// Disturbance acceleration on a vehicle moving at ground velocity `v`.
    pub fn accel_at(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.acc - v * self.self_drag_per_mass
    }

    pub(crate) fn is_finite(&self) -> bool {
        finite3(&self.acc) && self.self_drag_per_mass.is_finite()
    }
}

/// Axis-aligned boxes with an analytic nearest point: the test/simulation obstacle map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BoxObstacles {
    /// (min corner, max corner) of each box.
    pub boxes: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl BoxObstacles {
    /// One box per (min, max) pair; corners may be given in any order.
    pub fn new(boxes: impl IntoIterator<Item = (Vector3<f64>, Vector3<f64>)>) -> Self {
        let boxes = boxes.into_iter().map(|(a, b)| (a.inf(&b), a.sup(&b))).collect();
        BoxObstacles { boxes }
    }
}

impl Clearance for BoxObstacles {
    /// Signed: a point inside a box reports the nearest face point at minus the depth.
    fn nearest_within(&self, p: &Vector3<f64>, max_m: f64) -> Option<(Vector3<f64>, f64)> {
        if !finite3(p) || max_m.is_nan() {
            return None;
        }
        let mut best: Option<(Vector3<f64>, f64)> = None;
        for (lo, hi) in &self.boxes {
            // Clamping onto the box gives the nearest point of a convex box from outside.
            let q = p.sup(lo).inf(hi);
            let (q, d) = if q != *p {
                (q, (p - q).norm())
            } else {
                // Inside: push out through the closest face.
                let (mut face, mut depth) = (*p, f64::INFINITY);
                for k in 0..3 {
                    for bound in [lo[k], hi[k]] {
                        if (p[k] - bound).abs() < depth {
                            depth = (p[k] - bound).abs();
                            face = *p;
                            face[k] = bound;
                        }
                    }
                }
                (face, -depth)
            };
            if d <= max_m && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((q, d));
            }
        }
        best
    }
}

#[cfg(test)]
mod box_tests {
    use super::*;

    #[test]
    fn box_nearest_is_signed() {
        let m = BoxObstacles::new([(Vector3::new(1.0, 1.0, 1.0), Vector3::new(-1.0, -1.0, -1.0))]);
        let (q, d) = m.nearest_within(&Vector3::new(3.0, 0.5, 0.0), 5.0).unwrap();
        assert_eq!((q, d), (Vector3::new(1.0, 0.5, 0.0), 2.0));
        let (q, d) = m.nearest_within(&Vector3::new(0.2, 0.9, 0.0), 5.0).unwrap();
        assert!((q - Vector3::new(0.2, 1.0, 0.0)).norm() < 1e-12 && (d + 0.1).abs() < 1e-12);
        assert!(m.nearest_within(&Vector3::new(9.0, 0.0, 0.0), 5.0).is_none());
        assert!(m.nearest_within(&Vector3::new(f64::NAN, 0.0, 0.0), 5.0).is_none());
    }
}
