//! The engagement state machine: from "nothing heard yet" to "landed and disarmed".
//!
//! wait for heartbeat -> request streams -> wait for local position -> read parameters ->
//! stream hold-position setpoints (> 1 s) -> switch mode (PX4 OFFBOARD, ArduPilot GUIDED_NOGPS)
//! -> arm -> motor spool-up -> mission -> land -> disarm.
//! Stale state or link loss after engagement aborts at once: the companion stops commanding and
//! the autopilot's own failsafe takes over. Pure: the runtime feeds it observations, it answers
//! with actions; time is the vehicle's clock.

use super::estimator_health;
use crate::control::ThrustBound;
use mavlink::dialects::ardupilotmega::MavCmd;

pub use super::autopilot::{APM_GUIDED_NOGPS, AutopilotKind, GUID_OPTIONS_THRUST, PX4_OFFBOARD, mode_name};
pub use super::observed::Observed;

/// Where the engagement is.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    WaitHeartbeat,
    WaitPosition,
    ReadParams,
    Prestream,
    SwitchMode,
    Arm,
    SpoolUp,
    Mission,
    Land,
    Idle,
    Disarm,
    Done,
    Aborted(String),
}

/// What the control loop should stream now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Streaming {
    /// Nothing: before engagement, after an abort, when done.
    Nothing,
    /// Hold the position where engagement began.
    HoldStart,
    /// Follow the mission reference.
    Mission,
    /// Follow the landing descent.
    Land,
    /// Zero thrust on the ground before disarming.
    ZeroThrust,
}

/// Something for the runtime to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    RequestStreams,
    ReadParam(&'static str),
    Command(MavCmd, [f32; 7]),
    /// Start the mission reference now (from the current hold point).
    StartMission,
    /// Start the landing descent now.
    StartLanding,
    Say(String),
    /// The flight ends here, for this reason (logged once, at WARN).
    Abort(String),
}

/// The state machine.
#[derive(Debug, Clone)]
pub struct Engagement {
    pub phase: Phase,
    since: f64,
    last_try: f64,
    tries: u32,
    /// Arm the vehicle ourselves.
    pub arm: bool,
    /// Whether the hover throttle must come from the autopilot.
    pub need_hover_param: bool,
    /// The flight is a baseline of PX4's own position control (`--track-with autopilot`):
    /// another autopilot cannot give one, so it is refused before anything is commanded.
    pub px4_only: bool,
    landed_since: Option<f64>,
    /// The abort was a failsafe (link lost or state stale after engagement).
    pub faulted: bool,
    /// The mode the companion engaged (custom_mode), once the autopilot reported it.
    engaged_mode: Option<u32>,
    /// The disarm is forced (the autopilot never reported landed; see `after_touchdown`).
    pub force_disarm: bool,
    /// Someone else seems to have taken the vehicle: since when (vehicle s), and why.
    takeover_pending: Option<(f64, String)>,
    /// The configured thrust limit (weights): with the autopilot's hover throttle it must leave
    /// margin to hover, or nothing is commanded.
    pub thrust_max_weights: f64,
    /// The spool-up began on the ground (the autopilot said so), so its thrust ramps from idle;
    /// and how long it lasts (s).
    spool_from_ground: bool,
    spool_wait_s: f64,
}

/// Why an airborne start is refused: the vehicle stays with the autopilot, in its own mode.
pub const AIRBORNE_START: &str = "the vehicle is already flying (armed, and the autopilot says it is in the air): the companion starts only on the ground; nothing was commanded, the vehicle stays with the autopilot in its mode";

