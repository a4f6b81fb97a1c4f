//! The landing on an autopilot that is strict about it: the simulated ArduCopter declares itself
//! landed only after 1 s at minimum thrust, still and level, and refuses a disarm before. The
//! companion must drive the thrust to its minimum after touchdown, wait for the landed state,
//! then disarm, with no refusal on the way. Asserted from a ground station's view.

mod common;

use common::Gcs;
use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
use std::time::Duration;
use wind_driver::cmd::demo::{SimFlight, free_loopback_addr, start_sim};
use wind_driver::flight::engage::AutopilotKind;

async fn land(kind: AutopilotKind) {
    let mut f = SimFlight::new(kind, "const:0,3,0");
    f.speed = 10.0;
    f.mission.hover_s = 1.0;
    let gcs = Gcs::attach(&mut f).await;
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let flight = common::fly_to_the_end(&f, companion, 60).await;
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    assert!(s.completed, "{s:?}");
    assert!(!s.forced_disarm, "the autopilot reported landed: no force was needed");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let seen = gcs.snapshot();
    let b = seen.last_beat().unwrap();
    assert!(!b.armed, "still armed");
    let z = seen.positions.last().unwrap().2[2];
    assert!(z > -0.05, "disarmed at {z} m");
    assert!(seen.texts_with("Disarming denied").is_empty(), "{:?}", seen.texts);
    let disarm_acks: Vec<_> = seen
        .acks
        .iter()
        .filter(|a| a.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        .collect();
    println!("arm/disarm acks: {disarm_acks:?}");
    assert!(disarm_acks.iter().all(|a| a.1 == MavResult::MAV_RESULT_ACCEPTED));
    // Touchdown to disarm, on the vehicle clock: minimum thrust, the detector's 1 s, the wait.
    let idle: Vec<_> = flight
        .log
        .iter()
        .filter(|r| r.phase == "idle" || r.phase == "disarm")
        .collect();
    let (t0, t1) = (idle.first().unwrap().t, idle.last().unwrap().t);
    println!("{} s from touchdown to the last command", t1 - t0);
    assert!(
        idle.iter().all(|r| r.thrust_n == 0.0),
        "thrust above the minimum after touchdown"
    );
    assert!(t1 - t0 < 5.0, "{} s", t1 - t0);
    assert!(sitl.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_lands_waits_for_its_land_detector_and_disarms() {
    land(AutopilotKind::ArduPilot).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_lands_and_disarms() {
    land(AutopilotKind::Px4).await;
}

/// The estimated altitude of the ground moves during a flight (PX4 SIH: by up to 0.8 m in a
/// minute). The descent must go on until it meets the ground, wherever the estimate puts it: one
/// that stopped 0.5 m below the takeoff altitude hovered above a ground that had moved lower
/// until the 60 s timeout. Here the estimate sinks steadily, 1.5 cm/s, so the case is certain.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_lands_on_a_ground_its_estimate_moved_lower_during_the_flight() {
    use wind_sitl::vehicle::estimator::{EstimatorModel, Telemetry};
    let mut f = SimFlight::new(AutopilotKind::Px4, "calm");
    f.speed = 10.0;
    f.telemetry = Telemetry::Estimator(EstimatorModel {
        altitude_drift_m: 0.0,
        altitude_drift_rate_m_s: -0.015,
        ..EstimatorModel::px4_sih()
    });
    let companion = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, companion).await.unwrap();
    let flight = common::fly_to_the_end(&f, companion, 90).await;
    let at = |phase: &str| {
        flight
            .log
            .iter()
            .filter(|r| r.phase == phase)
            .map(|r| (r.t, r.d))
            .collect::<Vec<_>>()
    };
    let (mission, land) = (at("mission"), at("land"));
    let (takeoff_d, ground_d) = (mission[0].1, flight.log.last().unwrap().d);
    let land_s = land.last().unwrap().0 - land[0].0;
    println!(
        "estimated ground {takeoff_d:+.3} m at takeoff, {ground_d:+.3} m after the landing ({:+.3} m lower); landing {land_s:.1} s",
        ground_d - takeoff_d
    );
    assert!(flight.summary.completed, "{:?}", flight.summary);
    assert!(
        land_s < 25.0,
        "landing took {land_s:.1} s (a descent that stops above the ground times out at 60 s)"
    );
    assert!(
        ground_d - takeoff_d > 0.6,
        "the case is not made: {takeoff_d} -> {ground_d}"
    );
    assert!(sitl.stop().await.crash.is_none());
}

/// In an updraft (air rising at 3 m/s, with gusts) the touchdown rule must not fire in the air:
/// the companion cuts the thrust to its minimum only where the simulator's truth has the
/// vehicle on the ground, and nothing crashes. Lockstep, both personalities, gps telemetry.
#[test]
fn in_an_updraft_the_thrust_is_cut_only_on_the_ground() {
    for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
        let (flight, sim) = fly_to_the_ground(&on_gps(kind, "const:2,0,-3+ou:0,0,0,1,2", 4));
        let cut = flight
            .log
            .iter()
            .find(|r| r.phase == "idle")
            .unwrap_or_else(|| panic!("{kind:?}: no touchdown"));
        let truth = sim
            .truth
            .iter()
            .min_by(|a, b| (a.t_s - cut.t).abs().total_cmp(&(b.t_s - cut.t).abs()))
            .expect("truth samples");
        let height = -truth.position_ned[2];
        println!(
            "{kind:?}: thrust cut at vehicle t {:.2} s, {height:.3} m above the ground (truth)",
            cut.t
        );
        assert!(
            height < 0.05,
            "{kind:?}: the thrust was cut {height:.3} m above the ground"
        );
        // On the ground the reference held is where the vehicle sat down, not the takeoff point
        // (the plots drew a leg back to it, and a 12 m error spike).
        let worst = flight
            .log
            .iter()
            .filter(|r| r.phase == "idle" || r.phase == "disarm")
            .map(|r| (r.n - r.ref_n).hypot(r.e - r.ref_e))
            .fold(0.0f64, f64::max);
        assert!(
            worst < 0.3,
            "{kind:?}: the held reference is {worst:.2} m from the vehicle on the ground"
        );
        let starts = wind_driver::plots::phase_starts(&flight.log);
        assert_eq!(
            starts.iter().map(|s| s.0).collect::<Vec<_>>(),
            ["mission", "landing", "touchdown"]
        );
        assert!(starts.windows(2).all(|w| w[0].1 < w[1].1), "{starts:?}");
    }
}

/// On an EKF's estimate the velocity on the ground wanders, so the stop is seen late, and until
/// it is the landing's reference goes on down below a vehicle that is already down: the error
/// plot ramped to 2.5 m, then 1.27 m. The evidence now includes stopping vertically with the
/// reference 0.3 m below, and not falling at the minimum thrust; and the observer's estimate
/// goes back to the integrator when the first evidence stops it, so the thrust does not rise on
/// the ground. Over seeds 1-12, both personalities, `gps` telemetry, default mission in 5 m/s:
/// the reference at most 0.665 m below the vehicle (1.365 m before, median 0.49 against 0.6)
/// and the thrust cut at most 1.40 s after the truth's ground contact (3.22 s before). A user
/// needs the cut within 1.5 s (ArduCopter's own detector takes 1 s) and no reference running
/// off: bounds 1.5 s and 0.75 m.
#[test]
fn on_an_estimate_the_touchdown_is_seen_soon_and_the_reference_does_not_run_away() {
    let mut late = Vec::new();
    for seed in 1..=12 {
        for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
            let (flight, sim) = fly_to_the_ground(&on_gps(kind, "const:0,5,0", seed));
            let below = flight
                .log
                .iter()
                .filter(|r| r.phase == "land")
                .map(|r| r.ref_d - r.d)
                .fold(f64::MIN, f64::max);
            let (ground_t, cut_t, _) = touchdown_by_truth(&flight, &sim);
            println!(
                "{kind:?} seed {seed}: reference at most {below:.3} m below; thrust cut {:.2} s after ground contact",
                cut_t - ground_t
            );
            if below >= 0.75 || cut_t - ground_t >= 1.5 {
                late.push(format!("{kind:?} seed {seed}: {below:.3} m, {:.2} s", cut_t - ground_t));
            }
        }
    }
    assert!(late.is_empty(), "{late:?}");
}

