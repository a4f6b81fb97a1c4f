//! Uniform cubic B-splines: the trajectory representation of the back end (docs/maths.md §6.1).
//!
//! With control points `Q_0..Q_{N-1}` and knot span `Δt` the curve lives on `t ∈ [0, (N−3)Δt]`; span
//! `j` is shaped by `Q_j..Q_{j+3}`. At a knot (`u = 0` of span `j`):
//! `p = (Q_j + 4Q_{j+1} + Q_{j+2})/6`, `v = (Q_{j+2} − Q_j)/(2Δt)`, `a = (Q_j − 2Q_{j+1} + Q_{j+2})/Δt²`.
//! Acceleration is piecewise linear between the acceleration control points
//! `A_i = (Q_{i+2} − 2Q_{i+1} + Q_i)/Δt²`, so a convex constraint on every `A_i` holds on the whole
//! curve — the reason the SOCP can constrain control points only.

use super::{PlanError, finite3, invalid};
use nalgebra::Vector3;

/// Largest number of control points or samples we agree to allocate (guards absurd inputs).
const MAX_POINTS: usize = 200_000;
/// Below this horizontal speed the heading is meaningless and yaw is held.
const YAW_HOLD_SPEED: f64 = 0.2;

/// Position, velocity and acceleration at the start or end of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndState {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
}

impl EndState {
    /// At rest at `p`.
    pub fn rest(p: Vector3<f64>) -> Self {
        EndState {
            p,
            v: Vector3::zeros(),
            a: Vector3::zeros(),
        }
    }

    pub(crate) fn is_finite(&self) -> bool {
        finite3(&self.p) && finite3(&self.v) && finite3(&self.a)
    }

    /// The three control points that reproduce this state at a knot of a spline with span `dt`.
    ///
    /// Inverting the knot formulas: `Q_mid = p − aΔt²/6`, `Q_∓ = Q_mid + aΔt²/2 ∓ vΔt`. At rest
    /// this gives the usual triple point. Valid for both ends (first three or last three points).
    pub fn control_points(&self, dt: f64) -> [Vector3<f64>; 3] {
        let mid = self.p - self.a * (dt * dt / 6.0);
        let bend = self.a * (dt * dt / 2.0);
        [mid + bend - self.v * dt, mid, mid + bend + self.v * dt]
    }
}

/// One time sample of a trajectory (NED). `yaw` is the heading of the horizontal velocity, held
/// while slower than 0.2 m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub yaw: f64,
}

/// Derivatives of the curve at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivatives {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub jerk: Vector3<f64>,
}

/// A uniform cubic B-spline: control points plus the knot span `dt` (s).
#[derive(Debug, Clone, PartialEq)]
pub struct UniformBSpline {
    pub control_points: Vec<Vector3<f64>>,
    pub dt: f64,
}

impl UniformBSpline {
    /// Needs at least 4 finite control points and a finite `dt > 0`.
    pub fn new(control_points: Vec<Vector3<f64>>, dt: f64) -> Result<Self, PlanError> {
        if control_points.len() < 4 || control_points.len() > MAX_POINTS {
            return invalid(format!(
                "B-spline needs 4..{MAX_POINTS} control points, got {}",
                control_points.len()
            ));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return invalid(format!("knot span must be finite and positive, got {dt}"));
        }
        if !control_points.iter().all(finite3) {
            return invalid("non-finite control point");
        }
        Ok(UniformBSpline { control_points, dt })
    }

    /// Length of the time interval covered by the curve, `(N−3)Δt`.
    pub fn duration(&self) -> f64 {
        (self.control_points.len().saturating_sub(3)) as f64 * self.dt
    }

    /// Evaluate at time `t` (clamped to `[0, duration]`; NaN is treated as 0).
    pub fn eval(&self, t: f64) -> Derivatives {
        let q = &self.control_points;
        let spans = q.len().saturating_sub(3);
        if spans == 0 {
            let p = q.first().copied().unwrap_or_else(Vector3::zeros);
            return Derivatives {
                p,
                v: Vector3::zeros(),
                a: Vector3::zeros(),
                jerk: Vector3::zeros(),
            };
        }
        let s = if t.is_nan() {
            0.0
        } else {
            (t / self.dt).clamp(0.0, spans as f64)
        };
        // The end time belongs to the last span at u = 1.
        let j = (s.floor() as usize).min(spans - 1);
        let u = s - j as f64;
        let (q0, q1, q2, q3) = (q[j], q[j + 1], q[j + 2], q[j + 3]);
        let (u2, u3, w) = (u * u, u * u * u, 1.0 - u);
        let p = (q0 * (w * w * w)
            + q1 * (3.0 * u3 - 6.0 * u2 + 4.0)
            + q2 * (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0)
            + q3 * u3)
            / 6.0;
        let v = (q0 * (-3.0 * w * w) + q1 * (9.0 * u2 - 12.0 * u) + q2 * (-9.0 * u2 + 6.0 * u + 3.0) + q3 * (3.0 * u2))
            / (6.0 * self.dt);
        let a = (q0 * w + q1 * (3.0 * u - 2.0) + q2 * (1.0 - 3.0 * u) + q3 * u) / (self.dt * self.dt);
        let jerk = (q3 - q2 * 3.0 + q1 * 3.0 - q0) / (self.dt * self.dt * self.dt);
        Derivatives { p, v, a, jerk }
    }

