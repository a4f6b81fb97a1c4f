//! Baseline controller: P position / PID velocity -> desired force -> attitude + collective thrust.
//! Pure: takes the state, the reference and an optional force feed-forward, returns a command.
//! Frames: local NED, body FRD (gravity is +z, thrust pushes along -z body).

use crate::estimation::state::VehicleState;
use crate::frames::GRAVITY;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;

type V3 = Vector3<f64>;

/// Where the vehicle should be now (NED).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    pub position: V3,
    pub velocity: V3,
    pub acceleration: V3,
    /// Heading (rad from north, clockwise seen from above).
    pub yaw: f64,
}

/// A bound on the collective thrust for a while (weights), set by the flight's phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThrustBound {
    /// At most this: the spool-up's ramp on the ground.
    Ceiling(f64),
    /// At least this (under the thrust limit): the liftoff, crossed at once.
    Floor(f64),
}

impl ThrustBound {
    /// On the wire (the controller marker's one number): a ceiling positive, a floor negative,
    /// 0 for none, so that a recording made before floors existed reads the same.
    pub fn encode(bound: Option<ThrustBound>) -> f32 {
        match bound {
            Some(ThrustBound::Ceiling(w)) => w as f32,
            Some(ThrustBound::Floor(w)) => -(w as f32),
            None => 0.0,
        }
    }

    /// The inverse of `encode`; anything not finite is no bound.
    pub fn decode(z: f32) -> Option<ThrustBound> {
        let w = f64::from(z);
        if !w.is_finite() || w == 0.0 {
            None
        } else if w > 0.0 {
            Some(ThrustBound::Ceiling(w))
        } else {
            Some(ThrustBound::Floor(-w))
        }
    }
}

/// Gains and limits, from the `[control]` table of the companion config.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlGains {
    /// Position gain (1/s), per axis N, E, D.
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub kp_pos_per_s: [f64; 3],
    /// Velocity gain (1/s).
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub kp_vel_per_s: [f64; 3],
    /// Velocity integral gain (1/s^2).
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub ki_vel_per_s2: [f64; 3],
    /// Velocity derivative gain (dimensionless).
    #[serde(deserialize_with = "wind_common::config_file::exact")]
    pub kd_vel: [f64; 3],
    /// Largest tilt of the thrust vector (deg).
    pub tilt_max_deg: f64,
    /// Largest collective thrust as a multiple of the weight.
    pub thrust_max_weights: f64,
    /// Clamp of the velocity integral's acceleration (m/s^2).
    pub integral_max_m_s2: f64,
}

impl Default for ControlGains {
    fn default() -> Self {
        ControlGains {
            kp_pos_per_s: [1.5, 1.5, 2.0],
            kp_vel_per_s: [3.0, 3.0, 4.0],
            ki_vel_per_s2: [1.0, 1.0, 1.5],
            kd_vel: [0.0, 0.0, 0.0],
            tilt_max_deg: 35.0,
            thrust_max_weights: 1.8,
            integral_max_m_s2: 4.0,
        }
    }
}

/// The tracking error (position, velocity; NED) `t` seconds after it was `e0`, `de0`, as the
/// controller's own loop closes it: e'' = -kv e' - kv kp e per axis, the integral and the
/// derivative term left out (they act over seconds, and the derivative gain is 0 by default).
/// RK4 in steps of at most 25 ms: stable for every gain the configuration accepts (up to 50 /s).
pub fn error_after(gains: &ControlGains, e0: V3, de0: V3, t: f64) -> (V3, V3) {
    let kp = V3::from(gains.kp_pos_per_s);
    let kv = V3::from(gains.kp_vel_per_s);
    let n = ((t.max(0.0) / 0.025).ceil() as usize).max(1);
    let h = t.max(0.0) / n as f64;
    let f = |e: V3, de: V3| (de, -kv.component_mul(&de) - kv.component_mul(&kp).component_mul(&e));
    let (mut e, mut de) = (e0, de0);
    for _ in 0..n {
        let (k1e, k1v) = f(e, de);
        let (k2e, k2v) = f(e + k1e * (h / 2.0), de + k1v * (h / 2.0));
        let (k3e, k3v) = f(e + k2e * (h / 2.0), de + k2v * (h / 2.0));
        let (k4e, k4v) = f(e + k3e * h, de + k3v * h);
        e += (k1e + 2.0 * k2e + 2.0 * k3e + k4e) * (h / 6.0);
        de += (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * (h / 6.0);
    }
    (e, de)
}

/// The controller's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeThrust {
    /// Desired attitude (FRD -> NED).
    pub attitude: UnitQuaternion<f64>,
    /// Collective thrust (N).
    pub thrust_n: f64,
}

