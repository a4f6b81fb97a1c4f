//! The companion against a real PX4: upstream PX4 SITL (SIH quadrotor: PX4's own commander,
//! EKF2, controllers, land detector and failsafes) from `../shared/px4-sitl`, or
//! `$WIND_PX4_SITL`. It runs in real time, so the tests are few: an identification flight and the
//! companion on the model fitted from it against PX4's own position control, the default mission
//! in calm air and in 5 m/s wind; a ground station taking over; SIGTERM handing back. Each runs its own
//! PX4 instance (ports and system id shifted by the instance number).
//!
//! Without a PX4 build these tests say loudly that they did not run; with `CI=true` a missing
//! PX4 fails them.

mod common;

use common::px4::{Px4, finish, px4_home};
use common::{Gcs, PX4_HOLD, PX4_OFFBOARD};
use mavlink::dialects::ardupilotmega::MavCmd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Fly the default mission on a fresh PX4 with `wind_e` m/s of SIH wind from the west, tracked
/// by `who` (`companion`, or `autopilot`: PX4's own position controller on the same reference).
async fn default_mission(home: PathBuf, instance: u16, wind_e: f32, who: &'static str) -> serde_json::Value {
    mission_with(home, instance, wind_e, who, None).await
}

/// As `default_mission`, the companion on the configuration `config` (its text) when given.
async fn mission_with(
    home: PathBuf,
    instance: u16,
    wind_e: f32,
    who: &'static str,
    config: Option<String>,
) -> serde_json::Value {
    let px4 = Px4::start(&home, instance);
    let gcs = px4.gcs().await;
    if wind_e != 0.0 {
        gcs.param_set((px4.system_id(), 1), "SIH_WIND_E", wind_e).await;
    }
    let t = Instant::now();
    let config = match &config {
        Some(text) => px4.config_from(text),
        None => px4.companion_config(),
    };
    let (code, s, err) = finish(px4.fly_with(who, &config, None)).await;
    println!(
        "real PX4, wind E {wind_e} m/s, tracked by {who}: completed {}, rmse {} m, max {} m, flight {} s, \
         {:.0} s wall; telemetry {}",
        s["completed"],
        s["rmse_m"],
        s["max_error_m"],
        s["flight_time_s"],
        t.elapsed().as_secs_f64(),
        s["telemetry_hz"]
    );
    assert_eq!(code, Some(0), "{who}, wind {wind_e}: {s}\n{err}");
    assert_eq!(s["completed"], true, "{s}");
    assert_eq!(s["final_phase"], "done");
    assert_eq!(s["position_control"], who);
    assert_eq!(s["forced_disarm"], false, "PX4 reported the landing itself");
    // The ground station sees the disarm at PX4's next heartbeat (1 Hz).
    let disarmed = gcs
        .wait_for(Duration::from_secs(3), |g| g.last_beat().is_some_and(|b| !b.armed))
        .await;
    assert!(disarmed, "disarmed at the end: {:?}", gcs.snapshot().last_beat());
    s
}

/// The identification flight (`config/missions/identify.toml`) on a fresh PX4 with the shipped
/// configuration, then `wind-driver identify` on its recording: the fitted configuration's text
/// and the fit (JSON).
async fn identified(home: PathBuf, instance: u16) -> (String, serde_json::Value) {
    let px4 = Px4::start(&home, instance);
    let _gcs = px4.gcs().await;
    let mission = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/missions/identify.toml");
    let t = Instant::now();
    let (code, s, err) = finish(px4.fly_with("companion", &px4.companion_config(), Some(&mission))).await;
    println!(
        "real PX4, identification flight: completed {}, rmse {} m, flight {} s, {:.0} s wall",
        s["completed"],
        s["rmse_m"],
        s["flight_time_s"],
        t.elapsed().as_secs_f64()
    );
    assert_eq!(code, Some(0), "{s}\n{err}");
    let out = px4.work.join("identified.toml");
    let id = Command::new(env!("CARGO_BIN_EXE_wind-driver"))
        .arg("identify")
        .arg(px4.work.join("logs/flight.tlog"))
        .arg("--config")
        .arg(px4.companion_config())
        .arg("--out")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&id.stdout).to_string();
    assert!(id.status.success(), "{stdout}{}", String::from_utf8_lossy(&id.stderr));
    let fit: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    (std::fs::read_to_string(&out).unwrap(), fit)
}

