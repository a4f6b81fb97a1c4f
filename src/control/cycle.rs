//! One control cycle, shared by the flying companion and the headless experiments:
//! observer estimate -> controller (with the estimate as force feed-forward when enabled) ->
//! observer prediction with the thrust just commanded. Pure: values in, values out.

use crate::control::{AttitudeThrust, PositionController, Reference};
use crate::estimation::observer::{ObserverConfig, ObserverKind, WindObserver};
use crate::estimation::state::VehicleState;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// What a cycle produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    pub command: AttitudeThrust,
    /// Disturbance-force estimate (NED, N); zero without an observer.
    pub force_estimate: V3,
    /// Wind estimate (NED, m/s); zero without an observer.
    pub wind_estimate: V3,
}

/// Controller plus optional observer.
#[derive(Debug, Clone)]
pub struct ControlCycle {
    pub ctrl: PositionController,
    observer_cfg: ObserverConfig,
    observer: Option<WindObserver>,
    /// Subtract the estimate in the controller (IWSO-FF); false = baseline with the same gains.
    pub feedforward: bool,
    nominal_dt: f64,
}

impl ControlCycle {
    pub fn new(ctrl: PositionController, observer_cfg: ObserverConfig, feedforward: bool, nominal_dt: f64) -> Self {
        ControlCycle {
            ctrl,
            observer_cfg,
            observer: None,
            feedforward,
            nominal_dt,
        }
    }

    /// Start (or restart) the observer from zero: call once airborne, never on the ground, where
    /// the ground's reaction would be taken for a disturbance.
    /// With feed-forward, the observer starts from the force the integrator was holding (which is
    /// then cleared), so the hand-over is bumpless.
    /// Returns the prior it started from (NED, N).
    pub fn start_observer(&mut self) -> V3 {
        let prior = self.hand_over_integral();
        self.start_observer_with_prior(prior);
        prior
    }

    /// The integrator's force, cleared, when a feed-forward observer is to take it over (zero
    /// otherwise): the controller's half of `start_observer`, for a replay that starts the
    /// observer from its recorded prior.
    pub fn hand_over_integral(&mut self) -> V3 {
        if self.feedforward && self.observer_cfg.kind != ObserverKind::None {
            self.ctrl.take_integral_force()
        } else {
            V3::zeros()
        }
    }

    /// The attitude interval the observer's window is sized from (s), for the next start.
    pub fn set_nominal_dt(&mut self, dt: f64) {
        self.nominal_dt = dt;
    }

    /// Start the observer from an explicit prior estimate (NED, N).
    pub fn start_observer_with_prior(&mut self, prior: V3) {
        self.observer = match self.observer_cfg.kind {
            ObserverKind::None => None,
            _ => Some(WindObserver::new(&self.observer_cfg, self.ctrl.mass_kg, self.nominal_dt).with_prior(prior)),
        };
    }

    /// Stop the observer. With feed-forward the vertical part of its force estimate goes back to
    /// the controller's integrator, so the thrust does not step: it stops at a touchdown, where
    /// it had taken the ground's support for an upward force, and dropping that at once raised
    /// the thrust from 0.3 to 0.8 of the weight on the ground. The horizontal part is dropped: on
    /// the ground it would tilt a vehicle at low thrust to the tilt limit (35 degrees).
    pub fn stop_observer(&mut self) {
        if let Some(o) = self.observer.take()
            && self.feedforward
        {
            self.ctrl.give_integral_force(V3::new(0.0, 0.0, o.force().z));
        }
    }

    pub fn observing(&self) -> bool {
        self.observer.is_some()
    }

    /// One cycle over `dt` (s since the previous sample).
    pub fn step(&mut self, s: &VehicleState, r: &Reference, dt: f64, integrate: bool) -> CycleOutput {
        let f_hat = match self.observer.as_mut() {
            Some(o) => o.estimate(&s.velocity, &s.attitude, dt),
            None => V3::zeros(),
        };
        // The controller cancels the modelled self-induced drag always (§3.7: f_des = m(a + g) +
        // R A Rᵀ v − F̂), and the estimated disturbance only with feed-forward.
        let drag = crate::estimation::observer::self_drag(&self.observer_cfg.drag_matrix(), &s.attitude, &s.velocity);
        let ff = drag + if self.feedforward { f_hat } else { V3::zeros() };
        let command = self.ctrl.update(s, r, &ff, dt, integrate);
        let wind = self.predict(s, command.thrust_n, dt);
        CycleOutput {
            command,
            force_estimate: f_hat,
            wind_estimate: wind,
        }
    }

    /// The observer's half after the controller: predict with the thrust just commanded, then
    /// read the wind estimate (zero without an observer).
    fn predict(&mut self, s: &VehicleState, thrust_n: f64, dt: f64) -> V3 {
        let nominal = self.nominal_dt;
        match self.observer.as_mut() {
            Some(o) => {
                o.predict_with_thrust(&s.velocity, &s.attitude, thrust_n, if dt > 0.0 { dt } else { nominal });
                o.wind(&s.attitude, &s.velocity)
            }
            None => V3::zeros(),
        }
    }

    /// The observer's part of `step` alone, around a thrust that was already commanded (a
    /// replay in shadow): the force and wind estimates, or None without a running observer.
    pub fn observe_with_thrust(&mut self, s: &VehicleState, dt: f64, thrust_n: f64) -> Option<(V3, V3)> {
        let f_hat = self.observer.as_mut()?.estimate(&s.velocity, &s.attitude, dt);
        Some((f_hat, self.predict(s, thrust_n, dt)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControlGains;
    use crate::estimation::observer::ObserverConfig;
    use nalgebra::UnitQuaternion;

    #[test]
    fn the_modelled_self_drag_is_cancelled_without_an_observer() {
        let cfg = ObserverConfig {
            kind: ObserverKind::None,
            ..ObserverConfig::paper_iwso()
        };
        let mut cycle = ControlCycle::new(PositionController::new(ControlGains::default(), 1.5), cfg, false, 0.01);
        // Level, flying north at 2 m/s exactly on the reference: only the drag needs a force.
        let s = VehicleState {
            t: 1.0,
            position_t: 1.0,
            position: V3::new(0.0, 0.0, -2.0),
            velocity: V3::new(2.0, 0.0, 0.0),
            attitude: UnitQuaternion::identity(),
            body_rates: V3::zeros(),
        };
        let r = Reference {
            position: s.position,
            velocity: s.velocity,
            ..Default::default()
        };
        let out = cycle.step(&s, &r, 0.01, false);
        let force = out.command.attitude * V3::new(0.0, 0.0, -out.command.thrust_n);
        // A_xy v = 0.615 x 2 N forward, and the weight upward (to within the projection of the
        // thrust onto the still-level body axis, a 0.3 % cosine).
        assert!((force.x - 1.23).abs() < 0.01, "{force}");
        assert!(
            (force.z + 1.5 * crate::frames::GRAVITY).abs() < 0.005 * 1.5 * crate::frames::GRAVITY,
            "{force}"
        );
    }
}
