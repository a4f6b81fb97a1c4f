//! Garbage, truncated frames, bad CRCs, NaN fields and commands for another system never panic
//! the simulator or change what it does.

mod common;
use common::*;
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use proptest::prelude::*;
use wind_sitl::autopilot::{Mode, Personality};
use wind_sitl::server::link::{decode, encode, frames_in};
use wind_sitl::vehicle::{SimConfig, SimVehicle};

/// A vehicle hovering in offboard at 2 m, fed a valid 50 Hz setpoint stream.
fn hovering() -> SimVehicle {
    let mut v = SimVehicle::new(SimConfig::new(Personality::Px4));
    v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
    run(&mut v, 3.5);
    arm(&mut v);
    command(
        &mut v,
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, f32::NAN],
    );
    run(&mut v, 6.0);
    let sp = attitude_target([1.0, 0.0, 0.0, 0.0], 0.5);
    run_streaming(&mut v, 1.5, 50.0, &sp);
    set_mode(&mut v, 6.0, 0.0);
    assert_eq!(v.autopilot.mode, Mode::Offboard);
    v
}

fn feed(v: &mut SimVehicle, bytes: &[u8]) {
    for raw in frames_in(bytes) {
        if let Some((h, m)) = decode(&raw) {
            v.handle(&h, &m);
        }
    }
}

fn hostile_messages() -> Vec<(MavHeader, MavMessage)> {
    let other = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let mut nan_sp = attitude_target([f32::NAN, 0.0, 0.0, 0.0], 1.0);
    let mut foreign_sp = attitude_target([0.0, 1.0, 0.0, 0.0], 1.0);
    if let MavMessage::SET_ATTITUDE_TARGET(d) = &mut foreign_sp {
        d.target_system = 7;
    }
    let non_unit = attitude_target([0.5, 0.5, 0.0, 0.0], 0.9);
    let inf_thrust = attitude_target([1.0, 0.0, 0.0, 0.0], f32::INFINITY);
    if let MavMessage::SET_ATTITUDE_TARGET(d) = &mut nan_sp {
        d.body_roll_rate = f32::NAN;
    }
    let foreign_cmd = |cmd, p1: f32, p2: f32| {
        MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: cmd,
            target_system: 9,
            target_component: 1,
            confirmation: 0,
        })
    };
    let nan_interval = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
        param1: f32::NAN,
        param2: f32::NAN,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    });
    vec![
        (other, nan_sp),
        (other, foreign_sp),
        (other, non_unit),
        (other, inf_thrust),
        (other, foreign_cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0)),
        (other, foreign_cmd(MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0)),
        (other, foreign_cmd(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0)),
        (other, nan_interval),
    ]
}

