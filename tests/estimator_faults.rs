//! The autopilot's estimator misbehaving mid-flight, injected in the simulator (`--fault`): a
//! reset steps LOCAL_POSITION_NED, a GNSS glitch makes the estimate drift, flags itself in
//! ESTIMATOR_STATUS / EKF_STATUS_REPORT, and steps back at its end. The companion must not fly
//! the vehicle into the step, must stop commanding when the glitch lasts, and must not engage an
//! estimator that says it is unhealthy. Judged on the simulator's truth.

use nalgebra::{UnitQuaternion, Vector3};
use wind_driver::cmd::demo::{SimFlight, fly_simulated, wind_truth};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::summary::LogRow;
use wind_driver::plots::WindTruth;
use wind_sitl::server::RunSummary;
use wind_sitl::vehicle::estimator::Telemetry;
use wind_sitl::vehicle::estimator_faults::{EstimatorFault, EstimatorFaults};

type Flown = (wind_driver::flight::Flight, RunSummary);

/// Where the flight named `name` records its tlog.
fn tlog_of(name: &str) -> std::path::PathBuf {
    std::env::temp_dir()
        .join(format!("wind-driver-estimator-faults-{}-{name}", std::process::id()))
        .join("flight.tlog")
}

fn fly(autopilot: AutopilotKind, faults: &[&str], name: &str) -> Flown {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let mut f = SimFlight::new(autopilot, "const:0,3,0");
    f.telemetry = Telemetry::parse("gps").expect("preset");
    f.speed = 10.0;
    f.faults = EstimatorFaults(
        faults
            .iter()
            .map(|s| EstimatorFault::parse(s).expect("fault"))
            .collect(),
    );
    let tlog = tlog_of(name);
    std::fs::create_dir_all(tlog.parent().expect("folder")).expect("dir");
    f.record = Some(tlog);
    rt.block_on(fly_simulated(&f)).expect("flight")
}

/// The truth at the row's time: the true position against the reference (m).
fn truth_error(r: &LogRow, truth: &[WindTruth]) -> Option<f64> {
    let s = truth
        .iter()
        .min_by(|a, b| (a.t - r.t).abs().total_cmp(&(b.t - r.t).abs()))?;
    ((s.t - r.t).abs() < 0.06).then(|| {
        let p = Vector3::from(s.position_ned);
        (p - Vector3::new(r.ref_n, r.ref_e, r.ref_d)).norm()
    })
}

/// Largest truth error over the judged rows in `[from, to)` vehicle s.
fn worst_truth_error(flown: &Flown, from: f64, to: f64) -> f64 {
    let truth = wind_truth(&flown.1);
    flown
        .0
        .log
        .iter()
        .filter(|r| r.judged && r.t >= from && r.t < to)
        .filter_map(|r| truth_error(r, &truth))
        .fold(0.0, f64::max)
}

/// From the recorded SET_ATTITUDE_TARGETs: the largest change from one command to the next,
/// thrust (normalised) and attitude (deg), inside `[from, to)` vehicle s and outside it (over
/// `[begin, end)`).
fn command_steps(tlog: &std::path::Path, window: (f64, f64), span: (f64, f64)) -> ([f64; 2], [f64; 2]) {
    let data = std::fs::read(tlog).expect("tlog");
    let mut cmds: Vec<(f64, f32, UnitQuaternion<f64>)> = vec![];
    wind_driver::link::tlog::read(&data, |e| {
        if let mavlink::dialects::ardupilotmega::MavMessage::SET_ATTITUDE_TARGET(c) = &e.msg {
            let q = nalgebra::Quaternion::new(
                f64::from(c.q[0]),
                f64::from(c.q[1]),
                f64::from(c.q[2]),
                f64::from(c.q[3]),
            );
            cmds.push((
                f64::from(c.time_boot_ms) * 1e-3,
                c.thrust,
                UnitQuaternion::from_quaternion(q),
            ));
        }
    });
    let (mut inside, mut outside) = ([0.0f64; 2], [0.0f64; 2]);
    for w in cmds.windows(2) {
        let (t, d_thrust, d_att) = (
            w[1].0,
            f64::from((w[1].1 - w[0].1).abs()),
            w[1].2.angle_to(&w[0].2).to_degrees(),
        );
        let into = if t >= window.0 && t < window.1 {
            &mut inside
        } else if t >= span.0 && t < span.1 {
            &mut outside
        } else {
            continue;
        };
        into[0] = into[0].max(d_thrust);
        into[1] = into[1].max(d_att);
    }
    (inside, outside)
}

