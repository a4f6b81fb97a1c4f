//! The observer in shadow mode over a recording: the vehicle state is rebuilt with the same
//! `StateAssembler` the companion flies with (same rejections, same staleness on the record
//! timestamps), and the wind observer is stepped on exactly the samples it was stepped on in
//! flight, with the thrust the companion commanded at each (its SET_ATTITUDE_TARGET carries the
//! vehicle time of the sample it answers). Starts and stops come from the companion's
//! `wd_obs_on`/`wd_obs_off` markers; a log without them (someone else's) runs the observer while
//! the vehicle is airborne (see `unmarked_airborne`) with no prior. The step itself is the
//! companion's `ControlStep`, with its rules. Pure: messages in, estimates out.

use crate::config::CompanionConfig;
use crate::control::PositionController;
use crate::control::command::reference_of;
use crate::control::step::{ControlStep, Demand, Sample};
use crate::control::{Reference, ThrustBound};
use crate::estimation::state::{StateAssembler, VehicleState};
use crate::link::messages::{CONTROLLER, OBSERVER_OFF, OBSERVER_ON};
use mavlink::dialects::ardupilotmega::{MavCmd, MavLandedState, MavMessage};
use nalgebra::Vector3;
use std::collections::VecDeque;

type V3 = Vector3<f64>;

/// One observer step: what the companion would have estimated at this sample.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct ShadowRow {
    /// Vehicle clock (s).
    pub t: f64,
    pub n: f64,
    pub e: f64,
    pub d: f64,
    pub vn: f64,
    pub ve: f64,
    pub vd: f64,
    /// The thrust the companion commanded at this sample (N).
    pub thrust_n: f64,
    /// Disturbance force estimate (NED, N), the slow wind product (m/s) and the observer's
    /// fast wind estimate (m/s).
    pub force_n_est: f64,
    pub force_e_est: f64,
    pub force_d_est: f64,
    pub wind_n_est: f64,
    pub wind_e_est: f64,
    pub wind_n_fast: f64,
    pub wind_e_fast: f64,
}

/// One controller step re-run: the command the companion would send against the one it sent.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct ControllerRow {
    /// Vehicle clock (s).
    pub t: f64,
    /// Normalised thrust recorded and re-computed.
    pub thrust_recorded: f64,
    pub thrust_shadow: f64,
    /// Angle between the recorded and the re-computed attitude (deg).
    pub attitude_diff_deg: f64,
}

pub struct Shadow {
    cfg: CompanionConfig,
    pub asm: StateAssembler,
    autopilot: Option<(u32, u8)>,
    /// The companion's own control step.
    step: ControlStep,
    /// For a log without markers: the autopilot's landed state, and the first altitude seen
    /// (NED z, m), which judge when the vehicle is airborne.
    landed_state: Option<MavLandedState>,
    first_z: Option<f64>,
    /// The attitude interval the companion asked for (s): it sizes the observer's window in
    /// samples, exactly as online (from the recorded SET_MESSAGE_INTERVAL, else the config).
    nominal_dt: f64,
    /// The companion's markers were seen: starts and stops follow them only.
    markers: bool,
    /// States of recent attitude samples (time ms, state, dt), waiting for the command that
    /// answers each: the recorder writes what is received and what is sent from two tasks, so
    /// the command for one sample may follow the next sample in the log.
    pending: VecDeque<(u32, VehicleState, Sample)>,
    /// Observer starts (Some(prior)) and stops, by the vehicle time (ms) of their sample.
    marks: VecDeque<(u32, Option<V3>)>,
    pub rows: Vec<ShadowRow>,
    pub states: u64,
    pub commands: u64,
    /// The last command (attitude, normalised thrust), and per ATTITUDE_TARGET the attitude
    /// (deg) and thrust differences between what the autopilot tracked and what was commanded.
    last_command: Option<(nalgebra::UnitQuaternion<f64>, f64)>,
    pub target_vs_command: Vec<(f64, f64)>,
    /// The companion's reference of the latest step (vehicle time ms), and whether its
    /// controller integrates (its `wd_ctl` markers).
    reference: Option<(u32, Reference)>,
    integrate: bool,
    pub controller: Vec<ControllerRow>,
}

