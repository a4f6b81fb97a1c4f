//! ArduCopter's land detector (its `land_detector.cpp`, as of Copter 4.x): the vehicle is
//! declared landed only when, for `TRIGGER_S` = 1 s without a break, the motors sit at their
//! lower throttle limit, the requested tilt is under 15 deg, the attitude error under 30 deg,
//! the acceleration under 1 m/s^2 and the vertical speed under 1 m/s. Touching the ground is
//! not enough: a companion still pushing thrust keeps the vehicle "flying". While not landed,
//! ArduCopter refuses a disarm unless it is forced (param2 = 21196), and its auto-disarm waits.

use super::control::AttitudeSetpoint;
use crate::physics::dynamics::RigidState;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

const TRIGGER_S: f64 = 1.0;
const TILT_MAX_DEG: f64 = 15.0;
const ATTITUDE_ERROR_MAX_DEG: f64 = 30.0;
const ACCEL_MAX_M_S2: f64 = 1.0;
const VZ_MAX_M_S: f64 = 1.0;
const ACCEL_LPF_HZ: f64 = 1.0;

#[derive(Debug, Clone)]
pub struct CopterLandDetector {
    /// `ap.land_complete`: what EXTENDED_SYS_STATE and the HEARTBEAT's STANDBY report.
    pub landed: bool,
    since: Option<f64>,
    last: Option<(f64, V3)>,
    accel_filtered: V3,
}

impl Default for CopterLandDetector {
    /// A vehicle starts on the ground, landed.
    fn default() -> Self {
        CopterLandDetector {
            landed: true,
            since: None,
            last: None,
            accel_filtered: V3::zeros(),
        }
    }
}

impl CopterLandDetector {
    /// One control step: `demand` is what the flight mode asked of the motors (before any
    /// ground override), `idle_thrust_n` the lower throttle limit, `armed` the arming state.
    pub fn update(
        &mut self,
        t: f64,
        s: &RigidState,
        demand: &AttitudeSetpoint,
        idle_thrust_n: f64,
        hover_thrust_n: f64,
        armed: bool,
    ) {
        // ArduCopter low-passes the earth-frame acceleration at 1 Hz before comparing it
        // (an estimate's velocity steps would otherwise never look still).
        if let Some((t0, v0)) = self.last.filter(|(t0, _)| t > *t0) {
            let raw = (s.velocity - v0) / (t - t0);
            let k = 1.0 - (-std::f64::consts::TAU * ACCEL_LPF_HZ * (t - t0)).exp();
            self.accel_filtered += (raw - self.accel_filtered) * k;
        }
        let accel = self.accel_filtered.norm();
        self.last = Some((t, s.velocity));
        if !armed {
            // Disarmed: the motors are off; landed unless falling.
            self.landed = s.velocity.z.abs() < VZ_MAX_M_S;
            self.since = None;
            return;
        }
        if self.landed {
            // Takeoff: throttle raised toward a hover ends the landed state at once.
            if demand.thrust_n > 0.5 * hover_thrust_n {
                self.landed = false;
                self.since = None;
            }
            return;
        }
        let up = demand.attitude * V3::z();
        let tilt_deg = up.z.clamp(-1.0, 1.0).acos().to_degrees();
        let error_deg = demand.attitude.angle_to(&s.attitude).to_degrees();
        let still = demand.thrust_n <= idle_thrust_n * 1.001
            && tilt_deg < TILT_MAX_DEG
            && error_deg < ATTITUDE_ERROR_MAX_DEG
            && accel < ACCEL_MAX_M_S2
            && s.velocity.z.abs() < VZ_MAX_M_S;
        if !still {
            self.since = None;
            return;
        }
        let since = *self.since.get_or_insert(t);
        if t - since >= TRIGGER_S {
            self.landed = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn at_rest() -> RigidState {
        RigidState {
            position: V3::zeros(),
            velocity: V3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rates: V3::zeros(),
            rotor_speeds: [0.0; 4],
        }
    }

    fn demand(thrust_n: f64) -> AttitudeSetpoint {
        AttitudeSetpoint {
            attitude: UnitQuaternion::identity(),
            thrust_n,
            rates_ff: V3::zeros(),
        }
    }

    #[test]
    fn ground_contact_is_not_landed_until_a_second_at_minimum_thrust() {
        let mut d = CopterLandDetector::default();
        let s = at_rest();
        // Armed, taking off: the throttle raised above half a hover clears the landed state.
        d.update(0.0, &s, &demand(10.0), 1.0, 14.7, true);
        assert!(!d.landed);
        // Back on the ground, still pushing 60 % of a hover: never landed.
        for k in 0..300 {
            d.update(1.0 + k as f64 * 0.01, &s, &demand(9.0), 1.0, 14.7, true);
        }
        assert!(!d.landed);
        // At the lower limit: landed after 1 s, not before.
        for k in 0..99 {
            d.update(5.0 + k as f64 * 0.01, &s, &demand(0.0), 1.0, 14.7, true);
        }
        assert!(!d.landed);
        d.update(6.01, &s, &demand(0.0), 1.0, 14.7, true);
        assert!(d.landed);
    }

    #[test]
    fn a_tilted_demand_or_a_descent_keeps_it_flying() {
        let mut d = CopterLandDetector::default();
        let mut s = at_rest();
        d.update(0.0, &s, &demand(10.0), 1.0, 14.7, true);
        let tilted = AttitudeSetpoint {
            attitude: UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0),
            ..demand(0.0)
        };
        for k in 0..200 {
            d.update(1.0 + k as f64 * 0.01, &s, &tilted, 1.0, 14.7, true);
        }
        assert!(!d.landed, "17 deg requested tilt");
        s.velocity.z = -1.5;
        for k in 0..200 {
            d.update(4.0 + k as f64 * 0.01, &s, &demand(0.0), 1.0, 14.7, true);
        }
        assert!(!d.landed, "falling at 1.5 m/s");
    }
}
