//! Telemetry streams per link, as PX4 and ArduPilot keep them: each link (MAVLink instance,
//! channel) has its own stream table, started from its profile (PX4's onboard and
//! ground-station sets differ), and SET_MESSAGE_INTERVAL changes only the table of the link it
//! arrived on ("only applies to the link the command was received on"). A companion that reads
//! two streams turns the rest off on its link, and the ground station's link keeps them.
//!
//! Each link also numbers its frames on its own (`sequence`), so a link that is sent fewer
//! frames sees no gaps in the numbers and counts no loss.

use super::router::LinkMask;
use crate::autopilot::Personality;
use crate::vehicle::telemetry::{StreamProfile, StreamTable};
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};

pub struct LinkStreams {
    tables: Vec<StreamTable>,
    seq: Vec<u8>,
    scratch: Vec<u32>,
}

/// What to do with a received frame.
pub enum Handled {
    /// Give it to the vehicle.
    Vehicle,
    /// A SET_MESSAGE_INTERVAL for this vehicle, applied (or refused) here: the vehicle only
    /// acknowledges it with this result.
    Interval(MavResult),
}

impl LinkStreams {
    /// One table per link, from `profiles` by index (links beyond it are onboard links).
    pub fn new(personality: Personality, profiles: &[StreamProfile], links: usize) -> LinkStreams {
        let profile = |i: usize| profiles.get(i).copied().unwrap_or_default();
        LinkStreams {
            tables: (0..links).map(|i| StreamTable::new(personality, profile(i))).collect(),
            seq: vec![0; links],
            scratch: Vec::new(),
        }
    }

    /// A message that arrived on `link` for this vehicle (`own`: system, component), at
    /// vehicle time `t`.
    pub fn on_message(&mut self, link: usize, own: (u8, u8), msg: &MavMessage, t: f64) -> Handled {
        let (target, p1, p2) = match msg {
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                ((c.target_system, c.target_component), c.param1, c.param2)
            }
            MavMessage::COMMAND_INT(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                ((c.target_system, c.target_component), c.param1, c.param2)
            }
            _ => return Handled::Vehicle,
        };
        let for_us = (target.0 == own.0 || target.0 == 0) && (target.1 == own.1 || target.1 == 0);
        let Some(table) = self.tables.get_mut(link).filter(|_| for_us) else {
            return Handled::Vehicle;
        };
        let ok = (0.0..65_536.0).contains(&p1) && table.set_interval(p1 as u32, p2, t);
        Handled::Interval(if ok {
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            MavResult::MAV_RESULT_DENIED
        })
    }

    /// The streamed ids due at `t`, each once, with the links it is due on (`out` is cleared).
    pub fn due(&mut self, t: f64, out: &mut Vec<(u32, LinkMask)>) {
        out.clear();
        for (i, table) in self.tables.iter_mut().enumerate() {
            self.scratch.clear();
            table.due(t, &mut self.scratch);
            for &id in &self.scratch {
                match out.iter_mut().find(|(d, _)| *d == id) {
                    Some((_, mask)) => *mask |= 1 << i,
                    None => out.push((id, 1 << i)),
                }
            }
        }
    }

    /// The rate of `id` on `link` (Hz; 0 when off).
    pub fn rate_hz(&self, link: usize, id: u32) -> f64 {
        self.tables.get(link).map_or(0.0, |t| t.rate_hz(id))
    }

    /// The next sequence number of `link`.
    pub fn sequence(&mut self, link: usize) -> u8 {
        let Some(s) = self.seq.get_mut(link) else { return 0 };
        let now = *s;
        *s = s.wrapping_add(1);
        now
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::COMMAND_LONG_DATA;

    fn interval(id: f32, us: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: id,
            param2: us,
            ..Default::default()
        })
    }

    fn accepted(h: Handled) -> bool {
        matches!(h, Handled::Interval(MavResult::MAV_RESULT_ACCEPTED))
    }

    /// Messages of `id` sent to each of two links over one simulated second.
    fn counts(s: &mut LinkStreams, id: u32, t0: f64) -> [u32; 2] {
        let mut out = Vec::new();
        let mut n = [0; 2];
        for k in 0..1000 {
            s.due(t0 + f64::from(k) * 1e-3, &mut out);
            for (_, mask) in out.iter().filter(|(d, _)| *d == id) {
                for (i, c) in n.iter_mut().enumerate() {
                    *c += u32::from(mask & (1 << i) != 0);
                }
            }
        }
        n
    }

    #[test]
    fn each_link_keeps_its_own_rates() {
        let mut s = LinkStreams::new(
            Personality::Px4,
            &[StreamProfile::Onboard, StreamProfile::GroundStation],
            2,
        );
        // PX4's two sets: ATTITUDE 100 Hz onboard and 50 Hz to the ground station; ODOMETRY
        // only onboard.
        assert_eq!(counts(&mut s, 30, 0.0), [100, 50]);
        assert_eq!(counts(&mut s, 331, 1.0), [30, 0]);
        // Off on link 0 only.
        assert!(accepted(s.on_message(0, (1, 1), &interval(30.0, -1.0), 2.0)));
        assert_eq!(counts(&mut s, 30, 2.0), [0, 50]);
        // A rate on link 1 only: 200 Hz there, link 0 still off.
        assert!(accepted(s.on_message(1, (1, 1), &interval(30.0, 5_000.0), 3.0)));
        assert_eq!(counts(&mut s, 30, 3.0), [0, 200]);
        // 0 restores link 0's default.
        assert!(accepted(s.on_message(0, (1, 1), &interval(30.0, 0.0), 4.0)));
        assert_eq!(counts(&mut s, 30, 4.0), [100, 200]);
        // A message this vehicle cannot stream, or a meaningless id, is denied.
        for bad in [interval(332.0, 10_000.0), interval(f32::NAN, 0.0), interval(-1.0, 0.0)] {
            assert!(matches!(
                s.on_message(0, (1, 1), &bad, 5.0),
                Handled::Interval(MavResult::MAV_RESULT_DENIED)
            ));
        }
        // Real PX4 streams VFR_HUD (74) and the simulator does not build it: turning it off is
        // accepted, a rate is not; ArduPilot's table below denies both.
        assert!(accepted(s.on_message(0, (1, 1), &interval(74.0, -1.0), 5.0)));
        assert!(!accepted(s.on_message(0, (1, 1), &interval(74.0, 100_000.0), 5.0)));
        // Addressed to another vehicle: not ours to take.
        let mut other = interval(30.0, -1.0);
        if let MavMessage::COMMAND_LONG(c) = &mut other {
            c.target_system = 7;
        }
        assert!(matches!(s.on_message(0, (1, 1), &other, 5.0), Handled::Vehicle));
        assert_eq!(s.rate_hz(0, 30), 100.0);
        // Each link numbers its own frames.
        assert_eq!((s.sequence(0), s.sequence(0), s.sequence(1)), (0, 1, 0));
    }

    #[test]
    fn ardupilot_has_one_set_for_every_link() {
        let mut s = LinkStreams::new(
            Personality::ArduPilot,
            &[StreamProfile::Onboard, StreamProfile::GroundStation],
            2,
        );
        assert_eq!(counts(&mut s, 30, 0.0), [100, 100]);
        assert_eq!(counts(&mut s, 331, 1.0), [0, 0]);
        assert!(!accepted(s.on_message(0, (1, 1), &interval(74.0, -1.0), 1.0)));
    }
}
