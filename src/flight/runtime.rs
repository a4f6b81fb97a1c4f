//! The companion's runtime state: what the control loop knows and what it does with each message.
//! Commands go out from here, on each new attitude sample, never from a timer: when telemetry
//! stops, commanding stops. `fly` drives it; this file owns no loop of its own.

use super::engage::{Action, AutopilotKind, Engagement, LAND_BELOW_TAKEOFF_M, Observed, Phase, Streaming};
use super::fence::Geofence;
use super::own_commands;
use super::route::{Replanner, Route};
use super::streams::{self, StreamWatch};
use super::summary::{FlightSummary, FlyOptions, LogRow, explain_ack, phase_name};
use crate::control::command;
use crate::control::step::{ControlStep, Demand, StepOutput};
use crate::control::trajectory::Trajectory;
use crate::control::{PositionController, Reference, ThrustBound};
use crate::estimation::state::{StateAssembler, VehicleState};
use crate::frames::{GRAVITY, heading};
use crate::link::budget;
use crate::link::sources::SourceCheck;
use crate::link::{self, messages};
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage, MavResult};
use mavlink::{MavHeader, Message};
use nalgebra::Vector3;
use std::time::Instant;

type V3 = Vector3<f64>;

pub(super) struct Runtime {
    pub opts: FlyOptions,
    pub target: (u8, u8),
    pub asm: StateAssembler,
    pub(super) step: ControlStep,
    pub eng: Engagement,
    last_wind_cov: f64,
    /// The last WIND_COV sent, for a ground station's MAV_CMD_REQUEST_MESSAGE.
    last_wind_msg: Option<MavMessage>,
    /// The controller's integrate flag and thrust bound (encoded) last written to the
    /// recording, and a reset to write.
    controller_logged: Option<(bool, f32)>,
    controller_reset: bool,
    /// The autopilot's position controller flew the last step (`--track-with autopilot`).
    autopilot_tracked: bool,
    /// The first autopilot heard with another system id than the one configured.
    pub other_autopilot: Option<(u8, u8)>,
    /// The autopilot's STATUSTEXT chunks, joined.
    texts: link::statustext::TextAssembler,
    pub obs: Observed,
    t0_wall: Instant,
    pub last_hb_rx: Option<f64>,
    pub last_hb_tx: f64,
    start: Option<(V3, f64)>,
    /// Where the vehicle sat at its first zero-thrust sample: the reference held on the ground
    /// after touchdown (logged and plotted; zero thrust flies only its heading).
    landed_at: Option<V3>,
    /// The mission reference, the vehicle time it started and the takeoff's duration (s).
    pub mission: Option<(Trajectory, f64, f64)>,
    landing: Option<(Trajectory, f64)>,
    pub armed_at: Option<f64>,
    /// Tracking errors judged after the takeoff settles (m).
    pub summary: FlightSummary,
    pub log: super::flight_log::FlightLog,
    pub vehicle_t: f64,
    /// The planned route over the world, its replanner, and when each leg starts (mission s).
    pub route: Option<Route>,
    pub replanner: Option<Replanner>,
    pub leg_starts: Vec<f64>,
    /// The slow wind product (NED, m/s): what plans and replan triggers take.
    pub wind_estimate: V3,
    /// Since when (vehicle s) the wind has stood off the plan's (a replan waits `WIND_HOLD_S`).
    pub wind_moved_since: Option<f64>,
    /// The last tracking error (m), whether it counts toward the RMSE, the measured distance to
    /// the nearest obstacle (m), and the recent errors the planner's tube is sized from.
    pub tracking_error: f64,
    pub judged: bool,
    pub clearance: f64,
    pub tube: super::tube::TrackingTube,
    /// When (vehicle s) the last replan was asked, and the switch (mission s) of the last taken.
    pub last_replan_ask_t: f64,
    pub last_switch_t: f64,
    /// Vehicle seconds between a replan request and its switch time; grows when answers come late.
    pub replan_lead_s: f64,
    pub replan_ms: Vec<f64>,
    /// The mission's start in local NED (the route is relative to it).
    pub origin: V3,
    /// The last state used by the control loop: position, velocity (NED).
    pub(super) last_pv: Option<(V3, V3)>,
    pub fence: Geofence,
    /// The takeoff has climbed past the fence's floor (the floor counts from then on).
    cleared_floor: bool,
    /// Since when (vehicle s) the touchdown evidence and the stillness at zero thrust hold.
    pub(super) touch_since: Option<f64>,
    /// Touchdown evidence has been seen in this landing (it may come and go before it holds).
    pub(super) touch_seen: bool,
    /// The thrust of the last command (weights): the touchdown's evidence at low thrust.
    pub(super) last_thrust_weights: Option<f64>,
    pub(super) still_since: Option<f64>,
    pub streams: StreamWatch, // the telemetry asked for and what arrives
    /// Whether two senders answer as the autopilot.
    pub(super) sources: SourceCheck,
    /// Refusals already reported (command, result): each is said once.
    refusals: std::collections::HashSet<(u32, u32)>,
}

