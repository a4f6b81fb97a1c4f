//! What `identify` takes from a recorded flight: at every position sample of the autopilot, its
//! velocity, the latest attitude, the normalised thrust applied then, and whether the vehicle
//! was flying free (in the air, a metre or more above the ground it started from, the thrust
//! off its limits). The state goes through the companion's own `StateAssembler` (the same
//! rejections). The thrust is the companion's SET_ATTITUDE_TARGET when the log has it at a
//! control rate (each carries the vehicle time of the sample it answers), else the autopilot's
//! ATTITUDE_TARGET, which PX4 and ArduPilot stream in their own modes too. Pure: bytes in,
//! samples out.

use crate::estimation::identify::FlightSample;
use crate::estimation::state::{RejectionCounts, StateAssembler};
use crate::link::tlog::{self, TlogCounts};
use mavlink::dialects::ardupilotmega::{MavAutopilot, MavLandedState, MavMessage};

/// Below this rate (Hz) a stream is a ground station's, too slow for the fit.
pub const MIN_RATE_HZ: f64 = 10.0;
/// The vehicle counts as clear of the ground this high above where it was first seen (m).
const CLEAR_OF_GROUND_M: f64 = 1.0;

/// Where the thrust came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrustSource {
    /// The companion's SET_ATTITUDE_TARGET.
    Commands,
    /// The autopilot's ATTITUDE_TARGET.
    AutopilotTargets,
}

type State = (f64, nalgebra::Vector3<f64>, nalgebra::UnitQuaternion<f64>, f64);

/// What the log held, and the samples it gives.
#[derive(Debug, Clone)]
pub struct FlightLog {
    /// (vehicle time s, velocity, attitude, NED z) at each position sample.
    states: Vec<State>,
    /// The autopilot's landed states, at the vehicle time last seen.
    landed: Vec<(f64, MavLandedState)>,
    /// The thrust given (vehicle time s, normalised), in time order.
    thrust: Vec<(f64, f64)>,
    /// The ground's NED z, when the flight started on it.
    ground_z: Option<f64>,
    pub thrust_source: ThrustSource,
    /// The autopilot's own hover parameter, when the log carries it (MPC_THR_HOVER,
    /// MOT_THST_HOVER).
    pub hover_param: Option<f64>,
    /// Stream rates on the vehicle's clock (Hz).
    pub position_hz: f64,
    pub attitude_hz: f64,
    pub thrust_hz: f64,
    pub rejected: RejectionCounts,
    pub tlog: TlogCounts,
}

/// The flight's samples in `data` (a tlog); the error says, in one line, why it has none to fit.
pub fn read(data: &[u8]) -> Result<FlightLog, String> {
    let mut r = Reader::default();
    let counts = tlog::read(data, |e| {
        r.on(
            e.header.system_id,
            e.header.component_id,
            &e.msg,
            e.unix_us as f64 * 1e-6,
        )
    });
    if counts.messages == 0 {
        return Err(format!(
            "no MAVLink message in it ({} losses of sync): not a tlog",
            counts.bad_frames
        ));
    }
    r.finish(counts)
}

impl FlightLog {
    /// One sample per position sample, the thrust taken `delay_s` after it was given (the link,
    /// the autopilot and the motors delay it; `identify` fits the delay).
    pub fn samples(&self, delay_s: f64) -> Vec<FlightSample> {
        let thrust = &self.thrust;
        let mut samples = Vec::with_capacity(self.states.len());
        let (mut k, mut l) = (0usize, 0usize);
        let mut landed = None;
        for &(t, v, q, z) in &self.states {
            // The thrust acts `delay_s` after it was given.
            while k < thrust.len() && thrust[k].0 + delay_s <= t {
                k += 1;
            }
            while l < self.landed.len() && self.landed[l].0 <= t {
                landed = Some(self.landed[l].1);
                l += 1;
            }
            // The thrust in force at t: the last one given, if it is recent.
            let u = (k > 0 && t - thrust[k - 1].0 - delay_s <= 0.1).then(|| thrust[k - 1].1);
            let in_air = !matches!(
                landed,
                Some(
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                        | MavLandedState::MAV_LANDED_STATE_TAKEOFF
                        | MavLandedState::MAV_LANDED_STATE_LANDING
                )
            );
            let clear = self.ground_z.is_none_or(|g| z < g - CLEAR_OF_GROUND_M);
            let usable = u.is_some_and(|u| u > 0.02 && u < 0.98) && in_air && clear;
            samples.push(FlightSample {
                t,
                velocity: v,
                attitude: q,
                thrust: u.unwrap_or(0.0),
                usable,
            });
        }
        samples
    }
}

