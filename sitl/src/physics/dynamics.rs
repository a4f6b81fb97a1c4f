//! Rigid-body quadrotor dynamics with rotor aerodynamics (the truth model).
//!
//! World ENU, body FLU (see `frames`). Per rotor i, with hub airspeed
//! `v_i = R^T (v - v_wind) + Omega x r_i` (body frame):
//! thrust `T_i = k_eta w_i^2 + k_h (v_ix^2 + v_iy^2)` along body z,
//! H-force `H_i = -w_i diag(k_d, k_d, k_z) v_i`,
//! flapping moment `-k_flap w_i (v_i x e3)`, yaw reaction `dir_i k_m w_i^2 e3`,
//! and parasitic drag `-|v_a| diag(c_D) v_a` on the body.
//! Near hover the wind enters as `F_w = R A R^T v_w`, A = sum(w_i) diag(k_d, k_d, k_z).

use crate::physics::vehicle_params::VehicleParams;
use nalgebra::{Matrix3, Matrix4, Quaternion, UnitQuaternion, Vector3};

/// Standard gravity (m/s^2).
pub const GRAVITY: f64 = 9.81;

type V3 = Vector3<f64>;

/// The full state of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidState {
    /// Position in the world frame (ENU, m).
    pub position: V3,
    /// Velocity in the world frame (ENU, m/s).
    pub velocity: V3,
    /// Attitude: rotation from body FLU to world ENU.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rates (FLU, rad/s).
    pub body_rates: V3,
    /// Rotor speeds (rad/s).
    pub rotor_speeds: [f64; 4],
}

impl RigidState {
    /// At rest at `position`, level, facing yaw `yaw_enu` (rad from east), rotors stopped.
    pub fn at_rest(position: V3, yaw_enu: f64) -> Self {
        RigidState {
            position,
            velocity: V3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_enu),
            body_rates: V3::zeros(),
            rotor_speeds: [0.0; 4],
        }
    }
}

/// Force and moment on the body, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    pub force: V3,
    pub moment: V3,
}

/// The airframe: parameters arranged for fast evaluation.
#[derive(Debug, Clone)]
pub struct Airframe {
    pub mass: f64,
    pub inertia: Matrix3<f64>,
    pub inertia_inv: Matrix3<f64>,
    pub rotor_positions: [V3; 4],
    pub rotor_directions: [f64; 4],
    pub k_eta: f64,
    pub k_m: f64,
    pub k_d: f64,
    pub k_z: f64,
    pub k_h: f64,
    pub k_flap: f64,
    pub c_d: V3,
    pub rotor_speed_min: f64,
    pub rotor_speed_max: f64,
    pub tau_motor: f64,
}

/// The integrated state as RK4 sees it (the quaternion un-normalised between stages).
#[derive(Clone, Copy)]
struct Stage {
    p: V3,
    v: V3,
    q: Quaternion<f64>,
    w: V3,
    r: [f64; 4],
}

impl Stage {
    /// `self + h * d`.
    fn plus(&self, d: &Stage, h: f64) -> Stage {
        Stage {
            p: self.p + d.p * h,
            v: self.v + d.v * h,
            q: self.q + d.q * h,
            w: self.w + d.w * h,
            r: std::array::from_fn(|i| self.r[i] + d.r[i] * h),
        }
    }
}

impl Airframe {
    pub fn new(p: &VehicleParams) -> Self {
        let inertia = p.inertia();
        Airframe {
            mass: p.mass_kg,
            inertia,
            inertia_inv: inertia.try_inverse().expect("validated inertia is invertible"),
            rotor_positions: p.rotor_positions(),
            rotor_directions: p.rotor_directions.map(f64::from),
            k_eta: p.thrust_coeff_n_s2,
            k_m: p.yaw_moment_coeff_nm_s2,
            k_d: p.rotor_drag_xy_kg_per_rad,
            k_z: p.rotor_drag_z_kg_per_rad,
            k_h: p.translational_lift_n_s2_per_m2,
            k_flap: p.flap_moment_coeff,
            c_d: Vector3::from(p.parasitic_drag_n_s2_per_m2),
            rotor_speed_min: p.rotor_speed_min_rad_s,
            rotor_speed_max: p.rotor_speed_max_rad_s,
            tau_motor: p.motor_time_constant_s,
        }
    }