    /// State at the end of the curve (used to chain receding-horizon segments).
    pub fn end_state(&self) -> EndState {
        let d = self.eval(self.duration());
        EndState { p: d.p, v: d.v, a: d.a }
    }

    /// Samples at `rate_hz` from 0 to the duration inclusive (the last sample is exactly at the end).
    /// Yaw starts at `initial_yaw` and follows the velocity heading once it is defined.
    pub fn sample(&self, rate_hz: f64, initial_yaw: f64) -> Result<Vec<Sample>, PlanError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && initial_yaw.is_finite()) {
            return invalid(format!("sample rate must be finite and positive, got {rate_hz}"));
        }
        let t_end = self.duration();
        let steps = (t_end * rate_hz + 1e-9).floor();
        if !(steps.is_finite() && steps < MAX_POINTS as f64) {
            return invalid(format!(
                "{steps} samples requested (duration {t_end} s at {rate_hz} Hz)"
            ));
        }
        let mut times: Vec<f64> = (0..=steps as usize).map(|k| k as f64 / rate_hz).collect();
        if t_end - times.last().copied().unwrap_or(0.0) > 1e-9 {
            times.push(t_end);
        }
        let mut yaw = initial_yaw;
        Ok(times
            .into_iter()
            .map(|t| {
                let d = self.eval(t);
                if d.v.xy().norm() > YAW_HOLD_SPEED {
                    yaw = d.v.y.atan2(d.v.x); // NED: x north, y east → yaw from north towards east
                }
                Sample {
                    t,
                    p: d.p,
                    v: d.v,
                    a: d.a,
                    yaw,
                }
            })
            .collect())
    }
}

