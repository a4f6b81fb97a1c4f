//! Vehicle state assembled from telemetry, validated.
//!
//! Convention inside the companion: the wire's own, local NED (x north, y east, z down) and body
//! FRD, quaternions rotating FRD into NED. No conversion is needed at the link, so there is none.
//! Samples that are non-finite, not newer than the last one, or older than `max_age_s` when used
//! are rejected and counted.

use super::clock_restart::{ClockWatch, Verdict, fingerprint};
use mavlink::dialects::ardupilotmega::MavMessage;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

/// What the controller sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Vehicle clock of the attitude sample (s since its boot).
    pub t: f64,
    /// Vehicle clock of the position sample (s): `position` was extrapolated from it.
    pub position_t: f64,
    /// Position (NED, m) extrapolated to `t`.
    pub position: V3,
    /// Velocity (NED, m/s).
    pub velocity: V3,
    /// Attitude (FRD body -> NED).
    pub attitude: UnitQuaternion<f64>,
    /// Body rates (FRD, rad/s).
    pub body_rates: V3,
}

/// Why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    NonFinite,
    OutOfOrder,
    NotUnitQuaternion,
    /// The last sample again, same stamp and same values: not new, and not a fault.
    Repeat,
}

/// Counts of rejected samples, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RejectionCounts {
    pub non_finite: u64,
    pub out_of_order: u64,
    pub not_unit_quaternion: u64,
    pub stale: u64,
    /// Restarts of the vehicle's clock (reboots); the samples that showed one, before it was
    /// confirmed, count as out of order.
    pub clock_restart: u64,
    /// Not rejections: the last sample sent again, same stamp and same values, as an autopilot
    /// answering SET_MESSAGE_INTERVAL at once may do (the bundled simulator does). Ignored.
    pub repeated: u64,
}

#[derive(Debug, Clone, Copy)]
struct Stamped<T> {
    /// Vehicle time (s).
    t: f64,
    /// Local monotonic arrival time (s).
    arrived: f64,
    value: T,
}

/// Builds [`VehicleState`] from ATTITUDE_QUATERNION / ATTITUDE / LOCAL_POSITION_NED / ODOMETRY.
#[derive(Debug, Clone)]
pub struct StateAssembler {
    /// A sample older than this (local clock) is stale.
    pub max_age_s: f64,
    attitude: Option<Stamped<(UnitQuaternion<f64>, V3)>>,
    position: Option<Stamped<(V3, V3)>>,
    pub rejected: RejectionCounts,
    /// ATTITUDE (Euler) counts only until an ATTITUDE_QUATERNION arrives; ODOMETRY only until a
    /// LOCAL_POSITION_NED does.
    seen_quaternion: bool,
    seen_local_position: bool,
    /// The last attitude and position messages' stamps and values as sent, to know a repeat.
    last_attitude_sent: Option<(u32, [f32; 7])>,
    last_position_sent: Option<(u32, [f32; 6])>,
    /// Samples far behind the clock: a reboot's, or a lagging path's copies (`clock_restart`).
    clock: ClockWatch,
    /// A restart of the vehicle's clock confirmed and not yet taken: (from s, to s).
    restart: Option<(f64, f64)>,
    /// The position estimate's steps (NED, m), taken out of every position and given back at
    /// `STEP_GIVE_BACK_M_S`: the companion's frame does not jump when the autopilot's
    /// estimator resets.
    frame_offset: V3,
    /// Steps taken out, and the latest not yet reported: (vehicle s, step NED m).
    pub position_steps: u64,
    step_to_report: Option<(f64, V3)>,
}

/// A position sample that lands farther than this from where the last one's velocity put it
/// (m, plus what `STEP_ACCEL_M_S2` could do over the gap) is a step of the estimate, not motion:
/// an estimator reset or a GNSS glitch's recovery.
pub const STEP_MIN_M: f64 = 0.25;
const STEP_ACCEL_M_S2: f64 = 20.0;
/// Over a longer gap the motion is not known well enough to tell a step from it.
const STEP_MAX_GAP_S: f64 = 0.5;
/// How fast a step taken out is given back (m/s): the estimate after a reset is the
/// autopilot's better one, and the map and fence are in its frame.
pub const STEP_GIVE_BACK_M_S: f64 = 0.25;

