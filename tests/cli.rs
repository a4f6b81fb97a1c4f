//! The `wind-driver` command line: bad input is one line and exit code 2; `demo --json` prints
//! the summary object.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_wind-driver"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn bad_input_is_one_line_with_exit_code_2() {
    let dir = std::env::temp_dir().join(format!("wd-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad_mission = dir.join("m.toml");
    std::fs::write(
        &bad_mission,
        "takeoff_altitude_m = 2.0\nhover_s = 1.0\nspeed_m_s = 100.0\n",
    )
    .unwrap();
    let bad_config = dir.join("c.toml");
    std::fs::write(&bad_config, "[vehicle]\nmass_kg = \"x\"\n").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["fly".into(), "--connect".into(), "radio:1".into()], "--connect"),
        (
            vec!["fly".into(), "--mission".into(), bad_mission.display().to_string()],
            "speed_m_s",
        ),
        (
            vec!["fly".into(), "--config".into(), bad_config.display().to_string()],
            "vehicle.mass_kg",
        ),
        (vec!["demo".into(), "--wind".into(), "gale".into()], "--wind"),
        (vec!["demo".into(), "--speed".into(), "0".into()], "--speed"),
        (vec!["demo".into(), "--autopilot".into(), "inav".into()], "--autopilot"),
        // Not offered for the simulator, so refused by the parser itself.
        (vec!["demo".into(), "--autopilot".into(), "auto".into()], "--autopilot"),
        (
            vec!["fly".into(), "--heartbeat-wait-s".into(), "inf".into()],
            "--heartbeat-wait-s",
        ),
        (
            vec!["fly".into(), "--target-system".into(), "0".into()],
            "--target-system 0",
        ),
        (
            vec!["fly".into(), "--target-component".into(), "0".into()],
            "--target-component 0",
        ),
        (
            vec!["fly".into(), "--target-system".into(), "256".into()],
            "--target-system",
        ),
        (
            ["fly", "--track-with", "autopilot", "--autopilot", "ardupilot"]
                .map(String::from)
                .to_vec(),
            "--track-with autopilot",
        ),
    ];
    for (args, needle) in cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = run(&a);
        assert_eq!(code, 2, "{a:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{a:?}: {err}");
        assert!(lines[0].contains(needle), "{a:?}: {}", lines[0]);
    }
}

