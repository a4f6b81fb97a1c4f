//! The control step: one telemetry sample in, one command and the estimates out. The flying
//! companion (`flight::runtime`), the replay in shadow (`replay::shadow`) and the observer
//! experiments all call this, so every rule of the step is decided here once:
//! - dt is the time since the previous accepted sample, clamped to [0, `MAX_DT_S`]; the first
//!   sample counts as one nominal interval;
//! - the sample's velocity is corrected by its position (`estimation::conditioning`) before
//!   the observer and the controller see it;
//! - two wind products come out: the observer's fast estimate, which the feed-forward uses as
//!   a force, and a slow one (`estimation::wind_filter`) for everything that plans or reports;
//! - the observer runs only while the caller says the vehicle is airborne (never on the ground,
//!   whose push it would take for wind), starting from the force the integrator held;
//! - the controller tracks the reference as the recording holds it (f32), so a replay re-runs it
//!   exactly;
//! - zero thrust is a level attitude at the held heading, with the estimates cleared;
//! - the command goes on the wire normalised by `u = hover · T / (m g)` (see `command`), with the
//!   configured hover throttle, else the autopilot's reported one, else 0.5.
//!
//! Pure: values in, values out.

use super::command;
use super::cycle::{ControlCycle, CycleOutput};
use super::{AttitudeThrust, PositionController, Reference, ThrustBound};
use crate::estimation::conditioning::VelocityConditioner;
use crate::estimation::observer::ObserverConfig;
use crate::estimation::state::VehicleState;
use crate::estimation::wind_filter::{FilteredWind, WindFilter};
use mavlink::dialects::ardupilotmega::MavMessage;
use nalgebra::{UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

/// The longest step (s): a gap in the telemetry longer than this is not integrated as one step.
pub const MAX_DT_S: f64 = 0.1;

/// What the step is asked to do with this sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Demand {
    /// Track `reference`; the controller's integrator runs when `integrate`.
    Track { reference: Reference, integrate: bool },
    /// Motors at zero thrust, level at the heading of `hold`, the reference held: after touchdown.
    ZeroThrust { hold: Reference },
}

/// A change of the observer, for the caller to mark in the recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObserverChange {
    /// Started from this prior force (NED, N).
    Started(V3),
    Stopped,
}

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    pub command: AttitudeThrust,
    /// The reference as tracked: f32-rounded as recorded (the hold as given for zero thrust).
    pub reference: Reference,
    /// Disturbance-force estimate (NED, N) and wind estimate (NED, m/s); zero without an observer.
    pub force_estimate: V3,
    pub wind_estimate: V3,
    /// The slow wind product (mean NED, m/s, and variability): what the planner, the replan
    /// triggers, WIND_COV and the logs take. Zero without an observer.
    pub wind: FilteredWind,
}

/// The controller and observer with the rules of a step.
#[derive(Debug, Clone)]
pub struct ControlStep {
    cycle: ControlCycle,
    /// Hover throttle from the configuration (wins) and as the autopilot reported it.
    hover_configured: Option<f64>,
    hover_reported: Option<f64>,
    last_sample_t: Option<f64>,
    nominal_dt: f64,
    conditioner: VelocityConditioner,
    wind_filter: WindFilter,
}

/// How the step conditions its input and smooths its wind (the `[observer]` table's
/// `velocity_from_position_tau_s` and `wind_filter_tau_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothing {
    /// The EKF velocity's bias is taken from the position over this time (s); 0 = off.
    pub velocity_from_position_tau_s: f64,
    /// The slow wind product averages the fast one over this time (s); 0 = the fast one.
    pub wind_filter_tau_s: f64,
}

impl Smoothing {
    /// Neither: the step as the paper's idealised setting has it.
    pub const OFF: Smoothing = Smoothing {
        velocity_from_position_tau_s: 0.0,
        wind_filter_tau_s: 0.0,
    };
}

/// An accepted sample made ready for a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Since the previous accepted sample (s), clamped.
    pub dt: f64,
    /// The sample with its velocity conditioned (see `estimation::conditioning`).
    pub state: VehicleState,
}

impl ControlStep {
    /// `nominal_dt`: the attitude interval asked for (s), which sizes the observer's window.
    pub fn new(
        ctrl: PositionController,
        observer: ObserverConfig,
        feedforward: bool,
        nominal_dt: f64,
        hover_throttle: Option<f64>,
        smoothing: Smoothing,
    ) -> Self {
        ControlStep {
            cycle: ControlCycle::new(ctrl, observer, feedforward, nominal_dt),
            hover_configured: hover_throttle,
            hover_reported: None,
            last_sample_t: None,
            nominal_dt,
            conditioner: VelocityConditioner::new(smoothing.velocity_from_position_tau_s),
            wind_filter: WindFilter::new(smoothing.wind_filter_tau_s),
        }
    }

