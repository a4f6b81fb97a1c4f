//! The engagement's unit tests: each phase's transitions, the failsafes and the takeovers.

use super::*;
use crate::flight::observed::Answers;
use mavlink::dialects::ardupilotmega::MavResult;

#[test]
fn a_landing_never_confirmed_ends_after_the_timeout() {
    let mut e = Engagement::new(true, false);
    e.go(Phase::Land, 100.0);
    let mut o = Observed {
        now: 100.0,
        autopilot: Some(AutopilotKind::Px4),
        armed: true,
        state_fresh: true,
        link_alive: true,
        on_ground: Some(false),
        ..Default::default()
    };
    for t in [110.0, 150.0, 159.9] {
        o.now = t;
        assert!(e.tick(&o).is_empty(), "still descending at {t}");
        assert_eq!(e.phase, Phase::Land);
    }
    o.now = 160.1;
    let said = e.tick(&o);
    assert!(
        matches!(&e.phase, Phase::Aborted(why) if why.contains("did not report the landing")),
        "{:?}",
        e.phase
    );
    assert!(!e.faulted, "not a link failsafe: the flight ends at once");
    assert_eq!(said.len(), 1);
}

#[test]
fn walks_through_a_px4_engagement_and_aborts_on_stale_state() {
    let mut e = Engagement::new(true, true);
    let mut o = Observed {
        autopilot: Some(AutopilotKind::Px4),
        link_alive: true,
        ..Default::default()
    };
    assert!(e.tick(&o).contains(&Action::RequestStreams));
    o.state_fresh = true;
    e.tick(&o);
    assert_eq!(e.phase, Phase::ReadParams);
    assert!(e.tick(&o).contains(&Action::ReadParam("MPC_THR_HOVER")));
    o.hover_throttle = Some(0.5);
    e.tick(&o);
    assert_eq!(e.streaming(), Streaming::HoldStart);
    o.now = 1.6;
    e.tick(&o);
    assert!(matches!(
        e.tick(&o)[..],
        [Action::Command(MavCmd::MAV_CMD_DO_SET_MODE, _)]
    ));
    o.custom_mode = PX4_OFFBOARD;
    e.tick(&o);
    assert_eq!(e.phase, Phase::Arm);
    o.state_fresh = false;
    e.tick(&o);
    assert!(matches!(e.phase, Phase::Aborted(_)));
    assert_eq!(e.streaming(), Streaming::Nothing);
}

/// A PX4 engagement that needs the hover throttle, walked to its parameter reads.
fn px4_reading_params() -> (Engagement, Observed) {
    let mut e = Engagement::new(true, true).thrust_max(1.8);
    let o = Observed {
        autopilot: Some(AutopilotKind::Px4),
        link_alive: true,
        state_fresh: true,
        ..Default::default()
    };
    e.tick(&o);
    e.tick(&o);
    assert_eq!(e.phase, Phase::ReadParams);
    (e, o)
}

#[test]
fn an_autopilot_hover_throttle_that_leaves_no_thrust_margin_is_refused() {
    let (mut e, mut o) = px4_reading_params();
    o.hover_throttle = Some(0.9);
    e.tick(&o);
    assert!(
        matches!(&e.phase, Phase::Aborted(why) if why.contains("hover throttle") && why.contains("margin")),
        "{:?}",
        e.phase
    );
    assert_eq!(e.streaming(), Streaming::Nothing, "nothing commanded");
}

#[test]
fn refuses_ardupilot_without_thrust_bit() {
    let mut e = Engagement::new(true, false);
    let o = Observed {
        autopilot: Some(AutopilotKind::ArduPilot),
        link_alive: true,
        state_fresh: true,
        guid_options: Some(0.0),
        ..Default::default()
    };
    for _ in 0..4 {
        e.tick(&o);
    }
    match &e.phase {
        Phase::Aborted(why) => assert!(why.contains("GUID_OPTIONS"), "{why}"),
        p => panic!("{p:?}"),
    }
}

/// Airborne in the mission, as the engagement sees it after a PX4 engagement.
fn px4_in_mission() -> (Engagement, Observed) {
    let mut e = Engagement::new(true, false);
    let mut o = Observed {
        autopilot: Some(AutopilotKind::Px4),
        link_alive: true,
        state_fresh: true,
        custom_mode: PX4_OFFBOARD,
        armed: true,
        on_ground: Some(false),
        ..Default::default()
    };
    e.go(Phase::SwitchMode, 0.0);
    e.tick(&o);
    assert_eq!(e.phase, Phase::SpoolUp);
    o.now = 1.0;
    assert_eq!(e.tick(&o), vec![Action::StartMission]);
    (e, o)
}

