//! The telemetry the companion asks for, once per link (re)connection, and what it actually gets.
//!
//! Asked: ATTITUDE_QUATERNION and LOCAL_POSITION_NED at the rates the link allows (`budget`),
//! EXTENDED_SYS_STATE at 5 Hz, and "off" for the heavy streams it never reads (on its own link
//! only: PX4 and ArduPilot keep stream rates per link, so a ground station keeps them).
//! If an essential stream has not arrived 3 s after the request, its fallback is asked once
//! (ATTITUDE for the attitude, ODOMETRY for the position). Nothing is asked again after that: an
//! autopilot that refuses a stream (ArduCopter has no ODOMETRY) is not asked for the whole
//! flight. What arrives is counted on the vehicle clock and reported as rates. Pure.

use crate::link::budget::StreamRates;
use mavlink::MessageData;
use mavlink::dialects::ardupilotmega as apm;
use std::collections::BTreeMap;

pub const ATTITUDE: u32 = 30;
pub const ATTITUDE_QUATERNION: u32 = 31;
pub const LOCAL_POSITION_NED: u32 = 32;
pub const ODOMETRY: u32 = 331;
pub const EXTENDED_SYS_STATE: u32 = 245;
pub const ESTIMATOR_STATUS: u32 = 230;
pub const EKF_STATUS_REPORT: u32 = 193;
/// The rate the estimator's health is asked at (Hz).
const HEALTH_HZ: f64 = 2.0;
/// Streams the companion does not read, turned off on its link: ATTITUDE (Euler; the quaternion
/// is used), GLOBAL_POSITION_INT (PX4 sends it at 50 Hz on its onboard link), HIGHRES_IMU,
/// ODOMETRY. Each costs a datagram, a wake-up and a decode: at 100 Hz they were half of the
/// companion's CPU. The ground station's link keeps its own. A fallback that asks for one of
/// them turns it back on.
pub const UNUSED: [u32; 4] = [ATTITUDE, 33, 105, ODOMETRY];
/// PX4's onboard link also streams, unread here (measured on PX4 SITL main 2b79738a, Hz): GPS_RAW_INT
/// 8, and at 10 each VFR_HUD, ALTITUDE, DISTANCE_SENSOR, POSITION_TARGET_LOCAL_NED, SERVO_OUTPUT_RAW
/// and TIMESYNC (no time sync is needed: the companion works on the vehicle's stamps). About 2.9
/// kB/s with their headers, half of a 57600-baud radio: turned off on PX4 too.
pub const PX4_UNUSED: [u32; 7] = [
    apm::GPS_RAW_INT_DATA::ID,
    apm::VFR_HUD_DATA::ID,
    apm::ALTITUDE_DATA::ID,
    apm::DISTANCE_SENSOR_DATA::ID,
    apm::POSITION_TARGET_LOCAL_NED_DATA::ID,
    apm::SERVO_OUTPUT_RAW_DATA::ID,
    apm::TIMESYNC_DATA::ID,
];
/// ATTITUDE_TARGET, what the autopilot applies: off too, but kept (20 Hz) when the flight is
/// recorded, for `replay`'s comparison of commanded and applied (not on a limited link).
const ATTITUDE_TARGET: u32 = 83;
/// Without any attitude this long after the request, ATTITUDE is asked for instead.
const ATTITUDE_FALLBACK_AFTER_S: f64 = 3.0;
/// Without any position this long, ODOMETRY is asked for. Longer: an autopilot sends no local
/// position at all until its estimator has an origin, which is no reason to change streams.
const POSITION_FALLBACK_AFTER_S: f64 = 15.0;
/// A request that did not take effect is asked again, checked over windows this long (from
/// `CHECK_FROM_S` after the request), at most `MAX_REASKS` times. A SET_MESSAGE_INTERVAL lost on
/// a lossy radio would otherwise leave the autopilot's defaults, which on PX4's onboard link are
/// 50 Hz of attitude and 30 Hz of position, and 50 Hz of GLOBAL_POSITION_INT left on.
const CHECK_FROM_S: f64 = 0.5;
const REASK_WINDOW_S: f64 = 2.0;
const MAX_REASKS: u32 = 3;
/// Below this share of the asked rate a stream that arrives is asked again.
const RATE_TAKEN: f64 = 0.7;

/// MAVLink names of the ids counted.
pub fn name(id: u32) -> &'static str {
    match id {
        ATTITUDE => "ATTITUDE",
        ATTITUDE_QUATERNION => "ATTITUDE_QUATERNION",
        LOCAL_POSITION_NED => "LOCAL_POSITION_NED",
        ODOMETRY => "ODOMETRY",
        EXTENDED_SYS_STATE => "EXTENDED_SYS_STATE",
        33 => "GLOBAL_POSITION_INT",
        83 => "ATTITUDE_TARGET",
        105 => "HIGHRES_IMU",
        _ => "other",
    }
}

