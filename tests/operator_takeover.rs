//! The operator stays in charge: a ground station switching the mode mid-mission ends the
//! companion's commanding at once, and the vehicle then does what the ground station asked.
//! Asserted from the ground station's view of the vehicle, not only the companion's report.

mod common;

use common::{APM_GUIDED_NOGPS, APM_LAND, Gcs, PX4_HOLD, PX4_OFFBOARD};
use mavlink::dialects::ardupilotmega::MavCmd;
use std::time::Duration;
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::{self, Flight};

/// Fly the default mission; once airborne in the engaged mode, the ground station sends
/// DO_SET_MODE `switch`. Returns the companion's flight, the ground station, and the simulator.
async fn fly_and_switch(
    kind: AutopilotKind,
    engaged: u32,
    switch: [f32; 7],
) -> (Flight, Gcs, wind_sitl::server::RunningSitl) {
    let mut f = SimFlight::new(kind, "const:0,3,0");
    f.speed = 5.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let flight = tokio::spawn(flight::fly(fly_options(&f, companion), stop_rx));
    let airborne = gcs.wait_airborne(engaged).await;
    assert!(
        airborne,
        "never airborne in the engaged mode: {:?}",
        gcs.snapshot().last_beat()
    );
    gcs.command(MavCmd::MAV_CMD_DO_SET_MODE, switch).await;
    let flight = tokio::time::timeout(Duration::from_secs(30), flight)
        .await
        .expect("the companion returns after the takeover")
        .unwrap()
        .unwrap();
    (flight, gcs, sitl)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_ground_station_switches_to_hold_and_the_companion_lets_go() {
    let (flight, gcs, sitl) =
        fly_and_switch(AutopilotKind::Px4, PX4_OFFBOARD, [1.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0]).await;
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    let why = s.reason.as_deref().unwrap_or_default();
    assert!(!s.completed, "{s:?}");
    assert!(why.contains("operator took over: mode Hold"), "{why}");
    // Commanding stopped at the first heartbeat in Hold (heartbeats come at 1 Hz, commands at 100 Hz).
    gcs.wait_for(Duration::from_secs(2), |s| s.switched(PX4_OFFBOARD, PX4_HOLD).is_some())
        .await;
    let seen = gcs.snapshot();
    let hold = seen
        .switched(PX4_OFFBOARD, PX4_HOLD)
        .expect("the vehicle reported Hold");
    let last_command_t = flight.log.last().unwrap().t;
    println!(
        "Hold reported at vehicle t {:.2} s; last command at {last_command_t:.2} s",
        hold.vehicle_t
    );
    assert!(last_command_t <= hold.vehicle_t + 0.15, "commands went on after Hold");
    // The vehicle afterwards: still in Hold, armed, holding its altitude (it is not falling or
    // being steered) for 2 s of wall time (10 s simulated).
    let n0 = seen.positions.len();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let after = gcs.snapshot();
    let b = after.last_beat().unwrap();
    assert_eq!((b.custom_mode, b.armed), (PX4_HOLD, true), "{b:?}");
    let z: Vec<f32> = after.positions[n0..].iter().map(|p| p.2[2]).collect();
    let (lo, hi) = z.iter().fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    println!("altitude afterwards {:.2}..{:.2} m over {} samples", -hi, -lo, z.len());
    assert!(z.len() > 100 && hi - lo < 0.3 && hi < -1.0, "{lo}..{hi}");
    let sim = sitl.stop().await;
    assert!(sim.crash.is_none(), "{sim:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_ground_station_switches_to_land_and_the_vehicle_lands() {
    let (flight, gcs, sitl) = fly_and_switch(
        AutopilotKind::ArduPilot,
        APM_GUIDED_NOGPS,
        [1.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
    .await;
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    let why = s.reason.as_deref().unwrap_or_default();
    assert!(why.contains("operator took over: mode LAND"), "{why}");
    gcs.wait_for(Duration::from_secs(2), |s| {
        s.switched(APM_GUIDED_NOGPS, APM_LAND).is_some()
    })
    .await;
    let seen = gcs.snapshot();
    let land = seen
        .switched(APM_GUIDED_NOGPS, APM_LAND)
        .expect("the vehicle reported LAND");
    assert!(
        flight.log.last().unwrap().t <= land.vehicle_t + 0.15,
        "commands went on after LAND"
    );
    // The vehicle afterwards: LAND brings it down and disarms it, with no help from the companion.
    let landed = gcs
        .wait_for(Duration::from_secs(30), |s| s.last_beat().is_some_and(|b| !b.armed))
        .await;
    let after = gcs.snapshot();
    assert!(landed, "still armed: {:?}", after.last_beat());
    let z = after.positions.last().unwrap().2[2];
    println!("disarmed at altitude {:.2} m", -z);
    assert!(z > -0.3, "disarmed in the air at {z} m");
    let sim = sitl.stop().await;
    assert!(sim.crash.is_none(), "{sim:?}");
}