#[test]
fn a_mode_switch_by_someone_else_ends_the_commanding() {
    let (mut e, mut o) = px4_in_mission();
    o.now = 5.0;
    o.custom_mode = (4 << 16) | (3 << 24);
    assert!(e.tick(&o).is_empty());
    assert_eq!(e.streaming(), Streaming::Nothing, "commanding stops at the first sight");
    o.now = 5.35;
    let out = e.tick(&o);
    match &out[..] {
        [Action::Abort(why)] => assert!(why.starts_with("operator took over: mode Hold"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(e.streaming(), Streaming::Nothing);
    assert!(!e.faulted, "a takeover is not a link failsafe: the flight ends at once");
    // Back in offboard: the companion never takes the vehicle back by itself.
    o.custom_mode = PX4_OFFBOARD;
    assert!(e.tick(&o).is_empty());
    assert_eq!(e.streaming(), Streaming::Nothing);
}

#[test]
fn a_disarm_in_flight_is_a_takeover_but_one_after_touchdown_is_the_landing() {
    let (mut e, mut o) = px4_in_mission();
    o.armed = false;
    e.tick(&o);
    o.now += 0.35;
    match &e.tick(&o)[..] {
        [Action::Abort(why)] => assert!(why.contains("disarmed in flight"), "{why}"),
        other => panic!("{other:?}"),
    }
    // PX4 disarms by itself after its land detector fires: that ends the flight normally.
    let (mut e, mut o) = px4_in_mission();
    o.mission_done = true;
    e.tick(&o);
    assert_eq!(e.phase, Phase::Land);
    o.on_ground = Some(true);
    o.armed = false;
    for t in [10.0, 10.3, 10.6, 10.7] {
        o.now = t;
        e.tick(&o);
    }
    assert_eq!(e.phase, Phase::Done);
}

/// On the ground after an ArduPilot landing, at zero thrust.
fn ardupilot_touched_down() -> (Engagement, Observed) {
    let (mut e, mut o) = px4_in_mission();
    o.autopilot = Some(AutopilotKind::ArduPilot);
    o.custom_mode = APM_GUIDED_NOGPS;
    e.engaged_mode = Some(APM_GUIDED_NOGPS);
    o.mission_done = true;
    o.now = 20.0;
    assert_eq!(e.tick(&o), vec![Action::StartLanding]);
    o.now = 25.0;
    o.touchdown = true;
    assert_eq!(e.tick(&o).len(), 1, "touchdown is said");
    assert_eq!((e.phase.clone(), e.streaming()), (Phase::Idle, Streaming::ZeroThrust));
    (e, o)
}

#[test]
fn after_touchdown_the_disarm_waits_for_the_autopilots_landed_state() {
    let (mut e, mut o) = ardupilot_touched_down();
    o.now = 27.0;
    e.tick(&o);
    assert_eq!(e.phase, Phase::Idle, "not landed yet: no disarm asked");
    o.standby = true;
    e.tick(&o);
    assert_eq!(e.phase, Phase::Disarm);
    let out = e.tick(&o);
    assert_eq!(
        out,
        vec![Action::Command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7])],
        "an ordinary disarm"
    );
}

#[test]
fn a_landed_state_that_never_comes_forces_the_disarm_only_on_stillness() {
    let (mut e, mut o) = ardupilot_touched_down();
    // Not still: keep minimum thrust and wait, up to the timeout.
    o.still_at_min_thrust_s = 1.0;
    for t in [30.0, 31.0, 40.0] {
        o.now = t;
        e.tick(&o);
        assert_eq!(e.phase, Phase::Idle, "at {t}");
    }
    // Still for 3 s at zero thrust: only the ground holds it up. Forced disarm.
    o.still_at_min_thrust_s = 3.2;
    o.now = 41.0;
    e.tick(&o);
    assert_eq!(e.phase, Phase::Disarm);
    assert!(e.force_disarm);
    match &e.tick(&o)[..] {
        [Action::Command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p)] => assert_eq!(p[1], 21196.0),
        other => panic!("{other:?}"),
    }
    // And never still: the companion hands over after the timeout.
    let (mut e, mut o) = ardupilot_touched_down();
    o.now = 25.0 + LAND_TIMEOUT_S + 0.5;
    e.tick(&o);
    assert!(
        matches!(&e.phase, Phase::Aborted(w) if w.contains("did not keep still")),
        "{:?}",
        e.phase
    );
}

#[test]
fn a_px4_baseline_is_refused_on_another_autopilot_before_anything_is_commanded() {
    for (kind, refused) in [(AutopilotKind::ArduPilot, true), (AutopilotKind::Px4, false)] {
        let mut e = Engagement::new(true, false).px4_only(true);
        let o = Observed {
            now: 1.0,
            autopilot: Some(kind),
            link_alive: true,
            ..Default::default()
        };
        let said = e.tick(&o);
        assert_eq!(
            matches!(&e.phase, Phase::Aborted(why) if why.contains("--track-with autopilot")),
            refused,
            "{kind:?}: {:?}",
            e.phase
        );
        assert!(
            !said.iter().any(|a| matches!(a, Action::Command(..))),
            "{kind:?}: {said:?}"
        );
        if refused {
            assert_eq!(e.streaming(), Streaming::Nothing);
        }
    }
}