/// The thrust on the ground before and at the start of the spool-up (weights): enough to keep
/// the motors turning, far from lifting a vehicle or sliding it on a slope.
pub const IDLE_THRUST_WEIGHTS: f64 = 0.1;
/// Where the spool-up's ramp ends (weights); the liftoff's floor takes the thrust on from there.
/// In wind the rotors' drag grows as they spin up while the weight on the legs falls, and on a
/// slope gravity pulls along it, so above a fraction of the weight the ground no longer holds
/// the vehicle: about half in 8 m/s on level ground, 0.64 on a 10 degree slope in calm air, less
/// with both (friction 0.5). That range is crossed at once, not ramped through. A ramp to the
/// full weight skidded the vehicle 0.10 m (PX4, 0.5 s) and 0.38 m (ArduPilot, 2.5 s) in 8 m/s;
/// ending at 0.5 it still slid 0.14 m on a 10 degree slope in 5 m/s down it (ArduPilot, whose
/// spool-up is long), at 0.3 0.016 m (`tests/takeoff.rs`).
pub const SPOOL_TO_WEIGHTS: f64 = 0.3;
/// The liftoff: from the mission's start, after a spool-up on the ground, the thrust is at least
/// a floor that rises from `SPOOL_TO_WEIGHTS` to `LIFTOFF_WEIGHTS` over `LIFTOFF_RAMP_S` and holds
/// it until `LIFTOFF_S`. Without it the position loop decided when the vehicle left the ground,
/// and on an estimate whose altitude drifts (±0.1 m/s on the ground) it held the thrust at 0.6-1.0
/// of the weight for up to 0.6 s: 0.49 m of skid in 8 m/s. 15 % over the weight lifts a vehicle
/// whose hover throttle is known that well; the floor is over before the climb is 5 cm high.
pub const LIFTOFF_WEIGHTS: f64 = 1.15;
pub const LIFTOFF_RAMP_S: f64 = 0.1;
pub const LIFTOFF_S: f64 = 0.3;

const RETRY_S: f64 = 1.0;
/// Vehicle seconds of descent after which a landing the autopilot never confirms ends the flight:
/// the companion stops commanding and leaves the vehicle to the autopilot, instead of pushing
/// down for ever (a default descent takes about 5 s).
pub const LAND_TIMEOUT_S: f64 = 60.0;
/// How far below the takeoff altitude the landing's descent reference goes (m, down): far enough
/// that an estimate whose altitude drifted during the flight still meets the ground, so the
/// touchdown is found by pushing into it, not by reaching a height.
pub const LAND_BELOW_TAKEOFF_M: f64 = 3.0;
const MAX_TRIES: u32 = 6;
/// Vehicle seconds between the first sign of a takeover (commanding stops at once) and the
/// verdict: long enough for the duplicate-vehicle check to speak first when a second vehicle's
/// heartbeat was the "mode change".
const TAKEOVER_CONFIRM_S: f64 = 0.3;
/// After touchdown, how long the autopilot's landed state is waited for before the companion
/// judges by its own evidence (s; ArduCopter's detector needs 1 s at minimum thrust).
pub const LANDED_WAIT_S: f64 = 5.0;
/// Seconds at zero thrust without moving that prove ground support (a forced disarm's evidence).
pub const FORCE_DISARM_STILL_S: f64 = 3.0;

impl Engagement {
    pub fn new(arm: bool, need_hover_param: bool) -> Self {
        Engagement {
            phase: Phase::WaitHeartbeat,
            since: 0.0,
            last_try: f64::NEG_INFINITY,
            tries: 0,
            arm,
            need_hover_param,
            px4_only: false,
            landed_since: None,
            faulted: false,
            engaged_mode: None,
            force_disarm: false,
            takeover_pending: None,
            thrust_max_weights: f64::INFINITY,
            spool_from_ground: false,
            spool_wait_s: 0.5,
        }
    }