fn quaternion(q: &[f32; 4]) -> Option<nalgebra::UnitQuaternion<f64>> {
    let q = nalgebra::Quaternion::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]), f64::from(q[3]));
    (q.norm() > 0.5 && q.norm().is_finite()).then(|| nalgebra::UnitQuaternion::from_quaternion(q))
}

impl Shadow {
    /// `marked`: the log carries the companion's observer markers (see `has_markers`), so the
    /// observer runs only between them.
    pub fn new(cfg: CompanionConfig, marked: bool) -> Self {
        let l = &cfg.link;
        let nominal_dt =
            1.0 / crate::link::budget::choose(l.link_bytes_per_s, l.attitude_rate_hz, l.position_rate_hz).attitude_hz;
        Shadow {
            asm: StateAssembler::new(cfg.link.state_max_age_s),
            step: Self::control_step_of(&cfg, nominal_dt),
            landed_state: None,
            first_z: None,
            nominal_dt,
            cfg,
            autopilot: None,
            markers: marked,
            pending: VecDeque::new(),
            marks: VecDeque::new(),
            rows: Vec::new(),
            states: 0,
            commands: 0,
            last_command: None,
            target_vs_command: Vec::new(),
            reference: None,
            integrate: false,
            controller: Vec::new(),
        }
    }

    fn control_step_of(c: &CompanionConfig, nominal_dt: f64) -> ControlStep {
        let ctrl = PositionController::new(c.control.clone(), c.vehicle.mass_kg);
        let obs = c.observer.observer.clone();
        ControlStep::new(
            ctrl,
            obs,
            c.observer.feedforward,
            nominal_dt,
            c.vehicle.hover_throttle,
            c.observer.smoothing(),
        )
    }

    /// Start the observer as the companion did: a fresh observer at the requested rate; the
    /// controller keeps its state (online the observer starts within the same cycle), except the
    /// integral that a feed-forward observer takes over (the recorded prior is that force).
    fn start(&mut self, prior: V3) {
        self.step.set_nominal_dt(self.nominal_dt);
        self.step.start_observer_from(prior);
    }

    /// Someone else's log: airborne while the autopilot says so (EXTENDED_SYS_STATE in air or
    /// landing); without that message, while commanded thrust holds the vehicle 0.5 m or more
    /// above where it was first seen. Never on the ground, as the companion itself.
    fn unmarked_airborne(&self, s: &VehicleState, thrust: f32) -> bool {
        match self.landed_state {
            Some(l) => matches!(
                l,
                MavLandedState::MAV_LANDED_STATE_IN_AIR | MavLandedState::MAV_LANDED_STATE_LANDING
            ),
            None => thrust > 0.0 && self.first_z.is_some_and(|z0| s.position.z < z0 - 0.5),
        }
    }