    /// Body wrench from body rates, rotor speeds and the body's airspeed (body frame, v - v_wind).
    pub fn body_wrench(&self, body_rates: &V3, rotor_speeds: &[f64; 4], v_air_body: &V3) -> Wrench {
        let mut force = V3::zeros();
        let mut moment = V3::zeros();
        for (i, (r, &w)) in self.rotor_positions.iter().zip(rotor_speeds).enumerate() {
            let va = v_air_body + body_rates.cross(r);
            let thrust = self.k_eta * w * w + self.k_h * (va.x * va.x + va.y * va.y);
            let f = V3::new(-w * self.k_d * va.x, -w * self.k_d * va.y, thrust - w * self.k_z * va.z);
            force += f;
            moment += r.cross(&f);
            // Flapping: -k_flap w (va x e3) = -k_flap w (va_y, -va_x, 0).
            moment.x -= self.k_flap * w * va.y;
            moment.y += self.k_flap * w * va.x;
            moment.z += self.rotor_directions[i] * self.k_m * w * w;
        }
        let speed = v_air_body.norm();
        force -= speed * self.c_d.component_mul(v_air_body);
        Wrench { force, moment }
    }

    /// The part of the aerodynamic force (world frame) that is due to the wind: F(v - v_w) - F(v).
    pub fn wind_force_world(&self, s: &RigidState, wind: &V3) -> V3 {
        let r_inv = s.attitude.inverse();
        let with = self.body_wrench(&s.body_rates, &s.rotor_speeds, &(r_inv * (s.velocity - wind)));
        let without = self.body_wrench(&s.body_rates, &s.rotor_speeds, &(r_inv * s.velocity));
        s.attitude * (with.force - without.force)
    }

    /// Rotor thrusts -> (collective thrust, roll, pitch, yaw torque), ignoring lift and drag:
    /// rows `[1..]`, `[r_y]`, `[-r_x]`, `[dir k_m / k_eta]` (hubs in the body x-y plane).
    pub fn thrusts_to_wrench_matrix(&self) -> Matrix4<f64> {
        let k = self.k_m / self.k_eta;
        Matrix4::from_fn(|row, i| match row {
            0 => 1.0,
            1 => self.rotor_positions[i].y,
            2 => -self.rotor_positions[i].x,
            _ => k * self.rotor_directions[i],
        })
    }

    /// The linear drag matrix A = sum(w_i) diag(k_d, k_d, k_z) at the current rotor speeds (N s/m).
    pub fn drag_matrix(&self, rotor_speeds: &[f64; 4]) -> Matrix3<f64> {
        let s: f64 = rotor_speeds.iter().sum();
        Matrix3::from_diagonal(&V3::new(s * self.k_d, s * self.k_d, s * self.k_z))
    }

    fn derivative(&self, x: &Stage, wind: &V3, push: &V3, cmd: &[f64; 4]) -> Stage {
        let rot = UnitQuaternion::new_normalize(x.q);
        let v_air_body = rot.inverse() * (x.v - wind);
        let wrench = self.body_wrench(&x.w, &x.r, &v_air_body);
        let acc = (rot * wrench.force + push) / self.mass - V3::new(0.0, 0.0, GRAVITY);
        let w_dot = self.inertia_inv * (wrench.moment - x.w.cross(&(self.inertia * x.w)));
        let q_dot = x.q * Quaternion::new(0.0, x.w.x, x.w.y, x.w.z) * 0.5;
        let r_dot = std::array::from_fn(|i| {
            (cmd[i].clamp(self.rotor_speed_min, self.rotor_speed_max) - x.r[i]) / self.tau_motor
        });
        Stage {
            p: x.v,
            v: acc,
            q: q_dot,
            w: w_dot,
            r: r_dot,
        }
    }

    /// Advance `s` by `dt` with classical RK4, wind and rotor-speed commands held over the step.
    pub fn step_rk4(&self, s: &mut RigidState, wind: &V3, cmd: &[f64; 4], dt: f64) {
        self.step_rk4_pushed(s, wind, &V3::zeros(), cmd, dt);
    }