    /// The thrust bound (weights) the phase sets on the ground: at most idle until armed, then a
    /// ramp from idle to `SPOOL_TO_WEIGHTS` over the spool-up, as autopilots spool their motors, so
    /// a vehicle on a slope or in wind does not skid or hop; then at least the liftoff's floor
    /// (`LIFTOFF_WEIGHTS`). `None`: no bound (in flight, or a start in the air, or an autopilot that
    /// does not say it is on the ground).
    pub fn thrust_bound(&self, o: &Observed) -> Option<ThrustBound> {
        let dt = o.now - self.since;
        match self.phase {
            Phase::Prestream | Phase::SwitchMode | Phase::Arm => {
                (o.on_ground == Some(true)).then_some(ThrustBound::Ceiling(IDLE_THRUST_WEIGHTS))
            }
            Phase::SpoolUp if self.spool_from_ground => {
                let k = (dt / self.spool_wait_s).clamp(0.0, 1.0);
                Some(ThrustBound::Ceiling(
                    IDLE_THRUST_WEIGHTS + (SPOOL_TO_WEIGHTS - IDLE_THRUST_WEIGHTS) * k,
                ))
            }
            Phase::Mission if self.spool_from_ground && dt < LIFTOFF_S => {
                let k = (dt / LIFTOFF_RAMP_S).clamp(0.0, 1.0);
                Some(ThrustBound::Floor(
                    SPOOL_TO_WEIGHTS + (LIFTOFF_WEIGHTS - SPOOL_TO_WEIGHTS) * k,
                ))
            }
            _ => None,
        }
    }

    /// Into the spool-up, noting whether it starts on the ground.
    fn spool_up_from(&mut self, o: &Observed) {
        self.spool_from_ground = o.on_ground == Some(true);
        self.go(Phase::SpoolUp, o.now);
    }

    /// The configured thrust limit (weights), checked against the autopilot's hover throttle.
    pub fn thrust_max(mut self, weights: f64) -> Self {
        self.thrust_max_weights = weights;
        self
    }

    /// Refuse any autopilot but PX4 (see the field).
    pub fn px4_only(mut self, yes: bool) -> Self {
        self.px4_only = yes;
        self
    }

    fn go(&mut self, phase: Phase, now: f64) {
        self.phase = phase;
        self.since = now;
        self.last_try = f64::NEG_INFINITY;
        self.tries = 0;
    }

    /// What to stream in the current phase.
    pub fn streaming(&self) -> Streaming {
        if self.takeover_pending.is_some() {
            return Streaming::Nothing;
        }
        match self.phase {
            Phase::Prestream | Phase::SwitchMode | Phase::Arm | Phase::SpoolUp => Streaming::HoldStart,
            Phase::Mission => Streaming::Mission,
            Phase::Land => Streaming::Land,
            Phase::Idle | Phase::Disarm => Streaming::ZeroThrust,
            _ => Streaming::Nothing,
        }
    }

    /// The mode the companion engaged (custom_mode), once the autopilot reported it.
    pub fn engaged_mode(&self) -> Option<u32> {
        self.engaged_mode
    }

    /// True once the companion has taken control (a fault from here on is a failsafe).
    pub fn engaged(&self) -> bool {
        matches!(
            self.phase,
            Phase::SwitchMode
                | Phase::Arm
                | Phase::SpoolUp
                | Phase::Mission
                | Phase::Land
                | Phase::Idle
                | Phase::Disarm
        )
    }

    /// Commanding a vehicle that may be in the air: the estimator's health matters there.
    fn commanding_airborne(&self) -> bool {
        matches!(self.phase, Phase::SpoolUp | Phase::Mission | Phase::Land)
    }

    fn retry(&mut self, now: f64) -> Option<bool> {
        self.retry_up_to(now, MAX_TRIES)
    }

    /// `None` between tries; at a try, whether it is still within `max`.
    fn retry_up_to(&mut self, now: f64, max: u32) -> Option<bool> {
        if now - self.last_try < RETRY_S {
            return None;
        }
        self.last_try = now;
        self.tries += 1;
        Some(self.tries <= max)
    }

    fn abort(&mut self, now: f64, why: String) -> Vec<Action> {
        self.go(Phase::Aborted(why.clone()), now);
        vec![Action::Abort(why)]
    }

