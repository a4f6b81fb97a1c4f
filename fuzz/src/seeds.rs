//! The seed corpus, made from what the targets really receive: the messages an autopilot sends
//! and a ground station or companion commands, the bundled configuration, missions and worlds,
//! and a tlog of a flight's traffic. Small on purpose: the mutations do the rest.

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use std::path::Path;
use wind_common::framing::encode;

fn frame(m: &MavMessage, seq: u8, v1: bool) -> Vec<u8> {
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    encode(h, m, v1)
}

fn telemetry() -> Vec<MavMessage> {
    vec![
        MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
            custom_mode: 6 << 16,
            mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
            autopilot: apm::MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: apm::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: apm::MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }),
        MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
            time_boot_ms: 10_000,
            q1: 0.999,
            q2: 0.02,
            q3: -0.03,
            q4: 0.01,
            rollspeed: 0.1,
            ..Default::default()
        }),
        MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
            time_boot_ms: 10_000,
            x: 0.5,
            y: -0.2,
            z: -2.0,
            vx: 0.3,
            ..Default::default()
        }),
        MavMessage::ODOMETRY(apm::ODOMETRY_DATA {
            time_usec: 10_010_000,
            x: 0.5,
            z: -2.0,
            q: [1.0, 0.0, 0.0, 0.0],
            frame_id: apm::MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: apm::MavFrame::MAV_FRAME_BODY_FRD,
            ..Default::default()
        }),
        MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
            time_boot_ms: 10_020,
            roll: 0.05,
            ..Default::default()
        }),
        MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
            landed_state: apm::MavLandedState::MAV_LANDED_STATE_IN_AIR,
            ..Default::default()
        }),
        MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
            param_id: "MPC_THR_HOVER".into(),
            param_value: 0.5,
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
            param_count: 1,
            param_index: 0,
        }),
        MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: apm::MavResult::MAV_RESULT_ACCEPTED,
            ..Default::default()
        }),
    ]
}

fn command(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
    wind_driver::link::messages::command_long((1, 1), cmd, p)
}

fn commands() -> Vec<MavMessage> {
    vec![
        command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [31.0, 10_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        command(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.5]),
        MavMessage::SET_ATTITUDE_TARGET(apm::SET_ATTITUDE_TARGET_DATA {
            target_system: 1,
            target_component: 1,
            q: [1.0, 0.0, 0.0, 0.0],
            thrust: 0.6,
            type_mask: apm::AttitudeTargetTypemask::from_bits_truncate(7),
            ..Default::default()
        }),
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
            target_system: 1,
            target_component: 1,
            coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
            z: -2.0,
            ..Default::default()
        }),
        MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
            target_system: 1,
            target_component: 1,
            param_id: "GUID_OPTIONS".into(),
            param_value: 8.0,
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
    ]
}

/// Write the seed corpus under `root/TARGET/`; the number of files written.
pub fn write(root: &Path) -> std::io::Result<usize> {
    let mut n = 0;
    let mut put = |target: &str, name: &str, bytes: &[u8]| -> std::io::Result<()> {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(dir.join(name), bytes)?;
        n += 1;
        Ok(())
    };
    let tel = telemetry();
    for (i, m) in tel.iter().enumerate() {
        put("frame", &format!("msg-{i}.bin"), &frame(m, i as u8, false))?;
    }
    put("frame", "v1-heartbeat.bin", &frame(&tel[0], 9, true))?;
    let datagram: Vec<u8> = tel
        .iter()
        .enumerate()
        .flat_map(|(i, m)| frame(m, i as u8, false))
        .collect();
    put("frame", "all.bin", &datagram)?;
    let mut tlog = Vec::new();
    for (i, m) in tel.iter().chain(commands().iter()).enumerate() {
        tlog.extend_from_slice(&(1_700_000_000_000_000u64 + i as u64 * 10_000).to_be_bytes());
        tlog.extend_from_slice(&frame(m, i as u8, i % 5 == 4));
    }
    put("tlog", "flight.tlog", &tlog)?;
    put(
        "config",
        "companion.toml",
        include_bytes!("../../config/companion.toml"),
    )?;
    put(
        "mission",
        "default.toml",
        include_bytes!("../../config/missions/default.toml"),
    )?;
    put(
        "mission",
        "forest.toml",
        include_bytes!("../../config/missions/forest.toml"),
    )?;
    put(
        "world",
        "forest.toml",
        include_bytes!("../../config/worlds/forest.toml"),
    )?;
    put(
        "world",
        "table_r3.toml",
        include_bytes!("../../config/worlds/table_r3.toml"),
    )?;
    for (p, lead) in [("px4", 0u8), ("ardupilot", 1u8)] {
        let mut cmds = vec![lead];
        for (i, m) in commands().iter().enumerate() {
            cmds.extend(frame(m, i as u8, false));
        }
        put("sim-commands", &format!("{p}.bin"), &cmds)?;
    }
    Ok(n)
}