    /// As `step_rk4`, with an extra force `push` (world, N) on the centre of mass held over the step.
    pub fn step_rk4_pushed(&self, s: &mut RigidState, wind: &V3, push: &V3, cmd: &[f64; 4], dt: f64) {
        let x0 = Stage {
            p: s.position,
            v: s.velocity,
            q: *s.attitude.quaternion(),
            w: s.body_rates,
            r: s.rotor_speeds,
        };
        let k1 = self.derivative(&x0, wind, push, cmd);
        let k2 = self.derivative(&x0.plus(&k1, 0.5 * dt), wind, push, cmd);
        let k3 = self.derivative(&x0.plus(&k2, 0.5 * dt), wind, push, cmd);
        let k4 = self.derivative(&x0.plus(&k3, dt), wind, push, cmd);
        let x = x0
            .plus(&k1, dt / 6.0)
            .plus(&k2, dt / 3.0)
            .plus(&k3, dt / 3.0)
            .plus(&k4, dt / 6.0);
        s.position = x.p;
        s.velocity = x.v;
        s.attitude = UnitQuaternion::new_normalize(x.q);
        s.body_rates = x.w;
        s.rotor_speeds = x.r;
    }

    /// Specific force an accelerometer would read (body frame, m/s^2): total non-gravity force / m.
    pub fn specific_force_body(&self, s: &RigidState, wind: &V3) -> V3 {
        let v_air_body = s.attitude.inverse() * (s.velocity - wind);
        self.body_wrench(&s.body_rates, &s.rotor_speeds, &v_air_body).force / self.mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_is_an_equilibrium() {
        let p = VehicleParams::default_1_5kg();
        let a = Airframe::new(&p);
        let w = p.hover_rotor_speed(GRAVITY);
        let mut s = RigidState::at_rest(V3::new(0.0, 0.0, 10.0), 0.3);
        s.rotor_speeds = [w; 4];
        for _ in 0..1000 {
            a.step_rk4(&mut s, &V3::zeros(), &[w; 4], 1e-3);
        }
        assert!((s.position.z - 10.0).abs() < 1e-9, "{}", s.position.z);
        assert!(s.body_rates.norm() < 1e-9);
    }

    #[test]
    fn wind_force_matches_r_a_rt_near_hover() {
        let p = VehicleParams::default_1_5kg();
        let a = Airframe::new(&p);
        let w = p.hover_rotor_speed(GRAVITY);
        let mut s = RigidState::at_rest(V3::new(0.0, 0.0, 10.0), 0.0);
        s.rotor_speeds = [w; 4];
        s.attitude = UnitQuaternion::from_euler_angles(0.1, -0.05, 0.7);
        let wind = V3::new(1.0, -0.5, 0.0);
        let r = s.attitude.to_rotation_matrix().into_inner();
        let expected = r * a.drag_matrix(&s.rotor_speeds) * r.transpose() * wind;
        let got = a.wind_force_world(&s, &wind);
        // The linear model ignores translational lift and parasitic drag, both quadratic: small at 1 m/s.
        assert!(
            (got - expected).norm() < 0.03 * expected.norm() + 0.02,
            "{got} vs {expected}"
        );
    }

    #[test]
    fn free_fall_accelerates_at_g() {
        let a = Airframe::new(&VehicleParams::default_1_5kg());
        let mut s = RigidState::at_rest(V3::new(0.0, 0.0, 100.0), 0.0);
        for _ in 0..1000 {
            a.step_rk4(&mut s, &V3::zeros(), &[0.0; 4], 1e-3);
        }
        // Parasitic drag at ~10 m/s slows it a little.
        assert!((s.velocity.z + GRAVITY).abs() < 0.3, "{}", s.velocity.z);
    }

    #[test]
    fn a_push_accelerates_the_mass() {
        let a = Airframe::new(&VehicleParams::default_1_5kg());
        let mut s = RigidState::at_rest(V3::new(0.0, 0.0, 100.0), 0.0);
        for _ in 0..1000 {
            a.step_rk4_pushed(&mut s, &V3::zeros(), &V3::new(3.0, 0.0, 0.0), &[0.0; 4], 1e-3);
        }
        // 3 N on 1.5 kg for 1 s: 2 m/s, less the parasitic drag of also falling at up to 10 m/s.
        assert!((s.velocity.x - 2.0).abs() < 0.05, "{}", s.velocity.x);
    }
}