    /// Advance with what is known now.
    pub fn tick(&mut self, o: &Observed) -> Vec<Action> {
        if let Some(why) = o
            .rebooted
            .as_ref()
            .filter(|_| !matches!(self.phase, Phase::Done | Phase::Aborted(_)))
        {
            // It knows nothing of the flight, and may be in any mode: the operator decides.
            let what = if self.engaged() {
                "stopped commanding, the autopilot has control; the companion does not re-engage by itself"
            } else {
                "nothing was commanded"
            };
            return self.abort(o.now, format!("{why}: {what}"));
        }
        if let Some(why) = o
            .duplicate
            .as_ref()
            .filter(|_| !matches!(self.phase, Phase::Done | Phase::Aborted(_)))
        {
            // Every command would reach both vehicles, and the state is a mix of the two.
            let what = if self.engaged() {
                "stopped commanding, the autopilots' failsafes have control"
            } else {
                "nothing was commanded"
            };
            return self.abort(o.now, format!("{why}: {what}"));
        }
        if let Some(out) = self.failsafe(o).or_else(|| self.takeover(o)) {
            return out;
        }
        if let Some(why) = estimator_health::in_flight(o).filter(|_| self.commanding_airborne()) {
            self.faulted = true;
            return self.abort(o.now, why);
        }
        let now = o.now;
        match self.phase.clone() {
            Phase::WaitHeartbeat => self.wait_heartbeat(o),
            Phase::WaitPosition => self.wait_position(o),
            Phase::ReadParams => self.read_params(o),
            Phase::Prestream => {
                // PX4's commander needs only one fresh setpoint, its docs ask for more than 1 s:
                // stream 1.5 s so that any PX4 release sees a steady stream before the switch.
                match estimator_health::before_engaging(o, now - self.since) {
                    _ if now - self.since <= 1.5 => Vec::new(),
                    Some(Err(why)) => self.abort(now, why),
                    Some(Ok(say)) if self.retry(now).is_some() => vec![Action::Say(say)],
                    Some(Ok(_)) => Vec::new(),
                    None => {
                        self.go(Phase::SwitchMode, now);
                        Vec::new()
                    }
                }
            }
            Phase::SwitchMode => self.switch_mode(o),
            Phase::Arm => self.arm_vehicle(o),
            Phase::SpoolUp => self.spool_up(o),
            Phase::Mission => {
                if o.mission_done {
                    self.go(Phase::Land, now);
                    return vec![Action::StartLanding];
                }
                Vec::new()
            }
            Phase::Land => self.land(o),
            Phase::Idle => self.after_touchdown(o),
            Phase::Disarm => self.disarm(o),
            Phase::Done | Phase::Aborted(_) => Vec::new(),
        }
    }

    /// Once engaged, a lost link or stale state aborts at once: stop commanding and leave the
    /// vehicle to the autopilot's own failsafe.
    fn failsafe(&mut self, o: &Observed) -> Option<Vec<Action>> {
        if !self.engaged() {
            return None;
        }
        let why = if !o.link_alive {
            "link lost: stopped commanding, the autopilot's failsafe has control"
        } else if !o.state_fresh {
            "state stale: stopped commanding, the autopilot's failsafe has control"
        } else {
            return None;
        };
        self.faulted = true;
        Some(self.abort(o.now, why.into()))
    }

    /// Once the engaged mode is reported, any other mode, or a disarm the companion did not ask
    /// for while airborne, is someone else taking the vehicle (a pilot's switch, a ground station,
    /// the autopilot's own failsafe): stop commanding at once and never take it back.
    fn takeover(&mut self, o: &Observed) -> Option<Vec<Action>> {
        let want = self.engaged_mode?;
        let airborne = match self.phase {
            Phase::SpoolUp | Phase::Mission => true,
            Phase::Land => o.on_ground != Some(true),
            Phase::Arm => false,
            // After touchdown a disarm is the landing's end; a mode change while armed is not.
            Phase::Idle | Phase::Disarm if !o.armed => return None,
            Phase::Idle | Phase::Disarm => false,
            _ => return None,
        };
        if let Some((since, why)) = self.takeover_pending.clone() {
            // Commanding stopped at the first sight; the verdict waits a moment in case the
            // mode came from a second vehicle on the same system id (see `Observed::duplicate`).
            if o.now - since >= TAKEOVER_CONFIRM_S {
                return Some(self.abort(o.now, why));
            }
            return Some(Vec::new());
        }
        let kind = o.autopilot.unwrap_or(AutopilotKind::Px4);
        let why = if o.custom_mode != want {
            format!(
                "operator took over: mode {} (the autopilot left {}; a pilot, a ground station or its own failsafe switched it): stopped commanding",
                mode_name(kind, o.custom_mode),
                mode_name(kind, want)
            )
        } else if airborne && !o.armed && self.phase != Phase::SpoolUp {
            "operator took over: disarmed in flight (the companion did not ask): stopped commanding".to_string()
        } else {
            return None;
        };
        self.takeover_pending = Some((o.now, why));
        Some(Vec::new())
    }