#[derive(Default)]
struct Reader {
    asm: Option<StateAssembler>,
    /// (system, component) of the autopilot: the first HEARTBEAT of an autopilot. The companion
    /// shares its system id (component 191), so the component tells them apart.
    autopilot: Option<(u32, u8)>,
    /// (vehicle time s, velocity, attitude, NED z) at each accepted position sample.
    states: Vec<State>,
    last_position_t: Option<f64>,
    attitude_times: Vec<f64>,
    commands: Vec<(f64, f64)>,
    targets: Vec<(f64, f64)>,
    /// Landed states from EXTENDED_SYS_STATE, at the vehicle time last seen.
    landed: Vec<(f64, MavLandedState)>,
    last_vehicle_t: f64,
    hover_param: Option<f64>,
}

fn finite_thrust(t: f32) -> Option<f64> {
    (t.is_finite() && (0.0..=1.0).contains(&t)).then_some(f64::from(t))
}

impl Reader {
    fn on(&mut self, sys: u32, comp: u8, msg: &MavMessage, now: f64) {
        if let MavMessage::HEARTBEAT(h) = msg {
            if self.autopilot.is_none() && h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                self.autopilot = Some((sys, comp));
            }
            return;
        }
        let from_autopilot = self.autopilot.is_none_or(|a| a == (sys, comp));
        match msg {
            MavMessage::SET_ATTITUDE_TARGET(c) if !from_autopilot || self.autopilot.is_none() => {
                if let Some(u) = finite_thrust(c.thrust) {
                    self.commands.push((f64::from(c.time_boot_ms) * 1e-3, u));
                }
            }
            MavMessage::ATTITUDE_TARGET(a) if from_autopilot => {
                if let Some(u) = finite_thrust(a.thrust) {
                    self.targets.push((f64::from(a.time_boot_ms) * 1e-3, u));
                }
            }
            MavMessage::EXTENDED_SYS_STATE(e) if from_autopilot => {
                self.landed.push((self.last_vehicle_t, e.landed_state))
            }
            MavMessage::PARAM_VALUE(p) => {
                if let Some(h) = crate::link::messages::hover_throttle_param(p) {
                    self.hover_param = Some(h);
                }
            }
            MavMessage::ATTITUDE_QUATERNION(_)
            | MavMessage::ATTITUDE(_)
            | MavMessage::LOCAL_POSITION_NED(_)
            | MavMessage::ODOMETRY(_)
                if from_autopilot =>
            {
                // Staleness is the live loop's business: in a log every sample is on time.
                let asm = self.asm.get_or_insert_with(|| StateAssembler::new(f64::INFINITY));
                if let Some(ms) = asm.on_message(msg, now) {
                    self.attitude_times.push(f64::from(ms) * 1e-3);
                }
                let Some(s) = asm.current(now) else { return };
                self.last_vehicle_t = self.last_vehicle_t.max(s.t);
                if self.last_position_t != Some(s.position_t) {
                    self.last_position_t = Some(s.position_t);
                    let z = s.position.z - s.velocity.z * (s.t - s.position_t);
                    self.states.push((s.position_t, s.velocity, s.attitude, z));
                }
            }
            _ => {}
        }
    }

    fn finish(mut self, tlog: TlogCounts) -> Result<FlightLog, String> {
        let rate = |ts: &[f64]| match (ts.first(), ts.last()) {
            (Some(a), Some(b)) if b > a => (ts.len() - 1) as f64 / (b - a),
            _ => 0.0,
        };
        let position_hz = rate(&self.states.iter().map(|s| s.0).collect::<Vec<_>>());
        let attitude_hz = rate(&self.attitude_times);
        if self.states.is_empty() {
            return Err(
                "no local position with an attitude (LOCAL_POSITION_NED or ODOMETRY, and ATTITUDE_QUATERNION or ATTITUDE): a ground-station log, or no vehicle in it"
                    .into(),
            );
        }
        for (what, hz) in [
            ("position (LOCAL_POSITION_NED)", position_hz),
            ("attitude", attitude_hz),
        ] {
            if hz < MIN_RATE_HZ {
                return Err(format!(
                    "{what} at {hz:.1} Hz: a ground station's rate; identify needs {MIN_RATE_HZ:.0} Hz or more (record on the companion's link)"
                ));
            }
        }
        self.commands.sort_by(|a, b| a.0.total_cmp(&b.0));
        self.targets.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (thrust, thrust_source) = if rate(&self.commands.iter().map(|c| c.0).collect::<Vec<_>>()) >= MIN_RATE_HZ {
            (std::mem::take(&mut self.commands), ThrustSource::Commands)
        } else if rate(&self.targets.iter().map(|c| c.0).collect::<Vec<_>>()) >= MIN_RATE_HZ {
            (std::mem::take(&mut self.targets), ThrustSource::AutopilotTargets)
        } else {
            return Err(format!(
                "no thrust at {MIN_RATE_HZ:.0} Hz or more ({} SET_ATTITUDE_TARGET, {} ATTITUDE_TARGET): identify needs the thrust the vehicle was given",
                self.commands.len(),
                self.targets.len()
            ));
        };
        let thrust_hz = rate(&thrust.iter().map(|c| c.0).collect::<Vec<_>>());
        let ground_z = self.ground_z();
        Ok(FlightLog {
            states: self.states,
            landed: self.landed,
            thrust,
            ground_z,
            thrust_source,
            hover_param: self.hover_param,
            position_hz,
            attitude_hz,
            thrust_hz,
            rejected: self.asm.map(|a| a.rejected).unwrap_or_default(),
            tlog,
        })
    }

    /// The ground's height (NED z, m): where the vehicle was first seen, unless the autopilot
    /// said it was already in the air then (a start in flight: no ground known).
    fn ground_z(&self) -> Option<f64> {
        let first_t = self.states.first()?.0;
        let airborne_at_start = self
            .landed
            .iter()
            .take_while(|l| l.0 <= first_t + 1.0)
            .any(|l| l.1 == MavLandedState::MAV_LANDED_STATE_IN_AIR);
        (!airborne_at_start).then(|| self.states[0].3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega as apm;
    use mavlink::{MavHeader, MavlinkVersion};

    /// A log of `seconds` from an autopilot at `hz`: heartbeat, position, attitude, and the
    /// companion's thrust commands (component 191) at `thrust_hz`.
    fn log(seconds: u32, hz: u32, thrust_hz: u32) -> Vec<u8> {
        let mut data = Vec::new();
        let mut put = |t_ms: u32, comp: u8, msg: MavMessage| {
            let h = MavHeader {
                system_id: 1,
                component_id: comp,
                sequence: 0,
            };
            data.extend_from_slice(&(u64::from(t_ms) * 1000).to_be_bytes());
            data.extend(tlog::encode(h, &msg, MavlinkVersion::V2));
        };
        let hb = apm::HEARTBEAT_DATA {
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            ..Default::default()
        };
        put(0, 1, MavMessage::HEARTBEAT(hb));
        // Already in the air (a start in flight): no ground is known, so every sample is clear.
        let in_air = apm::EXTENDED_SYS_STATE_DATA {
            landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
            ..Default::default()
        };
        put(0, 1, MavMessage::EXTENDED_SYS_STATE(in_air));
        for t_ms in (0..seconds * 1000).step_by(10) {
            if t_ms % (1000 / hz) == 0 {
                let p = apm::LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t_ms,
                    z: -3.0,
                    ..Default::default()
                };
                put(t_ms, 1, MavMessage::LOCAL_POSITION_NED(p));
                let q = apm::ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: t_ms,
                    q1: 1.0,
                    ..Default::default()
                };
                put(t_ms, 1, MavMessage::ATTITUDE_QUATERNION(q));
            }
            if thrust_hz > 0 && t_ms % (1000 / thrust_hz) == 0 {
                let level = nalgebra::UnitQuaternion::identity();
                put(
                    t_ms,
                    191,
                    crate::link::messages::attitude_target((1, 1), t_ms, &level, 0.5),
                );
            }
        }
        data
    }

    #[test]
    fn ground_station_rates_and_no_thrust_are_refused_naming_why() {
        let e = read(&log(20, 2, 50)).unwrap_err();
        assert!(e.contains("2.0 Hz") && e.contains("ground station"), "{e}");
        let e = read(&log(20, 50, 0)).unwrap_err();
        assert!(e.contains("no thrust"), "{e}");
        let e = read(b"not a log").unwrap_err();
        assert!(e.contains("not a tlog"), "{e}");
    }

    #[test]
    fn the_companions_commands_give_the_thrust_after_the_delay() {
        let l = read(&log(20, 50, 50)).expect("a log");
        assert_eq!(l.thrust_source, ThrustSource::Commands);
        assert!((l.position_hz - 50.0).abs() < 0.1 && (l.thrust_hz - 50.0).abs() < 0.1);
        let s = l.samples(0.05);
        // The first 50 ms have no thrust acting yet; every later sample has the one given.
        assert!(!s[0].usable && !s[2].usable);
        assert!(s[3..].iter().all(|x| x.usable && x.thrust == 0.5), "{:?}", &s[..5]);
    }
}
