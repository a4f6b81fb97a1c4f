//! End-to-end: the companion flies the default mission against the simulator over loopback UDP.

use wind_driver::cmd::demo::{SimFlight, fly_simulated};
use wind_driver::flight::engage::AutopilotKind;

/// The baseline controller (with its integrator) and no observer, as the tracking targets ask.
fn baseline(autopilot: AutopilotKind, wind: &str) -> SimFlight {
    let mut f = SimFlight::new(autopilot, wind);
    f.config.observer.observer.kind = wind_driver::estimation::observer::ObserverKind::None;
    f.config.observer.feedforward = false;
    f
}

fn run(f: SimFlight) -> wind_driver::flight::FlightSummary {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let (flight, sim) = rt.block_on(fly_simulated(&f)).unwrap();
    let s = flight.summary;
    println!(
        "{:?} wind {}: {}",
        f.autopilot,
        f.wind,
        serde_json::to_string(&s).unwrap()
    );
    assert!(sim.crash.is_none(), "{sim:?}");
    assert!(s.completed, "{s:?}");
    assert!(s.tracking_samples > 1000, "{s:?}");
    s
}

#[test]
fn px4_still_air_tracks_within_2_cm() {
    let s = run(baseline(AutopilotKind::Px4, "calm"));
    assert!(s.rmse_m.unwrap() <= 0.02, "rmse {}", s.rmse_m.unwrap());
}

#[test]
fn px4_in_5_m_s_wind_tracks_within_4_cm() {
    let s = run(baseline(AutopilotKind::Px4, "const:0,5,0"));
    assert!(s.rmse_m.unwrap() <= 0.04, "rmse {}", s.rmse_m.unwrap());
}

#[test]
fn ardupilot_still_air_tracks_within_2_cm() {
    let s = run(baseline(AutopilotKind::ArduPilot, "calm"));
    assert!(s.rmse_m.unwrap() <= 0.02, "rmse {}", s.rmse_m.unwrap());
}

#[test]
fn ardupilot_in_5_m_s_wind_tracks_within_4_cm() {
    let s = run(baseline(AutopilotKind::ArduPilot, "const:5,0,0"));
    assert!(s.rmse_m.unwrap() <= 0.04, "rmse {}", s.rmse_m.unwrap());
}

/// The default configuration in gusts: 5 m/s east plus a 2 m/s (σ) gust of 1 s correlation.
/// The paper's gains (the old default) gave 0.26-0.29 m here, the default 0.10-0.13 m
/// (`experiment defaults`); the bound sits between, with room for a loaded host. Half the
/// demo's speed: the host's scheduling stalls count ×speed in simulated time.
fn in_gusts(autopilot: AutopilotKind) -> f64 {
    let mut f = SimFlight::new(autopilot, "const:0,5,0+ou:0,0,0,2,1");
    f.speed = 5.0;
    run(f).rmse_m.unwrap()
}

#[test]
fn px4_in_gusts_the_default_tracks_within_18_cm() {
    let rmse = in_gusts(AutopilotKind::Px4);
    assert!(rmse <= 0.18, "rmse {rmse}");
}

#[test]
fn ardupilot_in_gusts_the_default_tracks_within_18_cm() {
    let rmse = in_gusts(AutopilotKind::ArduPilot);
    assert!(rmse <= 0.18, "rmse {rmse}");
}

/// Through an EKF's telemetry (`Telemetry::Estimator`, the PX4 SIH figures) the companion
/// tracks its measured position at 0.057 m in 5 m/s (2026-12-25; 0.08 m against real PX4 SITL
/// in calm air, docs/real-px4.md), against 0.009 m with the exact state: the lower bound proves
/// the estimator is on.
#[test]
fn px4_through_an_estimators_telemetry_tracks_within_30_cm() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
    f.telemetry =
        wind_sitl::vehicle::estimator::Telemetry::Estimator(wind_sitl::vehicle::estimator::EstimatorModel::px4_sih());
    let s = run(f);
    let rmse = s.rmse_m.unwrap();
    assert!((0.03..=0.15).contains(&rmse), "rmse {rmse}");
    // A clean loopback link rejects nothing.
    assert_eq!(s.rejected.out_of_order, 0, "{:?}", s.rejected);
}

#[test]
fn ardupilot_without_guid_options_bit_3_is_refused_with_a_clear_reason() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut f = SimFlight::new(AutopilotKind::ArduPilot, "calm");
    f.guid_options = 0.0;
    let (flight, sim) = rt.block_on(fly_simulated(&f)).unwrap();
    let s = flight.summary;
    assert!(!s.completed && sim.crash.is_none(), "{s:?}");
    let why = s.reason.unwrap_or_default();
    assert!(why.contains("GUID_OPTIONS") && why.contains("climb rate"), "{why}");
    assert_eq!(s.commands_sent, 0, "nothing was commanded");
}

#[test]
fn iwso_feedforward_beats_the_baseline_twice_in_r15_wind_at_6_m_s() {
    let baseline = run(baseline(AutopilotKind::Px4, "r15:6"));
    let iwso = run(SimFlight::new(AutopilotKind::Px4, "r15:6"));
    println!(
        "R15 6 m/s: baseline RMSE {:.4} m, IWSO-FF {:.4} m",
        baseline.rmse_m.unwrap(),
        iwso.rmse_m.unwrap()
    );
    assert!(
        baseline.rmse_m.unwrap() >= 2.0 * iwso.rmse_m.unwrap(),
        "baseline {} vs IWSO-FF {}",
        baseline.rmse_m.unwrap(),
        iwso.rmse_m.unwrap()
    );
}