impl Runtime {
    /// A runtime for `opts`; with a world, the route is planned first (Err: nothing is flown).
    pub fn new(opts: FlyOptions) -> Result<Self, String> {
        let (route, replanner) = match &opts.world {
            Some(w) => {
                let (route, planner) = Route::plan(w, &opts.mission, &opts.config)?;
                (Some(route), Some(Replanner::start(planner, opts.lockstep)))
            }
            None => (None, None),
        };
        let rates = budget::choose(
            budget::link_bytes_per_s(&opts.connect, opts.config.link.link_bytes_per_s),
            opts.config.link.attitude_rate_hz,
            opts.config.link.position_rate_hz,
        );
        let fence = Geofence::new(&opts.config.safety);
        fence.check_mission(&opts.mission, route.as_ref())?;
        let c = &opts.config;
        Ok(Runtime {
            route,
            replanner,
            leg_starts: Vec::new(),
            wind_estimate: V3::zeros(),
            wind_moved_since: None,
            tracking_error: 0.0,
            tube: super::tube::TrackingTube::new(opts.config.planner.tube_window_s),
            judged: false,
            clearance: f64::INFINITY,
            last_replan_ask_t: f64::NEG_INFINITY,
            last_switch_t: f64::NEG_INFINITY,
            replan_lead_s: super::replan::LEAD_FLOOR_S,
            replan_ms: Vec::new(),
            origin: V3::zeros(),
            last_pv: None,
            fence,
            cleared_floor: false,
            touch_since: None,
            touch_seen: false,
            last_thrust_weights: None,
            still_since: None,
            target: (c.link.target_system, c.link.target_component),
            asm: StateAssembler::new(c.link.state_max_age_s),
            step: ControlStep::new(
                PositionController::new(c.control.clone(), c.vehicle.mass_kg),
                c.observer.observer.clone(),
                c.observer.feedforward,
                1.0 / rates.attitude_hz,
                c.vehicle.hover_throttle,
                c.observer.smoothing(),
            ),
            streams: StreamWatch::new(rates).with_attitude_target(opts.record.is_some()),
            refusals: Default::default(),
            sources: SourceCheck::default(),
            last_wind_cov: f64::NEG_INFINITY,
            last_wind_msg: None,
            texts: Default::default(),
            other_autopilot: None,
            autopilot_tracked: false,
            controller_logged: None,
            controller_reset: false,
            eng: Engagement::new(opts.arm, c.vehicle.hover_throttle.is_none())
                .px4_only(opts.track_with_autopilot)
                .thrust_max(c.control.thrust_max_weights),
            obs: Observed::default(),
            t0_wall: crate::link::now(),
            last_hb_rx: None,
            last_hb_tx: f64::NEG_INFINITY,
            start: None,
            landed_at: None,
            mission: None,
            landing: None,
            armed_at: None,
            summary: FlightSummary {
                position_control: if opts.track_with_autopilot {
                    "autopilot"
                } else {
                    "companion"
                },
                ..Default::default()
            },
            log: Default::default(),
            vehicle_t: 0.0,
            opts,
        })
    }

    /// Why the last measured position is outside the geofence, while the companion flies the
    /// vehicle (from spool-up to touchdown); None when inside or not flying.
    pub fn fence_breach(&mut self) -> Option<String> {
        let flying = matches!(self.eng.phase, Phase::SpoolUp | Phase::Mission | Phase::Land)
            && self.eng.streaming() != Streaming::Nothing;
        let ((p, _), (home, _)) = (self.last_pv?, self.start?);
        if !flying {
            return None;
        }
        let rel = p - home;
        // Enforced once clear of the floor by a margin (a noisy climb crosses it more than once).
        if self.eng.phase == Phase::Mission && -rel.z >= self.fence.min_altitude_m + super::fence::FLOOR_MARGIN_M {
            self.cleared_floor = true;
        }
        let with_floor = self.cleared_floor && self.eng.phase == Phase::Mission && !self.obs.mission_done;
        self.fence.outside(&rel, with_floor)
    }

