//! What the autopilot does on its own every control step: the land detectors, the offboard or
//! guided setpoint timeouts, the end of a takeoff, and the auto-disarm after a landing.

use super::px4_land_detector::LandInput;
use super::{Autopilot, Mode, Personality, statustext, yaw_of};
use crate::physics::dynamics::{GRAVITY, RigidState};
use mavlink::dialects::ardupilotmega::MavSeverity;

/// PX4's offboard-loss action COM_OBL_RC_ACT as this vehicle, which has no RC, carries it out.
/// The position, altitude and manual modes of 0-2 need sticks, so PX4 falls back to Return:
/// upstream PX4 SITL (no RC, the default 0) said "Failsafe activated" 1.04 s after the last
/// setpoint and flew AUTO.RTL.
fn offboard_loss_mode(action: f64) -> Option<Mode> {
    match action.round() as i64 {
        4 => Some(Mode::Land),
        5 => Some(Mode::Hold),
        // Terminate and Disarm: the motors stop.
        6 | 7 => None,
        _ => Some(Mode::Rtl),
    }
}

impl Autopilot {
    /// Timers and failsafes; call every control step with the estimate `s`.
    pub fn tick(&mut self, t: f64, s: &RigidState, on_ground: bool) {
        match self.cfg.personality {
            Personality::ArduPilot => {
                let (idle, hover) = (0.05 * self.max_thrust, self.mass * GRAVITY);
                self.land.update(t, s, &self.demand, idle, hover, self.armed);
            }
            Personality::Px4 => self.px4_land_detector(t, s),
        }
        if self.armed && !on_ground {
            self.has_flown = true;
        }
        match self.cfg.personality {
            Personality::Px4 => {
                if self.mode == Mode::Offboard && self.armed && t - self.last_sp_t > self.params.value("COM_OF_LOSS_T")
                {
                    self.outbox
                        .extend(statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Failsafe activated"));
                    match offboard_loss_mode(self.params.value("COM_OBL_RC_ACT")) {
                        Some(mode) => self.set_mode(t, mode, s),
                        None => self.disarm(),
                    }
                }
                if self.mode == Mode::Takeoff && (s.position.z - self.hold_target.z).abs() < 0.15 {
                    // Hold where the takeoff was aimed, not where the climb happened to end.
                    let (target, yaw) = (self.hold_target, self.hold_yaw);
                    self.set_mode(t, Mode::Hold, s);
                    self.hold_target = target;
                    self.hold_yaw = yaw;
                }
            }
            Personality::ArduPilot => {
                let timeout = self.params.value("GUID_TIMEOUT");
                if matches!(self.mode, Mode::Guided | Mode::GuidedNoGps)
                    && self.setpoint.is_some()
                    && !self.guided_timed_out
                    && t - self.last_sp_t > timeout
                {
                    self.guided_timed_out = true;
                    self.hold_target = s.position;
                    self.hold_yaw = yaw_of(&s.attitude);
                    self.outbox.extend(statustext(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "Guided target timed out: level, hold altitude",
                    ));
                }
            }
        }
        self.auto_disarm(t);
    }

    /// PX4's land detector on this step's demand, with the texts PX4's commander sends when
    /// the landed state changes while armed.
    fn px4_land_detector(&mut self, t: f64, s: &RigidState) {
        let was = self.px4_land.landed();
        let attitude_offboard = self.mode == Mode::Offboard && self.setpoint.is_some();
        let input = LandInput {
            t,
            est: s,
            throttle: self.thrust_to_normalised(self.demand.thrust_n),
            hover_throttle: self.hover_throttle(),
            climb_rate_control: !attitude_offboard && self.mode != Mode::Manual,
            descending: self.mode == Mode::Land || (self.mode == Mode::Rtl && self.over_home(s)),
            armed: self.armed,
        };
        let now = self.px4_land.update(&input);
        if self.armed && was != now {
            let text = if now { "Landing detected" } else { "Takeoff detected" };
            self.outbox.extend(statustext(MavSeverity::MAV_SEVERITY_INFO, text));
        }
    }

    /// Auto-disarm after landing: PX4 COM_DISARM_LAND after its land detector says landed;
    /// ArduPilot at the end of LAND, or DISARM_DELAY after landing.
    fn auto_disarm(&mut self, t: f64) {
        let landed = self.reports_landed();
        if !(self.armed && landed && (self.has_flown || self.mode == Mode::Land)) {
            self.landed_since = None;
            return;
        }
        let since = *self.landed_since.get_or_insert(t);
        let (delay, text) = match self.cfg.personality {
            Personality::Px4 => (self.params.value("COM_DISARM_LAND"), "Disarmed by landing"),
            Personality::ArduPilot if self.mode == Mode::Land => (1.0, "Landing detected, disarmed"),
            Personality::ArduPilot => (self.params.value("DISARM_DELAY"), "Landing detected, disarmed"),
        };
        // PX4's detector already requires minimum throttle; ArduCopter's motors must be low too.
        let thrust_low = self.applied.thrust_n < 0.9 * self.mass * GRAVITY;
        if delay > 0.0 && t - since >= delay && thrust_low {
            self.disarm();
            self.outbox.extend(statustext(MavSeverity::MAV_SEVERITY_INFO, text));
        }
    }
}
