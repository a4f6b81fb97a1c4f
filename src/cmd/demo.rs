//! The embedded default: the bundled simulator in-process, the companion flying the default
//! mission against it over real loopback UDP, faster than real time.

use super::{fail, outcome, print_summary};
use crate::config::CompanionConfig;
use crate::flight::engage::AutopilotKind;
use crate::flight::mission::Mission;
use crate::flight::{self, Flight, FlyOptions};
use crate::plots;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::ExitCode;
use tokio::sync::watch;
use wind_common::world::{World, WorldFile};
use wind_sitl::autopilot::Personality;
use wind_sitl::physics::vehicle_params::VehicleParams;
use wind_sitl::physics::wind::parse_wind_spec;
use wind_sitl::server::link::LinkSpec;
use wind_sitl::server::{self, RunSummary, ServerConfig, StreamProfile};
use wind_sitl::vehicle::estimator::Telemetry;
use wind_sitl::vehicle::estimator_faults::{EstimatorFault, EstimatorFaults};
use wind_sitl::vehicle::{SimConfig, SimVehicle};

/// How to run a simulated flight.
#[derive(Debug, Clone)]
pub struct SimFlight {
    pub autopilot: AutopilotKind,
    /// Wind spec as `wind-sitl --wind` takes it.
    pub wind: String,
    pub seed: u64,
    /// Simulated seconds per wall second.
    pub speed: f64,
    pub mission: Mission,
    pub config: CompanionConfig,
    /// Record the companion's tlog (every frame sent and received) here.
    pub record: Option<PathBuf>,
    /// GUID_OPTIONS of the simulated ArduPilot (8: thrust is thrust, as the companion needs).
    pub guid_options: f64,
    /// Show the companion's progress line.
    pub progress: bool,
    /// Obstacles: the simulator's truth and the companion's map (the same file).
    pub world: Option<WorldFile>,
    /// Also serve a ground station at this address (tests: a GCS that switches modes).
    pub gcs: Option<std::net::SocketAddr>,
    /// What the simulator's telemetry carries (`new`: the exact state, so that the tests'
    /// bounds are the idealised ones; `demo` flies the estimator's by default).
    pub telemetry: Telemetry,
    /// Keep the simulator's truth (wind, force) at 20 Hz for the plots; a long flight (the
    /// soak) keeps none, so that only the companion's memory is measured.
    pub keep_truth: bool,
    /// The simulated airframe (the simulator's truth; the companion has only its own model).
    pub vehicle: VehicleParams,
    /// Parameters of the simulated autopilot set before the flight (MPC_THR_HOVER 0.8: a heavy
    /// build, whose full throttle is 1.25 weights).
    pub sim_params: Vec<(&'static str, f64)>,
    /// Faults of the simulated autopilot's estimator (`wind-sitl --fault`).
    pub faults: wind_sitl::vehicle::estimator_faults::EstimatorFaults,
    /// Fly on a paused virtual clock (see `fly_lockstep`): set by that function.
    pub lockstep: bool,
    /// The simulator's ground: slope and the direction it falls toward (deg; `--ground-slope`).
    pub ground_slope_deg: [f64; 2],
}

impl SimFlight {
    pub fn new(autopilot: AutopilotKind, wind: &str) -> Self {
        SimFlight {
            autopilot,
            wind: wind.to_string(),
            seed: 1,
            speed: 10.0,
            mission: Mission::default_mission(),
            config: CompanionConfig::bundled(),
            record: None,
            guid_options: 8.0,
            progress: false,
            world: None,
            gcs: None,
            telemetry: Telemetry::Ideal,
            keep_truth: true,
            vehicle: VehicleParams::default_1_5kg(),
            sim_params: Vec::new(),
            faults: EstimatorFaults::default(),
            lockstep: false,
            ground_slope_deg: [0.0, 0.0],
        }
    }
}

fn free_udp_port() -> std::io::Result<u16> {
    Ok(UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// Start the bundled simulator sending to `to` (it answers whoever talks to it).
pub async fn start_sim(f: &SimFlight, to: std::net::SocketAddr) -> Result<server::RunningSitl, String> {
    start_sim_on(f, LinkSpec::UdpOut(to)).await
}

/// Start the bundled simulator on the companion's link `link` (and the ground station's, if
/// any): a test can bring a "rebooted" autopilot up on the address the last one had.
pub async fn start_sim_on(f: &SimFlight, link: LinkSpec) -> Result<server::RunningSitl, String> {
    let personality = match f.autopilot {
        AutopilotKind::Px4 => Personality::Px4,
        AutopilotKind::ArduPilot => Personality::ArduPilot,
    };
    let mut cfg = SimConfig::new(personality);
    cfg.vehicle = f.vehicle.clone();
    cfg.wind = parse_wind_spec(&f.wind, f.seed).map_err(|e| e.to_string())?;
    cfg.seed = f.seed;
    cfg.telemetry = f.telemetry;
    cfg.faults = f.faults.clone();
    cfg.ground_slope_deg = f.ground_slope_deg;
    if let Some(w) = &f.world {
        cfg.world = World::from_file("world", w).map_err(|e| e.to_string())?;
    }
    let mut vehicle = SimVehicle::new(cfg);
    if f.autopilot == AutopilotKind::ArduPilot {
        // The simulated ArduPilot is set up as a real one must be for thrust control.
        vehicle
            .autopilot
            .params
            .set("GUID_OPTIONS", f.guid_options)
            .map_err(|e| e.to_string())?;
    }
    for (name, value) in &f.sim_params {
        vehicle.autopilot.params.set(name, *value).map_err(|e| e.to_string())?;
    }
    let mut links = vec![link];
    links.extend(f.gcs.map(LinkSpec::UdpOut));
    let cfg = ServerConfig {
        links,
        // The companion's link gets PX4's onboard streams, a ground station its own.
        link_profiles: vec![StreamProfile::Onboard, StreamProfile::GroundStation],
        speed: f.speed,
        // The companion records the flight (as `fly` does); the simulator keeps no second copy.
        record: None,
        duration_s: None,
        send_v1: false,
        truth_hz: f.keep_truth.then_some(20.0),
        // A signed companion flies a simulator that holds the same key (pre-shared, as PX4's
        // key file after a SETUP_SIGNING).
        signing_key: f.config.link.signing_key.as_ref().map(|k| *k.bytes()),
    };
    server::start(vehicle, cfg).await.map_err(|e| e.to_string())
}

/// The companion's options for a simulated flight listening on `listen`.
pub fn fly_options(f: &SimFlight, listen: std::net::SocketAddr) -> FlyOptions {
    FlyOptions {
        connect: format!("udpin:{listen}"),
        autopilot: None,
        config: f.config.clone(),
        mission: f.mission.clone(),
        arm: true,
        linger_after_fault_s: 10.0,
        heartbeat_wait_s: 20.0,
        progress: f.progress,
        world: f.world.clone(),
        record: f.record.clone(),
        track_with_autopilot: false,
        lockstep: f.lockstep,
    }
}

/// A free loopback UDP address (bound and released; good enough for tests and the demo).
pub fn free_loopback_addr() -> Result<std::net::SocketAddr, String> {
    Ok(std::net::SocketAddr::from((
        [127, 0, 0, 1],
        free_udp_port().map_err(|e| e.to_string())?,
    )))
}

/// Fly once against the bundled simulator; returns the companion's flight and the simulator's summary.
pub async fn fly_simulated(f: &SimFlight) -> Result<(Flight, RunSummary), String> {
    let addr = free_loopback_addr()?;
    let sitl = start_sim(f, addr).await?;
    let (_stop_tx, stop_rx) = watch::channel(None);
    let flight = flight::fly(fly_options(f, addr), stop_rx).await;
    let sim = sitl.stop().await;
    Ok((flight?, sim))
}

/// Fly once, deterministically: the simulator and the companion on one thread, on a paused
/// clock that jumps to the next timer whenever both wait (tokio's paused time), over the same
/// loopback sockets. The simulator runs at speed 1 on that clock, so the companion's timeouts
/// are simulated seconds; the companion's computing, replans included, takes no simulated
/// time (as a lockstep SITL). The same `f` gives the same flight, bit for bit, on any machine
/// load: what `sweep` needs. Blocks the calling thread; call it from outside a runtime.
pub fn fly_lockstep(f: &SimFlight) -> Result<(Flight, RunSummary), String> {
    let mut f = f.clone();
    f.speed = 1.0;
    f.lockstep = true;
    f.progress = false;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .map_err(|e| format!("runtime: {e}"))?;
    rt.block_on(fly_simulated(&f))
}

/// What a flight through a spoiling relay gave: the companion's flight, the simulator's
/// summary, and what the relay did in each direction.
pub struct RelayedFlight {
    pub flight: Flight,
    pub sim: RunSummary,
    pub to_companion: wind_testkit::relay::DirectionCounts,
    pub to_vehicle: wind_testkit::relay::DirectionCounts,
}

/// Fly once against the bundled simulator through a relay with `faults` (seeded).
pub async fn fly_simulated_through(
    f: &SimFlight,
    faults: wind_testkit::relay::Faults,
    seed: u64,
) -> Result<RelayedFlight, String> {
    let listen = free_loopback_addr()?;
    let relay = wind_testkit::relay::Relay::start(listen, faults, seed)
        .await
        .map_err(|e| format!("relay: {e}"))?;
    let sitl = start_sim(f, relay.vehicle_side).await?;
    let (_stop_tx, stop_rx) = watch::channel(None);
    let flight = flight::fly(fly_options(f, listen), stop_rx).await;
    let sim = sitl.stop().await;
    Ok(RelayedFlight {
        flight: flight?,
        sim,
        to_companion: relay.to_companion(),
        to_vehicle: relay.to_vehicle(),
    })
}

/// The simulator's personality (`auto` has no meaning for a simulator, so it is not offered).
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum SimAutopilot {
    Px4,
    Ardupilot,
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, value_enum, default_value = "px4")]
    autopilot: SimAutopilot,
    /// Wind, as `wind-sitl --wind` takes it (air velocity in local NED, m/s).
    #[arg(long, default_value = "const:0,5,0")]
    wind: String,
    /// Where to write the tlog, CSV and plots.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 10.0)]
    speed: f64,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// World file: the simulator's obstacles and the companion's map; the planner connects the
    /// mission's waypoints (a top view `top.png` is drawn).
    #[arg(long)]
    world: Option<PathBuf>,
    /// Mission file (default: the bundled config/missions/default.toml).
    #[arg(long)]
    mission: Option<PathBuf>,
    /// Companion configuration (default: the bundled config/companion.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of the simulator's random parts: the telemetry's errors and a turbulent wind.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// What the simulator's telemetry carries, as `wind-sitl --telemetry` takes it: `gps` (an
    /// EKF's estimate on a GNSS fix, as upstream PX4 SITL's), `rtk` (cm), `mocap` (mm, 15 ms
    /// late), `ideal` (the exact state), or `estimator`, the older name of `gps`.
    #[arg(long, default_value = "gps")]
    telemetry: String,
    /// The simulated airframe: `default` (1.5 kg), `hummingbird` (0.5 kg) or a vehicle file
    /// (config/vehicles/). The companion flies on its own model (--config) either way.
    #[arg(long, default_value = "default")]
    vehicle: String,
    /// A fault of the simulated autopilot's estimator, repeatable, as `wind-sitl --fault` takes
    /// it: `ekf-reset@T[:N,E]` (the position estimate steps by N, E m at T s) or
    /// `gps-glitch@T:D` (the GNSS is rejected for D s from T s, then the estimate resets).
    #[arg(long = "fault", value_name = "SPEC")]
    faults: Vec<String>,
    /// The simulator's ground, as `wind-sitl --ground-slope` takes it: `DEG[:TOWARD]`, a slope
    /// falling toward TOWARD (deg from north, clockwise). Level by default.
    #[arg(long, value_name = "DEG[:TOWARD]")]
    ground_slope: Option<String>,
    /// Fly on a virtual clock instead of the wall clock: the simulator and the companion take
    /// turns, the companion's computing takes no simulated time, and the same command gives the
    /// same flight bit for bit, as fast as the machine goes (`--speed` is then unused).
    #[arg(long)]
    lockstep: bool,
}

/// Fly the default windy mission against the bundled simulator; write the tlog, CSV and plots.
pub fn run(a: Args, rt: &tokio::runtime::Runtime) -> ExitCode {
    let Args {
        autopilot,
        wind,
        out,
        speed,
        json,
        world,
        mission,
        config,
        seed,
        telemetry,
        vehicle,
        faults,
        ground_slope,
        lockstep,
    } = a;
    if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
        return fail(format!("--speed {speed}: must be in (0, 100]"), 2);
    }
    if let Err(e) = parse_wind_spec(&wind, 1) {
        return fail(e, 2);
    }
    let kind = match autopilot {
        SimAutopilot::Ardupilot => AutopilotKind::ArduPilot,
        SimAutopilot::Px4 => AutopilotKind::Px4,
    };
    let mut f = SimFlight::new(kind, &wind);
    f.seed = seed;
    f.telemetry = match Telemetry::parse(&telemetry) {
        Ok(t) => t,
        Err(e) => return fail(e, 2),
    };
    f.faults = match faults.iter().map(|s| EstimatorFault::parse(s)).collect() {
        Ok(v) => EstimatorFaults(v),
        Err(e) => return fail(e, 2),
    };
    if let Some(g) = &ground_slope {
        f.ground_slope_deg = match wind_sitl::cli::parse_ground_slope(g) {
            Ok(v) => v,
            Err(e) => return fail(e, 2),
        };
    }
    f.vehicle = match VehicleParams::load(&vehicle) {
        Ok(v) => v,
        Err(e) => return fail(format!("--vehicle {vehicle}: {e}"), 2),
    };
    match prepare(&mut f, world, mission, config) {
        Ok(()) => {}
        Err(e) => return fail(e, 2),
    }
    f.speed = speed;
    f.record = Some(out.join("flight.tlog"));
    f.progress = true;
    // Bad input stops here with exit 2, before a simulator starts or `--out` is made.
    if let Err(e) = flight::preflight(&fly_options(&f, std::net::SocketAddr::from(([127, 0, 0, 1], 9)))) {
        return fail(e, 2);
    }
    let flown = if lockstep {
        fly_lockstep(&f)
    } else {
        rt.block_on(fly_simulated(&f))
    };
    {
        let (flight, sim) = match flown {
            Ok(x) => x,
            Err(e) => return fail(e, 1),
        };
        let csv = out.join("flight.csv");
        let truth = wind_truth(&sim);
        if let Err(e) = plots::write_csv_with_truth(&flight.log, &truth, &csv) {
            return fail(e, 1);
        }
        let title = format!("{}, wind {wind}", super::autopilot_name(kind));
        let pngs = match plots::write_flight_plots_with_truth(
            &flight.log,
            &truth,
            &plots::flight_obstacles(&flight),
            &out,
            &title,
        ) {
            Ok(p) => p,
            Err(e) => return fail(format!("plots: {e}"), 1),
        };
        let mut pngs = pngs;
        if let Some(w) = &f.world {
            match top_view(&flight, w, &f, &out.join("top.png")) {
                Ok(()) => pngs.push(out.join("top.png").display().to_string()),
                Err(e) => return fail(format!("top view: {e}"), 1),
            }
        }
        let mut summary = flight.summary;
        summary.crashed |= sim.crash.is_some();
        let extra = serde_json::json!({
            "wind": wind,
            "tlog": out.join("flight.tlog").display().to_string(),
            "csv": csv.display().to_string(),
            "plots": pngs,
            "sim_time_s": super::round_sig(sim.sim_time_s, 6),
            "recording": flight.recording,
        });
        let mut extra = extra;
        if let Some(w) = plots::WindErrors::of(&flight.log, &truth) {
            let r = |v: &[f64]| v.iter().map(|x| super::round_sig(*x, 3)).collect::<Vec<_>>();
            // Against the simulator's truth, airborne with the observer on (see wind.png).
            extra["wind_rmse_ne_m_s"] = r(&w.wind_rmse_m_s).into();
            extra["wind_fast_rmse_ne_m_s"] = r(&w.wind_fast_rmse_m_s).into();
            extra["wind_mean_error_ne_m_s"] = r(&w.wind_mean_error_m_s).into();
            extra["force_rmse_ned_n"] = r(&w.force_rmse_n).into();
        }
        if let Some(t) = plots::TrackingTruth::of(&flight.log, &truth) {
            // The same rows as the RMSE, three ways: on the estimate, on the truth, and the
            // estimator's own error, the floor of what tracking on it can do.
            extra["rmse_truth_m"] = super::round_sig(t.rmse_truth_m, 3).into();
            extra["estimator_rmse_m"] = super::round_sig(t.estimator_rmse_m, 3).into();
        }
        if let Some(c) = sim.min_clearance_m {
            // The simulator's truth at every physics step, from the vehicle's surface.
            extra["true_surface_clearance_m"] = super::round_sig(c, 3).into();
        }
        print_summary(&summary, json, &extra);
        outcome(&summary)
    }
}

