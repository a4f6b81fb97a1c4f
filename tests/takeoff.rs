//! The takeoff from the ground in strong wind. The simulator's ground holds the vehicle by
//! Coulomb friction (0.5), and the rotors' drag in the wind grows as they spin up while the
//! weight on the legs falls: a vehicle given hover thrust at once skids downwind before it
//! lifts off (1.3 m in 1 s at 0.96 of the weight, in 8 m/s: sitl's `autopilot_flows`). The
//! companion ramps its thrust from idle to half the weight over the spool-up, as autopilots
//! spool their motors, and the mission's controller takes it through liftoff at once. Asserted
//! on the simulator's truth, lockstep, both personalities, on exact telemetry: on the default
//! `gps` telemetry the same flight skids 0.012-0.695 m (seeds 1-3, both personalities) before
//! it lifts off, which is not yet explained or fixed.

use wind_driver::cmd::demo::{SimFlight, fly_lockstep};
use wind_driver::flight::engage::AutopilotKind;

#[test]
fn in_8_m_s_of_wind_the_vehicle_leaves_the_ground_where_it_stood() {
    for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
        let mut f = SimFlight::new(kind, "const:0,8,0");
        f.telemetry = wind_sitl::vehicle::estimator::Telemetry::Ideal;
        f.mission.hover_s = 0.5;
        let (flight, sim) = fly_lockstep(&f).unwrap();
        assert!(flight.summary.completed, "{kind:?}: {:?}", flight.summary.reason);
        assert!(sim.crash.is_none(), "{kind:?}: {:?}", sim.crash);
        let start = sim.truth.first().expect("truth samples").position_ned;
        // The farthest from where it stood while lower than `h` (m) by the truth.
        let moved_below = |h: f64| {
            sim.truth
                .iter()
                .take_while(|s| -s.position_ned[2] < h)
                .map(|s| (s.position_ned[0] - start[0]).hypot(s.position_ned[1] - start[1]))
                .fold(0.0f64, f64::max)
        };
        let on_ground = moved_below(0.001);
        let climb = moved_below(0.5);
        let airborne = sim
            .truth
            .iter()
            .find(|s| -s.position_ned[2] >= 0.001)
            .expect("it lifted off");
        println!(
            "{kind:?}: lifted off at {:.2} s after skidding {on_ground:.3} m; {climb:.3} m off by 0.5 m up (truth)",
            airborne.t_s
        );
        assert!(on_ground < 0.05, "{kind:?}: skidded {on_ground:.3} m on the ground");
    }
}
