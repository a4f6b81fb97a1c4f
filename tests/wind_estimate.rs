//! The filtered wind (what WIND_COV sends and the planner takes) in steady 5 m/s toward east, on
//! the default `gps` telemetry, over 10 lockstep seeds of the default mission: its RMSE against
//! the simulator's true wind, per axis. Then the same seeds with the estimate's slow attitude
//! error taken out (everything else of `gps` kept): what is left of the worst seed says how much
//! of it is that tilt error, which no observer fed the autopilot's attitude can see (a tilt of
//! 0.75 degrees, the preset's 1 sigma, reads as g 0.013 / (A/m) = 0.31 m/s of wind).

use wind_driver::cmd::demo::{SimFlight, fly_lockstep, wind_truth};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::plots::WindErrors;
use wind_sitl::vehicle::estimator::{EstimatorModel, Telemetry};

/// The filtered wind's RMSE (north, east; m/s) and mean error of each seed.
fn per_seed(model: EstimatorModel) -> Vec<([f64; 2], [f64; 2])> {
    (1..=10)
        .map(|seed| {
            let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,5,0");
            f.telemetry = Telemetry::Estimator(model);
            f.seed = seed;
            let (flight, sim) = fly_lockstep(&f).unwrap();
            assert!(flight.summary.completed, "seed {seed}: {:?}", flight.summary.reason);
            let w = WindErrors::of(&flight.log, &wind_truth(&sim)).expect("wind compared");
            (w.wind_rmse_m_s, w.wind_mean_error_m_s)
        })
        .collect()
}

fn median_and_worst(rows: &[([f64; 2], [f64; 2])], axis: usize) -> (f64, f64) {
    let mut v: Vec<f64> = rows.iter().map(|r| r.0[axis]).collect();
    v.sort_by(f64::total_cmp);
    ((v[4] + v[5]) / 2.0, v[9])
}

#[test]
fn the_filtered_wind_is_within_0_3_m_s_and_its_worst_seeds_are_the_estimates_tilt() {
    let gps = per_seed(EstimatorModel::px4_sih());
    let level = per_seed(EstimatorModel {
        attitude_error_deg: [0.0, EstimatorModel::px4_sih().attitude_error_deg[1]],
        ..EstimatorModel::px4_sih()
    });
    for (axis, name) in [(0, "north"), (1, "east")] {
        let (med, worst) = median_and_worst(&gps, axis);
        let (med_level, worst_level) = median_and_worst(&level, axis);
        println!(
            "{name}: gps median {med:.3} worst {worst:.3} m/s; without the tilt error median {med_level:.3} worst {worst_level:.3}"
        );
        // Measured: north 0.193 / 0.415, east 0.207 / 0.330 (the east mean error was +0.3 m/s
        // on exact state with a linear drag model, 0.09 with the quadratic one).
        assert!(med <= 0.3, "{name}: median {med}");
        assert!(worst <= 0.5, "{name}: worst {worst}");
        // Without the tilt error every seed meets 0.3 m/s (measured worst: see the print).
        assert!(worst_level <= 0.3, "{name}: worst without the tilt error {worst_level}");
    }
    let means: Vec<[f64; 2]> = gps.iter().map(|r| r.1).collect();
    println!("per-seed mean errors (N, E) on gps: {means:?}");
}
