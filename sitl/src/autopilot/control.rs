//! The emulated autopilot's inner loops: attitude and rate control, motor allocation, and the
//! position/velocity controller it uses for its own modes (hold, takeoff, land, failsafes).
//! World ENU, body FLU, as in `dynamics`. Gains follow PX4's defaults in spirit, in SI units.

use crate::physics::dynamics::{Airframe, GRAVITY, RigidState};
use nalgebra::{Matrix3, Matrix4, UnitQuaternion, Vector3, Vector4};

type V3 = Vector3<f64>;

/// What the inner loop is asked to hold: an attitude, a collective thrust, optional rate feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSetpoint {
    /// Desired attitude (body FLU -> world ENU).
    pub attitude: UnitQuaternion<f64>,
    /// Collective thrust along body z (N).
    pub thrust_n: f64,
    /// Body-rate feed-forward (FLU, rad/s).
    pub rates_ff: V3,
}

/// Attitude P + rate PI controller with motor allocation.
#[derive(Debug, Clone)]
pub struct AttitudeController {
    pub k_att: V3,
    pub k_rate: V3,
    pub k_rate_i: V3,
    rate_integral: V3,
    inertia: Matrix3<f64>,
    tm_to_thrusts: Matrix4<f64>,
    k_eta: f64,
    max_rotor_thrust: f64,
    min_rotor_thrust: f64,
    /// Largest commanded tilt-rate (rad/s), as PX4's MC_ROLLRATE_MAX.
    pub max_rate: f64,
}

impl AttitudeController {
    pub fn new(a: &Airframe) -> Self {
        let f_to_tm = a.thrusts_to_wrench_matrix();
        AttitudeController {
            k_att: V3::new(6.5, 6.5, 2.8),
            k_rate: V3::new(25.0, 25.0, 10.0),
            k_rate_i: V3::new(5.0, 5.0, 2.0),
            rate_integral: V3::zeros(),
            inertia: a.inertia,
            tm_to_thrusts: f_to_tm
                .try_inverse()
                .expect("rotor layout must be able to make every torque"),
            k_eta: a.k_eta,
            max_rotor_thrust: a.k_eta * a.rotor_speed_max.powi(2),
            min_rotor_thrust: a.k_eta * a.rotor_speed_min.powi(2),
            max_rate: 3.8,
        }
    }

    /// Forget the integrator (on arming and mode changes).
    pub fn reset(&mut self) {
        self.rate_integral = V3::zeros();
    }

    /// Rotor speed commands (rad/s) that track `sp` from state `s`, over a control period `dt`.
    pub fn rotor_commands(&mut self, s: &RigidState, sp: &AttitudeSetpoint, dt: f64) -> [f64; 4] {
        let q_err = s.attitude.inverse() * sp.attitude;
        let sign = if q_err.w < 0.0 { -1.0 } else { 1.0 };
        let e = 2.0 * sign * q_err.imag();
        let mut rate_sp = self.k_att.component_mul(&e) + sp.rates_ff;
        for k in 0..2 {
            rate_sp[k] = rate_sp[k].clamp(-self.max_rate, self.max_rate);
        }
        let rate_err = rate_sp - s.body_rates;
        self.rate_integral = (self.rate_integral + rate_err * dt).map(|x| x.clamp(-0.3, 0.3));
        let ang_acc = self.k_rate.component_mul(&rate_err) + self.k_rate_i.component_mul(&self.rate_integral);
        let torque = self.inertia * ang_acc + s.body_rates.cross(&(self.inertia * s.body_rates));
        let thrusts = self.allocate(sp.thrust_n, &torque);
        thrusts.map(|f| (f.max(0.0) / self.k_eta).sqrt())
    }

    /// Per-rotor thrusts for a collective thrust and torque, giving up yaw first, then collective,
    /// then scaling roll/pitch, so attitude control survives saturation (as PX4's mixer does).
    fn allocate(&self, thrust: f64, torque: &V3) -> [f64; 4] {
        let (lo, hi) = (self.min_rotor_thrust, self.max_rotor_thrust);
        let solve = |t: f64, tau: &V3| {
            let f = self.tm_to_thrusts * Vector4::new(t, tau.x, tau.y, tau.z);
            [f[0], f[1], f[2], f[3]]
        };
        let fits = |f: &[f64; 4]| f.iter().all(|x| *x >= lo - 1e-9 && *x <= hi + 1e-9);
        let thrust = thrust.clamp(4.0 * lo, 4.0 * hi);
        let f = solve(thrust, torque);
        if fits(&f) {
            return f;
        }
        // Drop yaw authority progressively.
        let mut tau = *torque;
        for scale in [0.5, 0.0] {
            tau.z = torque.z * scale;
            let f = solve(thrust, &tau);
            if fits(&f) {
                return f;
            }
        }
        // Shift the collective to fit the roll/pitch spread, then scale the spread if it is too wide.
        let diff = solve(0.0, &tau);
        let (dmin, dmax) = diff
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
        let spread = dmax - dmin;
        let scale = if spread > hi - lo { (hi - lo) / spread } else { 1.0 };
        let base = (thrust / 4.0).clamp(lo - dmin * scale, hi - dmax * scale);
        diff.map(|d| base + d * scale)
    }
}

