//! Two simulated vehicles with the same system id send to the companion's port. Before takeoff
//! the companion must refuse to start; mid-flight it must stop commanding at once (every command
//! would reach both), leaving the flying vehicle to its own failsafe. Asserted from a ground
//! station on the flying vehicle.

mod common;

use common::{Gcs, PX4_OFFBOARD, PX4_RTL};
use std::time::Duration;
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight;
use wind_driver::flight::engage::AutopilotKind;

fn sim_flight(seed: u64, gcs: Option<std::net::SocketAddr>) -> SimFlight {
    sim_flight_of(AutopilotKind::Px4, seed, gcs)
}

fn sim_flight_of(kind: AutopilotKind, seed: u64, gcs: Option<std::net::SocketAddr>) -> SimFlight {
    let mut f = SimFlight::new(kind, "const:0,3,0");
    f.speed = 4.0;
    f.seed = seed;
    f.gcs = gcs;
    f
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_px4_vehicles_on_one_system_id_are_refused_before_takeoff() {
    refused_before_takeoff(AutopilotKind::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_ardupilot_vehicles_on_one_system_id_are_refused_before_takeoff() {
    refused_before_takeoff(AutopilotKind::ArduPilot).await;
}

async fn refused_before_takeoff(kind: AutopilotKind) {
    let gcs_addr = free_loopback_addr().unwrap();
    let gcs = Gcs::bind(gcs_addr).await;
    let companion = free_loopback_addr().unwrap();
    let a = sim_flight_of(kind, 1, Some(gcs_addr));
    let sim_a = start_sim(&a, companion).await.unwrap();
    let sim_b = start_sim(&sim_flight_of(kind, 2, None), companion).await.unwrap();
    let flight = common::fly_to_the_end(&a, companion, 30).await;
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    let why = s.reason.as_deref().unwrap_or_default();
    assert!(
        why.contains("answer as") && why.contains("MAV_SYS_ID") && why.contains("nothing was commanded"),
        "{why}"
    );
    assert_eq!(s.commands_sent, 0);
    assert_eq!(s.flight_time_s, None, "never armed");
    let seen = gcs.snapshot();
    assert!(seen.beats.iter().all(|b| !b.armed), "vehicle A was armed");
    assert!(sim_a.stop().await.crash.is_none());
    assert!(sim_b.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_vehicle_appearing_mid_flight_stops_the_commanding() {
    let gcs_addr = free_loopback_addr().unwrap();
    let gcs = Gcs::bind(gcs_addr).await;
    let companion = free_loopback_addr().unwrap();
    let a = sim_flight(1, Some(gcs_addr));
    let sim_a = start_sim(&a, companion).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let flight = tokio::spawn(flight::fly(fly_options(&a, companion), stop_rx));
    let airborne = gcs.wait_airborne(PX4_OFFBOARD).await;
    assert!(airborne);
    let sim_b = start_sim(&sim_flight(2, None), companion).await.unwrap();
    let flight = tokio::time::timeout(Duration::from_secs(20), flight)
        .await
        .expect("the companion returns")
        .unwrap()
        .unwrap();
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    let why = s.reason.as_deref().unwrap_or_default();
    assert!(
        why.contains("answer as") && why.contains("MAV_SYS_ID") && why.contains("stopped commanding"),
        "{why}"
    );
    // Vehicle A afterwards: PX4's offboard-loss failsafe (Return, since its default action,
    // Position, needs RC) brings it home and lands it there: disarmed by landing, not crashed.
    let returned = gcs
        .wait_for(Duration::from_secs(5), |g| g.switched(PX4_OFFBOARD, PX4_RTL).is_some())
        .await;
    assert!(returned, "vehicle A never returned: {:?}", gcs.snapshot().last_beat());
    let seen = gcs.snapshot();
    assert_eq!(seen.texts_with("Failsafe activated").len(), 1, "{:?}", seen.texts);
    // PX4 reports the disarm in its next 1 Hz HEARTBEAT.
    let landed = gcs
        .wait_for(Duration::from_secs(20), |g| {
            !g.texts_with("Disarmed by landing").is_empty() && g.last_beat().is_some_and(|b| !b.armed)
        })
        .await;
    assert!(landed, "{:?}", gcs.snapshot().texts);
    assert!(sim_a.stop().await.crash.is_none());
    assert!(sim_b.stop().await.crash.is_none());
}