#[test]
fn fly_with_no_autopilot_gives_up_with_a_reason() {
    // Nobody sends to this port: the companion says so after the wait, exit code 1.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("udpin:127.0.0.1:{port}");
    // A recording folder two levels deep that does not exist yet: nothing arrives, so neither
    // a 0-byte tlog nor the folders made for it are left behind.
    let base = std::env::temp_dir().join(format!("wd-noap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let out_dir = base.join("logs/run1");
    let t0 = std::time::Instant::now();
    let (code, out, err) = run(&[
        "fly",
        "--out",
        out_dir.to_str().unwrap(),
        "--connect",
        &url,
        "--heartbeat-wait-s",
        "1.5",
        "--json",
    ]);
    let took = t0.elapsed().as_secs_f64();
    assert_eq!(code, 1, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["completed"], false);
    let why = v["reason"].as_str().unwrap();
    assert!(why.contains("no autopilot HEARTBEAT") && why.contains(&url), "{why}");
    assert_eq!(v["commands_sent"], 0);
    assert!((1.5..10.0).contains(&took), "{took}");
    // The log went to a pipe: plain text, no ANSI colour codes, and it says what it waited for.
    assert!(err.contains("ERROR") && !err.contains('\u{1b}'), "{err:?}");
    assert!(v.get("recording").is_none(), "{v}");
    assert!(
        !base.join("logs").exists(),
        "a failed connect left {}",
        out_dir.display()
    );
    // A link that cannot open at all (exit 2) leaves nothing either, and a folder that existed
    // before stays.
    let (code, _, err) = run(&[
        "fly",
        "--out",
        base.to_str().unwrap(),
        "--connect",
        "serial:/dev/wd-no-such-port:57600",
        "--heartbeat-wait-s",
        "1",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(base.is_dir(), "the folder that existed before was removed");
    let left: Vec<_> = std::fs::read_dir(&base).unwrap().flatten().map(|e| e.path()).collect();
    assert!(left.is_empty(), "a failed connect left {left:?}");
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn replay_out_on_a_ground_station_log_says_nothing_was_written() {
    // The 2013 Copter log is a ground station's: no attitude and local position at flight rates.
    let log = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tlogs/apm-copter-2013-v1.tlog");
    let out_dir = std::env::temp_dir().join(format!("wd-gcs-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out_dir);
    let (code, out, err) = run(&[
        "replay",
        log.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!out_dir.exists(), "an empty {} was left", out_dir.display());
    assert!(err.contains("nothing written"), "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert!(v["out"].as_str().unwrap().starts_with("nothing written"), "{v}");
}

#[test]
fn every_link_kind_honours_the_wait_and_mavsdk_urls_are_understood() {
    let free_port = || {
        std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    };
    // tcpin waits for a peer to connect; nobody does. MAVSDK's udp://:PORT listens on all.
    for (url, canonical, needle) in [
        (
            format!("tcpin:127.0.0.1:{}", free_port()),
            None,
            "no autopilot connected to",
        ),
        (
            format!("udp://:{}", free_port()),
            Some("udpin:0.0.0.0:"),
            "no autopilot HEARTBEAT on",
        ),
    ] {
        let t0 = std::time::Instant::now();
        let (code, out, err) = run(&[
            "fly",
            "--no-record",
            "--connect",
            &url,
            "--heartbeat-wait-s",
            "1",
            "--json",
        ]);
        let took = t0.elapsed().as_secs_f64();
        assert_eq!(code, 1, "{url}: {err}");
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        let why = v["reason"].as_str().unwrap();
        assert!(why.contains(needle), "{url}: {why}");
        if let Some(c) = canonical {
            assert!(why.contains(c), "{url}: {why}");
        }
        assert!((1.0..10.0).contains(&took), "{url}: {took} s");
    }
    // A spelling that is not a link lists the accepted ones.
    let (code, _, err) = run(&["fly", "--connect", "http://127.0.0.1:80"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("accepted: udpin:HOST:PORT") && err.contains("MAVSDK"),
        "{err}"
    );
}

#[test]
fn demo_json_reports_a_completed_flight() {
    let dir = std::env::temp_dir().join(format!("wd-demo-{}", std::process::id()));
    let (code, out, err) = run(&["demo", "--json", "--out", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["completed"], true);
    assert_eq!(v["crashed"], false);
    // The demo flies through the simulated autopilot's estimate (`--telemetry gps`, the default):
    // measured 0.099 m on it (0.009 m on the exact state). Against the truth the vehicle is
    // off by what the estimate is off (its altitude drift most): 0.218 m, where the estimate
    // alone is 0.196 m from the truth, the floor no controller on it can beat (x1.11).
    let rmse = v["rmse_m"].as_f64().unwrap();
    assert!(rmse <= 0.15, "rmse {rmse}");
    let (truth, floor) = (
        v["rmse_truth_m"].as_f64().unwrap(),
        v["estimator_rmse_m"].as_f64().unwrap(),
    );
    assert!(floor > 0.05, "the telemetry is an estimate: {floor} m off the truth");
    assert!(
        truth <= 1.3 * floor,
        "against the truth {truth} m, the estimator's floor {floor} m"
    );
    assert!(v["tracking_samples"].as_u64().unwrap() > 3000, "{v}");
    assert!(v["flight_time_s"].as_f64().unwrap() > 30.0);
    for f in ["flight.tlog", "flight.csv", "position.png", "track.png", "wind.png"] {
        let m = std::fs::metadata(dir.join(f)).unwrap();
        assert!(m.len() > 1000, "{f}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_prints_json_with_both_measurements() {
    let (code, out, err) = run(&["bench", "--json", "--seconds", "1"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["control_cycle"]["samples"], 100_000);
    // 1 s at 250 Hz of the simulator's telemetry while the companion flies with its observer
    // on: every sample answered (measured 2500 of 2500 in 10 s, release build), each by the
    // control loop itself within milliseconds (measured p50 0.08-0.1 ms, p99 0.16-0.41 ms
    // released; the bound allows a debug build on a loaded 2-core machine; a resend timer at
    // 20 Hz would give a median of 25 ms).
    let l = &v["link_to_command"];
    let sent = l["telemetry_samples"].as_u64().unwrap();
    assert!((225..=275).contains(&sent), "{v}");
    assert!(l["unanswered"].as_u64().unwrap() <= sent / 100, "{v}");
    assert_eq!(
        l["samples"].as_u64().unwrap() + l["unanswered"].as_u64().unwrap(),
        sent,
        "{v}"
    );
    let (p50, p99) = (l["p50_us"].as_f64().unwrap(), l["p99_us"].as_f64().unwrap());
    assert!(p50 > 0.0 && p50 <= p99 && p50 < 10_000.0, "{v}");
    // The planner's timings sit at the top level.
    for k in ["wastar_r3", "wastar_3d", "pathfinding_3d", "backend", "replan"] {
        assert!(v[k]["p50_ms"].as_f64().is_some_and(|t| t > 0.0), "{k}: {v}");
        assert!(v[k]["samples"].as_u64().is_some_and(|n| n > 0), "{k}: {v}");
    }
    // Each row with a target says whether it met it, from its own p50.
    for k in ["wastar_r3", "wastar_3d", "backend", "replan"] {
        let (p50, t) = (v[k]["p50_ms"].as_f64().unwrap(), v[k]["target_ms"].as_f64().unwrap());
        assert_eq!(v[k]["meets_target"].as_bool(), Some(p50 <= t), "{k}: {v}");
    }
    // Every replan is soft-feasible, in a handful of solves (8, 6 and 6 measured), and the one
    // whose wind estimate moved within the same risk bands resumes the last search's tree
    // (7 cells expanded against 1780).
    for k in ["replan", "replan_in_flight", "replan_same_bands"] {
        assert_eq!(v[k]["soft_feasible"], true, "{k}: {v}");
        assert!(
            v[k]["solves"].as_u64().is_some_and(|n| (1..=12).contains(&n)),
            "{k}: {v}"
        );
    }
    let expanded = |k: &str| v[k]["search_expansions"].as_u64().unwrap();
    assert!(expanded("replan_same_bands") * 20 < expanded("replan_in_flight"), "{v}");
    let (ours, theirs) = (
        v["wastar_3d"]["cost_cells"].as_f64(),
        v["wastar_3d"]["pathfinding_cost_cells"].as_f64(),
    );
    assert!((ours.unwrap() - theirs.unwrap()).abs() < 1e-6 * theirs.unwrap(), "{v}");
}

#[test]
fn experiment_prints_rows_and_writes_csv_and_png() {
    let dir = std::env::temp_dir().join(format!("wd-exp-{}", std::process::id()));
    let (code, out, err) = run(&["experiment", "r7", "--json", "--out", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["experiment"], "r7");
    assert_eq!(v["rows"].as_array().unwrap().len(), 4);
    assert!(std::fs::metadata(dir.join("r7.csv")).unwrap().len() > 20);
    assert!(std::fs::metadata(dir.join("r7.png")).unwrap().len() > 1000);
    let (code, _, err) = run(&["experiment", "r99"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("r99"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_mission_outside_the_geofence_is_refused_before_anything_is_sent() {
    let dir = std::env::temp_dir().join(format!("wd-fence-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let head = "takeoff_altitude_m = 2.0\nhover_s = 1.0\nspeed_m_s = 1.0\naccel_m_s2 = 1.0\nland_speed_m_s = 0.5\nland = true\n";
    let far = dir.join("far.toml");
    std::fs::write(
        &far,
        format!("{head}[[waypoint]]\nnorth_m = 4000.0\neast_m = 0.0\nalt_m = 2.0\nhold_s = 1.0\n"),
    )
    .unwrap();
    let high = dir.join("high.toml");
    std::fs::write(
        &high,
        format!("{head}[[waypoint]]\nnorth_m = 1.0\neast_m = 0.0\nalt_m = 500.0\nhold_s = 1.0\n"),
    )
    .unwrap();
    // A vehicle would listen here; it must hear nothing.
    let vehicle = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    vehicle
        .set_read_timeout(Some(std::time::Duration::from_millis(300)))
        .unwrap();
    let connect = format!("udpout:{}", vehicle.local_addr().unwrap());
    for (mission, needle) in [
        (&far, "fence_max_distance_m = 100.0"),
        (&high, "fence_max_altitude_m = 30.0"),
    ] {
        let m = mission.display().to_string();
        let (code, _, err) = run(&["fly", "--connect", &connect, "--mission", &m]);
        assert_eq!(code, 2, "{err}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{err}");
        assert!(
            lines[0].contains("geofence") && lines[0].contains(needle),
            "{}",
            lines[0]
        );
        let mut buf = [0u8; 512];
        assert!(vehicle.recv(&mut buf).is_err(), "something was sent to the vehicle");
        // The demo refuses it the same way, and leaves no `--out` folder behind.
        let out = dir.join("demo-out");
        let o = out.display().to_string();
        let (code, _, err) = run(&["demo", "--mission", &m, "--out", &o]);
        assert_eq!(code, 2, "demo: {err}");
        assert!(
            err.lines().any(|l| l.contains("geofence") && l.contains(needle)),
            "demo: {err}"
        );
        assert!(!out.exists(), "the refused demo made {}", out.display());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn no_arguments_print_the_usage_and_exit_2() {
    let (code, out, err) = run(&[]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("Usage:") && err.contains("demo") && err.contains("fly"),
        "{err}"
    );
}

#[test]
fn the_demo_offers_only_the_simulators_personalities() {
    let (code, out, _) = run(&["demo", "--help"]);
    assert_eq!(code, 0);
    let line = out.lines().find(|l| l.contains("--autopilot")).unwrap_or_default();
    assert!(line.contains("px4, ardupilot") && !line.contains("auto,"), "{line}");
}

#[test]
fn quiet_keeps_the_errors_and_drops_the_rest() {
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("udpin:127.0.0.1:{port}");
    let args = ["fly", "--no-record", "--connect", &url, "--heartbeat-wait-s", "0.5"];
    let (code, _, normal) = run(&args);
    assert_eq!(code, 1, "{normal}");
    assert!(normal.contains("ERROR"), "{normal}");
    let with = |flag: &'static str| -> Vec<&str> { [flag].iter().chain(args.iter()).copied().collect() };
    let (code, _, err) = run(&with("-qq"));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("ERROR"), "-qq keeps the errors: {err}");
    let (code, _, err) = run(&with("-qqq"));
    assert_eq!(code, 1, "{err}");
    assert!(!err.contains("ERROR"), "-qqq logs nothing: {err}");
    // A system id to fly is a flag, not a copied configuration: an autopilot that answers as
    // system 2 is named, and with --target-system 2 it is the one found.
    let heartbeats = std::thread::spawn(move || {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let hb =
            mavlink::dialects::ardupilotmega::MavMessage::HEARTBEAT(mavlink::dialects::ardupilotmega::HEARTBEAT_DATA {
                autopilot: mavlink::dialects::ardupilotmega::MavAutopilot::MAV_AUTOPILOT_PX4,
                mavtype: mavlink::dialects::ardupilotmega::MavType::MAV_TYPE_QUADROTOR,
                ..Default::default()
            });
        for k in 0..60u8 {
            let header = mavlink::MavHeader {
                system_id: 2,
                component_id: 1,
                sequence: k,
            };
            let mut buf = Vec::new();
            mavlink::write_versioned_msg(&mut buf, mavlink::MavlinkVersion::V2, header, &hb).unwrap();
            let _ = sock.send_to(&buf, ("127.0.0.1", port));
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    });
    let (_, out, _) = run(&[
        "fly",
        "--no-record",
        "--json",
        "--connect",
        &url,
        "--heartbeat-wait-s",
        "1.5",
    ]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let why = v["reason"].as_str().unwrap_or_default();
    assert!(why.contains("system 2") && why.contains("--target-system 2"), "{why}");
    // It then waits for a position that never comes: stopped after 3 s.
    let mut child = Command::new(env!("CARGO_BIN_EXE_wind-driver"))
        .args([
            "fly",
            "--no-record",
            "--connect",
            &url,
            "--heartbeat-wait-s",
            "1.5",
            "--target-system",
            "2",
        ])
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(3));
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("autopilot Px4 found"), "{err}");
    heartbeats.join().unwrap();
}
