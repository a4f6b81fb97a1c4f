//! A pilot took off with a ground station (arm, MAV_CMD_NAV_TAKEOFF) and only then started the
//! companion. The policy: the companion starts only on the ground. It refuses before anything is
//! commanded, says why, and the vehicle goes on hovering under the autopilot, in its own mode.

mod common;

use common::{Gcs, PX4_OFFBOARD};
use wind_driver::cmd::demo::{SimFlight, free_loopback_addr, start_sim};
use wind_driver::flight::engage::{AIRBORNE_START, AutopilotKind};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_airborne_start_is_refused_and_the_vehicle_hovers_on_with_the_autopilot() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "calm");
    f.speed = 4.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    assert!(gcs.wait_beat(std::time::Duration::from_secs(10)).await);
    assert!(
        gcs.take_off((1, 1)).await,
        "the pilot's takeoff: {:?}",
        gcs.snapshot().last_beat()
    );
    let mode_before = gcs.snapshot().last_beat().unwrap().custom_mode;
    let flight = common::fly_to_the_end(&f, companion, 30).await;
    let s = &flight.summary;
    println!("{:?}: {} commands", s.reason, s.commands_sent);
    assert!(!s.completed);
    assert_eq!(s.reason.as_deref(), Some(AIRBORNE_START));
    assert_eq!(s.commands_sent, 0, "nothing was commanded");
    tokio::time::sleep(std::time::Duration::from_secs(1)).await;
    let seen = gcs.snapshot();
    let b = seen.last_beat().unwrap();
    let z = seen.positions.last().unwrap().2[2];
    println!(
        "after: mode {:#x} (before {mode_before:#x}), armed {}, {:.2} m up",
        b.custom_mode, b.armed, -z
    );
    assert!(b.armed && b.custom_mode != PX4_OFFBOARD, "{b:?}");
    assert!(z < -1.5, "still hovering: {z}");
    let sim = sitl.stop().await;
    assert!(sim.crash.is_none());
}
