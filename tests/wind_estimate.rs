//! The filtered wind (what WIND_COV sends and the planner takes) in steady 5 m/s toward east, on
//! the default `gps` telemetry, over 10 lockstep seeds of the default mission: its RMSE against
//! the simulator's true wind, per axis. Then the same seeds with the estimate's attitude error
//! taken out (everything else of `gps` kept), and with the attitude error alone (position and
//! velocity exact): what the worst seeds owe to the attitude error, which no observer fed the
//! autopilot's attitude can see. A tilt of 0.75 degrees, the preset's 1 sigma, reads as
//! g 0.013 / (A/m) = 0.31 m/s of wind; a yaw error of 2 degrees turns the ~2 m/s² of force that
//! holds the vehicle in 5 m/s by 0.07 m/s², 0.17 m/s of wind across it.

use wind_driver::cmd::demo::{SimFlight, fly_lockstep, wind_truth};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::plots::WindErrors;
use wind_sitl::vehicle::estimator::{EstimatorModel, Telemetry};

/// The filtered wind's RMSE (north, east; m/s) and mean error of each seed, two flights at once.
fn per_seed(model: EstimatorModel) -> Vec<([f64; 2], [f64; 2])> {
    let fly = |seed: u64| {
        let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
        f.telemetry = Telemetry::Estimator(model);
        f.seed = seed;
        let (flight, sim) = fly_lockstep(&f).unwrap();
        assert!(flight.summary.completed, "seed {seed}: {:?}", flight.summary.reason);
        let w = WindErrors::of(&flight.log, &wind_truth(&sim)).expect("wind compared");
        (w.wind_rmse_m_s, w.wind_mean_error_m_s)
    };
    std::thread::scope(|s| {
        let odd = s.spawn(|| (1..=10).step_by(2).map(fly).collect::<Vec<_>>());
        let even: Vec<_> = (2..=10).step_by(2).map(fly).collect();
        let odd = odd.join().unwrap();
        odd.into_iter().zip(even).flat_map(|(a, b)| [a, b]).collect()
    })
}

fn median_and_worst(rows: &[([f64; 2], [f64; 2])], axis: usize) -> (f64, f64) {
    let mut v: Vec<f64> = rows.iter().map(|r| r.0[axis]).collect();
    v.sort_by(f64::total_cmp);
    ((v[4] + v[5]) / 2.0, v[9])
}

#[test]
fn the_filtered_wind_is_within_0_3_m_s_and_its_worst_seeds_are_the_estimates_attitude() {
    let gps = EstimatorModel::px4_sih();
    let exact = EstimatorModel {
        position_error_m: [0.0, 0.0],
        position_white_m: 0.0,
        velocity_error_m_s: [0.0, 0.0],
        velocity_white_m_s: 0.0,
        rates_white_deg_s: 0.0,
        altitude_drift_m: 0.0,
        transport_delay_s: 0.0,
        ..gps
    };
    let on_gps = per_seed(gps);
    let level = per_seed(EstimatorModel {
        attitude_error_deg: [0.0, 0.0],
        attitude_white_deg: 0.0,
        ..gps
    });
    let attitude_only = per_seed(exact);
    for (axis, name) in [(0, "north"), (1, "east")] {
        let (med, worst) = median_and_worst(&on_gps, axis);
        let (med_level, worst_level) = median_and_worst(&level, axis);
        let (med_att, worst_att) = median_and_worst(&attitude_only, axis);
        println!(
            "{name}: gps median {med:.3} worst {worst:.3} m/s; without the attitude error median \
             {med_level:.3} worst {worst_level:.3}; the attitude error alone median {med_att:.3} worst {worst_att:.3}"
        );
        // Measured 2026-12-25 (the smooth estimate of docs/maths.md §10): north 0.243 / 0.321,
        // east 0.192 / 0.304; without the attitude error 0.043 / 0.070 and 0.110 / 0.123; the
        // attitude error alone 0.234 / 0.302 and 0.187 / 0.302.
        assert!(med <= 0.3, "{name}: median {med}");
        assert!(worst <= 0.5, "{name}: worst {worst}");
        // Without the attitude error every seed meets 0.3 m/s with room.
        assert!(
            worst_level <= 0.2,
            "{name}: worst without the attitude error {worst_level}"
        );
        // With it alone the worst seed is as bad as on the whole of `gps`: the worst seeds are
        // the attitude's.
        assert!(
            worst_att >= 0.85 * worst,
            "{name}: the attitude alone {worst_att}, gps {worst}"
        );
    }
    let means: Vec<[f64; 2]> = on_gps.iter().map(|r| r.1).collect();
    println!("per-seed mean errors (N, E) on gps: {means:?}");
}
