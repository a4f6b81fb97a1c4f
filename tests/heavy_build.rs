//! A heavy build: the autopilot's hover throttle high enough that full throttle is less than the
//! companion's configured thrust limit. The thrust asked for must stay what the wire can carry, so
//! the observer is told the thrust that was sent and does not read the shortfall as a force.

use wind_driver::cmd::demo::{SimFlight, fly_simulated, wind_truth};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::mission::Mission;
use wind_sitl::vehicle::estimator::Telemetry;

#[test]
fn a_heavy_build_flies_the_identification_legs_with_an_honest_force_estimate() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let mut f = SimFlight::new(AutopilotKind::Px4, "calm");
    f.telemetry = Telemetry::Ideal;
    f.speed = 10.0;
    f.sim_params = vec![("MPC_THR_HOVER", 0.8)];
    f.mission = Mission::load(std::path::Path::new("config/missions/identify.toml")).expect("mission");
    let (flight, sim) = rt.block_on(fly_simulated(&f)).expect("flight");
    assert!(sim.crash.is_none(), "{:?}", sim.crash);
    assert!(flight.summary.completed, "{:?}", flight.summary.reason);
    let w = wind_driver::plots::WindErrors::of(&flight.log, &wind_truth(&sim)).expect("truth");
    println!("heavy build, calm: {w:?}, rmse {:?}", flight.summary.rmse_m);
    // Measured at speed 10: 0.11-0.133 N down (0.11 on 2026-12-25; 0.089, 0.088 N north, east). At speed 20 it was 0.17-0.21
    // N here and 1.44 N once on a loaded CI machine, where a stall of the runtime is a second of
    // simulated time without a command. With the thrust asked for above full throttle and the
    // observer told that, 0.327 N down (0.061, 0.064 N; measured at speed 20).
    assert!(w.force_rmse_n[2] < 0.25, "{w:?}");
    assert!(w.force_rmse_n[0] < 0.2 && w.force_rmse_n[1] < 0.2, "{w:?}");
}
