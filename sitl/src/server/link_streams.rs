//! Streams turned off per link, as PX4 and ArduPilot do it: SET_MESSAGE_INTERVAL with -1 applies
//! to the link (MAVLink instance, channel) it arrived on. A companion that reads only two
//! streams turns the rest off on its link, and the ground station's link keeps them.
//!
//! The vehicle itself has one stream table (`vehicle::telemetry`): a positive interval still
//! sets the rate for every link, and turns the stream back on for the link that asked. Each link
//! also numbers its frames on its own (`sequence`), so a link that is sent fewer frames sees no
//! gaps in the numbers and counts no loss.

use super::router::LinkMask;
use mavlink::Message;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage};
use std::collections::HashSet;

pub struct LinkStreams {
    off: Vec<HashSet<u32>>,
    seq: Vec<u8>,
}

/// What to do with a received frame.
pub enum Handled {
    /// Give it to the vehicle.
    Vehicle,
    /// Taken here (the stream is off on this link): the vehicle only acknowledges it.
    Accepted,
}

impl LinkStreams {
    pub fn new(links: usize) -> LinkStreams {
        LinkStreams {
            off: vec![HashSet::new(); links],
            seq: vec![0; links],
        }
    }

    /// A message that arrived on `link` for this vehicle (`own`: system, component). `streamed`
    /// says whether the vehicle streams a message id at all.
    pub fn on_message(
        &mut self,
        link: usize,
        own: (u8, u8),
        msg: &MavMessage,
        streamed: impl Fn(u32) -> bool,
    ) -> Handled {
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
        if !for_us || link >= self.off.len() || !(p1.is_finite() && p1 >= 0.0 && p2.is_finite()) {
            return Handled::Vehicle;
        }
        let id = p1 as u32;
        if p2 < -0.5 && streamed(id) {
            self.off[link].insert(id);
            return Handled::Accepted;
        }
        // A rate (or the default): the vehicle sets it; this link has the stream again.
        self.off[link].remove(&id);
        Handled::Vehicle
    }

    /// `to` without the links that turned this message off.
    pub fn mask(&self, msg: &MavMessage, to: LinkMask) -> LinkMask {
        let id = msg.message_id();
        self.off
            .iter()
            .enumerate()
            .filter(|(_, off)| off.contains(&id))
            .fold(to, |m, (i, _)| m & !(1 << i))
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

    #[test]
    fn a_stream_turned_off_on_one_link_stays_on_the_others() {
        let mut s = LinkStreams::new(2);
        let attitude = MavMessage::ATTITUDE(Default::default());
        let streamed = |id: u32| id == 30;
        assert!(matches!(
            s.on_message(0, (1, 1), &interval(30.0, -1.0), streamed),
            Handled::Accepted
        ));
        assert_eq!(s.mask(&attitude, 0b11), 0b10);
        // A message the vehicle does not stream goes to the vehicle, which denies it.
        assert!(matches!(
            s.on_message(0, (1, 1), &interval(331.0, -1.0), streamed),
            Handled::Vehicle
        ));
        // A rate turns it back on for that link, and the vehicle sets the rate.
        assert!(matches!(
            s.on_message(0, (1, 1), &interval(30.0, 20_000.0), streamed),
            Handled::Vehicle
        ));
        assert_eq!(s.mask(&attitude, 0b11), 0b11);
        // Each link numbers its own frames.
        assert_eq!((s.sequence(0), s.sequence(0), s.sequence(1)), (0, 1, 0));
    }
}
