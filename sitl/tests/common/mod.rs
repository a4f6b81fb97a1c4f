//! Helpers shared by the SITL's integration tests: a GCS that talks to a `SimVehicle` directly.
#![allow(dead_code)]

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use wind_sitl::vehicle::SimVehicle;

pub const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

pub fn command(v: &mut SimVehicle, cmd: MavCmd, p: [f32; 7]) -> Option<apm::MavResult> {
    v.outbox.clear();
    v.handle(
        &GCS,
        &MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: cmd,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }),
    );
    v.outbox.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
        _ => None,
    })
}

pub fn attitude_target(q: [f32; 4], thrust: f32) -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(apm::SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: 0,
        q,
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust,
        target_system: 1,
        target_component: 1,
        type_mask: apm::AttitudeTargetTypemask::from_bits_truncate(7),
        thrust_body: [0.0; 3],
    })
}

/// Run for `seconds`, dropping telemetry.
pub fn run(v: &mut SimVehicle, seconds: f64) {
    let n = (seconds / v.dt()).round() as usize;
    for _ in 0..n {
        v.step();
        v.outbox.clear();
    }
}

/// Run for `seconds`, sending `msg` at `hz`.
pub fn run_streaming(v: &mut SimVehicle, seconds: f64, hz: f64, msg: &MavMessage) {
    let n = (seconds / v.dt()).round() as usize;
    let every = (1.0 / hz / v.dt()).round() as usize;
    for k in 0..n {
        if k % every == 0 {
            v.handle(&GCS, msg);
        }
        v.step();
        v.outbox.clear();
    }
}

pub fn arm(v: &mut SimVehicle) -> Option<apm::MavResult> {
    command(
        v,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

pub fn set_mode(v: &mut SimVehicle, main: f32, sub: f32) -> Option<apm::MavResult> {
    command(v, MavCmd::MAV_CMD_DO_SET_MODE, [1.0, main, sub, 0.0, 0.0, 0.0, 0.0])
}