#[test]
fn the_wind_estimate_reaches_the_ground_station_as_wind_cov() {
    use mavlink::dialects::ardupilotmega::MavMessage;
    let tlog = std::env::temp_dir().join(format!("wd-windcov-{}.tlog", std::process::id()));
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
    f.record = Some(tlog.clone());
    let s = run(f);
    let data = std::fs::read(&tlog).unwrap();
    std::fs::remove_file(&tlog).ok();
    let mut winds = Vec::new();
    wind_driver::link::tlog::read(&data, |e| {
        if let MavMessage::WIND_COV(w) = e.msg {
            winds.push(w);
        }
    });
    // 5 Hz of wall time while observing: the flight takes about 6 s at 10x.
    println!(
        "{} WIND_COV in {:.1} s of flight",
        winds.len(),
        s.flight_time_s.unwrap()
    );
    assert!(winds.len() >= 15, "{}", winds.len());
    // Mid-flight (hovering or on the square) the estimate reads the 5 m/s east wind (NED y).
    let mid = &winds[winds.len() / 2];
    assert!(
        (mid.wind_y - 5.0).abs() < 0.6 && mid.wind_x.abs() < 0.6 && mid.wind_alt > 1.0,
        "{mid:?}"
    );
    assert!(winds.windows(2).all(|w| w[0].time_usec < w[1].time_usec));
    // The variability (m²/s²) is filled in: small in a steady wind on exact telemetry.
    let v: Vec<_> = winds.iter().map(|w| (w.var_horiz, w.var_vert)).collect();
    assert!(
        v.iter()
            .all(|(h, z)| h.is_finite() && *h >= 0.0 && z.is_finite() && *z >= 0.0),
        "{v:?}"
    );
    assert!(mid.var_horiz < 0.5, "{mid:?}");
}

/// `--track-with autopilot` on the bundled PX4: its own position controller (P on position, PI on
/// velocity, with the reference's velocity and acceleration fed forward) flies the same
/// reference; the companion must beat it by far in wind, on the same metric.
#[test]
fn px4s_own_position_control_flies_the_same_reference_and_the_companion_beats_it() {
    use tokio::sync::watch;
    use wind_driver::cmd::demo::{fly_options, free_loopback_addr, start_sim};
    let fly = |by_autopilot: bool| {
        let f = baseline(AutopilotKind::Px4, "const:0,5,0");
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(async {
            let addr = free_loopback_addr().unwrap();
            let sitl = start_sim(&f, addr).await.unwrap();
            let mut opts = fly_options(&f, addr);
            opts.track_with_autopilot = by_autopilot;
            let (_stop, rx) = watch::channel(None);
            let flight = wind_driver::flight::fly(opts, rx).await.unwrap();
            let sim = sitl.stop().await;
            assert!(sim.crash.is_none() && sim.rejected_setpoints == 0, "{sim:?}");
            flight.summary
        })
    };
    let (ours, theirs) = (fly(false), fly(true));
    for s in [&ours, &theirs] {
        println!(
            "tracked by {}: completed {}, rmse {:?} m, max {:?} m",
            s.position_control, s.completed, s.rmse_m, s.max_error_m
        );
        assert!(s.completed, "{s:?}");
    }
    assert_eq!(
        (ours.position_control, theirs.position_control),
        ("companion", "autopilot")
    );
    let (a, b) = (ours.rmse_m.unwrap(), theirs.rmse_m.unwrap());
    assert!(
        b > 0.05 && a < 0.25 * b,
        "companion {a} m against the autopilot's own {b} m"
    );
}

/// `--track-with autopilot` asks for PX4's own position control as a baseline: an ArduPilot
/// found at the first HEARTBEAT cannot give one, so nothing is commanded and the reason says so
/// (no run flown by the companion and labelled as the autopilot's).
#[test]
fn a_px4_baseline_is_refused_on_ardupilot_before_anything_is_commanded() {
    use tokio::sync::watch;
    use wind_driver::cmd::demo::{fly_options, free_loopback_addr, start_sim};
    let f = SimFlight::new(AutopilotKind::ArduPilot, "calm");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (summary, sim) = rt.block_on(async {
        let addr = free_loopback_addr().unwrap();
        let sitl = start_sim(&f, addr).await.unwrap();
        let mut opts = fly_options(&f, addr);
        opts.track_with_autopilot = true;
        opts.autopilot = None;
        let (_stop, rx) = watch::channel(None);
        let flight = wind_driver::flight::fly(opts, rx).await.unwrap();
        (flight.summary, sitl.stop().await)
    });
    let why = summary.reason.clone().unwrap_or_default();
    println!("{why}");
    assert!(!summary.completed);
    assert!(
        why.contains("--track-with autopilot") && why.contains("nothing was commanded"),
        "{why}"
    );
    assert_eq!(summary.commands_sent, 0, "{summary:?}");
    assert_eq!(summary.flight_time_s, None, "never armed");
    assert!(sim.crash.is_none(), "{sim:?}");
}
