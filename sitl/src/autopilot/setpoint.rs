//! SET_ATTITUDE_TARGET, validated and converted to the simulator's frames.
//!
//! On the wire: q = (w, x, y, z) of the FRD body in local NED; body rates in FRD (rad/s);
//! thrust normalised 0..1 (or `thrust_body` in FRD when THRUST_BODY_SET).

use super::Personality;
use super::control::AttitudeSetpoint;
use crate::frames;
use crate::physics::dynamics::RigidState;
use mavlink::dialects::ardupilotmega as apm;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

const ROLL_RATE_IGNORE: u8 = 1;
const PITCH_RATE_IGNORE: u8 = 2;
const YAW_RATE_IGNORE: u8 = 4;
const THRUST_BODY_SET: u8 = 32;
const THROTTLE_IGNORE: u8 = 64;
const ATTITUDE_IGNORE: u8 = 128;

/// An accepted attitude target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardSetpoint {
    /// Desired attitude (FLU body in ENU), absent when the sender ignores attitude.
    pub attitude: Option<UnitQuaternion<f64>>,
    /// Body-rate setpoint or feed-forward (FLU, rad/s), absent when ignored.
    pub rates: Option<Vector3<f64>>,
    /// Normalised collective thrust, 0..1.
    pub thrust: f64,
}

impl OffboardSetpoint {
    /// Validate a message; the error says why it was refused.
    pub fn from_message(d: &apm::SET_ATTITUDE_TARGET_DATA, who: Personality) -> Result<Self, &'static str> {
        let mask = d.type_mask.bits();
        let fields = [
            d.q[0],
            d.q[1],
            d.q[2],
            d.q[3],
            d.body_roll_rate,
            d.body_pitch_rate,
            d.body_yaw_rate,
            d.thrust,
        ];
        if fields.iter().chain(d.thrust_body.iter()).any(|x| !x.is_finite()) {
            return Err("Attitude target rejected: non-finite field");
        }
        if mask & THROTTLE_IGNORE != 0 {
            return Err("Attitude target rejected: thrust ignored");
        }
        let rate_bits = mask & (ROLL_RATE_IGNORE | PITCH_RATE_IGNORE | YAW_RATE_IGNORE);
        if who == Personality::ArduPilot && rate_bits != 0 && rate_bits != 7 {
            return Err("Attitude target rejected: mixed rate bits");
        }
        let attitude = if mask & ATTITUDE_IGNORE == 0 {
            let q = Quaternion::new(
                f64::from(d.q[0]),
                f64::from(d.q[1]),
                f64::from(d.q[2]),
                f64::from(d.q[3]),
            );
            if (q.norm() - 1.0).abs() > 1e-3 {
                return Err("Attitude target rejected: quaternion not unit");
            }
            Some(frames::q_ned_frd_to_enu_flu(&UnitQuaternion::from_quaternion(q)))
        } else {
            None
        };
        let rates = if rate_bits == 7 {
            None
        } else {
            let frd = Vector3::new(
                f64::from(d.body_roll_rate),
                f64::from(d.body_pitch_rate),
                f64::from(d.body_yaw_rate),
            );
            let mut flu = frames::frd_to_flu(&frd);
            // Ignored axes carry no rate.
            for (k, bit) in [ROLL_RATE_IGNORE, PITCH_RATE_IGNORE, YAW_RATE_IGNORE]
                .iter()
                .enumerate()
            {
                if mask & bit != 0 {
                    flu[k] = 0.0;
                }
            }
            Some(flu)
        };
        if attitude.is_none() && rates.is_none() {
            return Err("Attitude target rejected: no attitude or rates");
        }
        let thrust = if who == Personality::Px4 && mask & THRUST_BODY_SET != 0 {
            -f64::from(d.thrust_body[2])
        } else {
            f64::from(d.thrust)
        };
        if !(-1.0..=1.0).contains(&thrust) {
            return Err("Attitude target rejected: thrust outside [-1, 1]");
        }
        Ok(OffboardSetpoint {
            attitude,
            rates,
            thrust: thrust.max(0.0),
        })
    }

    /// The inner-loop setpoint, given the collective thrust (N) the autopilot maps `thrust` to.
    /// Without an attitude, the current attitude is held and the rates drive the vehicle.
    pub fn to_inner(&self, s: &RigidState, thrust_n: f64) -> AttitudeSetpoint {
        AttitudeSetpoint {
            attitude: self.attitude.unwrap_or(s.attitude),
            thrust_n,
            rates_ff: self.rates.unwrap_or_else(Vector3::zeros),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(q: [f32; 4], mask: u8, thrust: f32) -> apm::SET_ATTITUDE_TARGET_DATA {
        apm::SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: 0,
            q,
            body_roll_rate: 0.0,
            body_pitch_rate: 0.0,
            body_yaw_rate: 0.0,
            thrust,
            target_system: 1,
            target_component: 1,
            type_mask: apm::AttitudeTargetTypemask::from_bits_truncate(mask),
            thrust_body: [0.0; 3],
        }
    }

    #[test]
    fn rejects_nan_and_non_unit_quaternions() {
        assert!(OffboardSetpoint::from_message(&msg([f32::NAN, 0.0, 0.0, 0.0], 7, 0.5), Personality::Px4).is_err());
        assert!(OffboardSetpoint::from_message(&msg([0.9, 0.0, 0.0, 0.0], 7, 0.5), Personality::Px4).is_err());
        assert!(
            OffboardSetpoint::from_message(&msg([1.0, 0.0, 0.0, 0.0], 7, f32::INFINITY), Personality::ArduPilot)
                .is_err()
        );
        assert!(OffboardSetpoint::from_message(&msg([1.0, 0.0, 0.0, 0.0], 3, 0.5), Personality::ArduPilot).is_err());
        let ok = OffboardSetpoint::from_message(&msg([1.0, 0.0, 0.0, 0.0], 7, 0.6), Personality::Px4).unwrap();
        assert_eq!(ok.thrust as f32, 0.6);
        // Identity on the wire = level, facing north = ENU yaw +90 deg.
        let a = ok.attitude.unwrap();
        assert!((super::super::yaw_of(&a) - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    }
}
