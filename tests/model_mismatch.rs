//! A wrong vehicle model in the companion (mass, rotor drag, hover throttle) against the
//! simulator's truth: the tracking must stay within 1.5x of the matched model's
//! (`wind-driver experiment mismatch` prints the whole table).

use wind_driver::cmd::demo::{SimFlight, fly_simulated};
use wind_driver::cmd::experiment::{CASES, hover_rmse, mismatched};
use wind_driver::config::CompanionConfig;
use wind_driver::flight::engage::AutopilotKind;
use wind_sitl::autopilot::Personality;
use wind_sitl::vehicle::estimator::Telemetry;

#[test]
fn the_model_is_put_wrong_where_the_companion_reads_it() {
    let base = CompanionConfig::bundled();
    let worst = CASES.last().unwrap();
    let c = mismatched(&base, worst, Personality::Px4);
    assert!((c.vehicle.mass_kg - 1.65).abs() < 1e-12, "{}", c.vehicle.mass_kg);
    // The observer and the controller's drag cancellation read the drag from here.
    assert!((c.observer.observer.drag_xy_n_s_per_m - 0.7 * 0.615).abs() < 1e-12);
    // The simulated PX4's MPC_THR_HOVER is 0.5.
    assert_eq!(c.vehicle.hover_throttle, Some(0.45));
    assert_eq!(
        mismatched(&base, &CASES[0], Personality::Px4).vehicle.hover_throttle,
        None
    );
}

#[test]
fn the_r10_hover_stays_within_1_5x_of_the_matched_model() {
    let base = CompanionConfig::bundled();
    let rmse: Vec<f64> = CASES
        .iter()
        .map(|m| hover_rmse(&mismatched(&base, m, Personality::Px4), 8.0, Telemetry::Ideal, 3).unwrap())
        .collect();
    println!("R15 8 m/s hover RMSE (m) per case: {rmse:.4?}");
    // Measured: matched 0.0383 m; mass and drag leave it unchanged to 3 digits (the loop works
    // in accelerations and the observer absorbs the drag model's error); a hover throttle 10 %
    // low gives 0.0424 m (1.11x), the combined worst case the same.
    for (m, r) in CASES.iter().zip(&rmse) {
        assert!(*r <= 1.5 * rmse[0], "{}: {r} against {}", m.name, rmse[0]);
    }
    // The perturbation reaches the loop: the hover throttle's error shows (measured 1.11x).
    assert!(rmse[5] > 1.05 * rmse[0], "{rmse:?}");
    assert!(rmse[0] < 0.05, "{rmse:?}");
}

fn flight_rmse(config: CompanionConfig) -> f64 {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut f = SimFlight::new(AutopilotKind::Px4, "r15:6");
    f.config = config;
    let (flight, sim) = rt.block_on(fly_simulated(&f)).unwrap();
    assert!(sim.crash.is_none() && flight.summary.completed, "{:?}", flight.summary);
    flight.summary.rmse_m.unwrap()
}

#[test]
fn the_r15_mission_with_the_worst_model_stays_within_1_5x_of_the_matched_one() {
    let base = CompanionConfig::bundled();
    let matched = flight_rmse(base.clone());
    let worst = flight_rmse(mismatched(&base, CASES.last().unwrap(), Personality::Px4));
    println!(
        "R15 6 m/s mission RMSE: matched {matched:.4} m, mass +10 %, drag -30 %, hover throttle -10 %: {worst:.4} m"
    );
    // Measured 0.0296 and 0.0333 m (1.13x).
    assert!(worst <= 1.5 * matched, "{worst} against {matched}");
    assert!(matched < 0.045, "{matched}");
}
