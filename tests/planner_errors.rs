//! A world or mission the planner cannot fly is refused in one line before takeoff, with exit
//! code 2 and nothing flown: `fly` says so before it opens the link (no autopilot is needed to
//! see it), `demo` before it starts the simulator.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wind-driver"))
}

fn temp(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("wd-planner-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const MISSION_10_NORTH: &str = "takeoff_altitude_m = 2.0\nhover_s = 1.0\nspeed_m_s = 1.0\n[[waypoint]]\nnorth_m = 10.0\neast_m = 0.0\nalt_m = 2.0\n";

/// Run `fly` (nothing listens on the port) and `demo` with a world and mission; both must refuse.
fn refused(world: &str, mission: &str) -> String {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    (world, mission).hash(&mut h);
    let tag = h.finish();
    let w = temp(&format!("w{tag:x}.toml"), world);
    let m = temp(&format!("m{tag:x}.toml"), mission);
    let mut lines = Vec::new();
    for args in [
        vec![
            "fly",
            "--no-record",
            "--connect",
            "udpin:127.0.0.1:14599",
            "--heartbeat-wait-s",
            "2",
        ],
        vec!["demo", "--out", "/tmp/wd-planner-errors-out"],
    ] {
        let out = bin()
            .args(&args)
            .arg("--world")
            .arg(&w)
            .arg("--mission")
            .arg(&m)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        let last = err.lines().last().unwrap_or("").to_string();
        assert!(last.starts_with("wind-driver: "), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!err.contains("phase"), "nothing may be flown: {err}");
        lines.push(last);
    }
    assert_eq!(lines[0], lines[1], "fly and demo say the same");
    lines.remove(0)
}

#[test]
fn a_goal_inside_an_obstacle_is_named() {
    let world = "[bounds]\nmin_m = [-5, -5, 0]\nmax_m = [5, 15, 5]\n[[cylinder]]\ncenter_xy_m = [0, 10]\nradius_m = 1.0\nheight_m = 4\n";
    let e = refused(world, MISSION_10_NORTH);
    assert!(
        e.contains("waypoint[0]") && e.contains("goal") && e.contains("obstacle"),
        "{e}"
    );
}

#[test]
fn a_goal_walled_off_is_unreachable() {
    let world =
        "[bounds]\nmin_m = [-5, -5, 0]\nmax_m = [5, 15, 5]\n[[box]]\ncenter_m = [0, 5, 2]\nsize_m = [10, 1, 4]\n";
    let e = refused(world, MISSION_10_NORTH);
    assert!(e.contains("unreachable"), "{e}");
}

#[test]
fn a_goal_outside_the_bounds_is_named() {
    let world = "[bounds]\nmin_m = [-5, -5, 0]\nmax_m = [5, 5, 5]\n";
    let e = refused(world, MISSION_10_NORTH);
    assert!(e.contains("waypoint[0]") && e.contains("outside"), "{e}");
}

#[test]
fn a_start_inside_an_obstacle_is_named() {
    let world = "[bounds]\nmin_m = [-5, -5, 0]\nmax_m = [5, 15, 5]\n[[cylinder]]\ncenter_xy_m = [0, 0]\nradius_m = 0.5\nheight_m = 4\n";
    let e = refused(world, MISSION_10_NORTH);
    assert!(e.contains("start") && e.contains("obstacle"), "{e}");
}

#[test]
fn an_empty_world_without_bounds_is_refused() {
    let e = refused("name = \"nothing\"\n", MISSION_10_NORTH);
    assert!(e.contains("no obstacles and no bounds"), "{e}");
}

#[test]
fn a_malformed_world_file_names_the_field() {
    let e = refused(
        "[[cylinder]]\ncenter_xy_m = [0, 5]\nradius_m = -1\nheight_m = 4\n",
        MISSION_10_NORTH,
    );
    assert!(e.contains("cylinder[0].radius_m"), "{e}");
    let e = refused("[[tree]]\nx = 1\n", MISSION_10_NORTH);
    assert!(e.contains("tree"), "{e}");
}

#[test]
fn a_waypoint_off_the_planning_layer_is_named() {
    let world = "[bounds]\nmin_m = [-5, -5, 0]\nmax_m = [5, 15, 5]\n";
    let mission = MISSION_10_NORTH.replace("alt_m = 2.0", "alt_m = 3.0");
    let e = refused(world, &mission);
    assert!(e.contains("waypoint[0].alt_m"), "{e}");
}
