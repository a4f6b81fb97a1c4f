//! `identify` on flights of the bundled simulator, on its default (estimator) telemetry: the
//! identification mission flown, recorded, and fitted, against the simulated airframes' truth.

use std::path::{Path, PathBuf};
use std::process::Command;
use wind_driver::cmd::demo::{SimFlight, fly_lockstep};
use wind_driver::cmd::identify::{vehicle_fit, with_vehicle};
use wind_driver::config::CompanionConfig;
use wind_driver::estimation::identify::{Fit, FitOptions, fit_with_delay};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::mission::Mission;
use wind_driver::replay::identify_log;
use wind_sitl::physics::vehicle_params::VehicleParams;
use wind_sitl::vehicle::estimator::{EstimatorModel, Telemetry};

// The simulator's gravity, the one its hover is computed with.
use wind_sitl::physics::dynamics::GRAVITY;

/// The airframe's rotor drag per unit mass at hover, 4 ω_hover k / m (1/s): horizontal, vertical.
fn drag_truth(v: &VehicleParams) -> (f64, f64) {
    let omega = (v.mass_kg * GRAVITY / (4.0 * v.thrust_coeff_n_s2)).sqrt();
    (
        4.0 * omega * v.rotor_drag_xy_kg_per_rad / v.mass_kg,
        4.0 * omega * v.rotor_drag_z_kg_per_rad / v.mass_kg,
    )
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wd-identify-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Fly `mission` on `vehicle` with the companion's `config`, calm air, gps telemetry, and
/// record it to `tlog`.
fn fly(vehicle: VehicleParams, config: CompanionConfig, mission: Mission, tlog: &Path) {
    let mut f = SimFlight::new(AutopilotKind::Px4, "calm");
    f.telemetry = Telemetry::parse("gps").expect("preset");
    f.vehicle = vehicle;
    f.config = config;
    f.mission = mission;
    f.record = Some(tlog.to_path_buf());
    let (_, sim) = fly_lockstep(&f).expect("flight");
    assert!(sim.crash.is_none(), "{:?}", sim.crash);
}

fn identification_mission() -> Mission {
    Mission::load(Path::new("config/missions/identify.toml")).expect("bundled mission")
}

fn fit_of(tlog: &Path) -> Fit {
    let data = std::fs::read(tlog).expect("tlog");
    let log = identify_log::read(&data).expect("a log to fit");
    assert_eq!(log.thrust_source, identify_log::ThrustSource::Commands);
    fit_with_delay(|d| log.samples(d), &FitOptions::default()).expect("fit")
}

fn within(got: f64, want: f64, rel: f64) -> bool {
    (got - want).abs() <= rel * want
}

/// Check a fit against the airframe; the simulated PX4 maps thrust through MPC_THR_HOVER 0.5.
fn check(name: &str, f: &Fit, v: &VehicleParams) {
    let (xy, z) = drag_truth(v);
    println!(
        "{name}: hover {:.4} (truth 0.5), A/m xy {:.4} ± {:.4} (truth {xy:.4}), z {:.4} ± {:.4} (truth {z:.4}), wind N {:.2} E {:.2}, thrust delay {:.3} s",
        f.hover_throttle.value,
        f.drag_xy_per_s.value,
        2.0 * f.drag_xy_per_s.std_error,
        f.drag_z_per_s.value,
        2.0 * f.drag_z_per_s.std_error,
        f.wind_ne_m_s[0].value,
        f.wind_ne_m_s[1].value,
        f.thrust_delay_s,
    );
    assert!(f.refusal().is_none(), "{name}: {:?}", f.refusal());
    assert!(within(f.hover_throttle.value, 0.5, 0.02), "{name}: {f:?}");
    assert!(within(f.drag_xy_per_s.value, xy, 0.10), "{name}: {f:?}");
    // Seeds 1-5 measured -2..+5 % (default) and -3..+10 % (Hummingbird) with the thrust delay
    // fitted; the vertical is the least excited axis, and the one the companion needs least.
    assert!(within(f.drag_z_per_s.value, z, 0.15), "{name}: {f:?}");
    assert!(f.quadratic.held_out_linear_m_s2.is_finite());
}

#[test]
fn identifies_both_bundled_vehicles_on_estimator_telemetry() {
    for (name, v) in [
        ("default", VehicleParams::default_1_5kg()),
        ("hummingbird", VehicleParams::hummingbird()),
    ] {
        let tlog = out_dir(name).join("flight.tlog");
        fly(v.clone(), CompanionConfig::bundled(), identification_mission(), &tlog);
        let f = fit_of(&tlog);
        check(name, &f, &v);
        // What `--out` writes is a configuration the companion takes, with the fit in it.
        let base = CompanionConfig::bundled();
        let m = vehicle_fit(&f, &base);
        let text = with_vehicle(CompanionConfig::bundled_text(), &m, &f, "flight.tlog").expect("section");
        let c = CompanionConfig::from_toml("fitted.toml", &text).expect("it loads");
        assert_eq!(c.vehicle.hover_throttle, Some((m.hover_throttle * 1e4).round() / 1e4));
        assert!((c.vehicle.drag_xy_n_s_per_m - f.drag_xy_per_s.value * 1.5).abs() < 1e-3);
        assert_eq!(c.control, base.control, "the other sections are the base's");
    }
}

#[test]
fn a_wrong_starting_model_gives_the_same_fit() {
    let v = VehicleParams::default_1_5kg();
    // Half the drag, a hover throttle 20 % low, a third more mass.
    let text = CompanionConfig::bundled_text()
        .replace("mass_kg = 1.5", "mass_kg = 2.0")
        .replace("# hover_throttle = 0.5", "hover_throttle = 0.4")
        .replace("drag_xy_n_s_per_m = 0.615", "drag_xy_n_s_per_m = 0.3")
        .replace("drag_z_n_s_per_m = 1.23", "drag_z_n_s_per_m = 0.6");
    let wrong = CompanionConfig::from_toml("wrong.toml", &text).expect("config");
    assert_eq!(wrong.vehicle.hover_throttle, Some(0.4));
    let dir = out_dir("wrong");
    fly(
        v.clone(),
        wrong.clone(),
        identification_mission(),
        &dir.join("first.tlog"),
    );
    let first = fit_of(&dir.join("first.tlog"));
    check("from the wrong model", &first, &v);
    // Fly again on the fitted model, fit again: the same within the fit's own confidence.
    let m = vehicle_fit(&first, &wrong);
    let fitted_text = with_vehicle(&text, &m, &first, "first.tlog").expect("section");
    let fitted = CompanionConfig::from_toml("fitted.toml", &fitted_text).expect("config");
    fly(v.clone(), fitted, identification_mission(), &dir.join("second.tlog"));
    let second = fit_of(&dir.join("second.tlog"));
    check("from the fitted model", &second, &v);
    assert!(within(second.hover_throttle.value, first.hover_throttle.value, 0.01));
    let (a, b) = (&first.drag_xy_per_s, &second.drag_xy_per_s);
    let both = 2.0 * a.std_error.hypot(b.std_error);
    assert!((a.value - b.value).abs() <= both, "{a:?} against {b:?}");
}

#[test]
fn a_hover_and_a_file_that_is_no_flight_are_refused_in_one_line() {
    let dir = out_dir("hover");
    let tlog = dir.join("hover.tlog");
    let mut m = Mission::default_mission();
    m.hover_s = 30.0;
    m.waypoints.clear();
    fly(VehicleParams::default_1_5kg(), CompanionConfig::bundled(), m, &tlog);
    let junk = dir.join("junk.tlog");
    std::fs::write(&junk, b"this is not a tlog at all, only text").expect("junk");
    // A ground station's log of a real flight (ArduCopter, 2013): no local position at all.
    let gcs = PathBuf::from("tests/data/tlogs/apm-copter-2013-v1.tlog");
    for (file, says) in [
        (&tlog, "horizontal drag"),
        (&junk, "not a tlog"),
        (&gcs, "ground-station log"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_wind-driver"))
            .arg("identify")
            .arg(file)
            .output()
            .expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(says), "{err}");
        assert!(out.stdout.is_empty());
    }
}

/// Fly the default mission in 5 m/s from the west on `config` and `telemetry` and return the
/// mean wind-estimate error against the simulator's truth, as `demo` reports it (north, east, m/s).
fn mean_wind_error(config: &CompanionConfig, seed: u64, telemetry: Telemetry) -> [f64; 2] {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
    f.telemetry = telemetry;
    f.config = config.clone();
    f.seed = seed;
    let (flight, sim) = fly_lockstep(&f).expect("flight");
    let truth = wind_driver::cmd::demo::wind_truth(&sim);
    let w = wind_driver::plots::WindErrors::of(&flight.log, &truth).expect("wind compared with the truth");
    w.wind_mean_error_m_s
}

/// In steady wind the fit takes the wind out per segment and finds the drag at the airspeeds the
/// vehicle will meet; with that model the companion's wind estimate in the same wind is unbiased
/// to within what the estimate's tilt error allows.
#[test]
fn in_steady_wind_the_fit_separates_wind_and_drag() {
    let v = VehicleParams::default_1_5kg();
    let tlog = out_dir("wind").join("flight.tlog");
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
    f.telemetry = Telemetry::parse("gps").expect("preset");
    f.mission = identification_mission();
    f.record = Some(tlog.clone());
    fly_lockstep(&f).expect("flight");
    let fit = fit_of(&tlog);
    let (xy, _) = drag_truth(&v);
    println!("in 5 m/s east: {fit:?}");
    assert!(fit.refusal().is_none(), "{:?}", fit.refusal());
    assert!((fit.wind_ne_m_s[1].value - 5.0).abs() < 0.35, "{:?}", fit.wind_ne_m_s);
    assert!(fit.wind_ne_m_s[0].value.abs() < 0.35, "{:?}", fit.wind_ne_m_s);
    // The drag at 3-8 m/s of airspeed is above the hover-linearised rotor drag (parasitic drag,
    // faster rotors under tilt): measured 0.431 against 0.409.
    assert!(within(fit.drag_xy_per_s.value, xy * 1.05, 0.10), "{fit:?}");
    let base = CompanionConfig::bundled();
    let m = vehicle_fit(&fit, &base);
    let text = with_vehicle(CompanionConfig::bundled_text(), &m, &fit, "flight.tlog").expect("section");
    let fitted = CompanionConfig::from_toml("fitted.toml", &text).expect("config");
    let gps = Telemetry::parse("gps").expect("preset");
    let mut east: Vec<f64> = (1..=3).map(|s| mean_wind_error(&fitted, s, gps)[1].abs()).collect();
    east.sort_by(f64::total_cmp);
    println!("mean east wind error, seeds 1-3, identified in the wind: {east:?}");
    // Measured 0.10, 0.13, 0.20 here (2026-12-25); docs/identify.md gives `demo` seeds 1-5 (a
    // model fitted in calm air reads high: its drag is that of 1-3 m/s).
    assert!(east[1] <= 0.2, "{east:?}");
    // The same seeds with the estimate's attitude error taken out (the rest of `gps` kept): what
    // is left is the model's own error, one figure on every seed (measured 2026-12-25: east
    // -0.194 to -0.204 m/s; the fitted drag 0.456 ± 0.013 /s, 6 % above the truth at these
    // airspeeds, and the wind 4.88 ± 0.10 m/s: drag and wind trade against each other in one
    // flight); the spread between seeds on `gps` is the estimate's tilt and yaw, which no model
    // of the vehicle takes out.
    let level = Telemetry::Estimator(EstimatorModel {
        attitude_error_deg: [0.0, 0.0],
        attitude_white_deg: 0.0,
        ..EstimatorModel::px4_sih()
    });
    let level: Vec<[f64; 2]> = (1..=3).map(|s| mean_wind_error(&fitted, s, level)).collect();
    println!("mean wind error (N, E), seeds 1-3, without the attitude error: {level:?}");
    for axis in 0..2 {
        let (lo, hi) = level
            .iter()
            .map(|e| e[axis])
            .fold((f64::MAX, f64::MIN), |(a, b), e| (a.min(e), b.max(e)));
        assert!(hi - lo <= 0.05, "axis {axis}: {level:?}");
    }
    assert!(level.iter().flatten().all(|e| e.abs() <= 0.25), "{level:?}");
}

/// Several flights of one vehicle fit together: one model, each flight its own wind segments.
/// A calm flight and one in 5 m/s together give the drag at the airspeeds of both.
#[test]
fn several_flights_fit_together_each_with_its_own_wind() {
    let v = VehicleParams::default_1_5kg();
    let dir = out_dir("joint");
    let mut logs = Vec::new();
    for wind in ["calm", "const:0,5,0"] {
        let tlog = dir.join(format!("{}.tlog", wind.replace([':', ','], "_")));
        let mut f = SimFlight::new(AutopilotKind::Px4, wind);
        f.telemetry = Telemetry::parse("gps").expect("preset");
        f.mission = identification_mission();
        f.record = Some(tlog.clone());
        fly_lockstep(&f).expect("flight");
        logs.push(tlog);
    }
    let identify = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_wind-driver"))
            .args(["-q", "identify"])
            .args(&logs)
            .args(extra)
            .output()
            .expect("wind-driver runs")
    };
    let out = identify(&["--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(j["flights"].as_array().map(Vec::len), Some(2), "{j}");
    let usable = |f: &Fit| f.excitation.usable_s;
    let (calm, windy) = (fit_of(&logs[0]), fit_of(&logs[1]));
    let joint_usable = j["fit"]["excitation"]["usable_s"].as_f64().expect("usable_s");
    assert!(
        (joint_usable - usable(&calm) - usable(&windy)).abs() < 1.0,
        "{joint_usable}"
    );
    let drag = j["fit"]["drag_xy_per_s"]["value"].as_f64().expect("drag");
    let hover = j["fit"]["hover_throttle"]["value"].as_f64().expect("hover");
    println!(
        "drag/mass: calm {:.4}, in wind {:.4}, together {drag:.4} /s; hover together {hover:.4}",
        calm.drag_xy_per_s.value, windy.drag_xy_per_s.value
    );
    // Between the calm-air drag (1-3 m/s) and the windy one (3-8 m/s), within 10 % of the rotor
    // drag 5 % up (measured 0.409, 0.456, 0.433 /s, 2026-12-25).
    let (xy, _) = drag_truth(&v);
    let (lo, hi) = (calm.drag_xy_per_s.value, windy.drag_xy_per_s.value);
    assert!(
        drag > lo.min(hi) && drag < lo.max(hi),
        "{drag} not between {lo} and {hi}"
    );
    assert!(within(drag, xy * 1.05, 0.10), "{drag}");
    assert!(within(hover, 0.5, 0.02), "{hover}");
    // One wind for both flights, calm and windy, would be wrong: refused.
    let out = identify(&["--wind-segment-s", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--wind-segment-s 0"));
}
