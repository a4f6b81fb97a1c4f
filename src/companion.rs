//! The companion's runtime: one control loop that owns the link's messages, the state, the
//! engagement and the controller. Commands go out from this loop, on each new attitude sample,
//! never from a timer: when telemetry stops, commanding stops. The HEARTBEAT also comes from here,
//! and not while the companion is faulted.

use crate::command;
use crate::config::CompanionConfig;
use crate::control::{AttitudeThrust, GRAVITY, PositionController, Reference};
use crate::cycle::{ControlCycle, CycleOutput};
use crate::engage::{Action, AutopilotKind, Engagement, Observed, Phase, Streaming};
use crate::link::{self, LinkEvent};
use crate::mission::Mission;
use crate::state::{RejectionCounts, StateAssembler, VehicleState};
use crate::trajectory::Trajectory;
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage, MavResult};
use nalgebra::{UnitQuaternion, Vector3};
use std::time::{Duration, Instant};
use tokio::sync::watch;

type V3 = Vector3<f64>;

/// What to fly and how.
#[derive(Debug, Clone)]
pub struct FlyOptions {
    pub connect: String,
    /// Force the autopilot type instead of detecting it from its HEARTBEAT.
    pub autopilot: Option<AutopilotKind>,
    pub config: CompanionConfig,
    pub mission: Mission,
    /// Arm the vehicle (otherwise wait for someone else to).
    pub arm: bool,
    /// After a failsafe, keep listening this long (wall s) for the link to come back, to report
    /// it and re-request streams; the companion never re-engages by itself.
    pub linger_after_fault_s: f64,
    /// Give up when no autopilot HEARTBEAT has arrived this long (wall s) after start; 0 waits
    /// for ever. A wrong port or address then ends with a reason instead of a silent wait.
    pub heartbeat_wait_s: f64,
    /// Show a progress line on stderr (phase and mission progress; hidden when not a terminal).
    pub progress: bool,
}

/// One logged control step.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct LogRow {
    /// Vehicle clock (s).
    pub t: f64,
    pub phase: &'static str,
    pub ref_n: f64,
    pub ref_e: f64,
    pub ref_d: f64,
    pub n: f64,
    pub e: f64,
    pub d: f64,
    pub vn: f64,
    pub ve: f64,
    pub vd: f64,
    pub thrust_n: f64,
    pub thrust_normalised: f64,
    /// Disturbance-force estimate (NED, N), 0 while the observer is off.
    pub force_n_est: f64,
    pub force_e_est: f64,
    pub force_d_est: f64,
    /// Wind estimate (NED, m/s).
    pub wind_n_est: f64,
    pub wind_e_est: f64,
}

/// The flight's outcome (what `--json` prints).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FlightSummary {
    pub completed: bool,
    pub crashed: bool,
    /// Position RMSE against the companion's own reference, after the takeoff settles (m).
    pub rmse_m: f64,
    pub max_error_m: f64,
    /// From arming to disarming, vehicle clock (s).
    pub flight_time_s: f64,
    pub tracking_samples: usize,
    pub commands_sent: u64,
    pub autopilot: Option<AutopilotKind>,
    /// Why the flight did not complete.
    pub reason: Option<String>,
    pub rejected: RejectionCounts,
    /// Messages from other systems, ignored.
    pub foreign_messages: u64,
    pub reconnects: u64,
    /// After a failsafe the link came back (streams were requested again; no re-engagement).
    pub link_restored: bool,
    /// Every message the link delivered, from anyone.
    pub messages_received: u64,
    /// The engagement phase the companion ended in.
    pub final_phase: String,
}

/// A finished flight.
pub struct Flight {
    pub summary: FlightSummary,
    pub log: Vec<LogRow>,
}

fn phase_name(p: &Phase) -> &'static str {
    match p {
        Phase::WaitHeartbeat => "wait-heartbeat",
        Phase::WaitPosition => "wait-position",
        Phase::ReadParams => "read-params",
        Phase::Prestream => "prestream",
        Phase::SwitchMode => "switch-mode",
        Phase::Arm => "arm",
        Phase::SpoolUp => "spool-up",
        Phase::Mission => "mission",
        Phase::Land => "land",
        Phase::Idle => "idle",
        Phase::Disarm => "disarm",
        Phase::Done => "done",
        Phase::Aborted(_) => "aborted",
    }
}

