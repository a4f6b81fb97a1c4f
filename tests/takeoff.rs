//! The takeoff from the ground in strong wind. The simulator's ground holds the vehicle by
//! Coulomb friction (0.5), and the rotors' drag in the wind grows as they spin up while the
//! weight on the legs falls: a vehicle given hover thrust at once skids downwind before it
//! lifts off (1.3 m in 1 s at 0.96 of the weight, in 8 m/s: sitl's `autopilot_flows`). The
//! companion ramps its thrust from idle to 0.3 of the weight over the spool-up, as autopilots
//! spool their motors, and a floor takes it from there to 1.15 weights in 0.1 s at the
//! mission's start, so the position loop does not decide when the vehicle leaves the ground. On
//! the default `gps` telemetry the estimate's altitude drifts on the ground (0.3 m while an
//! ArduPilot arms), and without the floor the loop held the thrust at 0.6-1.0 of the weight for
//! up to 0.6 s: 0.49-0.70 m of skid. Asserted on the simulator's truth, lockstep, both
//! personalities, exact telemetry and `gps` seeds 1-4 (now at most 0.013 m), and on a slope.

use wind_driver::cmd::demo::{SimFlight, fly_lockstep};
use wind_driver::flight::engage::AutopilotKind;

#[test]
fn in_8_m_s_of_wind_the_vehicle_leaves_the_ground_where_it_stood() {
    use wind_sitl::vehicle::estimator::Telemetry;
    let cases = std::iter::once(("exact", 1)).chain((1..=4).map(|seed| ("gps", seed)));
    for ((telemetry, seed), kind) in cases.flat_map(|c| [AutopilotKind::Px4, AutopilotKind::ArduPilot].map(|k| (c, k)))
    {
        let mut f = SimFlight::new(kind, "const:0,8,0");
        f.telemetry = if telemetry == "exact" {
            Telemetry::Ideal
        } else {
            Telemetry::parse(telemetry).unwrap()
        };
        f.seed = seed;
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
            "{kind:?} {telemetry} seed {seed}: lifted off at {:.2} s after skidding {on_ground:.3} m; {climb:.3} m off by 0.5 m up (truth)",
            airborne.t_s
        );
        assert!(
            on_ground < 0.05,
            "{kind:?} {telemetry} seed {seed}: skidded {on_ground:.3} m on the ground"
        );
    }
}

/// On sloped ground (10 degrees, falling toward east: the simulator's `--ground-slope 10:90`)
/// gravity pulls along the slope, held by friction only while the legs carry enough of the
/// weight: above 0.64 of it in calm air, less with wind blowing down the slope. The same ramp and
/// liftoff floor must take the vehicle off where it stood. Calm and 5 m/s toward east, `gps`
/// seeds 1-2, both personalities; "on the ground" is within 5 mm of the plane by the truth.
#[test]
fn on_a_10_degree_slope_the_vehicle_leaves_the_ground_where_it_stood() {
    let (sin, cos) = 10f64.to_radians().sin_cos();
    for wind in ["calm", "const:0,5,0"] {
        for seed in 1..=2 {
            for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
                let mut f = SimFlight::new(kind, wind);
                f.telemetry = wind_sitl::vehicle::estimator::Telemetry::parse("gps").unwrap();
                f.seed = seed;
                f.mission.hover_s = 0.5;
                f.ground_slope_deg = [10.0, 90.0];
                let (flight, sim) = fly_lockstep(&f).unwrap();
                assert!(flight.summary.completed, "{kind:?}: {:?}", flight.summary.reason);
                assert!(sim.crash.is_none(), "{kind:?}: {:?}", sim.crash);
                let start = sim.truth.first().expect("truth samples").position_ned;
                // Height above the plane: its normal leans east (NED: north, east, down).
                let above = |p: [f64; 3]| sin * (p[1] - start[1]) - cos * (p[2] - start[2]);
                let on_ground = sim
                    .truth
                    .iter()
                    .take_while(|s| above(s.position_ned) < 0.005)
                    .map(|s| (s.position_ned[0] - start[0]).hypot(s.position_ned[1] - start[1]))
                    .fold(0.0f64, f64::max);
                println!("{kind:?} {wind} seed {seed}: slid {on_ground:.3} m on the slope before liftoff (truth)");
                assert!(on_ground < 0.05, "{kind:?} {wind} seed {seed}: slid {on_ground:.3} m");
            }
        }
    }
}
