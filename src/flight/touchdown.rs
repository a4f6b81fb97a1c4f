//! The companion's own view of the touchdown while landing: the evidence that the vehicle is on
//! the ground, which sends the thrust to its minimum (ArduCopter declares itself landed only
//! then), and the stillness at zero thrust that a forced disarm waits for.

use super::engage::Streaming;
use super::runtime::Runtime;
use crate::control::Reference;
use crate::estimation::state::VehicleState;

/// Still: the measured speed under this (m/s), with the reference below the vehicle by
/// `PUSHING_DOWN_M`: exact or cm-level telemetry sees the stop at once.
const STILL_M_S: f64 = 0.1;
const PUSHING_DOWN_M: f64 = 0.15;

/// On an EKF's estimate the velocity on the ground wanders by 0.1-0.2 m/s for seconds, so the
/// stop may never look still. The other evidence: the vehicle has stopped following the landing
/// descent, the reference `LEFT_BEHIND_M` below it (4 s of a 0.26 m/s descent), and its vertical
/// speed is under `SLOW_DESCENT_M_S`. A flying vehicle this far above a reference it is asked to
/// descend to, and not descending, is held up by something: the ground.
const LEFT_BEHIND_M: f64 = 1.0;
const SLOW_DESCENT_M_S: f64 = 0.3;

/// The EKF's vertical velocity on the ground wanders far less than its horizontal one (PX4-like
/// `gps` telemetry on ArduPilot's ground: ±0.06 m/s against 0.1-0.25), so a vehicle that has
/// stopped descending, `PRESSED_M` above the reference, and is not moving across the ground
/// either, is on it. This sees the touchdown 2 s sooner than `LEFT_BEHIND_M`, which took the
/// reference 1.27 m below the vehicle on the ground before the thrust went to its minimum.
const PRESSED_M: f64 = 0.3;
const STILL_VERTICAL_M_S: f64 = 0.1;
const STILL_ACROSS_M_S: f64 = 0.5;

/// Physics, whatever the estimate's velocity does: a vehicle given at most `HELD_UP_WEIGHTS` of
/// thrust falls at 0.8 g, 4 m/s within `HOLD_S`, unless something holds it up. Not descending at
/// `SLOW_DESCENT_M_S` while the landing asks that little is the ground (an updraft that held up
/// 0.8 of the weight would be a 9 m/s vertical wind on the default vehicle). The EKF's vertical
/// velocity on PX4-like `gps` telemetry was biased 0.1-0.17 m/s on the ground, which kept the
/// other rules from firing while the reference went 1.3 m below a vehicle already at minimum thrust.
pub const HELD_UP_WEIGHTS: f64 = 0.2;

/// Whether sample `s`, its previous command `thrust_weights` of thrust (weights), is held up.
pub fn held_up_at_low_thrust(s: &VehicleState, thrust_weights: f64) -> bool {
    thrust_weights <= HELD_UP_WEIGHTS && s.velocity.z.abs() < SLOW_DESCENT_M_S
}

/// The evidence must hold this long without a break (s).
const HOLD_S: f64 = 0.5;

/// Whether sample `s` against reference `r` is evidence of ground contact.
pub fn on_the_ground(s: &VehicleState, r: &Reference) -> bool {
    let below = r.position.z - s.position.z;
    (s.velocity.norm() < STILL_M_S && below > PUSHING_DOWN_M)
        || (below > PRESSED_M && s.velocity.z.abs() < STILL_VERTICAL_M_S && s.velocity.xy().norm() < STILL_ACROSS_M_S)
        || (below > LEFT_BEHIND_M && s.velocity.z.abs() < SLOW_DESCENT_M_S)
}

impl Runtime {
    /// The companion's own view of the touchdown (see `Observed::touchdown` and
    /// `still_at_min_thrust_s`): judged on the vehicle clock from the measured state.
    pub(super) fn touchdown_evidence(&mut self, s: &VehicleState, r: &Reference, streaming: Streaming) {
        let (touch, zero) = match streaming {
            Streaming::Land => (
                on_the_ground(s, r) || self.last_thrust_weights.is_some_and(|w| held_up_at_low_thrust(s, w)),
                false,
            ),
            Streaming::ZeroThrust => (false, s.velocity.norm() < STILL_M_S),
            _ => (false, false),
        };
        let since = |flag: bool, at: &mut Option<f64>| {
            if flag {
                s.t - *at.get_or_insert(s.t)
            } else {
                *at = None;
                0.0
            }
        };
        self.touch_seen |= touch;
        self.obs.touchdown = since(touch, &mut self.touch_since) >= HOLD_S;
        self.obs.still_at_min_thrust_s = since(zero, &mut self.still_since);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn sample(z: f64, v: Vector3<f64>) -> VehicleState {
        VehicleState {
            t: 0.0,
            position_t: 0.0,
            position: Vector3::new(0.0, 0.0, z),
            velocity: v,
            attitude: nalgebra::UnitQuaternion::identity(),
            body_rates: Vector3::zeros(),
        }
    }

    fn reference(z: f64) -> Reference {
        Reference {
            position: Vector3::new(0.0, 0.0, z),
            ..Default::default()
        }
    }

    #[test]
    fn the_ground_is_seen_on_an_exact_and_on_a_wandering_estimate_and_flight_is_not_it() {
        // Exact state: stopped, the reference 0.2 m below.
        assert!(on_the_ground(&sample(0.0, Vector3::zeros()), &reference(0.2)));
        // An EKF's estimate on the ground: 0.15 m/s of wandering velocity, the reference left
        // 1.5 m below (NED: down is +z).
        let wandering = Vector3::new(0.08, -0.1, 0.15);
        assert!(
            !on_the_ground(&sample(0.0, wandering), &reference(0.4)),
            "too soon to tell"
        );
        assert!(on_the_ground(&sample(0.0, wandering), &reference(1.5)));
        // Its vertical velocity wanders less: stopped descending 0.35 m above the reference.
        let settled = Vector3::new(0.2, -0.15, 0.05);
        assert!(on_the_ground(&sample(0.0, settled), &reference(0.35)));
        assert!(!on_the_ground(&sample(0.0, settled), &reference(0.25)));
        // Flying the descent (0.26 m/s down, a normal lag) or falling behind while descending fast.
        assert!(!on_the_ground(
            &sample(0.0, Vector3::new(0.0, 0.0, 0.26)),
            &reference(0.2)
        ));
        assert!(!on_the_ground(
            &sample(0.0, Vector3::new(0.0, 0.0, 0.5)),
            &reference(1.5)
        ));
        // At minimum thrust a flying vehicle falls: not falling is the ground, whatever the
        // estimate's velocity wanders (0.15 m/s), and more thrust than that is no evidence.
        assert!(held_up_at_low_thrust(&sample(0.0, wandering), 0.1));
        assert!(!held_up_at_low_thrust(&sample(0.0, wandering), 0.3));
        assert!(!held_up_at_low_thrust(&sample(0.0, Vector3::new(0.0, 0.0, 0.5)), 0.1));
        // Held above the reference in level flight is not the ground unless far behind it.
        assert!(!on_the_ground(
            &sample(0.0, Vector3::new(1.0, 0.0, 0.0)),
            &reference(0.5)
        ));
    }
}