fn finite(xs: &[f32]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

fn v3(x: f32, y: f32, z: f32) -> V3 {
    V3::new(f64::from(x), f64::from(y), f64::from(z))
}

impl StateAssembler {
    pub fn new(max_age_s: f64) -> Self {
        StateAssembler {
            max_age_s,
            attitude: None,
            position: None,
            rejected: RejectionCounts::default(),
            seen_quaternion: false,
            seen_local_position: false,
            last_attitude_sent: None,
            last_position_sent: None,
            clock: ClockWatch::default(),
            restart: None,
            frame_offset: V3::zeros(),
            position_steps: 0,
            step_to_report: None,
        }
    }

    /// The latest step of the position estimate taken out (vehicle s, NED m), once.
    pub fn take_position_step(&mut self) -> Option<(f64, V3)> {
        self.step_to_report.take()
    }

    /// The sum of the steps taken out so far (NED, m).
    pub fn frame_offset(&self) -> V3 {
        self.frame_offset
    }

    /// One telemetry message from the autopilot, as the companion uses it (flying or replaying):
    /// ATTITUDE_QUATERNION (ATTITUDE until the first quaternion), LOCAL_POSITION_NED (ODOMETRY
    /// until the first local position). Returns the vehicle time (ms) of an accepted attitude
    /// sample: the moment the control loop runs. Anything else is ignored.
    pub fn on_message(&mut self, m: &MavMessage, now: f64) -> Option<u32> {
        match m {
            MavMessage::ATTITUDE_QUATERNION(a) => {
                let q = [a.q1, a.q2, a.q3, a.q4];
                let r = [a.rollspeed, a.pitchspeed, a.yawspeed];
                // The first quaternion often repeats the sample ATTITUDE just gave (PX4 streams
                // ATTITUDE until it is turned off): it replaces that sample, as the better form
                // of it, without being a new one or an out-of-order rejection.
                let t = f64::from(a.time_boot_ms) * 1e-3;
                let switching = !self.seen_quaternion && self.attitude.is_some_and(|s| s.t == t);
                self.seen_quaternion = true;
                if switching {
                    let euler = self.attitude.take();
                    if self.on_attitude_quaternion(a.time_boot_ms, q, r, now).is_err() {
                        self.attitude = euler;
                    }
                    return None;
                }
                self.on_attitude_quaternion(a.time_boot_ms, q, r, now)
                    .ok()
                    .map(|()| a.time_boot_ms)
            }
            MavMessage::ATTITUDE(a) if !self.seen_quaternion => {
                let e = [a.roll, a.pitch, a.yaw];
                let r = [a.rollspeed, a.pitchspeed, a.yawspeed];
                self.on_attitude_euler(a.time_boot_ms, e, r, now)
                    .ok()
                    .map(|()| a.time_boot_ms)
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                self.seen_local_position = true;
                let _ = self.on_local_position(p.time_boot_ms, [p.x, p.y, p.z], [p.vx, p.vy, p.vz], now);
                None
            }
            MavMessage::ODOMETRY(o) if !self.seen_local_position => {
                let _ = self.on_odometry(o.time_usec, [o.x, o.y, o.z], o.q, [o.vx, o.vy, o.vz], now);
                None
            }
            _ => None,
        }
    }

    fn count(&mut self, r: Rejection) -> Result<(), Rejection> {
        match r {
            Rejection::NonFinite => self.rejected.non_finite += 1,
            Rejection::OutOfOrder => self.rejected.out_of_order += 1,
            Rejection::NotUnitQuaternion => self.rejected.not_unit_quaternion += 1,
            Rejection::Repeat => self.rejected.repeated += 1,
        }
        Err(r)
    }

    /// ATTITUDE_QUATERNION: q = (w, x, y, z), rates FRD.
    pub fn on_attitude_quaternion(
        &mut self,
        time_boot_ms: u32,
        q: [f32; 4],
        rates: [f32; 3],
        now: f64,
    ) -> Result<(), Rejection> {
        if !finite(&q) || !finite(&rates) {
            return self.count(Rejection::NonFinite);
        }
        let sent = (time_boot_ms, [q[0], q[1], q[2], q[3], rates[0], rates[1], rates[2]]);
        if self.last_attitude_sent.replace(sent) == Some(sent) {
            return self.count(Rejection::Repeat);
        }
        let fp = fingerprint(0, time_boot_ms, &sent.1);
        let q = Quaternion::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]), f64::from(q[3]));
        if (q.norm() - 1.0).abs() > 1e-2 {
            return self.count(Rejection::NotUnitQuaternion);
        }
        self.set_attitude(
            time_boot_ms,
            fp,
            UnitQuaternion::from_quaternion(q),
            v3(rates[0], rates[1], rates[2]),
            now,
        )
    }

    /// ATTITUDE: roll, pitch, yaw (rad), rates FRD; used when no quaternion stream is available.
    pub fn on_attitude_euler(
        &mut self,
        time_boot_ms: u32,
        rpy: [f32; 3],
        rates: [f32; 3],
        now: f64,
    ) -> Result<(), Rejection> {
        if !finite(&rpy) || !finite(&rates) {
            return self.count(Rejection::NonFinite);
        }
        // (A repeat decides only which count a same-stamp sample goes to: it is refused either way.)
        let sent = (
            time_boot_ms,
            [rpy[0], rpy[1], rpy[2], 0.0, rates[0], rates[1], rates[2]],
        );
        if self.last_attitude_sent.replace(sent) == Some(sent) {
            return self.count(Rejection::Repeat);
        }
        let fp = fingerprint(0, time_boot_ms, &sent.1);
        let q = UnitQuaternion::from_euler_angles(f64::from(rpy[0]), f64::from(rpy[1]), f64::from(rpy[2]));
        self.set_attitude(time_boot_ms, fp, q, v3(rates[0], rates[1], rates[2]), now)
    }

    /// The latest vehicle time accepted on either stream (s).
    fn latest(&self) -> Option<f64> {
        match (self.attitude.map(|a| a.t), self.position.map(|p| p.t)) {
            (Some(a), Some(p)) => Some(a.max(p)),
            (a, p) => a.or(p),
        }
    }

    /// Whether a sample at `t` (s) of `stream`, identified by `fp`, may be taken after `last` on
    /// that stream: newer, or the confirmation of a restarted clock (the state then starts
    /// again). A copy of a sample already taken, far behind, is a repeat (`clock_restart`).
    fn in_order(&mut self, t: f64, last: Option<f64>, stream: usize, fp: u64) -> Result<(), Rejection> {
        let latest = self.latest();
        match self.clock.judge(t, latest, stream, fp) {
            Verdict::Copy => return self.count(Rejection::Repeat),
            Verdict::Behind => return self.count(Rejection::OutOfOrder),
            Verdict::Restart => {
                self.rejected.clock_restart += 1;
                self.restart = Some((latest.unwrap_or(0.0), t));
                self.attitude = None;
                self.position = None;
            }
            Verdict::OnClock => {
                if last.is_some_and(|l| t <= l) {
                    return self.count(Rejection::OutOfOrder);
                }
            }
        }
        self.clock.taken(t, fp);
        Ok(())
    }

    /// A restart of the vehicle's clock seen since the last call: (from, to) vehicle s.
    pub fn take_clock_restart(&mut self) -> Option<(f64, f64)> {
        self.restart.take()
    }

    fn set_attitude(
        &mut self,
        time_boot_ms: u32,
        fp: u64,
        q: UnitQuaternion<f64>,
        rates: V3,
        now: f64,
    ) -> Result<(), Rejection> {
        let t = f64::from(time_boot_ms) * 1e-3;
        self.in_order(t, self.attitude.map(|a| a.t), 0, fp)?;
        self.attitude = Some(Stamped {
            t,
            arrived: now,
            value: (q, rates),
        });
        Ok(())
    }

    /// LOCAL_POSITION_NED: position (m) and velocity (m/s), local NED.
    pub fn on_local_position(
        &mut self,
        time_boot_ms: u32,
        p: [f32; 3],
        v: [f32; 3],
        now: f64,
    ) -> Result<(), Rejection> {
        if !finite(&p) || !finite(&v) {
            return self.count(Rejection::NonFinite);
        }
        let sent = (time_boot_ms, [p[0], p[1], p[2], v[0], v[1], v[2]]);
        if self.last_position_sent.replace(sent) == Some(sent) {
            return self.count(Rejection::Repeat);
        }
        let t = f64::from(time_boot_ms) * 1e-3;
        self.in_order(t, self.position.map(|p| p.t), 1, fingerprint(1, time_boot_ms, &sent.1))?;
        if let Some(last) = self.position {
            // The step taken out is given back slowly: the vehicle moves to where the
            // autopilot's new estimate says it should be, at a walking pace, not in one jump.
            let give_back = STEP_GIVE_BACK_M_S * (t - last.t).max(0.0);
            let n = self.frame_offset.norm();
            self.frame_offset *= if n > give_back { 1.0 - give_back / n } else { 0.0 };
        }
        let mut pos = v3(p[0], p[1], p[2]) - self.frame_offset;
        if let Some(last) = self.position {
            let gap = t - last.t;
            let expected = last.value.0 + last.value.1 * gap;
            let jump = pos - expected;
            if gap > 0.0 && gap <= STEP_MAX_GAP_S && jump.norm() > STEP_MIN_M + 0.5 * STEP_ACCEL_M_S2 * gap * gap {
                self.frame_offset += jump;
                pos -= jump;
                self.position_steps += 1;
                self.step_to_report = Some((t, jump));
            }
        }
        self.position = Some(Stamped {
            t,
            arrived: now,
            value: (pos, v3(v[0], v[1], v[2])),
        });
        Ok(())
    }

    /// ODOMETRY in MAV_FRAME_LOCAL_NED with body-frame (FRD) velocity, as PX4 publishes it.
    pub fn on_odometry(
        &mut self,
        time_usec: u64,
        p: [f32; 3],
        q: [f32; 4],
        v_body: [f32; 3],
        now: f64,
    ) -> Result<(), Rejection> {
        if !finite(&p) || !finite(&q) || !finite(&v_body) {
            return self.count(Rejection::NonFinite);
        }
        let qq = Quaternion::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]), f64::from(q[3]));
        if (qq.norm() - 1.0).abs() > 1e-2 {
            return self.count(Rejection::NotUnitQuaternion);
        }
        let v = UnitQuaternion::from_quaternion(qq) * v3(v_body[0], v_body[1], v_body[2]);
        let ms = (time_usec / 1000).min(u64::from(u32::MAX)) as u32;
        self.on_local_position(ms, p, [v.x as f32, v.y as f32, v.z as f32], now)
    }

    /// True when both attitude and position are present and fresh at local time `now`.
    pub fn fresh(&self, now: f64) -> bool {
        self.fresh_within(now, self.max_age_s)
    }

    /// True when both attitude and position are present and no older than `age_s` at `now`.
    pub fn fresh_within(&self, now: f64, age_s: f64) -> bool {
        matches!((self.attitude, self.position), (Some(a), Some(p)) if now - a.arrived <= age_s && now - p.arrived <= age_s)
    }

    /// The state at the latest attitude sample, position extrapolated to it; None (counted as stale
    /// when samples exist) if anything is missing or too old.
    pub fn current(&mut self, now: f64) -> Option<VehicleState> {
        let (a, p) = (self.attitude?, self.position?);
        // Stale on the local clock, or attitude and position from different moments of the vehicle's.
        if !self.fresh(now) || (a.t - p.t).abs() > self.max_age_s {
            self.rejected.stale += 1;
            return None;
        }
        let dt = a.t - p.t;
        let (pos, vel) = p.value;
        Some(VehicleState {
            t: a.t,
            position_t: p.t,
            position: pos + vel * dt,
            velocity: vel,
            attitude: a.value.0,
            body_rates: a.value.1,
        })
    }

    /// Forget everything (after a reconnect the vehicle clock may have restarted).
    pub fn reset(&mut self) {
        self.attitude = None;
        self.position = None;
        self.clock.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assembles_and_rejects() {
        let mut s = StateAssembler::new(0.3);
        assert!(s.current(0.0).is_none());
        s.on_local_position(1000, [1.0, 2.0, -3.0], [1.0, 0.0, 0.0], 0.0)
            .unwrap();
        s.on_attitude_quaternion(1010, [1.0, 0.0, 0.0, 0.0], [0.0; 3], 0.01)
            .unwrap();
        let st = s.current(0.02).unwrap();
        assert!((st.position - V3::new(1.01, 2.0, -3.0)).norm() < 1e-6);
        assert_eq!(
            s.on_attitude_quaternion(1005, [1.0, 0.0, 0.0, 0.0], [0.0; 3], 0.03),
            Err(Rejection::OutOfOrder)
        );
        assert_eq!(
            s.on_local_position(1020, [f32::NAN, 0.0, 0.0], [0.0; 3], 0.03),
            Err(Rejection::NonFinite)
        );
        assert_eq!(
            s.on_attitude_quaternion(1030, [0.5, 0.0, 0.0, 0.0], [0.0; 3], 0.03),
            Err(Rejection::NotUnitQuaternion)
        );
        assert!(s.current(0.5).is_none(), "stale after 0.3 s");
        assert_eq!(
            s.rejected,
            RejectionCounts {
                non_finite: 1,
                out_of_order: 1,
                not_unit_quaternion: 1,
                stale: 1,
                clock_restart: 0,
                repeated: 0,
            }
        );
    }

    #[test]
    fn the_first_quaternion_takes_the_place_of_the_same_sample_from_attitude() {
        use mavlink::dialects::ardupilotmega as apm;
        let mut s = StateAssembler::new(0.3);
        let euler = |ms| {
            MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
                time_boot_ms: ms,
                yaw: 1.0,
                ..Default::default()
            })
        };
        let quaternion = |ms| {
            MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
                time_boot_ms: ms,
                q1: 1.0,
                ..Default::default()
            })
        };
        assert_eq!(s.on_message(&euler(1000), 0.0), Some(1000));
        // The same instant as a quaternion: no new sample, no rejection, the quaternion's value.
        assert_eq!(s.on_message(&quaternion(1000), 0.0), None);
        assert_eq!(s.rejected, RejectionCounts::default());
        assert_eq!(s.attitude.map(|a| a.value.0), Some(UnitQuaternion::identity()));
        // From then on ATTITUDE is ignored. The same quaternion again is a repeat, not a
        // rejection; another value at the same instant is out of order.
        assert_eq!(s.on_message(&euler(1010), 0.01), None);
        assert_eq!(s.on_message(&quaternion(1010), 0.01), Some(1010));
        assert_eq!(s.on_message(&quaternion(1010), 0.01), None);
        assert_eq!((s.rejected.out_of_order, s.rejected.repeated), (0, 1));
        let other = MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
            time_boot_ms: 1010,
            q1: 0.0,
            q2: 1.0,
            ..Default::default()
        });
        assert_eq!(s.on_message(&other, 0.01), None);
        assert_eq!((s.rejected.out_of_order, s.rejected.repeated), (1, 1));
    }

    #[test]
    fn a_clock_that_starts_again_is_a_restart_once_confirmed_and_a_late_datagram_is_not() {
        let mut s = StateAssembler::new(0.3);
        let q = [1.0, 0.0, 0.0, 0.0];
        for k in 0..100u32 {
            let ms = 60_000 + 10 * k;
            s.on_attitude_quaternion(ms, q, [0.0; 3], 0.0).unwrap();
            s.on_local_position(ms, [0.0; 3], [0.0; 3], 0.0).unwrap();
        }
        // One datagram from a second ago: out of order, no restart.
        assert_eq!(
            s.on_attitude_quaternion(59_500, q, [0.0; 3], 0.0),
            Err(Rejection::OutOfOrder)
        );
        // A single stray one from long ago does not restart the clock either.
        assert!(s.on_attitude_quaternion(1_000, q, [0.0; 3], 0.0).is_err());
        assert!(s.on_attitude_quaternion(61_000, q, [0.0; 3], 0.0).is_ok());
        assert!(s.take_clock_restart().is_none());
        // Old samples repeated (a replay, a stuck sender) are not a clock running on.
        for _ in 0..10 {
            let _ = s.on_local_position(1, [0.0; 3], [0.0; 3], 0.0);
        }
        assert!(s.take_clock_restart().is_none());
        assert!(s.on_attitude_quaternion(61_010, q, [0.0; 3], 0.0).is_ok());
        // The autopilot rebooted: its clock starts near zero and runs on, both streams.
        let mut taken = Vec::new();
        for k in 0..5u32 {
            let ms = 800 + 10 * k;
            taken.push(s.on_attitude_quaternion(ms, q, [0.0; 3], 0.0).is_ok());
            let _ = s.on_local_position(ms, [0.0; 3], [0.0; 3], 0.0);
        }
        assert_eq!(
            taken,
            [false, false, true, true, true],
            "confirmed on the fifth in a row"
        );
        let (from, to) = s.take_clock_restart().expect("a restart");
        assert!(
            (from - 61.01).abs() < 1e-9 && (to - 0.82).abs() < 1e-9,
            "{from} -> {to}"
        );
        assert!(s.take_clock_restart().is_none(), "reported once");
        assert_eq!(s.rejected.clock_restart, 1, "{:?}", s.rejected);
        assert!(s.current(0.0).is_some(), "the state runs on the new clock");
    }

    #[test]
    fn a_step_of_the_estimate_is_taken_out_and_motion_is_not() {
        let mut a = StateAssembler::new(0.5);
        // 2 m/s north at 30 Hz, then the estimate jumps 1.5 m north, 1 m east at sample 10.
        let mut last = V3::zeros();
        for k in 0..20u32 {
            let t_ms = 1000 + k * 33;
            let x = 2.0 * f64::from(k) * 0.033 + if k >= 10 { 1.5 } else { 0.0 };
            let y = if k >= 10 { 1.0 } else { 0.0 };
            a.on_local_position(t_ms, [x as f32, y as f32, -2.0], [2.0, 0.0, 0.0], 1.0)
                .unwrap();
            let p = a.position.unwrap().value.0;
            if k > 0 {
                // 6.6 cm a sample of motion; after the step, 8 mm of it given back a sample.
                let d = p - last;
                assert!(
                    (d.norm() - 0.066).abs() < 0.01 && d.y.abs() < 0.006,
                    "sample {k}: {d:?}"
                );
            }
            last = p;
        }
        assert_eq!(a.position_steps, 1);
        let (t, step) = a.take_position_step().unwrap();
        assert!(
            (t - 1.33).abs() < 1e-9 && (step - V3::new(1.5, 1.0, 0.0)).norm() < 1e-3,
            "{t} {step:?}"
        );
        assert_eq!(a.take_position_step(), None);
        // 9 samples of 33 ms after it, 0.07 m of the 1.8 m given back.
        assert!((a.frame_offset().norm() - (1.5f64.hypot(1.0) - 9.0 * 0.033 * STEP_GIVE_BACK_M_S)).abs() < 1e-3);
        // A hard manoeuvre the velocity reports is no step: 10 m/s in 33 ms, under 20 m/s^2.
        let mut b = StateAssembler::new(0.5);
        b.on_local_position(1000, [0.0, 0.0, -2.0], [0.0, 0.0, 0.0], 1.0)
            .unwrap();
        b.on_local_position(1033, [0.01, 0.0, -2.0], [0.6, 0.0, 0.0], 1.0)
            .unwrap();
        b.on_local_position(1066, [0.04, 0.0, -2.0], [1.2, 0.0, 0.0], 1.0)
            .unwrap();
        assert_eq!(b.position_steps, 0);
        // After a gap too long to tell motion from a step, nothing is taken out.
        b.on_local_position(2066, [3.0, 0.0, -2.0], [1.2, 0.0, 0.0], 1.0)
            .unwrap();
        assert_eq!(b.position_steps, 0);
    }
}