/// Total length of a polyline.
pub fn polyline_length(path: &[Vector3<f64>]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Resample a polyline at equal arc-length spacing no larger than `ds` (at least 4 points,
/// first and last waypoints kept exactly). These become the interior initial control points.
pub fn resample_polyline(path: &[Vector3<f64>], ds: f64) -> Result<Vec<Vector3<f64>>, PlanError> {
    if !(ds.is_finite() && ds > 0.0) {
        return invalid(format!("resample spacing must be finite and positive, got {ds}"));
    }
    if path.len() < 2 {
        return invalid(format!("path needs at least 2 waypoints, got {}", path.len()));
    }
    if !path.iter().all(finite3) {
        return invalid("non-finite waypoint");
    }
    let len = polyline_length(path);
    if len.is_nan() || len <= 1e-6 {
        return invalid("path has zero length");
    }
    let n = ((len / ds).ceil() + 1.0).max(4.0);
    if n.is_nan() || n >= MAX_POINTS as f64 {
        return invalid(format!("path of {len:.1} m at spacing {ds} m needs too many points"));
    }
    let n = n as usize;
    let step = len / (n - 1) as f64;
    let mut out = Vec::with_capacity(n);
    let (mut seg, mut seg_start) = (0usize, 0.0f64);
    for k in 0..n {
        let s = (k as f64 * step).min(len);
        // Walk forward to the segment containing arc length s (zero-length segments are skipped).
        while seg + 2 < path.len() && seg_start + (path[seg + 1] - path[seg]).norm() < s {
            seg_start += (path[seg + 1] - path[seg]).norm();
            seg += 1;
        }
        let (a, b) = (path[seg], path[seg + 1]);
        let l = (b - a).norm();
        let f = if l > 0.0 {
            ((s - seg_start) / l).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(a + (b - a) * f);
    }
    // Exact endpoints (n ≥ 4, so both indices exist).
    out[0] = path[0];
    out[n - 1] = path[path.len() - 1];
    Ok(out)
}

/// Cut a polyline at arc length `s`: (the part up to `s`, the part from `s` on).
pub fn split_polyline(path: &[Vector3<f64>], s: f64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let mut head = vec![];
    let mut acc = 0.0;
    for (i, w) in path.windows(2).enumerate() {
        let l = (w[1] - w[0]).norm();
        head.push(w[0]);
        if acc + l >= s && l > 0.0 {
            let cut = w[0] + (w[1] - w[0]) * ((s - acc) / l).clamp(0.0, 1.0);
            head.push(cut);
            let mut tail = vec![cut];
            tail.extend_from_slice(&path[i + 1..]);
            return (head, tail);
        }
        acc += l;
    }
    (path.to_vec(), path.last().map(|p| vec![*p]).unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    #[test]
    fn end_state_round_trip() {
        let s = EndState {
            p: v(1.0, -2.0, 0.5),
            v: v(0.7, 0.2, -0.1),
            a: v(-0.3, 1.1, 0.4),
        };
        let dt = 0.15;
        let mut q = s.control_points(dt).to_vec();
        q.push(v(3.0, 3.0, 3.0)); // one extra point to make a valid spline
        let sp = UniformBSpline::new(q, dt).unwrap();
        let d = sp.eval(0.0);
        assert!((d.p - s.p).norm() < 1e-12 && (d.v - s.v).norm() < 1e-12 && (d.a - s.a).norm() < 1e-12);
        // Same triple at the end of a spline.
        let mut q2 = vec![v(-3.0, 0.0, 0.0)];
        q2.extend_from_slice(&s.control_points(dt));
        let e = UniformBSpline::new(q2, dt).unwrap().end_state();
        assert!((e.p - s.p).norm() < 1e-12 && (e.v - s.v).norm() < 1e-12 && (e.a - s.a).norm() < 1e-12);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let q = vec![
            v(0., 0., 0.),
            v(1., 0.5, 0.),
            v(2., 2., 1.),
            v(3., 2., 0.),
            v(5., 1., -1.),
            v(6., 0., 0.),
        ];
        let sp = UniformBSpline::new(q, 0.4).unwrap();
        let h = 1e-5;
        for &t in &[0.05, 0.39, 0.41, 0.7, 1.1] {
            let (d, dp, dm) = (sp.eval(t), sp.eval(t + h), sp.eval(t - h));
            assert!(((dp.p - dm.p) / (2.0 * h) - d.v).norm() < 1e-6);
            assert!(((dp.v - dm.v) / (2.0 * h) - d.a).norm() < 1e-5);
        }
        // Continuity of position, velocity and acceleration at an interior knot.
        let (l, r) = (sp.eval(0.8 - 1e-9), sp.eval(0.8 + 1e-9));
        assert!((l.p - r.p).norm() < 1e-7 && (l.v - r.v).norm() < 1e-6 && (l.a - r.a).norm() < 1e-5);
        assert!((sp.duration() - 1.2).abs() < 1e-12);
        let s = sp.sample(100.0, 0.0).unwrap();
        assert_eq!(s.len(), 121);
        assert!((s.last().unwrap().t - 1.2).abs() < 1e-12);
    }

    #[test]
    fn resample_keeps_ends_and_spacing() {
        let path = [v(0., 0., 0.), v(3., 0., 0.), v(3., 0., 0.), v(3., 4., 0.)];
        let r = resample_polyline(&path, 0.3).unwrap();
        assert_eq!(r.len(), 25); // 7 m / 0.3 m → 24 steps
        assert_eq!(r[0], path[0]);
        assert_eq!(*r.last().unwrap(), path[3]);
        let step = 7.0 / 24.0;
        for w in r.windows(2) {
            assert!((w[1] - w[0]).norm() <= step + 1e-9);
        }
        assert!(resample_polyline(&[v(1., 1., 1.), v(1., 1., 1.)], 0.3).is_err());
        assert!(resample_polyline(&[v(0., 0., 0.), v(f64::NAN, 0., 0.)], 0.3).is_err());
        assert!(resample_polyline(&[], 0.3).is_err());
        assert!(resample_polyline(&path, 0.0).is_err());
        assert!(resample_polyline(&path, 1e-12).is_err());
    }

    #[test]
    fn split_at_arc_length() {
        let path = [v(0., 0., 0.), v(2., 0., 0.), v(2., 2., 0.)];
        let (h, t) = split_polyline(&path, 3.0);
        assert_eq!(h.last().copied().unwrap(), v(2., 1., 0.));
        assert_eq!(t, vec![v(2., 1., 0.), v(2., 2., 0.)]);
        assert!((polyline_length(&h) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_do_not_panic() {
        assert!(UniformBSpline::new(vec![Vector3::zeros(); 3], 0.1).is_err());
        assert!(UniformBSpline::new(vec![Vector3::zeros(); 4], f64::NAN).is_err());
        let sp = UniformBSpline::new(vec![Vector3::zeros(); 4], 0.1).unwrap();
        assert!(sp.sample(f64::INFINITY, 0.0).is_err());
        assert!(sp.sample(-1.0, 0.0).is_err());
        let _ = sp.eval(f64::NAN);
        let _ = sp.eval(-5.0);
        let _ = sp.eval(1e300);
    }
}