    /// An accepted sample `s`: the dt of the step that answers it and the sample conditioned.
    /// Call it for every accepted sample, stepped or not, so a pause in commanding is not one
    /// long step and the conditioning stays current.
    pub fn on_sample(&mut self, s: &VehicleState) -> Sample {
        let dt = self
            .last_sample_t
            .map_or(self.nominal_dt, |t0| (s.t - t0).clamp(0.0, MAX_DT_S));
        self.last_sample_t = Some(s.t);
        Sample {
            dt,
            state: self.conditioner.condition(s),
        }
    }

    /// The attitude interval (s) for the observer's next start (a replay learns it from the log).
    pub fn set_nominal_dt(&mut self, dt: f64) {
        self.nominal_dt = dt;
        self.cycle.set_nominal_dt(dt);
    }

    /// Follow the caller's judgement of airborne: start the observer when it becomes true (from
    /// the integrator's force with feed-forward, which the controller hands over), stop it when
    /// it becomes false.
    pub fn set_airborne(&mut self, airborne: bool) -> Option<ObserverChange> {
        match (airborne, self.cycle.observing()) {
            (true, false) => {
                self.wind_filter.reset();
                Some(ObserverChange::Started(self.cycle.start_observer()))
            }
            (false, true) => {
                self.stop_observer();
                Some(ObserverChange::Stopped)
            }
            _ => None,
        }
    }

    /// Start the observer from a given prior (NED, N) instead: a replay's recorded prior, or an
    /// experiment's idealisation. The controller hands over its integral as in `set_airborne`.
    pub fn start_observer_from(&mut self, prior: V3) {
        let _ = self.cycle.hand_over_integral();
        self.wind_filter.reset();
        self.cycle.start_observer_with_prior(prior);
    }

    pub fn stop_observer(&mut self) {
        self.cycle.stop_observer();
        self.wind_filter.reset();
    }

    pub fn observing(&self) -> bool {
        self.cycle.observing()
    }

    /// A fresh controller (no integral, no previous error): when the companion takes over.
    pub fn reset_controller(&mut self) {
        self.cycle.ctrl.reset();
    }

    /// Bound the thrust while `Some` (the spool-up's ramp on the ground, the liftoff).
    pub fn set_thrust_bound(&mut self, bound: Option<ThrustBound>) {
        self.cycle.ctrl.set_thrust_bound(bound);
    }

    /// The hover throttle the autopilot reported (MPC_THR_HOVER, MOT_THST_HOVER); the latest
    /// plausible one counts unless the configuration gives one.
    pub fn report_hover_throttle(&mut self, hover: f64) {
        self.hover_reported = Some(hover);
    }

    pub fn hover_throttle(&self) -> f64 {
        self.hover_configured.or(self.hover_reported).unwrap_or(0.5)
    }

    /// One step on a sample from `on_sample`.
    pub fn step(&mut self, sample: &Sample, demand: Demand) -> StepOutput {
        let (s, dt) = (&sample.state, sample.dt);
        match demand {
            Demand::ZeroThrust { hold } => StepOutput {
                command: AttitudeThrust {
                    attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, hold.yaw),
                    thrust_n: 0.0,
                },
                reference: hold,
                force_estimate: V3::zeros(),
                wind_estimate: V3::zeros(),
                wind: FilteredWind::default(),
            },
            Demand::Track { reference, integrate } => {
                let reference = as_recorded(&reference);
                // One thrust limit: what the normalisation with this hover throttle can carry.
                let hover = self.hover_throttle();
                self.cycle.ctrl.set_hover_throttle(hover);
                let CycleOutput {
                    command,
                    force_estimate,
                    wind_estimate,
                } = self.cycle.step(s, &reference, dt, integrate);
                StepOutput {
                    command,
                    reference,
                    force_estimate,
                    wind_estimate,
                    wind: self.filter_wind(&wind_estimate, dt),
                }
            }
        }
    }

    /// The observer's half alone, around a thrust already commanded (N): a replay of a log whose
    /// reference was not recorded. None without a running observer.
    pub fn observe_sent(&mut self, sample: &Sample, thrust_n: f64) -> Option<(V3, V3, FilteredWind)> {
        let (f, w) = self.cycle.observe_with_thrust(&sample.state, sample.dt, thrust_n)?;
        Some((f, w, self.filter_wind(&w, sample.dt)))
    }

    /// The slow product, fed while the observer runs.
    fn filter_wind(&mut self, fast: &V3, dt: f64) -> FilteredWind {
        if self.cycle.observing() {
            self.wind_filter.update(fast, dt)
        } else {
            FilteredWind::default()
        }
    }

    /// The command as SET_ATTITUDE_TARGET for `target`, stamped with the vehicle time of the
    /// sample it answers.
    pub fn attitude_target(&self, target: (u8, u8), time_boot_ms: u32, cmd: &AttitudeThrust) -> MavMessage {
        command::attitude_target(
            target,
            time_boot_ms,
            cmd,
            self.cycle.ctrl.mass_kg,
            self.hover_throttle(),
        )
    }

    /// A normalised thrust as sent (0..1) back in newtons, with this step's model.
    pub fn thrust_n_of(&self, normalised: f64) -> f64 {
        normalised / self.hover_throttle() * self.cycle.ctrl.mass_kg * crate::frames::GRAVITY
    }
}