    /// One message from system `sys`, component `comp`, recorded at `now` (s, log clock).
    pub fn on_message(&mut self, sys: u32, comp: u8, msg: &MavMessage, now: f64) {
        if let MavMessage::HEARTBEAT(h) = msg {
            // The autopilot: the first heartbeat of a vehicle that is not a ground station or us.
            let autopilot = h.autopilot != mavlink::dialects::ardupilotmega::MavAutopilot::MAV_AUTOPILOT_INVALID;
            if self.autopilot.is_none() && autopilot {
                self.autopilot = Some((sys, comp));
            }
            return;
        }
        let from_autopilot = self.autopilot.is_none_or(|a| a.0 == sys);
        match msg {
            MavMessage::ATTITUDE_QUATERNION(_)
            | MavMessage::ATTITUDE(_)
            | MavMessage::LOCAL_POSITION_NED(_)
            | MavMessage::ODOMETRY(_)
                if from_autopilot && self.asm.on_message(msg, now).is_some() =>
            {
                self.sample(now);
            }
            MavMessage::PARAM_VALUE(p) => {
                if let Some(h) = crate::link::messages::hover_throttle_param(p) {
                    self.step.report_hover_throttle(h);
                }
            }
            MavMessage::EXTENDED_SYS_STATE(e) if from_autopilot => self.landed_state = Some(e.landed_state),
            // The companion's attitude-rate request (param1 = 31, param2 = interval in µs).
            MavMessage::COMMAND_LONG(c)
                if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
                    && c.param1 == 31.0
                    && c.param2.is_finite()
                    && c.param2 > 0.0 =>
            {
                self.nominal_dt = f64::from(c.param2) * 1e-6;
            }
            MavMessage::POSITION_TARGET_LOCAL_NED(p) if comp == self.cfg.link.component_id => {
                self.reference = reference_of(p).map(|r| (p.time_boot_ms, r));
            }
            MavMessage::DEBUG_VECT(d) => {
                let name = d.name.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                let ms = (d.time_usec / 1000) as u32;
                if name == CONTROLLER {
                    // Recorded just before the step it concerns: it applies at once.
                    self.integrate = d.x > 0.5;
                    if d.y > 0.5 {
                        self.step.reset_controller();
                    }
                    self.step.set_thrust_bound(ThrustBound::decode(d.z));
                } else if name == OBSERVER_ON {
                    self.markers = true;
                    let prior = V3::new(f64::from(d.x), f64::from(d.y), f64::from(d.z));
                    self.marks.push_back((ms, Some(prior)));
                } else if name == OBSERVER_OFF {
                    self.markers = true;
                    self.marks.push_back((ms, None));
                }
            }
            MavMessage::ATTITUDE_TARGET(a) if from_autopilot => {
                if let (Some((q_cmd, u_cmd)), Some(q)) = (self.last_command, quaternion(&a.q)) {
                    let deg = q.angle_to(&q_cmd).to_degrees();
                    self.target_vs_command.push((deg, f64::from(a.thrust) - u_cmd));
                }
            }
            MavMessage::SET_ATTITUDE_TARGET(c) => {
                self.commands += 1;
                self.last_command = quaternion(&c.q).map(|q| (q, f64::from(c.thrust)));
                let Some(k) = self.pending.iter().position(|p| p.0 == c.time_boot_ms) else {
                    return;
                };
                self.pending.drain(..k);
                let Some((ms, s, sample)) = self.pending.pop_front() else {
                    return;
                };
                while let Some(&(at, mark)) = self.marks.front().filter(|m| m.0 <= ms) {
                    let _ = at;
                    self.marks.pop_front();
                    match mark {
                        Some(prior) => self.start(prior),
                        None => self.step.stop_observer(),
                    }
                }
                if !self.markers {
                    let _ = self.step.set_airborne(self.unmarked_airborne(&s, c.thrust));
                }
                match self.reference.take().filter(|r| r.0 == ms) {
                    Some((_, r)) => self.control_step(&s, &sample, &r, c),
                    None => self.observe(&s, &sample, self.step.thrust_n_of(f64::from(c.thrust))),
                }
            }
            _ => {}
        }
    }

    /// An accepted attitude sample: the state as the control loop would see it now.
    fn sample(&mut self, now: f64) {
        let Some(s) = self.asm.current(now) else { return };
        let sample = self.step.on_sample(&s);
        self.first_z.get_or_insert(s.position.z);
        self.states += 1;
        self.pending.push_back(((s.t * 1000.0).round() as u32, s, sample));
        if self.pending.len() > 32 {
            self.pending.pop_front();
        }
    }

    /// The whole control step on the recorded reference; its command against the recorded one.
    fn control_step(
        &mut self,
        s: &VehicleState,
        sample: &Sample,
        r: &Reference,
        recorded: &mavlink::dialects::ardupilotmega::SET_ATTITUDE_TARGET_DATA,
    ) {
        let demand = Demand::Track {
            reference: *r,
            integrate: self.integrate,
        };
        let out = self.step.step(sample, demand);
        // The very message the companion would have sent, so the f32 rounding is the same.
        let MavMessage::SET_ATTITUDE_TARGET(mine) = self.step.attitude_target((0, 0), 0, &out.command) else {
            return;
        };
        let angle = match (quaternion(&mine.q), quaternion(&recorded.q)) {
            (Some(a), Some(b)) => a.angle_to(&b).to_degrees(),
            _ => f64::NAN,
        };
        self.controller.push(ControllerRow {
            t: s.t,
            thrust_recorded: f64::from(recorded.thrust),
            thrust_shadow: f64::from(mine.thrust),
            attitude_diff_deg: angle,
        });
        if self.step.observing() {
            let w = (out.wind.mean, out.wind_estimate);
            self.push_row(s, out.command.thrust_n, out.force_estimate, w);
        }
    }