    /// Whether the wind observer runs (airborne).
    pub fn observing(&self) -> bool {
        self.step.observing()
    }

    /// Start the wind observer as if airborne (policy tests).
    #[cfg(test)]
    pub fn start_observer(&mut self) {
        let _ = self.step.set_airborne(true);
    }

    /// Start the local wall clock now (when the link is open).
    pub fn restart_clock(&mut self) {
        self.t0_wall = crate::link::now();
    }

    /// Local wall clock since start (s).
    pub fn wall(&self) -> f64 {
        crate::link::now().duration_since(self.t0_wall).as_secs_f64()
    }

    pub fn on_message(&mut self, h: &MavHeader, m: &MavMessage, at: Instant, link: &link::Link) {
        self.summary.messages_received += 1;
        let own = (self.target.0, self.opts.config.link.component_id);
        if let Some((cmd, p1)) = own_commands::addressed_to(m, own) {
            let from = (h.system_id as u8, h.component_id);
            tracing::info!("command {cmd:?} from {}/{} answered", from.0, from.1);
            for reply in own_commands::answer(cmd, p1, from, self.last_wind_msg.as_ref()) {
                link.send(reply);
            }
            return;
        }
        if h.system_id != u32::from(self.target.0) {
            self.summary.foreign_messages += 1;
            if let MavMessage::HEARTBEAT(hb) = m
                && hb.autopilot != apm::MavAutopilot::MAV_AUTOPILOT_INVALID
                && self.other_autopilot.is_none()
            {
                // Another vehicle's autopilot (a PX4 instance N is system N + 1): say so if ours
                // never shows up.
                self.other_autopilot = Some((h.system_id as u8, h.component_id));
            }
            return;
        }
        let now = at.duration_since(self.t0_wall).as_secs_f64();
        let autopilot_component = h.component_id == self.target.1;
        if autopilot_component && self.obs.duplicate.is_none() {
            self.obs.duplicate = self.sources.on_frame(h.sequence, link::sources::fingerprint(m), now);
        }
        self.streams.on_message(m.message_id(), self.vehicle_t);
        match m {
            MavMessage::HEARTBEAT(hb) if autopilot_component => self.on_heartbeat(hb, now),
            MavMessage::ATTITUDE_QUATERNION(_)
            | MavMessage::ATTITUDE(_)
            | MavMessage::LOCAL_POSITION_NED(_)
            | MavMessage::ODOMETRY(_) => {
                let accepted = self.asm.on_message(m, now);
                if let Some((from, to)) = self.asm.take_clock_restart() {
                    // An autopilot that rebooted knows nothing of the flight: never command it again.
                    self.obs.rebooted.get_or_insert(format!(
                        "the autopilot rebooted: its clock went back from {from:.1} s to {to:.1} s"
                    ));
                    tracing::error!("the autopilot's clock went back from {from:.1} s to {to:.1} s: it rebooted");
                }
                self.take_position_step();
                if let Some(ms) = accepted.filter(|_| self.obs.rebooted.is_none()) {
                    // The vehicle clock advances only with accepted samples: a bad stamp cannot jump it.
                    self.vehicle_t = f64::from(ms) * 1e-3;
                    self.control_step(link);
                }
            }
            MavMessage::ESTIMATOR_STATUS(_) | MavMessage::EKF_STATUS_REPORT(_) if autopilot_component => {
                self.on_estimator_health(m);
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.obs.on_ground = Some(e.landed_state == apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND);
            }
            MavMessage::PARAM_VALUE(p) => self.on_param(p),
            MavMessage::COMMAND_ACK(a) => {
                if autopilot_component && a.result != MavResult::MAV_RESULT_IN_PROGRESS {
                    self.obs.answers.ack = Some((a.command, a.result, self.vehicle_t));
                }
                if a.result != MavResult::MAV_RESULT_ACCEPTED
                    && a.result != MavResult::MAV_RESULT_IN_PROGRESS
                    && self.refusals.insert((a.command as u32, a.result as u32))
                {
                    tracing::warn!(
                        "{} (said once; the companion uses what the autopilot sends)",
                        explain_ack(a.command, a.result, self.obs.autopilot)
                    );
                }
            }
            MavMessage::STATUSTEXT(s) => {
                let Some(text) = self.texts.push(s) else { return };
                if autopilot_component && (s.severity as u8) <= apm::MavSeverity::MAV_SEVERITY_WARNING as u8 {
                    self.obs.answers.warning = Some((text.clone(), self.vehicle_t));
                }
                if text.starts_with("Crash") {
                    self.summary.crashed = true;
                }
                tracing::info!("autopilot: {text}");
            }
            _ => {}
        }
    }