/// The cascaded position/velocity controller with its integrator.
#[derive(Debug, Clone)]
pub struct PositionController {
    pub gains: ControlGains,
    /// The companion's belief of the vehicle mass (kg).
    pub mass_kg: f64,
    /// The hover throttle the thrust is normalised with: the thrust asked for stays under
    /// `thrust_limit_weights` of it, so what is commanded is what is sent, and the observer is
    /// told the thrust that was. `None` until the step sets it (then only `thrust_max_weights`).
    hover_throttle: Option<f64>,
    /// Bounds for a while (weights): the spool-up's ramp and the liftoff (`ThrustBound`).
    thrust_ceiling_weights: f64,
    thrust_floor_weights: f64,
    integral: V3,
    last_vel_err: Option<V3>,
}

/// The least thrust limit (weights) that can hover with margin: 20 % over the weight to climb,
/// tilt and hold against a gust.
pub const HOVER_MARGIN_WEIGHTS: f64 = 1.2;

/// The one thrust limit (weights): `thrust_max_weights`, or what the normalisation can carry,
/// 1 / hover throttle, whichever is less.
pub fn thrust_limit_weights(thrust_max_weights: f64, hover_throttle: f64) -> f64 {
    thrust_max_weights.min(1.0 / hover_throttle)
}

/// Why these limits cannot fly a vehicle with margin, in one line; `None` when they can.
pub fn thrust_limit_problem(thrust_max_weights: f64, hover_throttle: f64) -> Option<String> {
    let limit = thrust_limit_weights(thrust_max_weights, hover_throttle);
    (limit < HOVER_MARGIN_WEIGHTS).then(|| {
        format!(
            "thrust limit {limit:.2} weights (thrust_max_weights {thrust_max_weights}, or full throttle at hover throttle {hover_throttle}: 1/{hover_throttle} = {:.2}) leaves less than the {HOVER_MARGIN_WEIGHTS} needed to hover with margin",
            1.0 / hover_throttle
        )
    })
}

impl PositionController {
    pub fn new(gains: ControlGains, mass_kg: f64) -> Self {
        PositionController {
            gains,
            mass_kg,
            hover_throttle: None,
            thrust_ceiling_weights: f64::INFINITY,
            thrust_floor_weights: 0.0,
            integral: V3::zeros(),
            last_vel_err: None,
        }
    }

    /// The hover throttle the thrust is normalised with: the thrust asked for stays under
    /// 1 / hover weights, the most the normalisation can carry.
    pub fn set_hover_throttle(&mut self, hover_throttle: f64) {
        if hover_throttle.is_finite() && hover_throttle > 0.0 {
            self.hover_throttle = Some(hover_throttle);
        }
    }

    /// Bound the thrust further while `Some` (the spool-up's ramp, the liftoff); a bound that is
    /// not a finite, positive number of weights is none.
    pub fn set_thrust_bound(&mut self, bound: Option<ThrustBound>) {
        let ok = |w: f64| w.is_finite() && w >= 0.0;
        (self.thrust_ceiling_weights, self.thrust_floor_weights) = match bound {
            Some(ThrustBound::Ceiling(w)) if ok(w) => (w, 0.0),
            Some(ThrustBound::Floor(w)) if ok(w) => (f64::INFINITY, w),
            _ => (f64::INFINITY, 0.0),
        };
    }

    /// Hand the integrator's force over (N, NED: the disturbance it was cancelling) and clear it,
    /// so an observer taking over the disturbance starts where the integrator was.
    pub fn take_integral_force(&mut self) -> V3 {
        let f = -self.mass_kg * self.integral;
        self.integral = V3::zeros();
        f
    }

    /// Take a disturbance force (N, NED) into the integrator, within its clamp: the inverse of
    /// `take_integral_force`, when an observer that cancelled it stops.
    pub fn give_integral_force(&mut self, f: V3) {
        let lim = self.gains.integral_max_m_s2;
        if f.iter().all(|x| x.is_finite()) {
            self.integral = (-f / self.mass_kg).map(|x| x.clamp(-lim, lim));
        }
    }

