//! The emulated autopilots' rules, exercised through MAVLink messages without sockets.

mod common;
use common::*;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};
use nalgebra::Vector3;
use wind_sitl::autopilot::{Mode, Personality};
use wind_sitl::physics::wind::ConstantWind;
use wind_sitl::vehicle::{SimConfig, SimVehicle};

fn vehicle(p: Personality) -> SimVehicle {
    let mut v = SimVehicle::new(SimConfig::new(p));
    v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
    v
}

#[test]
fn px4_refuses_to_arm_before_the_estimator_has_an_origin() {
    let mut v = vehicle(Personality::Px4);
    run(&mut v, 1.0);
    // PX4 answers a refused arm TEMPORARILY_REJECTED (measured on upstream PX4 SITL).
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
    run(&mut v, 2.5);
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(v.autopilot.armed);
}

/// The STATUSTEXTs in the outbox, joined by chunk.
fn texts(v: &SimVehicle) -> Vec<String> {
    v.outbox
        .iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect()
}

#[test]
fn both_refuse_to_arm_with_a_reason_until_the_origin_a_few_seconds_after_boot() {
    // No client has spoken before: the origin comes from the boot, not from the first frame.
    for (p, origin_s, refused, reason) in [
        (
            Personality::Px4,
            wind_sitl::autopilot::EKF_ALIGN_PX4_S,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            "Arming denied: ",
        ),
        (
            Personality::ArduPilot,
            wind_sitl::autopilot::EKF_ALIGN_ARDUPILOT_S,
            MavResult::MAV_RESULT_DENIED,
            "PreArm: ",
        ),
    ] {
        let mut v = SimVehicle::new(SimConfig::new(p));
        assert!((3.0..=5.0).contains(&origin_s), "{p:?}: {origin_s}");
        run(&mut v, origin_s - 0.5);
        assert_eq!(arm(&mut v), Some(refused), "{p:?} before the origin");
        let said = texts(&v);
        assert!(
            said.iter().any(|t| t.starts_with(reason) && t.contains("osition")),
            "{p:?}: {said:?}"
        );
        assert!(!v.autopilot.armed);
        run(&mut v, 0.6);
        assert_eq!(
            arm(&mut v),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "{p:?} after the origin"
        );
        assert!(v.autopilot.armed);
    }
}