    /// The autopilot's HEARTBEAT: its type (once), armed state, mode, emergency.
    fn on_heartbeat(&mut self, hb: &apm::HEARTBEAT_DATA, now: f64) {
        self.last_hb_rx = Some(now);
        if self.obs.autopilot.is_none() {
            self.obs.autopilot = self.opts.autopilot.or(match hb.autopilot {
                apm::MavAutopilot::MAV_AUTOPILOT_PX4 => Some(AutopilotKind::Px4),
                apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(AutopilotKind::ArduPilot),
                _ => None,
            });
            self.summary.autopilot = self.obs.autopilot;
        }
        let armed = hb.base_mode.contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        if armed && !self.obs.armed {
            self.armed_at = Some(self.vehicle_t);
        }
        if let Some(t) = self.armed_at.filter(|_| !armed && self.obs.armed) {
            self.summary.flight_time_s = Some(self.vehicle_t - t);
        }
        self.obs.armed = armed;
        self.obs.custom_mode = hb.custom_mode;
        self.obs.standby = hb.system_status == apm::MavState::MAV_STATE_STANDBY;
        if hb.system_status == apm::MavState::MAV_STATE_EMERGENCY {
            self.summary.crashed = true;
        }
    }

    /// The parameters the engagement needs; implausible values are ignored.
    fn on_param(&mut self, p: &apm::PARAM_VALUE_DATA) {
        if let Some(h) = messages::hover_throttle_param(p) {
            self.obs.hover_throttle = Some(h);
            self.step.report_hover_throttle(h);
        }
        let v = f64::from(p.param_value);
        if p.param_id.to_str().unwrap_or("").trim_end_matches('\0') == "GUID_OPTIONS" && v.is_finite() {
            self.obs.guid_options = Some(v);
        }
    }

    /// The reference for this sample and whether the controller integrates. Also records the
    /// tracking error while the mission runs.
    fn reference(&mut self, s: &VehicleState, streaming: Streaming, hold: Reference) -> (Reference, bool) {
        match streaming {
            Streaming::HoldStart => (hold, false),
            Streaming::Mission => match &self.mission {
                Some((tr, t0, takeoff)) => {
                    let r = tr.sample(s.t - t0);
                    // Judge tracking once the takeoff has settled, until the mission ends.
                    let rel = s.t - t0;
                    self.tracking_error = (s.position - r.position).norm();
                    self.judged = rel > takeoff + 2.0 && rel <= tr.duration();
                    if self.judged {
                        self.log.track(self.tracking_error);
                        self.tube.push(s.t, (s.position - r.position).xy().norm());
                    }
                    (r, true)
                }
                None => (hold, false),
            },
            Streaming::Land => match &self.landing {
                Some((tr, t0)) => (tr.sample(s.t - t0), true),
                None => (hold, false),
            },
            Streaming::ZeroThrust | Streaming::Nothing => (hold, false),
        }
    }