#[test]
fn the_thrust_ramps_from_idle_over_the_spool_up_then_crosses_liftoff_only_from_the_ground() {
    let mut e = Engagement::new(true, false);
    let mut o = Observed {
        now: 10.0,
        autopilot: Some(AutopilotKind::Px4),
        link_alive: true,
        state_fresh: true,
        on_ground: Some(true),
        custom_mode: PX4_OFFBOARD,
        ..Default::default()
    };
    e.go(Phase::Arm, 10.0);
    assert_eq!(
        e.thrust_bound(&o),
        Some(ThrustBound::Ceiling(IDLE_THRUST_WEIGHTS)),
        "idle until armed"
    );
    o.armed = true;
    e.tick(&o);
    assert_eq!(e.phase, Phase::SpoolUp);
    let mut at = |e: &Engagement, t: f64| {
        o.now = t;
        e.thrust_bound(&o)
    };
    let ceiling = |b: Option<ThrustBound>| match b {
        Some(ThrustBound::Ceiling(w)) => w,
        other => panic!("expected a ceiling, got {other:?}"),
    };
    assert!((ceiling(at(&e, 10.0)) - 0.1).abs() < 1e-12);
    assert!((ceiling(at(&e, 10.25)) - (IDLE_THRUST_WEIGHTS + SPOOL_TO_WEIGHTS) / 2.0).abs() < 1e-9);
    assert_eq!(ceiling(at(&e, 10.5)), SPOOL_TO_WEIGHTS);
    assert_eq!(ceiling(at(&e, 11.0)), SPOOL_TO_WEIGHTS);
    o.now = 10.6;
    e.tick(&o);
    assert_eq!(e.phase, Phase::Mission);
    // The liftoff: a floor from where the ramp ended to LIFTOFF_WEIGHTS, then none.
    let mut at = |e: &Engagement, t: f64| {
        o.now = t;
        e.thrust_bound(&o)
    };
    assert_eq!(at(&e, 10.6), Some(ThrustBound::Floor(SPOOL_TO_WEIGHTS)));
    match at(&e, 10.6 + LIFTOFF_RAMP_S / 2.0) {
        Some(ThrustBound::Floor(w)) => assert!((w - (SPOOL_TO_WEIGHTS + LIFTOFF_WEIGHTS) / 2.0).abs() < 1e-9, "{w}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        at(&e, 10.6 + LIFTOFF_S - 0.01),
        Some(ThrustBound::Floor(LIFTOFF_WEIGHTS))
    );
    assert_eq!(at(&e, 10.6 + LIFTOFF_S), None, "no bound in flight");
    // Already flying when engaged (a pilot took off first): never cut to idle, no liftoff push.
    let mut e = Engagement::new(true, false);
    o.on_ground = Some(false);
    e.go(Phase::SwitchMode, 20.0);
    assert_eq!(e.thrust_bound(&o), None);
    o.now = 20.1;
    e.tick(&o);
    assert_eq!(e.phase, Phase::SpoolUp);
    assert_eq!(e.thrust_bound(&o), None);
    // An autopilot that does not say whether it is on the ground: no ramp either.
    o.on_ground = None;
    e.go(Phase::Arm, 30.0);
    assert_eq!(e.thrust_bound(&o), None);
}

#[test]
fn a_thrust_bound_survives_its_marker_and_an_old_marker_reads_as_a_ceiling() {
    for b in [None, Some(ThrustBound::Ceiling(0.3)), Some(ThrustBound::Floor(1.15))] {
        let back = ThrustBound::decode(ThrustBound::encode(b));
        match (b, back) {
            (None, None) => {}
            (Some(ThrustBound::Ceiling(a)), Some(ThrustBound::Ceiling(c)))
            | (Some(ThrustBound::Floor(a)), Some(ThrustBound::Floor(c))) => assert!((a - c).abs() < 1e-6),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(ThrustBound::decode(f32::NAN), None);
}

#[test]
fn a_reboot_aborts_and_names_it_engaged_or_not() {
    for engaged in [true, false] {
        let mut e = Engagement::new(true, false);
        e.go(if engaged { Phase::Mission } else { Phase::Prestream }, 5.0);
        let o = Observed {
            now: 6.0,
            autopilot: Some(AutopilotKind::Px4),
            link_alive: true,
            state_fresh: true,
            rebooted: Some("the autopilot rebooted: its clock went back from 61.0 s to 0.8 s".into()),
            ..Default::default()
        };
        let said = e.tick(&o);
        assert!(matches!(said[..], [Action::Abort(_)]), "{said:?}");
        let Phase::Aborted(why) = &e.phase else {
            panic!("{:?}", e.phase)
        };
        assert!(why.contains("rebooted") && why.contains("61.0 s"), "{why}");
        assert_eq!(why.contains("does not re-engage"), engaged, "{why}");
        assert_eq!(e.streaming(), Streaming::Nothing);
    }
}

#[test]
fn an_airborne_start_is_refused_before_anything_is_commanded() {
    let mut e = Engagement::new(true, false);
    let o = Observed {
        autopilot: Some(AutopilotKind::Px4),
        link_alive: true,
        state_fresh: true,
        armed: true,
        on_ground: Some(false),
        ..Default::default()
    };
    e.go(Phase::ReadParams, 0.0);
    let said = e.tick(&o);
    assert_eq!(said, vec![Action::Abort(AIRBORNE_START.into())]);
    assert_eq!(e.streaming(), Streaming::Nothing);
    // Armed on the ground (a pilot armed it: --no-arm) still flies.
    let mut e = Engagement::new(false, false);
    e.go(Phase::ReadParams, 0.0);
    e.tick(&Observed {
        on_ground: Some(true),
        ..o
    });
    assert_eq!(e.phase, Phase::Prestream);
}

#[test]
fn parameter_reads_are_retried_twelve_times_a_second_apart_then_abort() {
    let read = |answer_at: Option<u32>| {
        let (mut e, mut o) = px4_reading_params();
        let mut reads = 0;
        for i in 0..200 {
            if e.phase != Phase::ReadParams {
                break;
            }
            o.now = f64::from(i) * 0.1;
            if answer_at == Some(reads) {
                o.hover_throttle = Some(0.5);
            }
            reads += e
                .tick(&o)
                .iter()
                .filter(|a| **a == Action::ReadParam("MPC_THR_HOVER"))
                .count() as u32;
        }
        (e.phase, reads)
    };
    // The 11th answer in a row lost (a lossy radio): it still engages.
    let (phase, reads) = read(Some(11));
    assert_eq!((phase, reads), (Phase::Prestream, 11));
    let (phase, reads) = read(None);
    assert_eq!(reads, 12);
    assert!(
        matches!(&phase, Phase::Aborted(why) if why.contains("parameter reads")),
        "{phase:?}"
    );
}

/// An arm that never takes ends with its cause: no answer at all (lost on the link), a refusal
/// with the autopilot's words, or an acceptance the HEARTBEAT never showed. Answers from before
/// the phase began are not taken for it.
#[test]
fn an_arm_that_never_takes_names_its_cause() {
    let give_up = |answers: Answers| {
        let mut e = Engagement::new(true, true);
        e.go(Phase::Arm, 10.0);
        let mut o = Observed {
            now: 10.0,
            autopilot: Some(AutopilotKind::Px4),
            custom_mode: PX4_OFFBOARD,
            state_fresh: true,
            link_alive: true,
            on_ground: Some(true),
            answers,
            ..Default::default()
        };
        let mut arms = 0;
        for i in 0..100 {
            o.now = 10.0 + f64::from(i) * 0.1;
            let said = e.tick(&o);
            arms += said.iter().filter(|a| matches!(a, Action::Command(..))).count();
            if let Phase::Aborted(why) = &e.phase {
                return (arms, why.clone());
            }
        }
        panic!("never gave up: {:?}", e.phase);
    };
    let (arms, why) = give_up(Answers::default());
    assert_eq!(arms, 6);
    assert!(why.contains("did not arm: no answer to 6 requests"), "{why}");
    let arm = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
    let refused = Answers {
        ack: Some((arm, MavResult::MAV_RESULT_TEMPORARILY_REJECTED, 12.0)),
        warning: Some(("Arming denied: Offboard has no setpoint stream".into(), 12.0)),
    };
    let (_, why) = give_up(refused);
    assert!(
        why.contains("refused: arm/disarm refused")
            && why.contains("\"Arming denied: Offboard has no setpoint stream\""),
        "{why}"
    );
    let accepted = Answers {
        ack: Some((arm, MavResult::MAV_RESULT_ACCEPTED, 11.0)),
        warning: None,
    };
    assert!(give_up(accepted).1.contains("accepted, but its HEARTBEAT never showed"));
    let before = Answers {
        ack: Some((arm, MavResult::MAV_RESULT_DENIED, 9.0)),
        warning: Some(("PreArm: old".into(), 9.0)),
    };
    let (_, why) = give_up(before);
    assert!(why.contains("no answer") && !why.contains("old"), "{why}");
}
