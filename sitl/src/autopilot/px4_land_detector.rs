//! PX4's multicopter land detector (its `MulticopterLandDetector`), which is what PX4 reports in
//! EXTENDED_SYS_STATE and what its disarm check and auto-disarm wait for. Touching the ground
//! is not enough: three stages, each held for a third of LNDMC_TRIG_TIME (1 s), must follow
//! one another:
//! - ground contact: throttle under 30 % of the way from MPC_THR_MIN to the hover throttle, no
//!   vertical (0.25 m/s) or horizontal (1.5 m/s) motion, and, in a mode that controls the climb
//!   rate, a commanded descent;
//! - maybe landed: ground contact, no roll or pitch rate above 20 deg/s, and the throttle at its
//!   minimum: 10 % of that range in a climb-rate mode, but MPC_MANTHR_MIN + 0.01 when the mode
//!   gives thrust directly (offboard attitude);
//! - landed: maybe landed.
//!
//! Measured on upstream PX4 SITL (SIH) in offboard attitude after touchdown: 4 s at thrust
//! 0.10 left it flying (and a disarm was "denied: not landed"); at 0.05 "Landing detected" came
//! 0.74 s later, and "Disarmed by landing" 2.0 s after that (COM_DISARM_LAND).

use crate::physics::dynamics::RigidState;

/// PX4's defaults.
const TRIG_TIME_S: f64 = 1.0;
const Z_VEL_MAX_M_S: f64 = 0.25;
const XY_VEL_MAX_M_S: f64 = 1.5;
const ROT_MAX_DEG_S: f64 = 20.0;
const THR_MIN: f64 = 0.12;
const MANTHR_MIN: f64 = 0.08;
/// Thresholds widen once maybe landed, so propeller throttling does not flip the state back.
const WIDEN: f64 = 2.5;

/// A state that turns true only after its condition held for `TRIG_TIME_S / 3`, and false at once.
#[derive(Debug, Clone, Default)]
struct Stage {
    on: bool,
    since: Option<f64>,
}

impl Stage {
    fn update(&mut self, t: f64, condition: bool) {
        if !condition {
            *self = Stage::default();
            return;
        }
        let since = *self.since.get_or_insert(t);
        self.on = self.on || t - since >= TRIG_TIME_S / 3.0 - 1e-9;
    }

    fn set(&mut self, on: bool) {
        *self = Stage { on, since: None };
    }
}

/// What the detector reads in one control step.
pub struct LandInput<'a> {
    pub t: f64,
    /// The estimate (PX4 reads its local position and the gyro).
    pub est: &'a RigidState,
    /// Collective throttle the mode asked for, normalised 0..1 (PX4's actuator throttle).
    pub throttle: f64,
    pub hover_throttle: f64,
    /// The mode controls the climb rate (everything but offboard attitude and manual).
    pub climb_rate_control: bool,
    /// The mode commands a descent (Land).
    pub descending: bool,
    pub armed: bool,
}

#[derive(Debug, Clone)]
pub struct Px4LandDetector {
    ground_contact: Stage,
    maybe_landed: Stage,
    landed: Stage,
}

impl Default for Px4LandDetector {
    /// A vehicle starts on the ground, landed.
    fn default() -> Self {
        let on = || Stage { on: true, since: None };
        Px4LandDetector {
            ground_contact: on(),
            maybe_landed: on(),
            landed: on(),
        }
    }
}

impl Px4LandDetector {
    pub fn landed(&self) -> bool {
        self.landed.on
    }