    fn control_step(&mut self, link: &link::Link) {
        let wall = self.wall();
        let Some(s) = self.asm.current(wall) else { return };
        let sample = self.step.on_sample(&s);
        self.last_pv = Some((s.position, s.velocity));
        let streaming = self.eng.streaming();
        if streaming == Streaming::Nothing {
            return;
        }
        let (start, yaw) = *self.start.get_or_insert_with(|| (s.position, heading(&s.attitude)));
        let position = match streaming {
            Streaming::ZeroThrust => *self.landed_at.get_or_insert(s.position),
            _ => start,
        };
        let hold = Reference {
            position,
            yaw,
            ..Default::default()
        };
        let (reference, integrate) = self.reference(&s, streaming, hold);
        self.gate_observer(&s, streaming, link);
        self.touchdown_evidence(&s, &reference, streaming);
        let by_autopilot = self.autopilot_tracks(streaming);
        if self.autopilot_tracked && !by_autopilot {
            // The companion takes over from the autopilot's position controller (the landing):
            // its controller starts clean, not with what it integrated while it only watched.
            self.step.reset_controller();
            self.controller_reset = true;
        }
        self.autopilot_tracked = by_autopilot;
        // Stamp the command with the vehicle time of the sample it answers: logs can pair them.
        let time_ms = (s.t * 1000.0).round() as u32;
        let out = if streaming == Streaming::ZeroThrust {
            self.step.step(&sample, Demand::ZeroThrust { hold })
        } else {
            // The recording gets what a replay needs to re-run this step: the controller's
            // state changes and the reference as tracked (never sent: too much for a radio).
            let bound = ThrustBound::encode(self.eng.thrust_bound(&self.obs));
            if self.controller_logged != Some((integrate, bound)) || self.controller_reset {
                link.record_only(messages::controller_marker(
                    s.t,
                    integrate,
                    self.controller_reset,
                    bound,
                ));
                self.controller_logged = Some((integrate, bound));
                self.controller_reset = false;
            }
            self.step.set_thrust_bound(ThrustBound::decode(bound));
            let out = self.step.step(&sample, Demand::Track { reference, integrate });
            link.record_only(command::reference_target(time_ms, &out.reference));
            out
        };
        let (cmd, reference) = (out.command, out.reference);
        self.last_thrust_weights = Some(cmd.thrust_n / (self.opts.config.vehicle.mass_kg * GRAVITY));
        self.wind_estimate = out.wind.mean;
        if let Some(route) = self.route.as_ref().filter(|_| streaming != Streaming::HoldStart) {
            let d = route.map.distance(&(s.position - self.origin));
            self.clearance = d;
            let c = self.summary.min_clearance_m.get_or_insert(d);
            *c = c.min(d);
        }
        if self.step.observing() && wall - self.last_wind_cov >= 0.2 {
            self.last_wind_cov = wall;
            let variability = [out.wind.var_horiz, out.wind.var_vert];
            let w = messages::wind_cov(s.t, &out.wind.mean, variability, -s.position.z);
            link.send(w.clone());
            self.last_wind_msg = Some(w);
        }
        if by_autopilot {
            link.send(command::position_setpoint(self.target, time_ms, &reference));
        } else {
            link.send(self.step.attitude_target(self.target, time_ms, &cmd));
        }
        self.summary.commands_sent += 1;
        self.log_row(&s, &out);
    }

    /// Whether the autopilot's own position controller flies this step (`--track-with
    /// autopilot`): on PX4, during the mission (takeoff to the mission's end, where the error is
    /// judged). The hold before it and the landing stay the companion's, so that the touchdown,
    /// zero thrust and disarm follow the same rules whoever tracked.
    fn autopilot_tracks(&mut self, streaming: Streaming) -> bool {
        if !self.opts.track_with_autopilot || streaming != Streaming::Mission {
            return false;
        }
        // The engagement refuses another autopilot before anything is commanded (`px4_only`).
        self.obs.autopilot == Some(AutopilotKind::Px4)
    }

    fn log_row(&mut self, s: &VehicleState, out: &StepOutput) {
        let (cmd, r, hover) = (&out.command, &out.reference, self.step.hover_throttle());
        self.log.push(LogRow {
            t: s.t,
            phase: phase_name(&self.eng.phase),
            judged: std::mem::take(&mut self.judged),
            ref_n: r.position.x,
            ref_e: r.position.y,
            ref_d: r.position.z,
            n: s.position.x,
            e: s.position.y,
            d: s.position.z,
            vn: s.velocity.x,
            ve: s.velocity.y,
            vd: s.velocity.z,
            thrust_n: cmd.thrust_n,
            thrust_normalised: hover * cmd.thrust_n / (self.opts.config.vehicle.mass_kg * GRAVITY),
            force_n_est: out.force_estimate.x,
            force_e_est: out.force_estimate.y,
            force_d_est: out.force_estimate.z,
            wind_n_est: out.wind.mean.x,
            wind_e_est: out.wind.mean.y,
            wind_n_fast: out.wind_estimate.x,
            wind_e_fast: out.wind_estimate.y,
        });
    }

