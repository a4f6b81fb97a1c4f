//! MAVLink messages the companion sends, built from plain values. Pure: no I/O, no clock.
//! SET_ATTITUDE_TARGET carries q = (w, x, y, z) of the FRD body in local NED (w >= 0) with
//! type_mask 7 (attitude + thrust, rates ignored) and a normalised thrust in 0..1 (the controller's
//! thrust map, `control::normalised_thrust`, makes it from newtons).

use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use nalgebra::UnitQuaternion;

/// Attitude + normalised thrust setpoint.
pub fn attitude_target(
    target: (u8, u8),
    time_boot_ms: u32,
    attitude: &UnitQuaternion<f64>,
    thrust_normalised: f64,
) -> MavMessage {
    let q = attitude;
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    MavMessage::SET_ATTITUDE_TARGET(apm::SET_ATTITUDE_TARGET_DATA {
        time_boot_ms,
        q: [(s * q.w) as f32, (s * q.i) as f32, (s * q.j) as f32, (s * q.k) as f32],
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: thrust_normalised as f32,
        target_system: target.0,
        target_component: target.1,
        type_mask: apm::AttitudeTargetTypemask::from_bits_truncate(7),
        thrust_body: [0.0; 3],
    })
}

/// COMMAND_LONG with up to seven parameters.
pub fn command_long(target: (u8, u8), command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    })
}

/// MAV_CMD_SET_MESSAGE_INTERVAL for a message id at `hz`.
pub fn message_interval(target: (u8, u8), message_id: u32, hz: f64) -> MavMessage {
    command_long(
        target,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        // A negative rate turns the stream off (interval -1).
        [
            message_id as f32,
            if hz < 0.0 { -1.0 } else { (1e6 / hz) as f32 },
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    )
}

/// PARAM_REQUEST_READ by name.
pub fn param_read(target: (u8, u8), name: &str) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(apm::PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: target.0,
        target_component: target.1,
        param_id: name.into(),
    })
}

/// The companion's HEARTBEAT: an onboard controller, no autopilot of its own.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: apm::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: apm::MavModeFlag::empty(),
        system_status: apm::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// WIND_COV: the slow wind product for the ground station (NED, m/s) and its variability.
/// `variability`: MAVLink's horizontal and vertical variability, the spread of a 1 Hz
/// low-passed estimate (m²/s²).
pub fn wind_cov(
    vehicle_t: f64,
    wind_ned: &nalgebra::Vector3<f64>,
    variability: [f64; 2],
    altitude_m: f64,
) -> MavMessage {
    MavMessage::WIND_COV(apm::WIND_COV_DATA {
        time_usec: (vehicle_t.max(0.0) * 1e6) as u64,
        wind_x: wind_ned.x as f32,
        wind_y: wind_ned.y as f32,
        wind_z: wind_ned.z as f32,
        var_horiz: variability[0] as f32,
        var_vert: variability[1] as f32,
        wind_alt: altitude_m as f32,
        horiz_accuracy: 0.0,
        vert_accuracy: 0.0,
    })
}

/// DEBUG_VECT names of the observer's start (x, y, z: its prior force, NED, N) and stop.
pub const OBSERVER_ON: &str = "wd_obs_on";
pub const OBSERVER_OFF: &str = "wd_obs_off";

/// The observer started (with `prior`) or stopped at the sample of vehicle time `vehicle_t`.
pub fn observer_marker(vehicle_t: f64, prior: Option<&nalgebra::Vector3<f64>>) -> MavMessage {
    let (name, f) = match prior {
        Some(p) => (OBSERVER_ON, *p),
        None => (OBSERVER_OFF, nalgebra::Vector3::zeros()),
    };
    MavMessage::DEBUG_VECT(apm::DEBUG_VECT_DATA {
        time_usec: (vehicle_t.max(0.0) * 1e6).round() as u64,
        x: f.x as f32,
        y: f.y as f32,
        z: f.z as f32,
        name: name.into(),
    })
}

/// DEBUG_VECT name of the controller's state changes: x = 1 while it integrates, y = 1 when its
/// integral and memory were reset at that sample, z = the thrust bound (weights: the spool-up's
/// ceiling positive, the liftoff's floor negative, 0 = none; `ThrustBound::encode`) (recorded,
/// not sent).
pub const CONTROLLER: &str = "wd_ctl";

/// The controller's integrate flag, a reset and the thrust bound (encoded as
/// `ThrustBound::encode` puts it, as f32, which the controller then uses too, so a replay bounds
/// the thrust exactly as the flight did), at the sample of vehicle time `vehicle_t`.
pub fn controller_marker(vehicle_t: f64, integrate: bool, reset: bool, bound: f32) -> MavMessage {
    MavMessage::DEBUG_VECT(apm::DEBUG_VECT_DATA {
        time_usec: (vehicle_t.max(0.0) * 1e6).round() as u64,
        x: f32::from(u8::from(integrate)),
        y: f32::from(u8::from(reset)),
        z: bound,
        name: CONTROLLER.into(),
    })
}

/// The hover throttle from a PARAM_VALUE (PX4 MPC_THR_HOVER, ArduPilot MOT_THST_HOVER), if it is
/// one and plausible (0.05..0.95).
pub fn hover_throttle_param(p: &apm::PARAM_VALUE_DATA) -> Option<f64> {
    let name = p.param_id.to_str().unwrap_or("").trim_end_matches('\0');
    let v = f64::from(p.param_value);
    (matches!(name, "MPC_THR_HOVER" | "MOT_THST_HOVER") && (0.05..=0.95).contains(&v)).then_some(v)
}