/// At a telemetry radio's rates (57600 baud: the companion asks 43 Hz attitude and 21.5 Hz
/// position) the touchdown's 0.5 s of evidence is half as many samples. The thrust must still be
/// cut on the ground by the truth, and soon. Lockstep at the radio's rates (the bandwidth itself
/// is `slow_link.rs`'s, in real time), `gps` telemetry, seeds 1-4, both personalities, 5 m/s.
#[test]
fn at_a_radio_s_rates_the_touchdown_is_seen_on_the_ground_and_soon() {
    for seed in 1..=4 {
        for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
            let mut f = on_gps(kind, "const:0,5,0", seed);
            f.config.link.link_bytes_per_s = Some(5760.0);
            let (flight, sim) = fly_to_the_ground(&f);
            let s = &flight.summary;
            let pos_hz = s.telemetry_hz.get("LOCAL_POSITION_NED").copied().unwrap_or(0.0);
            assert!(
                s.position_rate_requested_hz < 25.0 && pos_hz < 25.0,
                "{kind:?}: position at {pos_hz} Hz"
            );
            let (ground_t, cut_t, height) = touchdown_by_truth(&flight, &sim);
            println!(
                "{kind:?} seed {seed}: position at {pos_hz:.1} Hz; thrust cut {:.2} s after ground contact, {height:.3} m up (truth)",
                cut_t - ground_t
            );
            assert!(
                height < 0.05,
                "{kind:?} seed {seed}: cut {height:.3} m above the ground"
            );
            assert!(
                cut_t - ground_t < 2.0,
                "{kind:?} seed {seed}: {:.2} s",
                cut_t - ground_t
            );
        }
    }
}