    /// Ask for the telemetry (once per link connection; see `streams`).
    pub fn request_streams(&mut self, link: &link::Link) {
        let px4 = self.obs.autopilot != Some(AutopilotKind::ArduPilot);
        for (id, hz) in self.streams.on_connect(self.wall(), px4) {
            link.send(messages::message_interval(self.target, id, hz));
        }
    }

    /// Fallbacks for essential streams that never came (once), and requests that did not take.
    pub fn stream_follow_up(&mut self, link: &link::Link) {
        for (id, hz, why) in self.streams.follow_ups(self.wall()) {
            let rate = if hz < 0.0 {
                "off".to_string()
            } else {
                format!("{hz:.0} Hz")
            };
            tracing::warn!("{} {rate} ({why})", streams::name(id));
            link.send(messages::message_interval(self.target, id, hz));
        }
    }

    pub fn act(&mut self, a: Action, link: &link::Link) {
        match a {
            Action::RequestStreams => self.request_streams(link),
            Action::ReadParam(name) => link.send(messages::param_read(self.target, name)),
            Action::Command(cmd, p) => link.send(messages::command_long(self.target, cmd, p)),
            Action::StartMission => {
                // The ground is where the estimate says it is now, not where it said at the
                // first sample: a barometer's drift moved it 0.3 m in the 10 s an arming can take,
                // and a takeoff that starts below the estimate holds the thrust under the weight,
                // where a vehicle in wind skids (0.7 m in 8 m/s).
                if let (Some((start, _)), Some((p, _))) = (self.start.as_mut(), self.last_pv) {
                    start.z = p.z;
                }
                let (start, yaw) = self.start.unwrap_or((V3::zeros(), 0.0));
                self.origin = start;
                let (tr, takeoff) = match &self.route {
                    Some(route) => {
                        let (tr, takeoff, starts) = route.flight(&self.opts.mission, start, yaw);
                        self.leg_starts = starts;
                        (tr, takeoff)
                    }
                    None => self.opts.mission.flight(start, yaw),
                };
                self.step.reset_controller();
                self.controller_reset = true;
                self.mission = Some((tr, self.vehicle_t, takeoff));
                tracing::info!(
                    "mission started ({:.1} s of reference)",
                    self.mission.as_ref().map_or(0.0, |m| m.0.duration())
                );
            }
            Action::StartLanding => {
                let (start, yaw) = self.start.unwrap_or((V3::zeros(), 0.0));
                let from = self
                    .mission
                    .as_ref()
                    .map_or(start, |(tr, _, _)| tr.sample(tr.duration() + 1.0).position);
                let mut tr = Trajectory::new(from, yaw);
                let m = &self.opts.mission;
                // Over a world the vehicle lands below its last waypoint (a straight line home
                // could cross obstacles); otherwise where it took off. The descent goes on until
                // touchdown is seen: on PX4 SIH the estimate's altitude drifted so far that one
                // ending 0.5 m below the takeoff altitude hovered above the ground for 60 s.
                let (x, y) = if self.route.is_some() {
                    (from.x, from.y)
                } else {
                    (start.x, start.y)
                };
                let floor = V3::new(x, y, start.z + LAND_BELOW_TAKEOFF_M);
                tr.move_to(floor, m.land_speed_m_s, m.accel_m_s2.min(0.5));
                self.landing = Some((tr, self.vehicle_t));
                tracing::info!("landing");
            }
            Action::Say(s) => tracing::info!("{s}"),
            Action::Abort(why) => tracing::warn!("abort: {why}"),
        }
    }

    /// The measured state relative to the mission's start, at rest in acceleration.
    pub fn measured_relative(&self) -> crate::planning::back_end::EndState {
        let (p, v) = self.last_pv.unwrap_or((self.origin, V3::zeros()));
        crate::planning::back_end::EndState {
            p: p - self.origin,
            v,
            a: V3::zeros(),
        }
    }

    /// The mission's progress in 0..1 (0 before it starts).
    pub fn mission_progress(&self) -> f64 {
        self.mission.as_ref().map_or(0.0, |(tr, t0, _)| {
            ((self.vehicle_t - t0) / tr.duration()).clamp(0.0, 1.0)
        })
    }

    /// True when the engagement has aborted for a failsafe.
    pub fn faulted(&self) -> bool {
        matches!(self.eng.phase, Phase::Aborted(_))
    }
}