/// Per message id: how many arrived, and the vehicle time of the last (s).
type Counts = BTreeMap<u32, (u64, f64)>;

#[derive(Debug, Clone)]
pub struct StreamWatch {
    rates: StreamRates,
    requested_at: Option<f64>,
    fallbacks_asked: (bool, bool),
    /// Keep ATTITUDE_TARGET on (a recorded flight).
    attitude_target: bool,
    /// Per id: count, first and last vehicle time (s).
    seen: BTreeMap<u32, (u64, f64, f64)>,
    /// What was asked (Hz; negative: off), by id.
    asked: BTreeMap<u32, f64>,
    /// Start of the current check window: local time, and per id the count and last vehicle
    /// time then.
    window: Option<(f64, Counts)>,
    reasks: u32,
}

impl StreamWatch {
    pub fn new(rates: StreamRates) -> Self {
        StreamWatch {
            rates,
            requested_at: None,
            fallbacks_asked: (false, false),
            attitude_target: false,
            seen: BTreeMap::new(),
            asked: BTreeMap::new(),
            window: None,
            reasks: 0,
        }
    }

    /// Keep ATTITUDE_TARGET streaming (for a recorded flight), unless the link is limited.
    pub fn with_attitude_target(mut self, keep: bool) -> Self {
        self.attitude_target = keep;
        self
    }

    pub fn rates(&self) -> &StreamRates {
        &self.rates
    }

    /// The requests for a fresh connection: (message id, Hz; a negative rate turns it off).
    /// `px4`: PX4 or not known yet; false for ArduCopter, which streams no ODOMETRY (turning it
    /// off is DENIED) and none of `PX4_UNUSED` by default.
    pub fn on_connect(&mut self, now: f64, px4: bool) -> Vec<(u32, f64)> {
        self.requested_at = Some(now);
        self.fallbacks_asked = (false, false);
        let mut out = vec![
            (ATTITUDE_QUATERNION, self.rates.attitude_hz),
            (LOCAL_POSITION_NED, self.rates.position_hz),
            (EXTENDED_SYS_STATE, 5.0),
        ];
        // The estimator's health (`estimator_health`), faster than PX4's 0.5 Hz default.
        out.push((if px4 { ESTIMATOR_STATUS } else { EKF_STATUS_REPORT }, HEALTH_HZ));
        let off = UNUSED.iter().filter(|&&id| px4 || id != ODOMETRY);
        out.extend(off.map(|&id| (id, -1.0)));
        if px4 {
            out.extend(PX4_UNUSED.iter().map(|&id| (id, -1.0)));
        }
        if !self.attitude_target || self.rates.link_bytes_per_s.is_some() {
            out.push((ATTITUDE_TARGET, -1.0));
        }
        self.asked = out.iter().copied().collect();
        self.window = None;
        self.reasks = 0;
        out
    }

    /// A message of `id` arrived at vehicle time `t`.
    pub fn on_message(&mut self, id: u32, t: f64) {
        if matches!(
            id,
            ATTITUDE | ATTITUDE_QUATERNION | LOCAL_POSITION_NED | ODOMETRY | EXTENDED_SYS_STATE | 33 | 83 | 105
        ) {
            let e = self.seen.entry(id).or_insert((0, t, t));
            e.0 += 1;
            e.2 = t;
        }
    }

    /// Fallback requests, once each, for essentials still missing after the request (local
    /// clock, s).
    pub fn follow_up(&mut self, now: f64) -> Vec<(u32, f64)> {
        let Some(at) = self.requested_at else { return Vec::new() };
        let has = |ids: &[u32]| ids.iter().any(|id| self.seen.contains_key(id));
        let mut out = Vec::new();
        if !self.fallbacks_asked.0 && now - at >= ATTITUDE_FALLBACK_AFTER_S {
            self.fallbacks_asked.0 = true;
            if !has(&[ATTITUDE_QUATERNION]) {
                out.push((ATTITUDE, self.rates.attitude_hz));
            }
        }
        if !self.fallbacks_asked.1 && now - at >= POSITION_FALLBACK_AFTER_S {
            self.fallbacks_asked.1 = true;
            if !has(&[LOCAL_POSITION_NED, ODOMETRY]) {
                out.push((ODOMETRY, self.rates.position_hz));
            }
        }
        for &(id, hz) in &out {
            self.asked.insert(id, hz);
        }
        out
    }

    /// `follow_up` and `not_taken` together, each request with why it is sent.
    pub fn follow_ups(&mut self, now: f64) -> Vec<(u32, f64, &'static str)> {
        let mut out: Vec<_> = self
            .follow_up(now)
            .into_iter()
            .map(|(id, hz)| (id, hz, "fallback"))
            .collect();
        let again = self.not_taken(now).into_iter();
        out.extend(again.map(|(id, hz)| (id, hz, "the request did not take: asked again")));
        out
    }