/// Plain words for a refused command.
pub fn explain_ack(cmd: MavCmd, result: MavResult, kind: Option<AutopilotKind>) -> String {
    let what = match cmd {
        MavCmd::MAV_CMD_DO_SET_MODE => match kind {
            Some(AutopilotKind::ArduPilot) => "GUIDED_NOGPS refused",
            _ => "offboard refused",
        },
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => "arm/disarm refused",
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => "stream request refused",
        _ => "command refused",
    };
    let why = match result {
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED if cmd == MavCmd::MAV_CMD_DO_SET_MODE => {
            "no setpoint stream yet, or no position"
        }
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => "not now (temporarily rejected)",
        MavResult::MAV_RESULT_DENIED => "denied by the autopilot's checks",
        MavResult::MAV_RESULT_UNSUPPORTED => "not supported by this autopilot",
        MavResult::MAV_RESULT_FAILED => "failed",
        _ => "unexpected result",
    };
    format!("{what}: {why} ({cmd:?} -> {result:?})")
}

struct Runtime {
    opts: FlyOptions,
    target: (u8, u8),
    asm: StateAssembler,
    cycle: ControlCycle,
    eng: Engagement,
    last_wind_cov: f64,
    obs: Observed,
    t0_wall: Instant,
    last_hb_rx: Option<f64>,
    last_hb_tx: f64,
    last_state_t: Option<f64>,
    start: Option<(V3, f64)>,
    mission: Option<(Trajectory, f64, f64)>,
    landing: Option<(Trajectory, f64)>,
    armed_at: Option<f64>,
    errors: Vec<f64>,
    summary: FlightSummary,
    log: Vec<LogRow>,
    seen_local_position: bool,
    /// ATTITUDE (Euler) is used only until an ATTITUDE_QUATERNION arrives.
    seen_quaternion: bool,
    vehicle_t: f64,
}

impl Runtime {
    fn wall(&self) -> f64 {
        self.t0_wall.elapsed().as_secs_f64()
    }

    fn hover_throttle(&self) -> f64 {
        self.opts
            .config
            .vehicle
            .hover_throttle
            .or(self.obs.hover_throttle)
            .unwrap_or(0.5)
    }

