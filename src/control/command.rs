//! The control output as the autopilot reads it: an attitude and a thrust in newtons become a
//! SET_ATTITUDE_TARGET with the thrust normalised by `u = hover_throttle * T / (m g)`, clamped
//! to 0..1, with the companion's own mass. The reference the controller tracked goes into the
//! recording as POSITION_TARGET_LOCAL_NED (`reference_target`), so that a replay can re-run it.

use super::position::{AttitudeThrust, Reference, normalised_thrust};
use crate::link::messages;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};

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

/// The reference as a SET_POSITION_TARGET_LOCAL_NED for the autopilot's own position controller
/// (position, velocity and acceleration feed-forward, yaw; yaw rate ignored): the baseline the
/// companion is compared with.
pub fn position_setpoint(target: (u8, u8), time_boot_ms: u32, r: &Reference) -> MavMessage {
    let MavMessage::POSITION_TARGET_LOCAL_NED(p) = reference_target(time_boot_ms, r) else {
        unreachable!("reference_target builds a POSITION_TARGET_LOCAL_NED")
    };
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: p.x,
        y: p.y,
        z: p.z,
        vx: p.vx,
        vy: p.vy,
        vz: p.vz,
        afx: p.afx,
        afy: p.afy,
        afz: p.afz,
        yaw: p.yaw,
        yaw_rate: 0.0,
        type_mask: p.type_mask,
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: p.coordinate_frame,
    })
}

/// The controller's reference at one sample, as POSITION_TARGET_LOCAL_NED (local NED position,
/// velocity, acceleration and yaw; yaw rate ignored), stamped with the sample's vehicle time.
pub fn reference_target(time_boot_ms: u32, r: &Reference) -> MavMessage {
    MavMessage::POSITION_TARGET_LOCAL_NED(apm::POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: r.position.x as f32,
        y: r.position.y as f32,
        z: r.position.z as f32,
        vx: r.velocity.x as f32,
        vy: r.velocity.y as f32,
        vz: r.velocity.z as f32,
        afx: r.acceleration.x as f32,
        afy: r.acceleration.y as f32,
        afz: r.acceleration.z as f32,
        yaw: r.yaw as f32,
        yaw_rate: 0.0,
        type_mask: apm::PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// The reference a POSITION_TARGET_LOCAL_NED carries (all fields finite), in f32 precision.
pub fn reference_of(p: &apm::POSITION_TARGET_LOCAL_NED_DATA) -> Option<Reference> {
    let v = |a: f32, b: f32, c: f32| nalgebra::Vector3::new(f64::from(a), f64::from(b), f64::from(c));
    let r = Reference {
        position: v(p.x, p.y, p.z),
        velocity: v(p.vx, p.vy, p.vz),
        acceleration: v(p.afx, p.afy, p.afz),
        yaw: f64::from(p.yaw),
    };
    let finite = r
        .position
        .iter()
        .chain(r.velocity.iter())
        .chain(r.acceleration.iter())
        .all(|x| x.is_finite());
    (finite && r.yaw.is_finite() && p.coordinate_frame == apm::MavFrame::MAV_FRAME_LOCAL_NED).then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn the_reference_survives_its_message() {
        let r = Reference {
            position: Vector3::new(1.0, -2.0, -3.0),
            velocity: Vector3::new(0.5, 0.25, -0.125),
            acceleration: Vector3::new(0.0, 1.5, 0.0),
            yaw: 0.75,
        };
        let m = reference_target(1234, &r);
        let MavMessage::POSITION_TARGET_LOCAL_NED(p) = &m else {
            panic!()
        };
        assert_eq!(p.time_boot_ms, 1234);
        assert_eq!(reference_of(p), Some(r));
        let bad = apm::POSITION_TARGET_LOCAL_NED_DATA { x: f32::NAN, ..*p };
        assert_eq!(reference_of(&bad), None);
    }
}