    /// Forget the integrator (before takeoff, after a failsafe).
    pub fn reset(&mut self) {
        self.integral = V3::zeros();
        self.last_vel_err = None;
    }

    /// One control step of length `dt` (s). `force_ff` (NED, N) is subtracted from the force the
    /// thrust must produce: the disturbance the wind observer estimates goes here.
    pub fn update(
        &mut self,
        s: &VehicleState,
        r: &Reference,
        force_ff: &V3,
        dt: f64,
        integrate: bool,
    ) -> AttitudeThrust {
        let g = &self.gains;
        let kp = V3::from(g.kp_pos_per_s);
        let kv = V3::from(g.kp_vel_per_s);
        let ki = V3::from(g.ki_vel_per_s2);
        let kd = V3::from(g.kd_vel);
        let v_sp = r.velocity + kp.component_mul(&(r.position - s.position));
        let err = v_sp - s.velocity;
        if integrate && dt > 0.0 {
            let lim = g.integral_max_m_s2;
            self.integral += ki.component_mul(&err) * dt;
            self.integral = self.integral.map(|x| x.clamp(-lim, lim));
        }
        let d = match (self.last_vel_err, dt > 0.0) {
            (Some(prev), true) => (err - prev) / dt,
            _ => V3::zeros(),
        };
        self.last_vel_err = Some(err);
        let a_cmd = r.acceleration + kv.component_mul(&err) + self.integral + kd.component_mul(&d);
        // Force the thrust must supply: m (a - g e3) - F_ff (NED, so gravity is +z).
        let mut t = self.mass_kg * (a_cmd - V3::new(0.0, 0.0, GRAVITY)) - force_ff;
        // Never ask for less than a tenth of the weight upward (nor under a floor, which bounds
        // the vertical part: a liftoff must not tilt harder), and keep the tilt limited.
        let up = (-t.z)
            .max(0.1 * self.mass_kg * GRAVITY)
            .max(self.thrust_floor_weights * self.mass_kg * GRAVITY);
        t.z = -up;
        let horiz = (t.x * t.x + t.y * t.y).sqrt();
        let max_h = up * g.tilt_max_deg.to_radians().tan();
        if horiz > max_h {
            t.x *= max_h / horiz;
            t.y *= max_h / horiz;
        }
        let weights = self
            .hover_throttle
            .map_or(g.thrust_max_weights, |h| thrust_limit_weights(g.thrust_max_weights, h))
            .min(self.thrust_ceiling_weights);
        let thrust_max = weights * self.mass_kg * GRAVITY;
        let b3 = -t.normalize();
        let b1c = V3::new(r.yaw.cos(), r.yaw.sin(), 0.0);
        let b2 = b3.cross(&b1c).normalize();
        let b1 = b2.cross(&b3);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[b1, b2, b3]));
        // Project onto the current body axis so a tilted vehicle does not over-thrust (Lee et al.).
        let body_z = s.attitude * V3::z();
        let projected = -t.dot(&body_z);
        AttitudeThrust {
            attitude: UnitQuaternion::from_rotation_matrix(&rot),
            thrust_n: projected.clamp(0.0, thrust_max),
        }
    }
}