/// Prints the companion's RMSE on `model` against PX4's own, a row a wind, as a markdown table;
/// returns each row's (wind, companion RMSE, PX4's RMSE) in metres.
fn ratio_table<'a>(
    model: &str,
    rows: [(&'a str, &serde_json::Value, &serde_json::Value); 2],
) -> Vec<(&'a str, f64, f64)> {
    let rmse = |s: &serde_json::Value| s["rmse_m"].as_f64().unwrap();
    println!("| wind | companion RMSE ({model}) | PX4's own RMSE | ratio |");
    rows.iter()
        .map(|(wind, ours, theirs)| {
            let (a, b) = (rmse(ours), rmse(theirs));
            println!("| {wind} | {a:.3} m | {b:.3} m | {:.2} |", a / b);
            (*wind, a, b)
        })
        .collect()
}

/// The default mission in calm air and in 5 m/s wind, flown by PX4's own position controller
/// and by the companion on the model `identify` fitted from one identification flight on the same
/// PX4 build, the same reference and error metric; PX4 runs in real time, so PX4's flights run
/// beside the identification flight, five PX4 instances in all.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn real_px4_identified_model_against_px4s_own_position_control() {
    let Some(home) = px4_home() else { return };
    let ours = async {
        let (config, fit) = identified(home.clone(), 3).await;
        tokio::join!(
            async { fit },
            mission_with(home.clone(), 4, 0.0, "companion", Some(config.clone())),
            mission_with(home.clone(), 5, 5.0, "companion", Some(config)),
        )
    };
    let ((fit, calm, windy), px4_calm, px4_windy) = tokio::join!(
        ours,
        default_mission(home.clone(), 6, 0.0, "autopilot"),
        default_mission(home.clone(), 7, 5.0, "autopilot"),
    );
    let f = &fit["fit"];
    let figure = |k: &str| {
        (
            f[k]["value"].as_f64().unwrap(),
            2.0 * f[k]["std_error"].as_f64().unwrap(),
        )
    };
    let (hover, hover_2s) = figure("hover_throttle");
    let (drag, drag_2s) = figure("drag_xy_per_s");
    let (drag_z, drag_z_2s) = figure("drag_z_per_s");
    println!(
        "identified on real PX4 SIH: hover {hover:.3} ± {hover_2s:.3} (MPC_THR_HOVER 0.5; SIH's own 9.81/20 = 0.490), \
         A/m {drag:.3} ± {drag_2s:.3} /s horizontal, {drag_z:.3} ± {drag_z_2s:.3} vertical (SIH_KDV/SIH_MASS = 1), \
         quadratic kept {}, thrust delay {:.3} s",
        f["quadratic"]["kept"],
        f["thrust_delay_s"].as_f64().unwrap()
    );
    assert!((hover - 0.5).abs() <= 0.15 * 0.5, "hover throttle {hover}");
    assert!((drag - 1.0).abs() <= 0.15, "A/m {drag}");
    let rmse = |s: &serde_json::Value| s["rmse_m"].as_f64().unwrap();
    ratio_table(
        "identified model",
        [("calm", &calm, &px4_calm), ("5 m/s E", &windy, &px4_windy)],
    );
    // At most 0.4 of PX4's own tracking of the same reference, calm and in wind. With the
    // shipped model (nothing fitted) three runs measured 0.09-0.14 on 2026-12-25 (docs/real-px4.md).
    assert!(
        rmse(&calm) < 0.4 * rmse(&px4_calm),
        "calm: {} against {}",
        rmse(&calm),
        rmse(&px4_calm)
    );
    assert!(
        rmse(&windy) < 0.4 * rmse(&px4_windy),
        "wind: {} against {}",
        rmse(&windy),
        rmse(&px4_windy)
    );
}

/// The default mission on the shipped configuration as it is (its 1.5 kg model, nothing fitted
/// for SIH's 1 kg vehicle), calm and in 5 m/s, against PX4's own position control: at most half
/// its RMSE. Not in `cargo test` (four PX4 instances for two minutes; the identified model's test
/// above covers the same flights): run it with `-- --ignored`, once a measurement.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "a measurement: four real PX4 instances for two minutes"]
async fn real_px4_shipped_model_against_px4s_own_position_control() {
    let Some(home) = px4_home() else { return };
    let (calm, windy, px4_calm, px4_windy) = tokio::join!(
        default_mission(home.clone(), 4, 0.0, "companion"),
        default_mission(home.clone(), 5, 5.0, "companion"),
        default_mission(home.clone(), 6, 0.0, "autopilot"),
        default_mission(home.clone(), 7, 5.0, "autopilot"),
    );
    let rows = [("calm", &calm, &px4_calm), ("5 m/s E", &windy, &px4_windy)];
    for (wind, ours, theirs) in ratio_table("shipped model", rows) {
        assert!(ours <= 0.5 * theirs, "{wind}: {ours} against {theirs}");
    }
}