    fn on_message(&mut self, h: &MavHeader, m: &MavMessage, at: Instant, link: &link::Link) {
        self.summary.messages_received += 1;
        if h.system_id != u32::from(self.target.0) {
            self.summary.foreign_messages += 1;
            return;
        }
        let now = at.duration_since(self.t0_wall).as_secs_f64();
        let autopilot_component = h.component_id == self.target.1;
        match m {
            MavMessage::HEARTBEAT(hb) if autopilot_component => {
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
                    self.summary.flight_time_s = self.vehicle_t - t;
                }
                self.obs.armed = armed;
                self.obs.custom_mode = hb.custom_mode;
                if hb.system_status == apm::MavState::MAV_STATE_EMERGENCY {
                    self.summary.crashed = true;
                }
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                self.seen_quaternion = true;
                let ok = self.asm.on_attitude_quaternion(
                    a.time_boot_ms,
                    [a.q1, a.q2, a.q3, a.q4],
                    [a.rollspeed, a.pitchspeed, a.yawspeed],
                    now,
                );
                if ok.is_ok() {
                    // The vehicle clock advances only with accepted samples: a bad stamp cannot jump it.
                    self.vehicle_t = f64::from(a.time_boot_ms) * 1e-3;
                    self.control_step(link);
                }
            }
            MavMessage::ATTITUDE(a) if !self.seen_quaternion => {
                let ok = self.asm.on_attitude_euler(
                    a.time_boot_ms,
                    [a.roll, a.pitch, a.yaw],
                    [a.rollspeed, a.pitchspeed, a.yawspeed],
                    now,
                );
                if ok.is_ok() {
                    self.vehicle_t = f64::from(a.time_boot_ms) * 1e-3;
                    self.control_step(link);
                }
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                self.seen_local_position = true;
                let _ = self
                    .asm
                    .on_local_position(p.time_boot_ms, [p.x, p.y, p.z], [p.vx, p.vy, p.vz], now);
            }
            MavMessage::ODOMETRY(o) if !self.seen_local_position => {
                let _ = self
                    .asm
                    .on_odometry(o.time_usec, [o.x, o.y, o.z], o.q, [o.vx, o.vy, o.vz], now);
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                self.obs.on_ground = Some(e.landed_state == apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND);
            }
            MavMessage::PARAM_VALUE(p) => {
                let name = p.param_id.to_str().unwrap_or("").trim_end_matches('\0');
                let v = f64::from(p.param_value);
                match name {
                    "MPC_THR_HOVER" | "MOT_THST_HOVER" if v.is_finite() && (0.05..=0.95).contains(&v) => {
                        self.obs.hover_throttle = Some(v)
                    }
                    "GUID_OPTIONS" if v.is_finite() => self.obs.guid_options = Some(v),
                    _ => {}
                }
            }
            MavMessage::COMMAND_ACK(a)
                if a.result != MavResult::MAV_RESULT_ACCEPTED && a.result != MavResult::MAV_RESULT_IN_PROGRESS =>
            {
                tracing::warn!("{}", explain_ack(a.command, a.result, self.obs.autopilot));
            }
            MavMessage::STATUSTEXT(s) => {
                let text = s.text.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                if text.starts_with("Crash") {
                    self.summary.crashed = true;
                }
                tracing::info!("autopilot: {text}");
            }
            _ => {}
        }
    }

    fn control_step(&mut self, link: &link::Link) {
        let wall = self.wall();
        let Some(s) = self.asm.current(wall) else { return };
        let dt = self.last_state_t.map_or(0.0, |t| (s.t - t).clamp(0.0, 0.1));
        self.last_state_t = Some(s.t);
        let streaming = self.eng.streaming();
        if streaming == Streaming::Nothing {
            return;
        }
        let (start, yaw) = *self.start.get_or_insert_with(|| (s.position, heading(&s.attitude)));
        let hold = Reference {
            position: start,
            yaw,
            ..Default::default()
        };
        let (reference, integrate) = match streaming {
            Streaming::HoldStart => (hold, false),
            Streaming::Mission => match &self.mission {
                Some((tr, t0, takeoff)) => {
                    let r = tr.sample(s.t - t0);
                    // Judge tracking once the takeoff has settled, until the mission ends.
                    let rel = s.t - t0;
                    if rel > takeoff + 2.0 && rel <= tr.duration() {
                        self.errors.push((s.position - r.position).norm());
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
        };
        // The observer runs once airborne: from the end of the takeoff until the vehicle is down.
        let airborne = match (&self.mission, streaming) {
            (Some((_, t0, takeoff)), Streaming::Mission) => s.t - t0 >= *takeoff,
            (_, Streaming::Land) => true,
            _ => false,
        };
        if airborne && !self.cycle.observing() {
            self.cycle.start_observer();
        } else if !airborne && self.cycle.observing() {
            self.cycle.stop_observer();
        }
        let out = if streaming == Streaming::ZeroThrust {
            let command = AttitudeThrust {
                attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                thrust_n: 0.0,
            };
            CycleOutput {
                command,
                force_estimate: V3::zeros(),
                wind_estimate: V3::zeros(),
            }
        } else {
            self.cycle.step(&s, &reference, dt, integrate)
        };
        let cmd = out.command;
        if self.cycle.observing() && wall - self.last_wind_cov >= 0.2 {
            self.last_wind_cov = wall;
            link.send(command::wind_cov(s.t, &out.wind_estimate, -s.position.z));
        }
        let (mass, hover) = (self.opts.config.vehicle.mass_kg, self.hover_throttle());
        // Stamp the command with the vehicle time of the sample it answers: logs can pair them.
        let time_ms = (s.t * 1000.0).round() as u32;
        link.send(command::attitude_target(self.target, time_ms, &cmd, mass, hover));
        self.summary.commands_sent += 1;
        self.log_row(&s, &reference, &out, hover);
    }

    fn log_row(&mut self, s: &VehicleState, r: &Reference, out: &CycleOutput, hover: f64) {
        let cmd = &out.command;
        self.log.push(LogRow {
            t: s.t,
            phase: phase_name(&self.eng.phase),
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
            wind_n_est: out.wind_estimate.x,
            wind_e_est: out.wind_estimate.y,
        });
    }

    fn request_streams(&self, link: &link::Link) {
        let l = &self.opts.config.link;
        link.send(command::message_interval(self.target, 31, l.attitude_rate_hz));
        link.send(command::message_interval(self.target, 32, l.position_rate_hz));
        link.send(command::message_interval(self.target, 331, l.position_rate_hz));
        link.send(command::message_interval(self.target, 245, 5.0));
    }

    fn act(&mut self, a: Action, link: &link::Link) {
        match a {
            Action::RequestStreams => self.request_streams(link),
            Action::ReadParam(name) => link.send(command::param_read(self.target, name)),
            Action::Command(cmd, p) => link.send(command::command_long(self.target, cmd, p)),
            Action::StartMission => {
                let (start, yaw) = self.start.unwrap_or((V3::zeros(), 0.0));
                let (tr, takeoff) = self.opts.mission.flight(start, yaw);
                self.cycle.ctrl.reset();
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
                // Aim half a metre below the takeoff point so the vehicle settles firmly.
                tr.move_to(
                    V3::new(start.x, start.y, start.z + 0.5),
                    m.land_speed_m_s,
                    m.accel_m_s2.min(0.5),
                );
                self.landing = Some((tr, self.vehicle_t));
                tracing::info!("landing");
            }
            Action::Say(s) => tracing::info!("{s}"),
        }
    }
}

/// Heading (rad from north) of an FRD-in-NED attitude.
pub fn heading(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * V3::x();
    x.y.atan2(x.x)
}

/// Fly the mission over the link until it completes, aborts, or `stop` turns true.
pub async fn fly(opts: FlyOptions, mut stop: watch::Receiver<bool>) -> Result<Flight, String> {
    let header = MavHeader {
        system_id: u32::from(opts.config.link.target_system),
        component_id: opts.config.link.component_id,
        sequence: 0,
    };
    let mut link = link::open(&opts.connect, header).await.map_err(|e| e.to_string())?;
    let target = (opts.config.link.target_system, opts.config.link.target_component);
    let mut rt = Runtime {
        asm: StateAssembler::new(opts.config.link.state_max_age_s),
        cycle: ControlCycle::new(
            PositionController::new(opts.config.control.clone(), opts.config.vehicle.mass_kg),
            opts.config.observer.observer.clone(),
            opts.config.observer.feedforward,
            1.0 / opts.config.link.attitude_rate_hz,
        ),
        last_wind_cov: f64::NEG_INFINITY,
        eng: Engagement::new(opts.arm, opts.config.vehicle.hover_throttle.is_none()),
        obs: Observed::default(),
        t0_wall: Instant::now(),
        last_hb_rx: None,
        last_hb_tx: f64::NEG_INFINITY,
        last_state_t: None,
        start: None,
        mission: None,
        landing: None,
        armed_at: None,
        errors: Vec::new(),
        summary: FlightSummary::default(),
        log: Vec::new(),
        seen_local_position: false,
        seen_quaternion: false,
        vehicle_t: 0.0,
        target,
        opts,
    };
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    let mut user_stop = false;
    let mut fault_at: Option<f64> = None;
    let progress = if rt.opts.progress {
        indicatif::ProgressBar::new_spinner()
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut last_progress = f64::NEG_INFINITY;
    loop {
        tokio::select! {
            ev = link.events.recv() => match ev {
                Some(LinkEvent::Message(h, m, at)) => rt.on_message(&h, &m, at, &link),
                Some(LinkEvent::Lost(why)) => tracing::warn!("link error: {why}; reconnecting"),
                Some(LinkEvent::Reconnected) => {
                    rt.summary.reconnects += 1;
                    rt.asm.reset();
                    rt.request_streams(&link);
                    tracing::info!("link reconnected; streams requested again");
                }
                None => break,
            },
            _ = tick.tick() => {}
            _ = stop.changed() => { user_stop = true; }
        }
        let wall = rt.wall();
        rt.obs.now = rt.vehicle_t;
        rt.obs.state_fresh = rt.asm.fresh(wall);
        rt.obs.link_alive = rt
            .last_hb_rx
            .is_some_and(|t| wall - t < rt.opts.config.link.heartbeat_timeout_s);
        rt.obs.mission_done = rt
            .mission
            .as_ref()
            .is_some_and(|(tr, t0, _)| rt.vehicle_t - t0 >= tr.duration());
        if user_stop {
            // Hand the vehicle back: PX4 Hold, ArduPilot LAND.
            let p = match rt.obs.autopilot {
                Some(AutopilotKind::ArduPilot) => [1.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                _ => [1.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0],
            };
            if rt.eng.engaged() {
                link.send(command::command_long(target, MavCmd::MAV_CMD_DO_SET_MODE, p));
            }
            rt.summary.reason = Some("stopped by the user".into());
            tokio::time::sleep(Duration::from_millis(200)).await;
            break;
        }
        let before = phase_name(&rt.eng.phase);
        for a in rt.eng.tick(&rt.obs) {
            rt.act(a, &link);
        }
        let after = phase_name(&rt.eng.phase);
        if after != before {
            tracing::info!("phase {before} -> {after} (vehicle t = {:.1} s)", rt.vehicle_t);
        }
        if wall - last_progress >= 0.2 {
            last_progress = wall;
            let done = rt
                .mission
                .as_ref()
                .map_or(0.0, |(tr, t0, _)| ((rt.vehicle_t - t0) / tr.duration()).clamp(0.0, 1.0));
            progress.set_message(format!(
                "{after}: mission {:.0} %, vehicle t {:.1} s",
                done * 100.0,
                rt.vehicle_t
            ));
            progress.tick();
        }
        let faulted = matches!(rt.eng.phase, Phase::Aborted(_));
        if !faulted && wall - rt.last_hb_tx >= 1.0 {
            link.send(command::heartbeat());
            rt.last_hb_tx = wall;
        }
        let waiting = matches!(rt.eng.phase, Phase::WaitHeartbeat);
        if waiting && rt.opts.heartbeat_wait_s > 0.0 && wall > rt.opts.heartbeat_wait_s {
            rt.summary.reason = Some(format!(
                "no autopilot HEARTBEAT on {} within {:.0} s ({} messages received)",
                rt.opts.connect, rt.opts.heartbeat_wait_s, rt.summary.messages_received
            ));
            tracing::error!("{}", rt.summary.reason.as_deref().unwrap_or_default());
            break;
        }
        match &rt.eng.phase {
            Phase::Done => {
                rt.summary.completed = true;
                break;
            }
            Phase::Aborted(why) if !rt.eng.faulted => {
                rt.summary.reason = Some(why.clone());
                break;
            }
            Phase::Aborted(why) => {
                // Failsafe: silent (no commands, no heartbeat) until the link is back or we give up.
                let since = *fault_at.get_or_insert(wall);
                rt.summary.reason = Some(why.clone());
                let back = rt.last_hb_rx.is_some_and(|t| t > since) && rt.asm.fresh(wall);
                if back {
                    rt.request_streams(&link);
                    rt.summary.link_restored = true;
                    tracing::warn!("link restored; streams requested again; not re-engaging (run again to fly)");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    break;
                }
                if wall - since > rt.opts.linger_after_fault_s {
                    break;
                }
            }
            _ => {}
        }
    }
    progress.finish_and_clear();
    rt.summary.final_phase = phase_name(&rt.eng.phase).to_string();
    if let Some(t) = rt.armed_at.filter(|_| rt.summary.flight_time_s == 0.0) {
        rt.summary.flight_time_s = rt.vehicle_t - t;
    }
    let n = rt.errors.len();
    rt.summary.tracking_samples = n;
    if n > 0 {
        rt.summary.rmse_m = (rt.errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        rt.summary.max_error_m = rt.errors.iter().cloned().fold(0.0, f64::max);
    }
    rt.summary.rejected = rt.asm.rejected;
    if rt.summary.crashed {
        rt.summary.completed = false;
        rt.summary.reason.get_or_insert_with(|| "the vehicle crashed".into());
    }
    Ok(Flight {
        summary: rt.summary,
        log: rt.log,
    })
}
