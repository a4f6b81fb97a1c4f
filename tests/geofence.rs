//! The geofence: a mission that leaves it is refused before anything is sent; a vehicle blown
//! out of it by a wind beyond its authority is handed back to the autopilot, which then holds
//! (PX4) or lands (ArduPilot). Asserted from a ground station's view of the vehicle.

mod common;

use common::{APM_GUIDED_NOGPS, APM_LAND, Gcs, PX4_HOLD, PX4_OFFBOARD};
use std::time::Duration;
use wind_driver::cmd::demo::{SimFlight, free_loopback_addr, start_sim};
use wind_driver::flight::engage::AutopilotKind;

/// A wind stronger than the 35 deg tilt limit can hold against blows the vehicle east.
async fn blown_out(kind: AutopilotKind, engaged: u32, handed: u32) -> common::Seen {
    let mut f = SimFlight::new(kind, "const:0,25,0");
    f.speed = 4.0;
    f.config.safety.fence_max_distance_m = 6.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let flight = common::fly_to_the_end(&f, companion, 60).await;
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    let why = s.reason.as_deref().unwrap_or_default();
    assert!(!s.completed);
    assert!(
        why.starts_with("geofence: ") && why.contains("> safety.fence_max_distance_m = 6.0 m"),
        "{why}"
    );
    assert!(why.contains("(confirmed)"), "{why}");
    let switched = gcs
        .wait_for(Duration::from_secs(3), |g| g.switched(engaged, handed).is_some())
        .await;
    let seen = gcs.snapshot();
    assert!(
        switched,
        "the vehicle never reported the hand-back mode: {:?}",
        seen.last_beat()
    );
    let at = seen.switched(engaged, handed).unwrap();
    let last = flight.log.last().unwrap();
    let east = last.e - flight.origin.y;
    println!(
        "handed back at vehicle t {:.2} s, {east:.2} m east of home",
        at.vehicle_t
    );
    assert!(last.t <= at.vehicle_t + 0.15, "commands went on after the hand-back");
    // The breach is seen at the first sample outside, and the vehicle handed back within a
    // second of it (it flies downwind at several m/s by then: the spool-up holds it on the
    // ground at idle, so the wind only takes it once it lifts).
    let out = flight
        .log
        .iter()
        .find(|r| (r.n - flight.origin.x).hypot(r.e - flight.origin.y) > 6.0)
        .expect("a sample outside the fence");
    println!(
        "first sample outside at {:.2} s, {east:.2} m east at the last command",
        out.t
    );
    assert!(
        last.t - out.t <= 1.0,
        "handed back {:.2} s after the breach",
        last.t - out.t
    );
    assert!(east > 6.0, "{east} m east");
    let _ = sitl.stop().await;
    seen
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_blown_out_of_the_fence_is_handed_back_in_hold() {
    let seen = blown_out(AutopilotKind::Px4, PX4_OFFBOARD, PX4_HOLD).await;
    let b = seen.last_beat().unwrap();
    assert!(b.armed, "PX4 holds (armed) after the hand-back");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_blown_out_of_the_fence_is_handed_back_in_land() {
    blown_out(AutopilotKind::ArduPilot, APM_GUIDED_NOGPS, APM_LAND).await;
}