/// Collective thrust (N) -> normalised thrust 0..1 through the hover throttle:
/// `u = hover_throttle * T / (m g)`.
pub fn normalised_thrust(thrust_n: f64, mass_kg: f64, hover_throttle: f64) -> f64 {
    (hover_throttle * thrust_n / (mass_kg * GRAVITY)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_tracking_error_decays_as_the_closed_loop_says() {
        // Default gains: e'' + 3 e' + 4.5 e = 0, roots -1.5 +- 1.5i; from e = 1, e' = 0:
        // e(t) = exp(-1.5 t) (cos 1.5 t + sin 1.5 t).
        let g = ControlGains::default();
        let (e, de) = error_after(&g, V3::new(1.0, 0.0, 0.0), V3::zeros(), 1.0);
        let exact = (-1.5f64).exp() * (1.5f64.cos() + 1.5f64.sin());
        assert!((e.x - exact).abs() < 1e-6, "{} against {exact}", e.x);
        // The derivative: -3 exp(-1.5 t) sin 1.5 t.
        assert!((de.x + 3.0 * (-1.5f64).exp() * 1.5f64.sin()).abs() < 1e-6);
        assert_eq!((e.y, e.z), (0.0, 0.0));
        // No time, no change.
        assert_eq!(
            error_after(&g, V3::new(0.3, 0.2, 0.1), V3::zeros(), 0.0).0,
            V3::new(0.3, 0.2, 0.1)
        );
    }

    use super::*;

    fn hover_state() -> VehicleState {
        VehicleState {
            t: 0.0,
            position_t: 0.0,
            position: V3::new(0.0, 0.0, -2.0),
            velocity: V3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rates: V3::zeros(),
        }
    }

    #[test]
    fn hover_needs_the_weight_and_a_level_attitude() {
        let mut c = PositionController::new(ControlGains::default(), 1.5);
        let r = Reference {
            position: V3::new(0.0, 0.0, -2.0),
            ..Default::default()
        };
        let out = c.update(&hover_state(), &r, &V3::zeros(), 0.01, true);
        assert!((out.thrust_n - 1.5 * GRAVITY).abs() < 1e-9);
        assert!(out.attitude.angle() < 1e-9);
        assert!((normalised_thrust(out.thrust_n, 1.5, 0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_heavy_build_is_limited_where_the_wire_saturates() {
        // Hover throttle 0.7: full throttle is 1/0.7 = 1.43 weights, under thrust_max_weights 1.8.
        let mut c = PositionController::new(ControlGains::default(), 1.5);
        c.set_hover_throttle(0.7);
        let climb = Reference {
            position: V3::new(0.0, 0.0, -12.0),
            ..Default::default()
        };
        let out = c.update(&hover_state(), &climb, &V3::zeros(), 0.01, false);
        let weight = 1.5 * GRAVITY;
        assert!((out.thrust_n - weight / 0.7).abs() < 1e-9, "{}", out.thrust_n / weight);
        // So the normalisation does not clip it: what is commanded is what is sent.
        let u = normalised_thrust(out.thrust_n, 1.5, 0.7);
        assert!((u - 1.0).abs() < 1e-12 && (0.7 * out.thrust_n / weight - u).abs() < 1e-12);
        // A light build keeps the configured limit.
        c.set_hover_throttle(0.4);
        let out = c.update(&hover_state(), &climb, &V3::zeros(), 0.01, false);
        assert!((out.thrust_n - 1.8 * weight).abs() < 1e-9);
    }

    #[test]
    fn limits_that_cannot_hover_with_margin_are_named() {
        assert!(thrust_limit_problem(1.8, 0.5).is_none());
        assert!(thrust_limit_problem(1.8, 0.8).is_none(), "1.25 weights");
        let why = thrust_limit_problem(1.8, 0.9).expect("1.11 weights");
        assert!(
            why.contains("1.11") && why.contains("1.2") && !why.contains('\n'),
            "{why}"
        );
        assert!(thrust_limit_problem(1.15, 0.5).is_some());
        assert_eq!(thrust_limit_weights(1.8, 0.7), 1.0 / 0.7);
    }

    #[test]
    fn north_error_tilts_nose_down_and_feedforward_cancels_a_push() {
        let mut c = PositionController::new(ControlGains::default(), 1.5);
        let r = Reference {
            position: V3::new(1.0, 0.0, -2.0),
            ..Default::default()
        };
        let out = c.update(&hover_state(), &r, &V3::zeros(), 0.01, false);
        // To accelerate north the thrust (-body z) must lean north: body z gets a -north component.
        let bz = out.attitude * V3::z();
        assert!(bz.x < -0.05, "{bz}");
        // A 3 N push toward north from the wind is cancelled by leaning south.
        let r0 = Reference {
            position: V3::new(0.0, 0.0, -2.0),
            ..Default::default()
        };
        let out = c.update(&hover_state(), &r0, &V3::new(3.0, 0.0, 0.0), 0.01, false);
        let bz = out.attitude * V3::z();
        assert!((bz.x / bz.z - 3.0 / (1.5 * GRAVITY)).abs() < 1e-6, "{bz}");
    }

    #[test]
    fn tilt_is_limited() {
        let mut c = PositionController::new(ControlGains::default(), 1.5);
        let r = Reference {
            position: V3::new(100.0, 0.0, -2.0),
            ..Default::default()
        };
        let out = c.update(&hover_state(), &r, &V3::zeros(), 0.01, false);
        let tilt = (out.attitude * V3::z()).angle(&V3::z());
        assert!(tilt <= 35f64.to_radians() + 1e-9, "{}", tilt.to_degrees());
    }
}