#[test]
fn an_estimator_reset_mid_mission_moves_neither_the_vehicle_nor_its_commands() {
    // At 20 s (mid-mission) the estimate steps 1.5 m north and 1 m east.
    let flown = fly(AutopilotKind::Px4, &["ekf-reset@20:1.5,1.0"], "reset");
    let s = &flown.0.summary;
    assert!(flown.1.crash.is_none(), "{:?}", flown.1.crash);
    assert!(s.completed, "{:?}", s.reason);
    assert_eq!(s.estimator_steps, 1, "{s:?}");
    assert!((s.largest_estimator_step_m - 1.5f64.hypot(1.0)).abs() < 0.1, "{s:?}");
    // The truth. The simulated reset leaves the estimate 1.8 m off for good, so in the end the
    // vehicle must fly 1.8 m to where the new estimate puts the reference: flown into the step,
    // that is a jump within a few tenths of a second. Taken out, and given back at 0.25 m/s, it
    // is a walk: the first second after the reset keeps the tracking error plus 0.25 m.
    let before = worst_truth_error(&flown, 10.0, 20.0);
    let first_second = worst_truth_error(&flown, 20.0, 21.0);
    let later = worst_truth_error(&flown, 28.0, 35.0);
    println!(
        "worst true error to the reference: {before:.3} m before the reset, {first_second:.3} m in the second after, {later:.3} m 8-15 s after"
    );
    assert!(
        first_second < before + 0.35,
        "the second after the reset: {first_second:.3} m (before {before:.3} m)"
    );
    assert!(later > 1.4, "the step was given back: {later:.3} m");
    for t in [21.0, 23.0, 25.0] {
        let (a, b) = (
            worst_truth_error(&flown, t - 1.0, t),
            worst_truth_error(&flown, t, t + 1.0),
        );
        assert!(
            b - a < 0.5,
            "more than a walk between {} and {} s: {a:.3} -> {b:.3} m",
            t - 1.0,
            t + 1.0
        );
    }
    // The commands: no larger a step in the 2 s after the reset than anywhere else in the mission.
    let (inside, outside) = command_steps(&tlog_of("reset"), (19.9, 22.0), (10.0, 45.0));
    println!(
        "largest command step: thrust {:.4}, attitude {:.2} deg after the reset; elsewhere {:.4}, {:.2} deg",
        inside[0], inside[1], outside[0], outside[1]
    );
    assert!(
        inside[0] <= outside[0] * 1.5 && inside[1] <= outside[1] * 1.5,
        "{inside:?} against {outside:?}"
    );
    // The reference, in the companion's frame, and the position it measures: no step either.
    let rows: Vec<_> = flown.0.log.iter().filter(|r| r.t > 10.0 && r.t < 45.0).collect();
    let step = |f: &dyn Fn(&LogRow) -> Vector3<f64>, lo: f64, hi: f64| {
        rows.windows(2)
            .filter(|w| w[1].t >= lo && w[1].t < hi)
            .map(|w| (f(w[1]) - f(w[0])).norm())
            .fold(0.0, f64::max)
    };
    let reference = |r: &LogRow| Vector3::new(r.ref_n, r.ref_e, r.ref_d);
    let measured = |r: &LogRow| Vector3::new(r.n, r.e, r.d);
    let (ref_in, pos_in) = (step(&reference, 19.9, 22.0), step(&measured, 19.9, 22.0));
    let (ref_all, pos_all) = (step(&reference, 10.0, 45.0), step(&measured, 10.0, 45.0));
    println!(
        "largest step a sample: reference {ref_in:.3} m, position {pos_in:.3} m after the reset; {ref_all:.3}, {pos_all:.3} m over the mission"
    );
    assert!(
        pos_in < 0.1 && ref_in <= ref_all,
        "position {pos_in:.3} m, reference {ref_in:.3} m"
    );
}

#[test]
fn a_short_glitch_is_flown_through_and_a_long_one_hands_the_vehicle_back() {
    // 1 s of glitch, within the 2 s grace: flown through; its recovery's step is taken out.
    let short = fly(AutopilotKind::Px4, &["gps-glitch@20:1"], "short");
    let s = &short.0.summary;
    assert!(
        short.1.crash.is_none() && s.completed,
        "{:?} {:?}",
        short.1.crash,
        s.reason
    );
    assert!(s.estimator_unhealthy_s > 0.5 && s.estimator_unhealthy_s < 2.0, "{s:?}");
    assert_eq!(s.estimator_steps, 1, "the step back at the recovery: {s:?}");
    // The estimate drifts 0.42 m in the glitch and the vehicle with it (nothing on board can
    // tell); at the recovery that step is taken out, then given back at a walk.
    let before = worst_truth_error(&short, 10.0, 20.0);
    let after = worst_truth_error(&short, 20.0, 30.0);
    println!("short glitch: worst true error {before:.3} m before, {after:.3} m during and after");
    assert!(
        after < before + 0.5,
        "during and after the glitch: {after:.3} m (before {before:.3} m)"
    );
    // 4 s of glitch, on both autopilots: control goes back to the autopilot after the grace.
    for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
        let long = fly(kind, &["gps-glitch@20:4"], "long");
        let s = &long.0.summary;
        let why = s.reason.clone().unwrap_or_default();
        println!("{kind:?}: {why}");
        assert!(
            !s.completed && why.contains("estimator reported itself unhealthy"),
            "{kind:?}: {why}"
        );
        assert!(why.contains("GPS glitch"), "{kind:?}: {why}");
        assert!(long.1.crash.is_none(), "{kind:?}: {:?}", long.1.crash);
        // Stopped within the grace and the reports' period (2 Hz) after the glitch began.
        let last = long
            .0
            .log
            .iter()
            .filter(|r| r.phase == "mission")
            .map(|r| r.t)
            .fold(0.0, f64::max);
        assert!(
            (21.9..23.0).contains(&last),
            "{kind:?}: last mission row at {last:.2} s"
        );
    }
}

#[test]
fn an_unhealthy_estimator_is_not_engaged() {
    // Glitching from boot for a minute: the companion waits 30 s, then refuses; nothing flies.
    let flown = fly(AutopilotKind::Px4, &["gps-glitch@0:60"], "refused");
    let s = &flown.0.summary;
    let why = s.reason.clone().unwrap_or_default();
    assert!(why.starts_with("not engaging") && why.contains("GPS glitch"), "{why}");
    assert_eq!(s.flight_time_s, None, "never armed: {s:?}");
    assert!(s.commands_sent > 0, "it streamed setpoints while it waited");
    let highest = flown
        .1
        .truth
        .iter()
        .map(|t| -t.position_ned[2])
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(highest < 0.05, "the vehicle rose {highest:.2} m");
}
