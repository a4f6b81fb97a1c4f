//! The control output as the autopilot reads it: an attitude and a thrust in newtons become a
//! SET_ATTITUDE_TARGET with the thrust normalised by `u = hover_throttle * T / (m g)`, clamped
//! to 0..1, with the companion's own mass.

use super::position::{AttitudeThrust, normalised_thrust};
use crate::link::messages;
use mavlink::dialects::ardupilotmega::MavMessage;

/// SET_ATTITUDE_TARGET for a command, stamped with the vehicle time of the sample it answers.
pub fn attitude_target(
    target: (u8, u8),
    time_boot_ms: u32,
    cmd: &AttitudeThrust,
    mass_kg: f64,
    hover_throttle: f64,
) -> MavMessage {
    let u = normalised_thrust(cmd.thrust_n, mass_kg, hover_throttle);
    messages::attitude_target(target, time_boot_ms, &cmd.attitude, u)
}
