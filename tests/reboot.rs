//! An autopilot that reboots mid-flight on a UDP link: its clock starts again near zero, so
//! every later sample would be "out of order" for ever. The companion must see the reboot, stop
//! commanding, say so, and never engage the rebooted autopilot by itself.

mod common;

use common::{Gcs, PX4_OFFBOARD};
use std::time::Duration;
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim, start_sim_on};
use wind_driver::flight::{self, engage::AutopilotKind};
use wind_sitl::server::link::LinkSpec;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reboot_on_udp_stops_the_companion_and_it_never_reengages() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "calm");
    f.speed = 4.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let flight = tokio::spawn(flight::fly(fly_options(&f, companion), stop_rx));
    assert!(gcs.wait_airborne(PX4_OFFBOARD).await, "never airborne");
    tokio::time::sleep(Duration::from_secs(1)).await;
    // The reboot: the running autopilot goes silent and a fresh one boots on the same link, at
    // the same address (an autopilot binds its MAVLink port), answering the companion's next
    // datagram, as a rebooted PX4 on the offboard port does.
    let port = sitl.links[0].local.rsplit(':').next().unwrap().parse::<u16>().unwrap();
    let before = sitl.stop().await;
    let same: std::net::SocketAddr = ([127, 0, 0, 1], port).into();
    let mut rebooted = None;
    for _ in 0..50 {
        match start_sim_on(&f, LinkSpec::UdpIn(same)).await {
            Ok(s) => {
                rebooted = Some(s);
                break;
            }
            // The old link's socket may take a moment to close.
            Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    }
    let rebooted = rebooted.expect("the rebooted autopilot binds its old port");
    let flight = tokio::time::timeout(Duration::from_secs(20), flight)
        .await
        .expect("the companion returns")
        .unwrap()
        .unwrap();
    let s = &flight.summary;
    let why = s.reason.as_deref().unwrap_or_default();
    println!("{why}; rejected {:?}", s.rejected);
    assert!(!s.completed);
    assert!(
        why.starts_with("the autopilot rebooted: its clock went back from") && why.contains("does not re-engage"),
        "{why}"
    );
    assert_eq!(s.rejected.clock_restart, 1, "{:?}", s.rejected);
    // Nothing went to the rebooted autopilot: it stays disarmed on the ground, in its own mode.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let after = rebooted.stop().await;
    let b = gcs.snapshot().last_beat().expect("heartbeats");
    assert!(!b.armed && b.custom_mode != PX4_OFFBOARD, "{b:?}");
    assert_eq!(after.rejected_setpoints, 0);
    println!(
        "before the reboot: {} frames from the companion; after: {}",
        before.frames_received, after.frames_received
    );
    let last_cmd = flight.log.last().map(|r| r.t).unwrap_or(0.0);
    assert!(
        last_cmd > 5.0,
        "the log ends on the old clock ({last_cmd} s): nothing on the new one"
    );
}