/// Attitude and thrust that produce a desired world acceleration (ENU) at yaw `yaw` (rad from east),
/// with the tilt limited to `max_tilt` (rad).
pub fn acceleration_to_attitude(mass: f64, acc: &V3, yaw: f64, max_tilt: f64, max_thrust: f64) -> AttitudeSetpoint {
    let mut f = mass * (acc + V3::new(0.0, 0.0, GRAVITY));
    f.z = f.z.max(0.1 * mass * GRAVITY);
    let horiz = (f.x * f.x + f.y * f.y).sqrt();
    let max_h = f.z * max_tilt.tan();
    if horiz > max_h {
        f.x *= max_h / horiz;
        f.y *= max_h / horiz;
    }
    let b3 = f.normalize();
    let c1 = V3::new(yaw.cos(), yaw.sin(), 0.0);
    let b2 = b3.cross(&c1).normalize();
    let b1 = b2.cross(&b3);
    let rot = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[b1, b2, b3]));
    AttitudeSetpoint {
        attitude: UnitQuaternion::from_rotation_matrix(&rot),
        thrust_n: f.norm().min(max_thrust),
        rates_ff: V3::zeros(),
    }
}

/// A PX4-like position P / velocity PI controller producing an acceleration setpoint.
#[derive(Debug, Clone)]
pub struct PositionController {
    pub k_pos: V3,
    pub k_vel: V3,
    pub k_vel_i: V3,
    pub max_speed_xy: f64,
    pub max_climb: f64,
    pub max_descent: f64,
    integral: V3,
}

impl Default for PositionController {
    fn default() -> Self {
        PositionController {
            k_pos: V3::new(0.95, 0.95, 1.0),
            k_vel: V3::new(1.8, 1.8, 4.0),
            k_vel_i: V3::new(1.0, 1.0, 2.0),
            max_speed_xy: 3.0,
            max_climb: 2.0,
            max_descent: 1.0,
            integral: V3::zeros(),
        }
    }
}

impl PositionController {
    pub fn reset(&mut self) {
        self.integral = V3::zeros();
    }

    /// Velocity setpoint toward a position setpoint, limited.
    pub fn velocity_toward(&self, s: &RigidState, target: &V3) -> V3 {
        let mut v = self.k_pos.component_mul(&(target - s.position));
        let h = (v.x * v.x + v.y * v.y).sqrt();
        if h > self.max_speed_xy {
            v.x *= self.max_speed_xy / h;
            v.y *= self.max_speed_xy / h;
        }
        v.z = v.z.clamp(-self.max_descent, self.max_climb);
        v
    }

    /// Acceleration setpoint tracking a velocity setpoint; `axes` masks which axes are controlled.
    pub fn acceleration(&mut self, s: &RigidState, vel_sp: &V3, dt: f64) -> V3 {
        let err = vel_sp - s.velocity;
        self.integral = (self.integral + err * dt).map(|x| x.clamp(-10.0, 10.0));
        self.k_vel.component_mul(&err) + self.k_vel_i.component_mul(&self.integral)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::vehicle_params::VehicleParams;

    #[test]
    fn attitude_controller_reaches_a_tilted_setpoint() {
        let p = VehicleParams::default_1_5kg();
        let a = Airframe::new(&p);
        let mut c = AttitudeController::new(&a);
        let mut s = RigidState::at_rest(V3::new(0.0, 0.0, 50.0), 0.0);
        s.rotor_speeds = [p.hover_rotor_speed(GRAVITY); 4];
        let target = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5);
        let sp = AttitudeSetpoint {
            attitude: target,
            thrust_n: p.mass_kg * GRAVITY,
            rates_ff: V3::zeros(),
        };
        for _ in 0..1500 {
            let cmd = c.rotor_commands(&s, &sp, 1e-3);
            a.step_rk4(&mut s, &V3::zeros(), &cmd, 1e-3);
        }
        assert!(
            s.attitude.angle_to(&target) < 0.01,
            "error {} rad",
            s.attitude.angle_to(&target)
        );
    }

    #[test]
    fn allocation_keeps_roll_pitch_when_saturated() {
        let a = Airframe::new(&VehicleParams::default_1_5kg());
        let c = AttitudeController::new(&a);
        let f = c.allocate(1000.0, &V3::new(0.5, 0.0, 5.0));
        assert!(f.iter().all(|x| *x <= c.max_rotor_thrust + 1e-9 && *x >= -1e-9));
        // Roll torque still present: left rotors (y > 0) push harder than right ones.
        assert!(f[0] + f[3] > f[1] + f[2]);
    }
}