    /// Requests to send again (local clock, s): streams asked off that still arrive, and
    /// streams asked on that arrive slower than asked (one that does not arrive at all is the
    /// fallbacks' business).
    pub fn not_taken(&mut self, now: f64) -> Vec<(u32, f64)> {
        if self.requested_at.is_none_or(|at| now - at < CHECK_FROM_S) {
            return Vec::new();
        }
        let Some((t0, before)) = &self.window else {
            self.window = Some((now, self.snapshot()));
            return Vec::new();
        };
        if now - t0 < REASK_WINDOW_S || self.reasks >= MAX_REASKS {
            return Vec::new();
        }
        let again: Vec<(u32, f64)> = self
            .asked
            .iter()
            .filter(|&(id, &hz)| {
                let (n0, last0) = before.get(id).copied().unwrap_or((0, f64::NAN));
                let Some(&(n, _, last)) = self.seen.get(id) else {
                    return false;
                };
                let new = n - n0;
                if hz < 0.0 {
                    return new > 0;
                }
                // Over the vehicle time the new messages span (the first one new, if none before).
                let span = if last0.is_nan() {
                    last - self.seen[id].1
                } else {
                    last - last0
                };
                let count = if last0.is_nan() { new.saturating_sub(1) } else { new };
                count >= 2 && span > 0.0 && (count as f64 / span) < RATE_TAKEN * hz
            })
            .map(|(&id, &hz)| (id, hz))
            .collect();
        if !again.is_empty() {
            self.reasks += 1;
        }
        self.window = Some((now, self.snapshot()));
        again
    }

    fn snapshot(&self) -> Counts {
        self.seen.iter().map(|(&id, &(n, _, last))| (id, (n, last))).collect()
    }

    /// Rates received (Hz, on the vehicle clock) by message name, for streams that lasted: over
    /// at least a second, and over half the time anything was received or on to its end (a
    /// stream asked for late, as a fallback, is still a stream). A stream turned off after its
    /// first second has a count (`received_counts`), not a rate.
    pub fn received_hz(&self) -> BTreeMap<String, f64> {
        let first = self.seen.values().map(|s| s.1).fold(f64::INFINITY, f64::min);
        let last = self.seen.values().map(|s| s.2).fold(f64::NEG_INFINITY, f64::max);
        self.seen
            .iter()
            .filter(|(_, (n, t0, t1))| *n > 1 && t1 - t0 >= 1.0 && lasted([*t0, *t1], [first, last]))
            .map(|(&id, &(n, t0, t1))| (name(id).to_string(), ((n - 1) as f64 / (t1 - t0) * 10.0).round() / 10.0))
            .collect()
    }

    /// Messages received by name, over the whole flight.
    pub fn received_counts(&self) -> BTreeMap<String, u64> {
        self.seen
            .iter()
            .map(|(&id, &(n, _, _))| (name(id).to_string(), n))
            .collect()
    }
}