/// When the landing met the ground by the simulator's truth (first under 1 cm, vehicle s), when
/// the companion cut the thrust (its first zero-thrust step), and how high it was then (m).
fn touchdown_by_truth(
    flight: &wind_driver::flight::summary::Flight,
    sim: &wind_sitl::server::RunSummary,
) -> (f64, f64, f64) {
    let land_t = flight.log.iter().find(|r| r.phase == "land").expect("a landing").t;
    let ground_t = sim
        .truth
        .iter()
        .find(|x| x.t_s > land_t && -x.position_ned[2] < 0.01)
        .expect("on the ground by the truth")
        .t_s;
    let cut_t = flight.log.iter().find(|r| r.phase == "idle").expect("a touchdown").t;
    let at_cut = sim
        .truth
        .iter()
        .min_by(|a, b| (a.t_s - cut_t).abs().total_cmp(&(b.t_s - cut_t).abs()))
        .expect("truth samples");
    (ground_t, cut_t, -at_cut.position_ned[2])
}

/// The default mission in `wind` on the simulator's `gps` telemetry, seed `seed`.
fn on_gps(kind: AutopilotKind, wind: &str, seed: u64) -> SimFlight {
    let mut f = SimFlight::new(kind, wind);
    f.telemetry = wind_sitl::vehicle::estimator::Telemetry::parse("gps").unwrap();
    f.seed = seed;
    f
}

/// Fly `f` in lockstep; it must complete (landed, disarmed) without a crash.
fn fly_to_the_ground(f: &SimFlight) -> (wind_driver::flight::summary::Flight, wind_sitl::server::RunSummary) {
    let (flight, sim) = wind_driver::cmd::demo::fly_lockstep(f).unwrap();
    let (kind, seed) = (f.autopilot, f.seed);
    assert!(
        flight.summary.completed,
        "{kind:?} seed {seed}: {:?}",
        flight.summary.reason
    );
    assert!(sim.crash.is_none(), "{kind:?} seed {seed}: {:?}", sim.crash);
    (flight, sim)
}
