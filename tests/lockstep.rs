//! Lockstep flights (`demo --lockstep`, `sweep`): the simulator and the companion on one paused
//! clock, over the same loopback sockets. A seed must give the same flight bit for bit, and the
//! flight must be the one a vehicle flies in real time: in the forest, a replan asked every
//! 0.5 s of flown time (a real vehicle's rate, which a 10x-speed simulation had hidden) used to
//! start each new plan from an offset the vehicle had meanwhile flown out of, and cascade.

use wind_driver::cmd::demo::{SimFlight, fly_lockstep};
use wind_driver::config::load_world;
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::mission::Mission;
use wind_sitl::vehicle::estimator::Telemetry;

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn forest(wind: &str, seed: u64) -> SimFlight {
    let mut f = SimFlight::new(AutopilotKind::Px4, wind);
    f.telemetry = Telemetry::parse("gps").unwrap();
    f.seed = seed;
    f.world = Some(load_world(&root().join("config/worlds/forest.toml")).unwrap());
    f.mission = Mission::load(&root().join("config/missions/forest.toml")).unwrap();
    f
}

#[test]
fn a_seed_gives_the_same_flight_bit_for_bit() {
    // With replans (the forest) and without (ArduPilot in turbulence), each flown twice, with
    // the other core busy the second time.
    for f in [forest("const:0,6,0", 2), {
        let mut f = SimFlight::new(AutopilotKind::ArduPilot, "r15:6");
        f.telemetry = Telemetry::parse("gps").unwrap();
        f.seed = 3;
        f
    }] {
        let (a, sim_a) = fly_lockstep(&f).unwrap();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let hog = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        };
        let (b, sim_b) = fly_lockstep(&f).unwrap();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        hog.join().unwrap();
        assert!(a.summary.completed, "{:?}", a.summary.reason);
        // The simulator answers SET_MESSAGE_INTERVAL with the sample it has just sent, within
        // the same simulated millisecond here: a repeat, ignored, not an out-of-order rejection
        // (every demo printed "rejected: out of order 1" before).
        assert_eq!(a.summary.rejected.out_of_order, 0, "{:?}", a.summary.rejected);
        assert!(a.summary.rejected.repeated >= 1, "{:?}", a.summary.rejected);
        assert!(a.log.len() > 3000, "{} rows", a.log.len());
        assert_eq!(a.log.len(), b.log.len());
        for (k, (x, y)) in a.log.iter().zip(&b.log).enumerate() {
            let bits = |r: &wind_driver::flight::summary::LogRow| {
                [
                    r.t,
                    r.n,
                    r.e,
                    r.d,
                    r.ref_n,
                    r.ref_e,
                    r.thrust_n,
                    r.wind_n_est,
                    r.wind_e_est,
                ]
                .map(f64::to_bits)
            };
            assert_eq!(bits(x), bits(y), "row {k} differs");
        }
        assert_eq!(a.summary.rmse_m.map(f64::to_bits), b.summary.rmse_m.map(f64::to_bits));
        assert_eq!(a.summary.replans, b.summary.replans);
        assert_eq!(sim_a.sim_time_s.to_bits(), sim_b.sim_time_s.to_bits());
        assert_eq!(
            sim_a.min_clearance_m.map(f64::to_bits),
            sim_b.min_clearance_m.map(f64::to_bits)
        );
    }
}

#[test]
fn forest_replans_from_the_measured_state_do_not_cascade() {
    // Seeds that cascaded (8 to 22 replans, errors of 5 to 9 m) before the replan waited for its
    // switch to settle and carried the offset as the controller closes it; 20 seeds each way now
    // give at most 1 replan and 0.91 m of error.
    for seed in [6, 11, 12] {
        let (flight, sim) = fly_lockstep(&forest("const:0,6,0", seed)).unwrap();
        let s = &flight.summary;
        let max = s.max_error_m.unwrap_or(f64::INFINITY);
        println!(
            "seed {seed}: {} replans, max error {max:.2} m, rmse {:?}",
            s.replans, s.rmse_m
        );
        assert!(s.completed && sim.crash.is_none(), "{:?} {:?}", s.reason, sim.crash);
        assert!(
            s.replans <= 3 && s.plan_failures == 0,
            "{} replans, {} failed",
            s.replans,
            s.plan_failures
        );
        assert!(max < 1.0, "max error {max:.2} m");
        assert!(
            sim.min_clearance_m.is_some_and(|c| c >= 0.3),
            "{:?}",
            sim.min_clearance_m
        );
    }
}

#[test]
fn an_ardupilot_landing_on_an_ekf_estimate_is_seen_and_completes() {
    // On the estimate the velocity on the ground wanders by 0.1-0.2 m/s for seconds, and the
    // stillness the touchdown waited for never came on these seeds: ArduCopter, which declares
    // itself landed only at minimum thrust, never did, and the flights ended after the 60 s
    // landing timeout. The touchdown is now also seen when the vehicle has stopped following
    // the descent by 1 m.
    for seed in [4, 6] {
        let mut f = forest("calm", seed);
        f.autopilot = AutopilotKind::ArduPilot;
        let (flight, sim) = fly_lockstep(&f).unwrap();
        let s = &flight.summary;
        println!(
            "seed {seed}: {:?}, flight {:.1} s",
            s.reason,
            s.flight_time_s.unwrap_or(f64::NAN)
        );
        assert!(s.completed && sim.crash.is_none(), "{:?} {:?}", s.reason, sim.crash);
        assert!(s.flight_time_s.is_some_and(|t| t < 45.0), "{:?}", s.flight_time_s);
    }
}

#[test]
fn a_lockstep_recording_keeps_every_frame() {
    // 200x real time outruns the tlog writer; a lockstep flight's sender waits for it instead
    // of dropping (24 033 of about 24 500 frames were lost before).
    let dir = std::env::temp_dir().join(format!("wind-lockstep-rec-{}", std::process::id()));
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
    f.record = Some(dir.join("flight.tlog"));
    let (flight, _) = fly_lockstep(&f).unwrap();
    let r = flight.recording.expect("a recording");
    println!("{} frames, {} dropped", r.frames, r.dropped);
    assert!(r.frames > 20_000 && r.dropped == 0 && r.write_errors == 0, "{r:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