    /// The observer alone around the thrust that was sent (N): no reference in the log.
    fn observe(&mut self, s: &VehicleState, sample: &Sample, thrust_n: f64) {
        let Some((f, fast, slow)) = self.step.observe_sent(sample, thrust_n) else {
            return;
        };
        self.push_row(s, thrust_n, f, (slow.mean, fast));
    }

    /// A row of the state as received, the force, and the (slow, fast) wind.
    fn push_row(&mut self, s: &VehicleState, thrust_n: f64, f: V3, (w, fast): (V3, V3)) {
        self.rows.push(ShadowRow {
            t: s.t,
            n: s.position.x,
            e: s.position.y,
            d: s.position.z,
            vn: s.velocity.x,
            ve: s.velocity.y,
            vd: s.velocity.z,
            thrust_n,
            force_n_est: f.x,
            force_e_est: f.y,
            force_d_est: f.z,
            wind_n_est: w.x,
            wind_e_est: w.y,
            wind_n_fast: fast.x,
            wind_e_fast: fast.y,
        });
    }
}

/// Whether `data` holds the companion's observer markers (a log the companion recorded).
pub fn has_markers(data: &[u8]) -> bool {
    let mut found = false;
    crate::link::tlog::read(data, |e| {
        if let MavMessage::DEBUG_VECT(d) = &e.msg {
            found |= d.name.to_str().unwrap_or("").trim_end_matches('\0') == OBSERVER_ON;
        }
    });
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega as apm;

    /// Someone else's log (no markers): 2 s on the ground with thrust commanded (spool-up), then
    /// 2 s in the air, 50 Hz; the autopilot's landed state says which, if `landed_state`.
    fn unmarked_flight(landed_state: bool) -> Shadow {
        let mut sh = Shadow::new(CompanionConfig::bundled(), false);
        let hb = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_PX4,
            ..Default::default()
        });
        sh.on_message(1, 1, &hb, 0.0);
        for k in 0..200u32 {
            let (t_ms, now) = (1000 + 20 * k, 1.0 + 0.02 * f64::from(k));
            let airborne = k >= 100;
            if landed_state && k % 10 == 0 {
                let state = if airborne {
                    apm::MavLandedState::MAV_LANDED_STATE_IN_AIR
                } else {
                    apm::MavLandedState::MAV_LANDED_STATE_ON_GROUND
                };
                let e = MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
                    landed_state: state,
                    ..Default::default()
                });
                sh.on_message(1, 1, &e, now);
            }
            // The last 0.2 s on the ground it climbs at 10 m/s to 2 m (a jump with no velocity
            // would be a step of the estimate, and taken out).
            let climbing = (90..100).contains(&k);
            let z = if airborne {
                -2.0
            } else if climbing {
                -0.2 * f64::from(k - 89) as f32
            } else {
                0.0
            };
            let p = MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
                time_boot_ms: t_ms,
                z,
                vz: if climbing { -10.0 } else { 0.0 },
                ..Default::default()
            });
            sh.on_message(1, 1, &p, now);
            let a = MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
                time_boot_ms: t_ms,
                q1: 1.0,
                ..Default::default()
            });
            sh.on_message(1, 1, &a, now);
            let level = nalgebra::UnitQuaternion::identity();
            let c = crate::link::messages::attitude_target((1, 1), t_ms, &level, 0.5);
            sh.on_message(255, 190, &c, now);
        }
        sh
    }

    #[test]
    fn someone_elses_log_runs_the_observer_only_in_the_air() {
        for landed_state in [true, false] {
            let sh = unmarked_flight(landed_state);
            assert_eq!(sh.commands, 200);
            let first = sh.rows.first().map(|r| r.t).unwrap_or(f64::NAN);
            // In the air from 3.0 s by the landed state; without it, from the first sample
            // 0.5 m up in the climb (0.6 m at 2.84 s). Never a sample on the ground.
            let (t, rows, up) = if landed_state {
                (3.0, 100, -1.0)
            } else {
                (2.84, 108, -0.5)
            };
            assert!(
                (first - t).abs() < 1e-9,
                "landed state {landed_state}: first row at {first} s"
            );
            assert_eq!(sh.rows.len(), rows, "landed state {landed_state}");
            assert!(sh.rows.iter().all(|r| r.d < up), "landed state {landed_state}");
        }
    }
}
