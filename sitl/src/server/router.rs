//! MAVLink routing between the simulator's links, as a real autopilot does it (ArduPilot always,
//! PX4 with forwarding on): a companion on one link and a ground station on another see each
//! other through the vehicle.
//!
//! The rules are MAVLink's: learn which systems and components talk on which link; forward a
//! broadcast (no target, or target system 0) to every other link; forward a targeted message only
//! to the links where its target was seen; never send a frame back where it came from, and keep
//! what is addressed to the vehicle itself.

use mavlink::Message;
use mavlink::dialects::ardupilotmega::MavMessage;
use std::collections::HashSet;

/// The most links a router serves (a bit each in `LinkMask`).
pub const MAX_LINKS: usize = 64;

/// A set of links, bit `i` for link `i`.
pub type LinkMask = u64;

/// Every link.
pub const ALL_LINKS: LinkMask = LinkMask::MAX;

/// Where the vehicle's peers are.
#[derive(Debug, Clone)]
pub struct Router {
    /// The vehicle's own (system, component).
    own: (u8, u8),
    /// (system, component) pairs seen sending on each link.
    seen: Vec<HashSet<(u8, u8)>>,
    /// Frames forwarded to at least one link.
    pub forwarded: u64,
}

impl Router {
    pub fn new(own_system: u8, own_component: u8, links: usize) -> Self {
        Router {
            own: (own_system, own_component),
            seen: vec![HashSet::new(); links.min(MAX_LINKS)],
            forwarded: 0,
        }
    }

    /// Learn the sender of a frame that arrived on `link`, and say which other links it goes to
    /// (0: none).
    pub fn route(&mut self, link: usize, sender: (u8, u8), msg: &MavMessage) -> LinkMask {
        if link >= self.seen.len() || sender == self.own {
            // An echo of our own frames (a looped-back serial line) is never passed on.
            return 0;
        }
        self.seen[link].insert(sender);
        let target_system = msg.target_system_id().unwrap_or(0);
        let target_component = msg.target_component_id().unwrap_or(0);
        let mut mask: LinkMask = 0;
        for (i, seen) in self.seen.iter().enumerate() {
            if i == link {
                continue;
            }
            let goes = if target_system == 0 {
                true
            } else if target_system == self.own.0 && target_component == self.own.1 {
                false
            } else if target_component == 0 {
                seen.iter().any(|(s, _)| *s == target_system)
            } else {
                seen.contains(&(target_system, target_component))
            };
            if goes {
                mask |= 1 << i;
            }
        }
        if mask != 0 {
            self.forwarded += 1;
        }
        mask
    }

    /// Where a frame of the vehicle's own goes: a reply addressed to a peer (a COMMAND_ACK, a
    /// PARAM_VALUE to a request) only to the links that peer talks on, as a real autopilot
    /// answers on the link a request came in; broadcasts, and replies to a peer not yet seen, to
    /// every link.
    pub fn route_own(&self, msg: &MavMessage) -> LinkMask {
        let target = msg.target_system_id().unwrap_or(0);
        if target == 0 {
            return ALL_LINKS;
        }
        let component = msg.target_component_id().unwrap_or(0);
        let mask = self
            .seen
            .iter()
            .enumerate()
            .filter(|(_, seen)| {
                seen.iter()
                    .any(|(s, c)| *s == target && (component == 0 || *c == component))
            })
            .fold(0, |m, (i, _)| m | (1 << i));
        if mask == 0 { ALL_LINKS } else { mask }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_ATTITUDE_TARGET_DATA};

    const COMPANION: (u8, u8) = (1, 191);
    const GCS: (u8, u8) = (255, 190);

    fn command_to(system: u8, component: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: system,
            target_component: component,
            ..Default::default()
        })
    }

    #[test]
    fn broadcasts_go_everywhere_else_and_targeted_messages_only_where_their_target_is() {
        let mut r = Router::new(1, 1, 3);
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        // Link 0: companion, link 1: ground station, link 2: nobody yet.
        assert_eq!(r.route(0, COMPANION, &hb), 0b110);
        assert_eq!(r.route(1, GCS, &hb), 0b101);
        // The ground station commands the companion: only link 0.
        assert_eq!(r.route(1, GCS, &command_to(1, 191)), 0b001);
        // ... and the vehicle itself: nowhere else.
        assert_eq!(r.route(1, GCS, &command_to(1, 1)), 0);
        // Every component of system 1 (the vehicle and its companion): where system 1 was seen.
        assert_eq!(r.route(1, GCS, &command_to(1, 0)), 0b001);
        // The companion answers the ground station: only link 1.
        assert_eq!(r.route(0, COMPANION, &command_to(255, 190)), 0b010);
        // An unknown target goes nowhere; broadcast commands go to every other link.
        assert_eq!(r.route(0, COMPANION, &command_to(42, 1)), 0);
        assert_eq!(r.route(0, COMPANION, &command_to(0, 0)), 0b110);
        // The companion's setpoints to the vehicle are the vehicle's alone.
        let sp = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        assert_eq!(r.route(0, COMPANION, &sp), 0);
        // The vehicle's reply to the companion goes to the companion's link alone; its
        // broadcasts, and replies to a stranger, everywhere.
        let ack_to = |s, c| {
            MavMessage::COMMAND_ACK(mavlink::dialects::ardupilotmega::COMMAND_ACK_DATA {
                target_system: s,
                target_component: c,
                ..Default::default()
            })
        };
        assert_eq!(r.route_own(&ack_to(1, 191)), 0b001);
        assert_eq!(r.route_own(&ack_to(255, 0)), 0b010);
        assert_eq!(r.route_own(&ack_to(9, 9)), ALL_LINKS);
        assert_eq!(r.route_own(&hb), ALL_LINKS);
        // Our own frames echoed back are not passed on; a link beyond the table is ignored.
        assert_eq!(r.route(1, (1, 1), &hb), 0);
        assert_eq!(r.route(7, GCS, &hb), 0);
    }
}