/// A pilot arms and takes off with a ground station (MAV_CMD_NAV_TAKEOFF), and only then starts
/// the companion: it refuses, having commanded nothing, and PX4 goes on hovering in its own mode.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_px4_airborne_start_is_refused_and_px4_keeps_hovering() {
    let Some(home) = px4_home() else { return };
    // After the first batch (PX4's own flights, the takeover and SIGTERM tests) has landed: a
    // sixth PX4 at once on two cores starved the others' estimators (one fell back to Altitude).
    // The identification test runs 225 s, so this adds no wall time.
    tokio::time::sleep(Duration::from_secs(90)).await;
    let px4 = Px4::start(&home, 2);
    let gcs = px4.gcs().await;
    assert!(
        gcs.take_off((px4.system_id(), 1)).await,
        "the pilot's takeoff: {:?}",
        gcs.snapshot().last_beat()
    );
    let (code, s, err) = finish(px4.fly()).await;
    let why = s["reason"].as_str().unwrap_or_default();
    println!(
        "airborne start on real PX4: exit {code:?}, {why}; {} commands",
        s["commands_sent"]
    );
    assert_eq!(code, Some(1), "{s}\n{err}");
    assert_eq!(why, wind_driver::flight::engage::AIRBORNE_START);
    assert_eq!(s["commands_sent"], 0, "{s}");
    tokio::time::sleep(Duration::from_secs(2)).await;
    let seen = gcs.snapshot();
    let b = seen.last_beat().unwrap();
    let z = seen.positions.last().unwrap().2[2];
    println!(
        "PX4 after: custom_mode {:#x}, armed {}, {:.2} m up",
        b.custom_mode, b.armed, -z
    );
    assert!(b.armed && b.custom_mode != PX4_OFFBOARD, "{b:?}");
    assert!(z < -1.5, "still in the air: {z}");
}

/// Start PX4 and the companion, and wait until the vehicle is airborne in OFFBOARD.
async fn airborne(instance: u16) -> Option<(Px4, Gcs, Child)> {
    let home = px4_home()?;
    let px4 = Px4::start(&home, instance);
    let gcs = px4.gcs().await;
    let child = px4.fly();
    assert!(
        gcs.wait_airborne(PX4_OFFBOARD).await,
        "never airborne: {:?}",
        gcs.snapshot().last_beat()
    );
    Some((px4, gcs, child))
}

async fn finish_within(child: Child, s: u64) -> (Option<i32>, serde_json::Value) {
    let (code, summary, err) = tokio::time::timeout(Duration::from_secs(s), finish(child))
        .await
        .expect("the companion returns");
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("WARN")).collect();
    println!("{summary}\n{}", warnings.join("\n"));
    (code, summary)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_px4_ground_station_switches_to_hold_and_the_companion_lets_go() {
    let Some((px4, gcs, child)) = airborne(8).await else {
        return;
    };
    // QGC's Hold: DO_SET_MODE custom, main mode AUTO (4), sub mode LOITER (3).
    let hold = [1.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0];
    let sent = Instant::now();
    gcs.command_to((px4.system_id(), 1), MavCmd::MAV_CMD_DO_SET_MODE, hold)
        .await;
    let (code, s) = finish_within(child, 20).await;
    let why = s["reason"].as_str().unwrap_or_default();
    println!(
        "the companion returned {:.2} s after the switch: {why}",
        sent.elapsed().as_secs_f64()
    );
    assert_eq!(code, Some(1));
    assert!(why.contains("operator took over: mode Hold"), "{why}");
    // PX4 holds, armed, in the air: the companion did not fight the pilot.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let seen = gcs.snapshot();
    let b = seen.last_beat().unwrap();
    assert_eq!((b.custom_mode, b.armed), (PX4_HOLD, true), "{b:?}");
    assert!(seen.positions.last().unwrap().2[2] < -1.0, "still in the air");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_px4_sigterm_hands_the_vehicle_back_in_hold() {
    let Some((_px4, gcs, child)) = airborne(9).await else {
        return;
    };
    let sent = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let t = Instant::now();
    let (code, s) = finish_within(child, 10).await;
    let why = s["reason"].as_str().unwrap_or_default();
    println!("exited {:.2} s after SIGTERM: {why}", t.elapsed().as_secs_f64());
    assert_eq!(code, Some(1));
    assert!(
        why.starts_with("stopped by SIGTERM: handed back to the autopilot in Hold (confirmed)"),
        "{why}"
    );
    tokio::time::sleep(Duration::from_secs(2)).await;
    let seen = gcs.snapshot();
    let b = seen.last_beat().unwrap();
    assert_eq!((b.custom_mode, b.armed), (PX4_HOLD, true), "{b:?}");
    // PX4's offboard-loss failsafe says "Failsafe activated" (measured), and then returns home.
    assert!(
        seen.texts_with("Failsafe activated").is_empty(),
        "PX4 ran its offboard-loss failsafe instead: {:?}",
        seen.texts
    );
}
