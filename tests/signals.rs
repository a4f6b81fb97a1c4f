//! The operating system stops the companion mid-mission (systemd's SIGTERM, an SSH hang-up's
//! SIGHUP, the operator's Ctrl-C): the real `wind-driver fly` process hands the vehicle back to the autopilot, says so,
//! and exits 1. Asserted from a ground station's view of the vehicle afterwards.

mod common;

use common::{APM_GUIDED_NOGPS, APM_LAND, Gcs, PX4_HOLD, PX4_OFFBOARD, PX4_RTL};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use wind_driver::cmd::demo::{SimFlight, free_loopback_addr, start_sim};
use wind_driver::flight::engage::AutopilotKind;

struct Stopped {
    code: Option<i32>,
    /// Messages in the tlog the stopped process left behind.
    recorded: u64,
    summary: serde_json::Value,
    gcs: Gcs,
    sitl: wind_sitl::server::RunningSitl,
}

/// Fly the default mission with the `wind-driver` binary; once airborne, send it `signal`.
async fn fly_and_signal(kind: AutopilotKind, engaged: u32, signal: &str) -> Stopped {
    let mut f = SimFlight::new(kind, "const:0,3,0");
    f.speed = 2.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let out_dir = std::env::temp_dir().join(format!("wd-signal-{signal}-{}", std::process::id()));
    let child = Command::new(env!("CARGO_BIN_EXE_wind-driver"))
        .args(["fly", "--json", "--heartbeat-wait-s", "20", "--connect"])
        .arg(format!("udpin:{companion}"))
        .arg("--out")
        .arg(&out_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let airborne = gcs.wait_airborne(engaged).await;
    assert!(airborne, "never airborne: {:?}", gcs.snapshot().last_beat());
    let sent = Command::new("kill")
        .args([format!("-{signal}"), child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let t = Instant::now();
    let out = tokio::task::spawn_blocking(move || child.wait_with_output())
        .await
        .unwrap()
        .unwrap();
    println!("exited {:.2} s after {signal}", t.elapsed().as_secs_f64());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("stderr:\n{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("summary is not JSON ({e}): {stdout}"));
    assert!(t.elapsed() < Duration::from_secs(5), "took {:?}", t.elapsed());
    let tlog = std::fs::read(out_dir.join("flight.tlog")).expect("the stopped process left its tlog");
    let recorded = wind_driver::link::tlog::read(&tlog, |_| {}).messages;
    println!(
        "{recorded} messages recorded; summary recording {}",
        summary["recording"]
    );
    assert_eq!(summary["recording"]["frames"].as_u64(), Some(recorded));
    std::fs::remove_dir_all(&out_dir).ok();
    Stopped {
        recorded,
        code: out.status.code(),
        summary,
        gcs,
        sitl,
    }
}

/// PX4 stopped by `signal`: handed back in Hold, confirmed, and holding afterwards.
async fn px4_is_handed_back_in_hold(signal: &str) {
    let s = fly_and_signal(AutopilotKind::Px4, PX4_OFFBOARD, signal).await;
    assert!(s.recorded > 1000, "{} messages recorded", s.recorded);
    let why = s.summary["reason"].as_str().unwrap_or_default();
    assert_eq!(s.code, Some(1), "{why}");
    let expected = format!("stopped by SIG{signal}: handed back to the autopilot in Hold (confirmed)");
    assert!(why.starts_with(&expected), "{why}");
    // The vehicle afterwards: in Hold, armed, holding its altitude (not falling, not steered).
    let n0 = s.gcs.snapshot().positions.len();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let after = s.gcs.snapshot();
    let b = after.last_beat().unwrap();
    assert_eq!((b.custom_mode, b.armed), (PX4_HOLD, true), "{b:?}");
    assert!(
        !after.texts.iter().any(|t| t.contains("Failsafe activated")),
        "PX4 ran its failsafe instead of the hand-back: {:?}",
        after.texts
    );
    let z: Vec<f32> = after.positions[n0..].iter().map(|p| p.2[2]).collect();
    let (lo, hi) = z.iter().fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    println!("altitude afterwards {:.2}..{:.2} m over {} samples", -hi, -lo, z.len());
    assert!(z.len() > 50 && hi - lo < 0.3 && hi < -1.0, "{lo}..{hi}");
    assert!(s.sitl.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_hands_px4_back_in_hold() {
    px4_is_handed_back_in_hold("TERM").await;
}

/// Ctrl-C in the operator's terminal is a SIGINT to the process.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctrl_c_hands_px4_back_in_hold() {
    px4_is_handed_back_in_hold("INT").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sighup_hands_ardupilot_back_in_land_and_it_lands() {
    let s = fly_and_signal(AutopilotKind::ArduPilot, APM_GUIDED_NOGPS, "HUP").await;
    let why = s.summary["reason"].as_str().unwrap_or_default();
    assert_eq!(s.code, Some(1), "{why}");
    assert!(
        why.starts_with("stopped by SIGHUP: handed back to the autopilot in LAND (confirmed)"),
        "{why}"
    );
    let landed = s
        .gcs
        .wait_for(Duration::from_secs(30), |g| {
            g.switched(APM_GUIDED_NOGPS, APM_LAND).is_some() && g.last_beat().is_some_and(|b| !b.armed)
        })
        .await;
    let after = s.gcs.snapshot();
    assert!(landed, "not landed and disarmed: {:?}", after.last_beat());
    let z = after.positions.last().unwrap().2[2];
    println!("disarmed at altitude {:.2} m", -z);
    assert!(z > -0.3, "disarmed in the air at {z} m");
    assert!(s.sitl.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_process_leaves_a_tlog_readable_to_its_last_flush() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    f.speed = 2.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let out_dir = std::env::temp_dir().join(format!("wd-kill9-{}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_wind-driver"))
        .args(["fly", "--heartbeat-wait-s", "20", "--connect"])
        .arg(format!("udpin:{companion}"))
        .arg("--out")
        .arg(&out_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let airborne = gcs.wait_airborne(PX4_OFFBOARD).await;
    assert!(airborne);
    child.kill().unwrap(); // SIGKILL: no handler runs, nothing is flushed on the way out
    let _ = child.wait();
    let tlog = std::fs::read(out_dir.join("flight.tlog")).expect("the tlog is on disk");
    let c = wind_driver::link::tlog::read(&tlog, |_| {});
    println!("after SIGKILL: {} messages readable, {:?}", c.messages, c);
    // At 2x, airborne takes several seconds of flight: flushed every 0.5 s, most of it is there.
    assert!(c.messages > 1000 && c.bad_frames <= 1, "{c:?}");
    // The vehicle afterwards: PX4's own offboard-loss failsafe takes it home (Return: its default
    // action, Position, needs RC).
    let returned = gcs
        .wait_for(Duration::from_secs(5), |g| g.switched(PX4_OFFBOARD, PX4_RTL).is_some())
        .await;
    assert!(returned, "{:?}", gcs.snapshot().last_beat());
    assert_eq!(gcs.snapshot().texts_with("Failsafe activated").len(), 1);
    std::fs::remove_dir_all(&out_dir).ok();
    assert!(sitl.stop().await.crash.is_none());
}