    fn wait_heartbeat(&mut self, o: &Observed) -> Vec<Action> {
        let Some(kind) = o.autopilot else { return Vec::new() };
        if self.px4_only && kind != AutopilotKind::Px4 {
            return self.abort(
                o.now,
                format!(
                    "--track-with autopilot flies PX4's own OFFBOARD position control as the baseline; \
                     this autopilot is {kind:?}, whose run would be the companion's: nothing was commanded"
                ),
            );
        }
        self.go(Phase::WaitPosition, o.now);
        vec![
            Action::Say(format!("autopilot {kind:?} found; requesting streams")),
            Action::RequestStreams,
        ]
    }

    fn wait_position(&mut self, o: &Observed) -> Vec<Action> {
        if o.state_fresh {
            self.go(Phase::ReadParams, o.now);
        } else if self.retry(o.now).is_some() && self.tries.is_multiple_of(5) {
            return vec![Action::Say(
                "waiting for the autopilot's local position (estimator origin)".into(),
            )];
        }
        Vec::new()
    }

    fn switch_mode(&mut self, o: &Observed) -> Vec<Action> {
        let now = o.now;
        let kind = o.autopilot.unwrap_or(AutopilotKind::Px4);
        let (want, cmd) = match kind {
            AutopilotKind::Px4 => (PX4_OFFBOARD, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            AutopilotKind::ArduPilot => (APM_GUIDED_NOGPS, [1.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        };
        if o.custom_mode == want {
            self.engaged_mode = Some(want);
            if o.armed {
                self.spool_up_from(o);
            } else {
                self.go(Phase::Arm, now);
            }
            return Vec::new();
        }
        match self.retry(now) {
            Some(true) => vec![Action::Command(MavCmd::MAV_CMD_DO_SET_MODE, cmd)],
            Some(false) => {
                let why = o
                    .answers
                    .why_not(MavCmd::MAV_CMD_DO_SET_MODE, self.since, MAX_TRIES, o.autopilot);
                self.abort(
                    now,
                    format!("the autopilot did not take the offboard/guided mode: {why}"),
                )
            }
            None => Vec::new(),
        }
    }

    fn arm_vehicle(&mut self, o: &Observed) -> Vec<Action> {
        let now = o.now;
        if o.armed {
            self.spool_up_from(o);
            return Vec::new();
        }
        if !self.arm {
            if self.retry(now).is_some() && self.tries % 5 == 1 {
                return vec![Action::Say(
                    "waiting for the pilot to arm the vehicle (--no-arm; without it the companion arms)".into(),
                )];
            }
            return Vec::new();
        }
        match self.retry(now) {
            Some(true) => vec![Action::Command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )],
            Some(false) => {
                let why = o
                    .answers
                    .why_not(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, self.since, MAX_TRIES, o.autopilot);
                self.abort(now, format!("the autopilot did not arm: {why}"))
            }
            None => Vec::new(),
        }
    }

    fn spool_up(&mut self, o: &Observed) -> Vec<Action> {
        // ArduPilot ignores thrust for about 2 s after arming while the motors spool up.
        let wait = if o.autopilot == Some(AutopilotKind::ArduPilot) {
            2.5
        } else {
            0.5
        };
        self.spool_wait_s = wait;
        if o.now - self.since >= wait {
            self.go(Phase::Mission, o.now);
            return vec![Action::StartMission];
        }
        Vec::new()
    }

    /// The autopilot says it is landed: EXTENDED_SYS_STATE, or (ArduPilot) a STANDBY heartbeat.
    fn autopilot_landed(o: &Observed) -> bool {
        o.on_ground == Some(true) || (o.autopilot == Some(AutopilotKind::ArduPilot) && o.standby)
    }

    /// Down once the autopilot has said "on the ground" for half a second, or once the
    /// companion's own touchdown evidence holds (ArduCopter declares itself landed only after
    /// the thrust is at its minimum, so it cannot be waited for while still pushing down);
    /// given up after `LAND_TIMEOUT_S` with neither.
    fn land(&mut self, o: &Observed) -> Vec<Action> {
        if o.touchdown && !Self::autopilot_landed(o) {
            self.go(Phase::Idle, o.now);
            return vec![Action::Say(
                "touchdown: thrust to minimum, waiting for the autopilot to report landed".into(),
            )];
        }
        if Self::autopilot_landed(o) {
            let since = *self.landed_since.get_or_insert(o.now);
            if o.now - since >= 0.5 {
                self.go(Phase::Idle, o.now);
            }
        } else {
            self.landed_since = None;
            if o.now - self.since > LAND_TIMEOUT_S {
                return self.abort(
                    o.now,
                    format!(
                        "the autopilot did not report the landing within {LAND_TIMEOUT_S:.0} s: stopped commanding, the autopilot has control"
                    ),
                );
            }
        }
        Vec::new()
    }

    /// On the ground at minimum thrust: disarm once the autopilot reports landed (it refuses
    /// before). If it never does, disarm by force only on unambiguous evidence of our own:
    /// `FORCE_DISARM_STILL_S` at zero thrust without moving, which only ground support explains
    /// (in the air zero thrust is a free fall). Otherwise keep minimum thrust, say so, and
    /// hand over after `LAND_TIMEOUT_S`.
    fn after_touchdown(&mut self, o: &Observed) -> Vec<Action> {
        let now = o.now;
        if !o.armed {
            self.go(Phase::Done, now);
        } else if Self::autopilot_landed(o) && now - self.since >= 1.0 {
            self.go(Phase::Disarm, now);
        } else if now - self.since >= LANDED_WAIT_S && !Self::autopilot_landed(o) {
            if o.still_at_min_thrust_s >= FORCE_DISARM_STILL_S {
                self.force_disarm = true;
                self.go(Phase::Disarm, now);
                return vec![Action::Say(format!(
                    "the autopilot has not reported landed {LANDED_WAIT_S:.0} s after touchdown; {:.1} s at zero thrust without moving: forcing the disarm",
                    o.still_at_min_thrust_s
                ))];
            }
            if now - self.since >= LAND_TIMEOUT_S {
                return self.abort(
                    now,
                    format!("the autopilot did not report the landing within {LAND_TIMEOUT_S:.0} s of touchdown and the vehicle did not keep still at zero thrust: stopped commanding, the autopilot has control"),
                );
            }
            if self.retry(now).is_some() && self.tries % 5 == 1 {
                return vec![Action::Say(
                    "keeping minimum thrust: the autopilot does not report landed and the vehicle is not still".into(),
                )];
            }
        }
        Vec::new()
    }

    fn disarm(&mut self, o: &Observed) -> Vec<Action> {
        if !o.armed {
            self.go(Phase::Done, o.now);
            return Vec::new();
        }
        // MAV_CMD_COMPONENT_ARM_DISARM param2 = 21196 forces it past the autopilot's checks.
        let force = if self.force_disarm { 21196.0 } else { 0.0 };
        match self.retry(o.now) {
            Some(true) => vec![Action::Command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [0.0, force, 0.0, 0.0, 0.0, 0.0, 0.0],
            )],
            Some(false) => self.abort(o.now, "the autopilot refused to disarm".into()),
            None => Vec::new(),
        }
    }
}

#[path = "engage_params.rs"]
mod params;

#[cfg(test)]
#[path = "engage_tests.rs"]
mod tests;
