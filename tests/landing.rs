//! The landing on an autopilot that is strict about it: the simulated ArduCopter declares itself
//! landed only after 1 s at minimum thrust, still and level, and refuses a disarm before. The
//! companion must drive the thrust to its minimum after touchdown, wait for the landed state,
//! then disarm, with no refusal on the way. Asserted from a ground station's view.

mod common;

use common::Gcs;
use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
use std::time::Duration;
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight;
use wind_driver::flight::engage::AutopilotKind;

async fn land(kind: AutopilotKind) {
    let mut f = SimFlight::new(kind, "const:0,3,0");
    f.speed = 10.0;
    f.mission.hover_s = 1.0;
    let gcs_addr = free_loopback_addr().unwrap();
    f.gcs = Some(gcs_addr);
    let gcs = Gcs::bind(gcs_addr).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let flight = tokio::time::timeout(
        Duration::from_secs(60),
        flight::fly(fly_options(&f, companion), stop_rx),
    )
    .await
    .expect("the companion returns")
    .unwrap();
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    assert!(s.completed, "{s:?}");
    assert!(!s.forced_disarm, "the autopilot reported landed: no force was needed");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let seen = gcs.snapshot();
    let b = seen.last_beat().unwrap();
    assert!(!b.armed, "still armed");
    let z = seen.positions.last().unwrap().2[2];
    assert!(z > -0.05, "disarmed at {z} m");
    assert!(seen.texts_with("Disarming denied").is_empty(), "{:?}", seen.texts);
    let disarm_acks: Vec<_> = seen
        .acks
        .iter()
        .filter(|a| a.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        .collect();
    println!("arm/disarm acks: {disarm_acks:?}");
    assert!(disarm_acks.iter().all(|a| a.1 == MavResult::MAV_RESULT_ACCEPTED));
    // Touchdown to disarm, on the vehicle clock: minimum thrust, the detector's 1 s, the wait.
    let idle: Vec<_> = flight
        .log
        .iter()
        .filter(|r| r.phase == "idle" || r.phase == "disarm")
        .collect();
    let (t0, t1) = (idle.first().unwrap().t, idle.last().unwrap().t);
    println!("{} s from touchdown to the last command", t1 - t0);
    assert!(
        idle.iter().all(|r| r.thrust_n == 0.0),
        "thrust above the minimum after touchdown"
    );
    assert!(t1 - t0 < 5.0, "{} s", t1 - t0);
    assert!(sitl.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_lands_waits_for_its_land_detector_and_disarms() {
    land(AutopilotKind::ArduPilot).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_lands_and_disarms() {
    land(AutopilotKind::Px4).await;
}