/// The reference as the recording holds it (f32 fields); unchanged if it is not finite.
fn as_recorded(r: &Reference) -> Reference {
    match command::reference_target(0, r) {
        MavMessage::POSITION_TARGET_LOCAL_NED(p) => command::reference_of(&p).unwrap_or(*r),
        _ => *r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControlGains;
    use crate::estimation::observer::ObserverConfig;

    fn step() -> ControlStep {
        let ctrl = PositionController::new(ControlGains::default(), 1.5);
        ControlStep::new(ctrl, ObserverConfig::paper_iwso(), true, 0.01, None, Smoothing::OFF)
    }

    fn state(t: f64) -> VehicleState {
        VehicleState {
            t,
            position_t: t,
            position: V3::new(0.0, 0.0, -2.0),
            velocity: V3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rates: V3::zeros(),
        }
    }

    #[test]
    fn dt_is_clamped_and_the_first_sample_is_one_nominal_interval() {
        let mut s = step();
        let mut dt = |t: f64| s.on_sample(&state(t)).dt;
        assert_eq!(dt(5.0), 0.01);
        assert!((dt(5.02) - 0.02).abs() < 1e-12);
        assert_eq!(dt(9.0), MAX_DT_S);
        assert_eq!(dt(8.5), 0.0);
    }

    #[test]
    fn the_observer_follows_airborne_and_starts_from_the_integral() {
        let mut s = step();
        assert_eq!(s.set_airborne(false), None);
        let r = Reference {
            position: V3::new(0.0, 0.0, -2.5),
            ..Default::default()
        };
        // Integrate a while below the reference: the integrator takes it for a push down.
        for k in 0..100 {
            let sample = s.on_sample(&state(f64::from(k) * 0.01));
            s.step(
                &sample,
                Demand::Track {
                    reference: r,
                    integrate: true,
                },
            );
        }
        let Some(ObserverChange::Started(prior)) = s.set_airborne(true) else {
            panic!("the observer did not start")
        };
        // The prior is the disturbance the integrator was cancelling (NED: down is +z).
        assert!(prior.z > 0.01 && prior.x.abs() < 1e-12, "{prior}");
        assert!(s.observing());
        assert_eq!(s.set_airborne(true), None);
        assert_eq!(s.set_airborne(false), Some(ObserverChange::Stopped));
        assert!(!s.observing());
    }

    #[test]
    fn the_reference_is_tracked_as_recorded_and_zero_thrust_is_level() {
        let mut s = step();
        let r = Reference {
            position: V3::new(0.1, 0.2, -2.0),
            yaw: 0.3,
            ..Default::default()
        };
        let sample = |t: f64| Sample {
            dt: 0.01,
            state: state(t),
        };
        let out = s.step(
            &sample(0.0),
            Demand::Track {
                reference: r,
                integrate: false,
            },
        );
        assert_eq!(out.reference.position.x, f64::from(0.1f32));
        assert_eq!(out.reference.yaw, f64::from(0.3f32));
        let zero = s.step(&sample(0.01), Demand::ZeroThrust { hold: r });
        assert_eq!(zero.command.thrust_n, 0.0);
        assert!((zero.command.attitude.euler_angles().2 - 0.3).abs() < 1e-12);
    }

    #[test]
    fn the_configured_hover_throttle_wins_over_the_reported_one() {
        let mut s = step();
        assert_eq!(s.hover_throttle(), 0.5);
        s.report_hover_throttle(0.4);
        assert_eq!(s.hover_throttle(), 0.4);
        let ctrl = PositionController::new(ControlGains::default(), 1.5);
        let mut configured = ControlStep::new(
            ctrl,
            ObserverConfig::paper_iwso(),
            true,
            0.01,
            Some(0.6),
            Smoothing::OFF,
        );
        configured.report_hover_throttle(0.4);
        assert_eq!(configured.hover_throttle(), 0.6);
        assert!((configured.thrust_n_of(0.6) - 1.5 * crate::frames::GRAVITY).abs() < 1e-9);
    }
}