/// The simulator's truth in the plots' own terms (the same vehicle clock as the log).
pub fn wind_truth(sim: &RunSummary) -> Vec<plots::WindTruth> {
    sim.truth
        .iter()
        .map(|s| plots::WindTruth {
            t: s.t_s,
            wind_ned: s.wind_ned,
            force_ned: s.force_ned,
            position_ned: s.position_ned,
        })
        .collect()
}

/// Read the optional files into the flight, and plan the route once so that a world that cannot
/// be flown is refused before the simulator starts.
fn prepare(
    f: &mut SimFlight,
    world: Option<PathBuf>,
    mission: Option<PathBuf>,
    config: Option<PathBuf>,
) -> Result<(), String> {
    f.config = super::load_config(config)?;
    if let Some(p) = mission {
        f.mission = Mission::load(&p).map_err(|e| e.to_string())?;
    }
    if let Some(p) = world {
        let w = crate::config::load_world(&p)?;
        crate::flight::route::Route::plan(&w, &f.mission, &f.config)?;
        f.world = Some(w);
    }
    Ok(())
}

/// The top view of a flight over a world: obstacles, the risk cells of the last wind estimate,
/// every plan and the flown track.
fn top_view(flight: &Flight, world: &WorldFile, f: &SimFlight, png: &std::path::Path) -> Result<(), String> {
    let mut planner = crate::flight::route::planner_for(world, &f.mission, &f.config)?;
    let wind = flight
        .log
        .iter()
        .rev()
        .find(|r| r.phase == "mission")
        .map_or(nalgebra::Vector3::zeros(), |r| {
            nalgebra::Vector3::new(r.wind_n_est, r.wind_e_est, 0.0)
        });
    let o = flight.origin;
    let view = plots::TopView {
        shapes: planner.map().shapes().to_vec(),
        bounds: planner.map().bounds(),
        risk_cells: planner.risk_cells(wind)?,
        cell_m: planner.grid().res(),
        plans: flight.route.as_ref().map_or(Vec::new(), |r| {
            r.history
                .iter()
                .enumerate()
                .map(|(i, p)| (format!("plan {i}"), p.clone()))
                .collect()
        }),
        track: flight
            .log
            .iter()
            .filter(|r| r.phase == "mission")
            .map(|r| nalgebra::Vector3::new(r.n - o.x, r.e - o.y, r.d - o.z))
            .collect(),
        waypoints: flight.route.as_ref().map_or(Vec::new(), |r| {
            r.legs
                .first()
                .map(|l| l.from)
                .into_iter()
                .chain(r.legs.iter().map(|l| l.goal))
                .collect()
        }),
    };
    let title = format!("top view, wind estimate ({:.1}, {:.1}) m/s N, E", wind.x, wind.y);
    plots::write_top_view(&view, png, &title)
}