#[test]
fn px4_takeoff_then_hold_in_wind() {
    let mut cfg = SimConfig::new(Personality::Px4);
    cfg.wind = Box::new(ConstantWind(Vector3::new(5.0, 0.0, 0.0)));
    let mut v = SimVehicle::new(cfg);
    v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
    run(&mut v, 3.5);
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
    let r = command(
        &mut v,
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    run(&mut v, 8.0);
    assert_eq!(v.autopilot.mode, Mode::Hold);
    run(&mut v, 10.0);
    let p = v.state.position;
    println!("hold in 5 m/s wind: {p:?}");
    assert!((p.z - 2.5).abs() < 0.1, "altitude {}", p.z);
    assert!(p.xy().norm() < 0.15, "drift {:?}", p);
    assert!(v.crash().is_none());
    // Land and auto-disarm.
    assert_eq!(
        command(&mut v, MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    run(&mut v, 10.0);
    assert!(v.on_ground());
    assert!(!v.autopilot.armed, "auto-disarm after landing");
}

#[test]
fn px4_offboard_needs_a_fresh_setpoint_and_fails_safe_when_it_stops() {
    let mut v = vehicle(Personality::Px4);
    run(&mut v, 3.5);
    // Disarmed, PX4 takes OFFBOARD without a stream (the user's intention); arming in it then
    // needs a setpoint fresher than COM_OF_LOSS_T.
    assert_eq!(set_mode(&mut v, 6.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(v.autopilot.mode, Mode::Offboard);
    assert_eq!(
        arm(&mut v),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "no setpoint yet"
    );
    let climb = attitude_target([1.0, 0.0, 0.0, 0.0], 0.6);
    // A stream that stopped longer ago than COM_OF_LOSS_T (1 s) is no proof of life.
    run_streaming(&mut v, 0.3, 50.0, &climb);
    run(&mut v, 1.05);
    assert_eq!(
        arm(&mut v),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "last setpoint 1.05 s old"
    );
    // MAVSDK's pattern: one setpoint, then the switch at once (PX4's commander delays only
    // the loss of offboard availability, not its gain).
    v.handle(&GCS, &climb);
    assert_eq!(set_mode(&mut v, 6.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
    run_streaming(&mut v, 3.0, 50.0, &climb);
    assert!(v.state.position.z > 1.0, "climbed to {}", v.state.position.z);
    assert_eq!(v.autopilot.mode, Mode::Offboard);
    // Stop streaming: after COM_OF_LOSS_T = 1 s, the offboard-loss action. Its default
    // (Position) needs RC, so PX4 falls back to Return.
    run(&mut v, 0.95);
    assert_eq!(v.autopilot.mode, Mode::Offboard);
    run(&mut v, 0.1);
    assert_eq!(v.autopilot.mode, Mode::Rtl);
    assert!(v.autopilot.armed);
    // In the air without a stream, OFFBOARD is acknowledged but refused, the mode unchanged.
    assert_eq!(set_mode(&mut v, 6.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(v.autopilot.mode, Mode::Rtl);
    // The return lands at home, in the same mode, and PX4 disarms on landing.
    run(&mut v, 20.0);
    assert!(v.on_ground() && !v.autopilot.armed, "z {}", v.state.position.z);
    assert_eq!(v.autopilot.mode, Mode::Rtl);
}

#[test]
fn px4_offboard_loss_action_follows_com_obl_rc_act() {
    for (action, mode) in [(4.0, Some(Mode::Land)), (5.0, Some(Mode::Hold)), (7.0, None)] {
        let mut v = vehicle(Personality::Px4);
        v.autopilot.params.set("COM_OBL_RC_ACT", action).unwrap();
        run(&mut v, 3.5);
        let climb = attitude_target([1.0, 0.0, 0.0, 0.0], 0.6);
        v.handle(&GCS, &climb);
        assert_eq!(set_mode(&mut v, 6.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
        run_streaming(&mut v, 2.0, 50.0, &climb);
        run(&mut v, 1.1);
        match mode {
            Some(m) => assert_eq!((v.autopilot.mode, v.autopilot.armed), (m, true), "action {action}"),
            None => assert!(!v.autopilot.armed, "action {action} disarms"),
        }
    }
}

#[test]
fn ardupilot_guided_nogps_thrust_spool_up_and_timeout() {
    let mut v = vehicle(Personality::ArduPilot);
    run(&mut v, 0.5);
    // GUIDED needs a position; GUIDED_NOGPS does not.
    assert_eq!(
        set_mode(&mut v, 4.0, 0.0),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    assert_eq!(set_mode(&mut v, 20.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    v.autopilot.params.set("GUID_OPTIONS", 8.0).unwrap();
    // Arming waits for the estimator's origin, 5 s after boot, in every mode.
    run(&mut v, 4.6);
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
    let climb = attitude_target([1.0, 0.0, 0.0, 0.0], 0.45);
    run_streaming(&mut v, 1.9, 50.0, &climb);
    assert!(v.state.position.z < 1e-6, "thrust ignored while spooling up");
    run_streaming(&mut v, 2.0, 50.0, &climb);
    assert!(
        v.state.position.z > 0.5,
        "climbs with thrust above hover: {}",
        v.state.position.z
    );
    // Stop: after GUID_TIMEOUT the vehicle levels and holds its altitude.
    run(&mut v, 6.0);
    let z = v.state.position.z;
    run(&mut v, 3.0);
    assert!(
        (v.state.position.z - z).abs() < 0.2,
        "altitude held: {} -> {}",
        z,
        v.state.position.z
    );
    assert!(v.autopilot.armed);
}

#[test]
fn ardupilot_climb_rate_thrust_without_guid_options() {
    let mut v = vehicle(Personality::ArduPilot);
    run(&mut v, 5.0);
    assert_eq!(set_mode(&mut v, 20.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
    // 0.7 means climb at 0.4 * WPNAV_SPEED_UP = 1 m/s.
    let climb = attitude_target([1.0, 0.0, 0.0, 0.0], 0.7);
    run_streaming(&mut v, 6.0, 50.0, &climb);
    assert!(
        (v.state.velocity.z - 1.0).abs() < 0.1,
        "climb rate {}",
        v.state.velocity.z
    );
}

#[test]
fn same_seed_gives_a_bit_identical_trajectory() {
    let fly = || {
        let mut cfg = SimConfig::new(Personality::Px4);
        cfg.wind = wind_sitl::physics::wind::parse_wind_spec("r15:6+ou:0,0,0,1,2", 7).unwrap();
        let mut v = SimVehicle::new(cfg);
        v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
        run(&mut v, 3.5);
        arm(&mut v);
        command(
            &mut v,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, f32::NAN],
        );
        run(&mut v, 10.0);
        v.state
    };
    assert_eq!(fly(), fly());
}

#[test]
fn flying_into_an_obstacle_is_a_reported_crash() {
    let world: wind_sitl::physics::world::WorldFile = wind_sitl::config_file::parse_toml(
        "w.toml",
        "[[box]]\ncenter_m = [0.0, 4.0, 2.0]\nsize_m = [4.0, 1.0, 4.0]\n",
    )
    .unwrap();
    let mut cfg = SimConfig::new(Personality::Px4);
    cfg.world = wind_sitl::physics::world::World::from_file("w.toml", &world).unwrap();
    // 6 m/s wind toward north pushes the hovering vehicle into the wall 3.5 m north of it.
    cfg.wind = Box::new(ConstantWind(Vector3::new(0.0, 6.0, 0.0)));
    let mut v = SimVehicle::new(cfg);
    v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
    run(&mut v, 3.5);
    arm(&mut v);
    let climb = attitude_target([1.0, 0.0, 0.0, 0.0], 0.55);
    run_streaming(&mut v, 1.2, 50.0, &climb);
    assert_eq!(set_mode(&mut v, 6.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    let mut texts = Vec::new();
    for k in 0..10_000 {
        if k % 20 == 0 {
            v.handle(&GCS, &climb);
        }
        v.step();
        for m in v.outbox.drain(..) {
            if let MavMessage::STATUSTEXT(s) = m {
                texts.push(s.text.to_str().unwrap_or("").to_string());
            }
        }
        if v.crash().is_some() {
            break;
        }
    }
    assert_eq!(v.crash(), Some("collided with box[0]"));
    assert!(
        texts.iter().any(|t| t.starts_with("Crash: collided with box[0]")),
        "{texts:?}"
    );
    assert!(!v.autopilot.armed);
    let p = v.state.position;
    run(&mut v, 1.0);
    assert_eq!(v.state.position, p, "a crashed vehicle stops");
}

/// Wind drags on a vehicle standing on the ground, and the drag grows with the rotor speed
/// while the weight on the legs falls: near hover thrust it skids, at low thrust the ground
/// holds it where it stood. Offboard in 8 m/s from the west, level attitude, ground friction 0.5.
#[test]
fn on_the_ground_in_wind_low_thrust_holds_and_near_hover_thrust_skids() {
    let skid = |thrust: f32| {
        let mut cfg = SimConfig::new(Personality::Px4);
        cfg.wind = Box::new(ConstantWind(Vector3::new(8.0, 0.0, 0.0)));
        let mut v = SimVehicle::new(cfg);
        v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
        run(&mut v, 3.5);
        let level = attitude_target([1.0, 0.0, 0.0, 0.0], thrust);
        run_streaming(&mut v, 0.2, 50.0, &level);
        assert_eq!(set_mode(&mut v, 6.0, 0.0), Some(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
        let start = v.state.position;
        run_streaming(&mut v, 1.0, 50.0, &level);
        assert!(v.on_ground(), "thrust {thrust} lifted off");
        (v.state.position - start).norm()
    };
    // MPC_THR_HOVER 0.5: 0.4 of the weight on the rotors, 0.48 of it.
    let held = skid(0.2);
    let skidded = skid(0.48);
    println!("1 s on the ground: {held:.4} m at 0.4 weights, {skidded:.3} m at 0.96");
    assert_eq!(held, 0.0, "the ground holds it at low thrust");
    assert!(skidded > 0.3, "near hover thrust it skids: {skidded} m");
}