#[test]
fn hostile_traffic_changes_nothing_that_flies() {
    let sp = attitude_target([1.0, 0.0, 0.0, 0.0], 0.5);
    let mut clean = hovering();
    let mut dirty = hovering();
    let junk: Vec<Vec<u8>> = hostile_messages().iter().map(|(h, m)| encode(*h, m, false)).collect();
    for k in 0..3000 {
        if k % 20 == 0 {
            clean.handle(&GCS, &sp);
            dirty.handle(&GCS, &sp);
        }
        if k % 7 == 0 {
            let frame = &junk[(k / 7) % junk.len()];
            feed(&mut dirty, frame);
            // The same frame truncated, with a flipped CRC byte, and wrapped in garbage.
            feed(&mut dirty, &frame[..frame.len() / 2]);
            let mut bad = frame.clone();
            let n = bad.len();
            bad[n - 1] ^= 0x5a;
            feed(&mut dirty, &bad);
            let mut wrapped = vec![0xfd, 0xfe, 0x00, 0xff, 0x13];
            wrapped.extend_from_slice(frame);
            wrapped.extend_from_slice(&[0xfd, 0x09]);
            feed(&mut dirty, &wrapped);
        }
        clean.step();
        dirty.step();
        clean.outbox.clear();
        dirty.outbox.clear();
    }
    assert_eq!(clean.state, dirty.state, "hostile input changed the trajectory");
    assert_eq!(dirty.autopilot.mode, Mode::Offboard);
    assert!(dirty.autopilot.armed);
    assert!(
        dirty.counters.foreign >= 4 * 3000 / 7 / 8,
        "foreign {}",
        dirty.counters.foreign
    );
    assert!(
        dirty.autopilot.rejected_setpoints > 100,
        "rejected {}",
        dirty.autopilot.rejected_setpoints
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Random bytes, alone or spliced into valid frames, never panic the decoder or the vehicle,
    /// and never arm it.
    #[test]
    fn random_bytes_never_panic_or_arm(noise in proptest::collection::vec(any::<u8>(), 0..600), cut in 0usize..64, flip in any::<u8>()) {
        let mut v = SimVehicle::new(SimConfig::new(Personality::ArduPilot));
        feed(&mut v, &noise);
        let arm = MavMessage::COMMAND_LONG(apm::COMMAND_LONG_DATA {
            param1: 1.0, param2: 0.0, param3: 0.0, param4: 0.0, param5: 0.0, param6: 0.0, param7: 0.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, target_system: 1, target_component: 1, confirmation: 0,
        });
        let mut frame = encode(GCS, &arm, false);
        let i = cut % frame.len();
        frame[i] ^= flip | 1;
        let mut bytes = noise.clone();
        bytes.extend_from_slice(&frame);
        bytes.extend_from_slice(&noise);
        feed(&mut v, &bytes);
        for _ in 0..10 { v.step(); }
        prop_assert!(!v.autopilot.armed);
        prop_assert!(v.state.position.norm() == 0.0);
    }

    /// Arbitrary SET_ATTITUDE_TARGET fields never produce a non-finite motor command.
    #[test]
    fn arbitrary_setpoints_keep_the_physics_finite(q in proptest::array::uniform4(any::<f32>()), thrust in any::<f32>(),
                                                   rates in proptest::array::uniform3(any::<f32>()), mask in any::<u8>()) {
        let mut v = hovering_fast();
        let msg = MavMessage::SET_ATTITUDE_TARGET(apm::SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: 0, q, body_roll_rate: rates[0], body_pitch_rate: rates[1], body_yaw_rate: rates[2], thrust,
            target_system: 1, target_component: 1, type_mask: apm::AttitudeTargetTypemask::from_bits_truncate(mask), thrust_body: [0.0; 3],
        });
        for _ in 0..200 { v.handle(&GCS, &msg); v.step(); v.outbox.clear(); }
        let s = v.state;
        prop_assert!(s.position.iter().chain(s.velocity.iter()).chain(s.body_rates.iter()).all(|x| x.is_finite()));
        prop_assert!(s.rotor_speeds.iter().all(|x| x.is_finite()));
    }
}

fn hovering_fast() -> SimVehicle {
    let mut v = SimVehicle::new(SimConfig::new(Personality::Px4));
    v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
    run(&mut v, 3.1);
    arm(&mut v);
    let sp = attitude_target([1.0, 0.0, 0.0, 0.0], 0.6);
    run_streaming(&mut v, 1.2, 50.0, &sp);
    set_mode(&mut v, 6.0, 0.0);
    v
}

#[test]
fn mavlink1_frames_are_accepted() {
    let mut v = SimVehicle::new(SimConfig::new(Personality::ArduPilot));
    let read = MavMessage::PARAM_REQUEST_READ(apm::PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: "GUID_TIMEOUT".into(),
    });
    let frame = encode(GCS, &read, true);
    assert_eq!(frame[0], 0xfe, "a MAVLink 1 frame");
    feed(&mut v, &frame);
    let value = v.outbox.iter().find_map(|m| match m {
        MavMessage::PARAM_VALUE(p) => Some(p.param_value),
        _ => None,
    });
    assert_eq!(value, Some(3.0));
}
