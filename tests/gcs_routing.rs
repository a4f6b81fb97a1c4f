//! A ground station on the simulator's second link sees the companion through the vehicle, as
//! on a real autopilot that routes MAVLink between its links: the companion's HEARTBEAT and
//! WIND_COV reach it, a command it addresses to the companion is answered, and the companion's
//! setpoints (addressed to the autopilot) are not copied to it.

mod common;

use common::{Gcs, PX4_OFFBOARD};
use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
use std::time::Duration;
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight;
use wind_driver::flight::engage::AutopilotKind;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ground_station_sees_and_commands_the_companion_through_the_vehicle() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    f.speed = 5.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let wall0 = std::time::Instant::now();
    let flight = tokio::spawn(flight::fly(fly_options(&f, companion), stop_rx));
    assert!(gcs.wait_airborne(PX4_OFFBOARD).await, "never airborne");
    // Wait for the observer's estimate to settle, then ask the companion for it.
    let winds = gcs
        .wait_for(Duration::from_secs(20), |s| s.companion_wind.len() >= 20)
        .await;
    assert!(
        winds,
        "WIND_COV from the companion: {:?}",
        gcs.snapshot().companion.len()
    );
    let p1 = [231.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    gcs.command_to((1, 191), MavCmd::MAV_CMD_REQUEST_MESSAGE, p1).await;
    gcs.command_to((1, 191), MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7])
        .await;
    let answered = gcs
        .wait_for(Duration::from_secs(5), |s| s.companion_acks.len() >= 2)
        .await;
    let flight = tokio::time::timeout(Duration::from_secs(60), flight)
        .await
        .expect("the mission ends")
        .unwrap()
        .unwrap();
    let wall = wall0.elapsed().as_secs_f64();
    let sim = sitl.stop().await;
    let seen = gcs.snapshot();
    let count = |name: &str| seen.companion.iter().filter(|n| **n == name).count();
    println!(
        "companion frames at the GCS: {} HEARTBEAT, {} WIND_COV, acks {:?}; vehicle forwarded {} frames; \
         {:.1} s of wall time",
        count("HEARTBEAT"),
        count("WIND_COV"),
        seen.companion_acks,
        sim.forwarded,
        wall
    );
    assert!(answered, "acks from the companion: {:?}", seen.companion_acks);
    assert_eq!(
        seen.companion_acks[..2],
        [
            (MavCmd::MAV_CMD_REQUEST_MESSAGE, MavResult::MAV_RESULT_ACCEPTED),
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_UNSUPPORTED),
        ]
    );
    // The commands to the companion did not reach the vehicle, and the vehicle's acks to the
    // companion went to the companion's link only: no ack from the autopilot here.
    assert!(seen.acks.is_empty(), "{:?}", seen.acks);
    // Streams are per link: the companion turned off what it does not read (ATTITUDE, ODOMETRY,
    // HIGHRES_IMU, ATTITUDE_TARGET) on its link; the ground station still gets ATTITUDE at its
    // own link's rate (PX4 SITL's ground-station link: 50 Hz).
    let att_hz = seen.attitude_euler as f64 / sim.sim_time_s;
    let companion_hz = flight.summary.messages_received as f64 / sim.sim_time_s;
    println!("ATTITUDE at the GCS {att_hz:.0} Hz; the companion receives {companion_hz:.0} messages/s");
    assert!((40.0..60.0).contains(&att_hz), "{att_hz}");
    assert!(companion_hz < 250.0, "{companion_hz}");
    assert!(flight.summary.completed, "{:?}", flight.summary.reason);
    // The companion's HEARTBEAT, 1 Hz of wall time, all the way (the simulator runs at 5x).
    assert!(
        count("HEARTBEAT") as f64 >= 0.8 * wall - 1.0,
        "{} heartbeats in {wall:.1} s",
        count("HEARTBEAT")
    );
    // WIND_COV at 5 Hz while observing, the estimate near the 3 m/s east wind.
    assert!(count("WIND_COV") >= 20);
    let last = seen.companion_wind.last().unwrap();
    assert!(last[0].abs() < 0.6 && (last[1] - 3.0).abs() < 0.6, "wind {last:?}");
    // The companion's setpoints and stream requests are for the autopilot only.
    assert_eq!(count("SET_ATTITUDE_TARGET"), 0);
    assert_eq!(count("COMMAND_LONG"), 0);
}
