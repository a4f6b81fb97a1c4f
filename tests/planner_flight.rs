//! End to end over loopback UDP: the companion plans through the forest world and flies it against
//! the simulator, which has the same world as truth, in a 6 m/s lateral wind from either side. The
//! companion is given no wind: it plans the legs in still air before takeoff and replans them from
//! its own online IWSO estimate once airborne. The simulator sends an EKF's estimate (the default
//! `gps` telemetry), and the clearance is judged on its truth: the vehicle's surface must stay
//! 0.3 m from every tree at every physics step.

use nalgebra::Vector3;
use wind_driver::cmd::demo::{SimFlight, fly_simulated};
use wind_driver::config::load_world;
use wind_driver::flight::Flight;
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::mission::Mission;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One forest flight at a time: each replans on a thread of its own, and two at once on a
/// 2-core CI machine starve the simulated vehicle and the companion alike.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn fly_forest(wind: &str, seed: u64) -> Flight {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut f = SimFlight::new(AutopilotKind::Px4, wind);
    f.telemetry = wind_sitl::vehicle::estimator::Telemetry::parse("gps").unwrap();
    f.seed = seed;
    f.world = Some(load_world(&root().join("config/worlds/forest.toml")).unwrap());
    f.mission = Mission::load(&root().join("config/missions/forest.toml")).unwrap();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (flight, sim) = rt.block_on(fly_simulated(&f)).unwrap();
    assert!(sim.crash.is_none(), "{:?}", sim.crash);
    // The truth, from the vehicle's 0.35 m collision sphere (the 40 lockstep seeds below:
    // 0.417 m at the worst since position_uncertainty_m is 0.3; 0.318 at 0.2).
    let gap = sim.min_clearance_m.expect("the route passes within 5 m of a tree");
    println!("{wind} seed {seed}: true surface clearance {gap:.3} m");
    assert!(gap >= 0.3, "true surface clearance {gap:.3} m");
    flight
}

/// Trees as (north, east) of their axes: the world file's ENU (east, north) swapped.
fn trees() -> Vec<(f64, f64)> {
    let w = load_world(&root().join("config/worlds/forest.toml")).unwrap();
    w.cylinders
        .iter()
        .map(|c| (c.center_xy_m[1], c.center_xy_m[0]))
        .collect()
}

/// For every tree, the mean east offset of the flown track while level with it (north within
/// 0.5 m), relative to the tree: its sign says the side.
fn east_offsets(flight: &Flight) -> Vec<f64> {
    let o = flight.origin;
    trees()
        .iter()
        .map(|&(n, e)| {
            let beside: Vec<f64> = flight
                .log
                .iter()
                .filter(|r| r.phase == "mission" && (r.n - o.x - n).abs() < 0.5)
                .map(|r| r.e - o.y - e)
                .collect();
            assert!(!beside.is_empty(), "the track never passes the tree at ({n}, {e})");
            beside.iter().sum::<f64>() / beside.len() as f64
        })
        .collect()
}

fn check(flight: &Flight, lee_sign: f64) {
    let s = &flight.summary;
    println!(
        "completed {} clearance {:?} m replans {} failures {} replan p50 {:?} ms path {:.1} m energy {:.0} J rmse {:.3} m",
        s.completed,
        s.min_clearance_m,
        s.replans,
        s.plan_failures,
        s.replan_ms_p50,
        s.path_length_m,
        s.energy_j,
        s.rmse_m.unwrap()
    );
    assert!(s.completed && !s.crashed, "{s:?}");
    // On the estimate, from the vehicle's centre: radius 0.35 + margin 0.3 m.
    let clearance = s.min_clearance_m.expect("a world was given");
    assert!(clearance >= 0.65, "min clearance {clearance} m");
    let offsets = east_offsets(flight);
    println!("east offsets from each tree while level with it (m): {offsets:.2?}");
    for (i, d) in offsets.iter().enumerate() {
        assert!(
            d * lee_sign > 0.0,
            "tree {i} passed on its windward side ({d:.2} m east)"
        );
    }
    // The flown track ends at the goal, 12 m north.
    let last = flight.log.iter().rev().find(|r| r.phase == "mission").unwrap();
    let end = Vector3::new(last.n, last.e, 0.0) - Vector3::new(flight.origin.x, flight.origin.y, 0.0);
    assert!((end - Vector3::new(12.0, 0.0, 0.0)).norm() < 0.3, "{end}");
}

#[test]
fn through_the_forest_in_6_m_s_wind_toward_east_passes_every_tree_on_its_east_lee_side() {
    let flight = fly_forest("const:0,6,0", 1);
    check(&flight, 1.0);
}

#[test]
fn through_the_forest_in_6_m_s_wind_toward_west_passes_every_tree_on_its_west_lee_side() {
    let flight = fly_forest("const:0,-6,0", 1);
    check(&flight, -1.0);
}

#[test]
fn twenty_lockstep_seeds_each_way_complete_on_the_lee_side_with_true_clearance_and_steady_routes() {
    // Issue 26's forest criteria on the default `gps` telemetry, 20 seeds each way, flown in
    // lockstep (deterministic, ~0.2 s a flight): every flight completes, passes every tree on its
    // lee side, keeps 0.3 m between the vehicle's surface and every tree on the simulator's
    // truth, and the flight times and path lengths spread by at most 1.2 (max/min).
    for (wind, lee_sign) in [("const:0,6,0", 1.0), ("const:0,-6,0", -1.0)] {
        let (mut times, mut paths, mut worst) = (Vec::new(), Vec::new(), f64::INFINITY);
        for seed in 1..=20 {
            let mut f = SimFlight::new(AutopilotKind::Px4, wind);
            f.telemetry = wind_sitl::vehicle::estimator::Telemetry::parse("gps").unwrap();
            f.seed = seed;
            f.world = Some(load_world(&root().join("config/worlds/forest.toml")).unwrap());
            f.mission = Mission::load(&root().join("config/missions/forest.toml")).unwrap();
            let (flight, sim) = wind_driver::cmd::demo::fly_lockstep(&f).unwrap();
            let s = &flight.summary;
            assert!(
                s.completed && !s.crashed && sim.crash.is_none(),
                "{wind} seed {seed}: {s:?}"
            );
            for (i, d) in east_offsets(&flight).iter().enumerate() {
                assert!(
                    d * lee_sign > 0.0,
                    "{wind} seed {seed}: tree {i} on its windward side ({d:.2} m east)"
                );
            }
            let gap = sim.min_clearance_m.expect("the route passes the trees");
            worst = worst.min(gap);
            times.push(s.flight_time_s.unwrap_or(f64::NAN));
            paths.push(s.path_length_m);
        }
        let spread =
            |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) / v.iter().cloned().fold(f64::MAX, f64::min);
        println!(
            "{wind}: worst true surface clearance {worst:.3} m, flight time max/min {:.3}, path max/min {:.3}",
            spread(&times),
            spread(&paths)
        );
        assert!(worst >= 0.3, "{wind}: true surface clearance {worst:.3} m");
        assert!(
            spread(&times) <= 1.2 && spread(&paths) <= 1.2,
            "{wind}: {times:?} {paths:?}"
        );
    }
}