/// Whether a message type seen over `span` was a stream over `all` (both s, on one clock): it
/// covered half of it, or it ran a second or more on to its end (a stream asked for late, as a
/// fallback, is still a stream). A burst, or requests now and then, is not: its rate over its own
/// short span would read 83333 Hz. The flight's rates and the replay's take this one rule.
pub fn lasted([t0, t1]: [f64; 2], [start, end]: [f64; 2]) -> bool {
    t1 - t0 >= 0.5 * (end - start) || (t1 >= end - 1.0 && t1 - t0 >= 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rates(limited: bool) -> StreamRates {
        crate::link::budget::choose(limited.then_some(5760.0), 100.0, 50.0)
    }

    #[test]
    fn a_stream_turned_off_after_a_second_has_a_count_and_no_rate() {
        let mut w = StreamWatch::new(rates(false));
        // ATTITUDE at 100 Hz for its first second only (then turned off), the quaternion at
        // 100 Hz for a minute.
        for i in 0..100 {
            w.on_message(ATTITUDE, i as f64 * 0.01);
        }
        for i in 0..6000 {
            w.on_message(ATTITUDE_QUATERNION, i as f64 * 0.01);
        }
        // ODOMETRY asked for late, at 50 Hz over the last 20 s: a stream.
        for i in 0..1000 {
            w.on_message(ODOMETRY, 40.0 + i as f64 * 0.02);
        }
        let hz = w.received_hz();
        assert_eq!(hz.get("ATTITUDE"), None, "{hz:?}");
        assert_eq!(hz["ATTITUDE_QUATERNION"], 100.0);
        assert_eq!(hz["ODOMETRY"], 50.0);
        let n = w.received_counts();
        assert_eq!((n["ATTITUDE"], n["ATTITUDE_QUATERNION"]), (100, 6000));
    }

    #[test]
    fn asks_once_and_falls_back_once() {
        let mut w = StreamWatch::new(rates(false));
        let asked = w.on_connect(0.0, true);
        assert_eq!(
            asked,
            vec![
                (31, 100.0),
                (32, 50.0),
                (245, 5.0),
                (230, 2.0),
                (30, -1.0),
                (33, -1.0),
                (105, -1.0),
                (331, -1.0),
                (24, -1.0),
                (74, -1.0),
                (141, -1.0),
                (132, -1.0),
                (85, -1.0),
                (36, -1.0),
                (111, -1.0),
                (83, -1.0)
            ]
        );
        // Attitude arrives, position never does (ArduCopter with no estimator origin yet).
        for k in 0..300 {
            w.on_message(31, k as f64 * 0.01);
        }
        assert!(w.follow_up(2.0).is_empty(), "too early");
        assert!(w.follow_up(3.5).is_empty(), "the attitude came");
        assert!(w.follow_up(10.0).is_empty(), "an estimator may take a while");
        assert_eq!(w.follow_up(15.5), vec![(ODOMETRY, 50.0)]);
        for t in [16.0, 20.0, 100.0] {
            assert!(w.follow_up(t).is_empty(), "asked again at {t}");
        }
        assert_eq!(w.received_hz()["ATTITUDE_QUATERNION"], 100.0);
        // A reconnection asks again, once.
        assert_eq!(
            w.on_connect(200.0, false).len(),
            8,
            "ArduCopter: no ODOMETRY to turn off, EKF_STATUS_REPORT asked"
        );
    }

    #[test]
    fn a_request_that_did_not_take_is_asked_again_three_times_at_most() {
        let mut w = StreamWatch::new(rates(false));
        w.on_connect(0.0, true);
        // PX4's onboard defaults, as if every request had been lost: attitude at 50 Hz (asked
        // 100), position at 30 (asked 50), GLOBAL_POSITION_INT on (asked off), events at 5 Hz.
        let mut again = Vec::new();
        for step in 0..2000 {
            let t = f64::from(step) * 0.01;
            if step % 2 == 0 {
                w.on_message(ATTITUDE_QUATERNION, t);
                w.on_message(33, t);
            }
            if step % 3 == 0 {
                w.on_message(LOCAL_POSITION_NED, t);
            }
            if step % 20 == 0 {
                w.on_message(EXTENDED_SYS_STATE, t);
            }
            assert!(w.follow_up(t).is_empty(), "no fallback: every stream arrives");
            again.extend(w.not_taken(t).into_iter().map(|r| (t, r)));
        }
        let times: Vec<f64> = again.iter().map(|(t, _)| *t).collect();
        println!("{again:?}");
        // Checked over 2 s windows from 0.5 s: asked again at 2.5, 4.5 and 6.5 s, then never.
        let asked_at = |id| {
            again
                .iter()
                .filter(|(_, r)| r.0 == id)
                .map(|(t, r)| (*t, r.1))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            asked_at(ATTITUDE_QUATERNION),
            vec![(2.5, 100.0), (4.5, 100.0), (6.5, 100.0)]
        );
        assert_eq!(
            asked_at(LOCAL_POSITION_NED),
            vec![(2.5, 50.0), (4.5, 50.0), (6.5, 50.0)]
        );
        assert_eq!(asked_at(33), vec![(2.5, -1.0), (4.5, -1.0), (6.5, -1.0)]);
        // EXTENDED_SYS_STATE came at the 5 Hz asked; the streams never seen are not re-asked.
        assert!(
            asked_at(EXTENDED_SYS_STATE).is_empty() && asked_at(105).is_empty(),
            "{again:?}"
        );
        assert_eq!(times.len(), 9);
        // Once they take, nothing more.
        let mut w = StreamWatch::new(rates(false));
        w.on_connect(0.0, true);
        for step in 0..2000 {
            let t = f64::from(step) * 0.01;
            w.on_message(ATTITUDE_QUATERNION, t);
            if step % 2 == 0 {
                w.on_message(LOCAL_POSITION_NED, t);
            }
            assert!(
                w.follow_up(t).is_empty() && w.not_taken(t).is_empty(),
                "asked again at {t}"
            );
        }
    }

    #[test]
    fn a_limited_link_turns_off_what_is_not_read() {
        let mut w = StreamWatch::new(rates(true));
        let asked = w.on_connect(0.0, true);
        assert!(
            asked.contains(&(105, -1.0)) && asked.contains(&(ODOMETRY, -1.0)) && asked.contains(&(83, -1.0)),
            "{asked:?}"
        );
        assert!(asked[0].1 < 50.0, "{asked:?}");
    }
}