    /// One control step; returns the landed state.
    pub fn update(&mut self, i: &LandInput) -> bool {
        if !i.armed {
            // Disarmed counts as landed, in every stage.
            self.ground_contact.set(true);
            self.maybe_landed.set(true);
            self.landed.set(true);
            return true;
        }
        let widen = if self.maybe_landed.on { WIDEN } else { 1.0 };
        let v = &i.est.velocity;
        let vertical = v.z.abs() > Z_VEL_MAX_M_S * widen;
        let horizontal = v.x.hypot(v.y) > XY_VEL_MAX_M_S;
        let range = (i.hover_throttle - THR_MIN).max(0.0);
        let low_throttle = i.throttle <= THR_MIN + range * 0.3;
        // In a climb-rate mode, ground contact needs a commanded descent until landed.
        let descent_ok = !i.climb_rate_control || i.descending || self.maybe_landed.on || self.landed.on;
        let contact = low_throttle && descent_ok && !vertical && !horizontal;
        self.ground_contact.update(i.t, contact);

        let min_throttle = if i.climb_rate_control {
            THR_MIN + range * 0.1
        } else {
            MANTHR_MIN + 0.01
        };
        let rates = &i.est.body_rates;
        let rotating = rates.x.hypot(rates.y) > ROT_MAX_DEG_S.to_radians() * widen;
        let maybe = i.throttle <= min_throttle && !rotating && self.ground_contact.on;
        self.maybe_landed.update(i.t, maybe);
        self.landed.update(i.t, self.maybe_landed.on);
        self.landed.on
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn at_rest() -> RigidState {
        RigidState::at_rest(Vector3::zeros(), 0.0)
    }

    /// Seconds until landed, stepping at 4 ms with a fixed throttle (None: not within 5 s).
    fn time_to_land(throttle: f64, climb_rate_control: bool, descending: bool) -> Option<f64> {
        time_to_land_from(
            &mut Px4LandDetector::default(),
            throttle,
            climb_rate_control,
            descending,
        )
    }

    fn time_to_land_from(
        d: &mut Px4LandDetector,
        throttle: f64,
        climb_rate_control: bool,
        descending: bool,
    ) -> Option<f64> {
        let est = at_rest();
        // Flying first: a hover throttle ends every stage.
        let mut input = LandInput {
            t: 0.0,
            est: &est,
            throttle: 0.5,
            hover_throttle: 0.5,
            climb_rate_control,
            descending,
            armed: true,
        };
        assert!(!d.update(&input));
        input.throttle = throttle;
        for k in 1..=1250 {
            input.t = f64::from(k) * 0.004;
            if d.update(&input) {
                return Some(input.t);
            }
        }
        None
    }

    #[test]
    fn offboard_attitude_lands_only_at_minimum_throttle_after_two_thirds_of_a_second() {
        // As on PX4 SITL: 0.10 never (ground contact only), then 0.05 lands two stages later.
        let mut d = Px4LandDetector::default();
        assert_eq!(time_to_land_from(&mut d, 0.10, false, false), None);
        assert!(d.ground_contact.on && !d.maybe_landed.on);
        let mut input = LandInput {
            t: 5.0,
            est: &at_rest(),
            throttle: 0.05,
            hover_throttle: 0.5,
            climb_rate_control: false,
            descending: false,
            armed: true,
        };
        let landed_at = (0..500).find_map(|k| {
            input.t = 5.0 + f64::from(k) * 0.004;
            d.update(&input).then_some(input.t - 5.0)
        });
        let t = landed_at.expect("lands");
        assert!((t - 0.667).abs() < 0.02, "{t}");
        // From flight straight to minimum throttle, all three stages: 1 s.
        let t = time_to_land(0.0, false, false).expect("lands");
        assert!((t - 1.0).abs() < 0.02, "{t}");
    }

    #[test]
    fn a_climb_rate_mode_lands_only_while_commanding_a_descent() {
        // 10 % of the way from MPC_THR_MIN to hover: 0.158.
        assert_eq!(time_to_land(0.15, true, false), None);
        let t = time_to_land(0.15, true, true).expect("lands");
        assert!((t - 1.0).abs() < 0.02, "{t}");
        assert_eq!(time_to_land(0.17, true, true), None);
    }

    #[test]
    fn motion_or_rotation_keeps_it_flying_and_disarm_lands_at_once() {
        let mut d = Px4LandDetector::default();
        let mut est = at_rest();
        est.velocity.z = -0.4;
        let mut input = LandInput {
            t: 0.0,
            est: &est,
            throttle: 0.5,
            hover_throttle: 0.5,
            climb_rate_control: false,
            descending: false,
            armed: true,
        };
        d.update(&input);
        input.throttle = 0.0;
        for k in 1..=500 {
            input.t = f64::from(k) * 0.004;
            assert!(!d.update(&input), "sinking at 0.4 m/s is not landed");
        }
        let mut spinning = at_rest();
        spinning.body_rates = Vector3::new(0.5, 0.0, 0.0);
        spinning.attitude = UnitQuaternion::identity();
        input.est = &spinning;
        for k in 501..=1000 {
            input.t = f64::from(k) * 0.004;
            assert!(!d.update(&input), "rolling at 29 deg/s is not landed");
        }
        input.armed = false;
        assert!(d.update(&input));
    }
}
