//! The embedded default: the bundled simulator in-process, the companion flying the default
//! mission against it over real loopback UDP, faster than real time.

use super::{AutopilotArg, fail, outcome, print_summary};
use crate::config::CompanionConfig;
use crate::flight::engage::AutopilotKind;
use crate::flight::mission::Mission;
use crate::flight::{self, Flight, FlyOptions};
use crate::plots;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::ExitCode;
use tokio::sync::watch;
use wind_sitl::autopilot::Personality;
use wind_sitl::physics::wind::parse_wind_spec;
use wind_sitl::server::link::LinkSpec;
use wind_sitl::server::{self, RunSummary, ServerConfig};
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
    /// Record the simulator's tlog here.
    pub record: Option<PathBuf>,
    /// GUID_OPTIONS of the simulated ArduPilot (8: thrust is thrust, as the companion needs).
    pub guid_options: f64,
    /// Show the companion's progress line.
    pub progress: bool,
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
        }
    }
}

fn free_udp_port() -> std::io::Result<u16> {
    Ok(UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// Start the bundled simulator sending to `to` (it answers whoever talks to it).
pub async fn start_sim(f: &SimFlight, to: std::net::SocketAddr) -> Result<server::RunningSitl, String> {
    let personality = match f.autopilot {
        AutopilotKind::Px4 => Personality::Px4,
        AutopilotKind::ArduPilot => Personality::ArduPilot,
    };
    let mut cfg = SimConfig::new(personality);
    cfg.wind = parse_wind_spec(&f.wind, f.seed).map_err(|e| e.to_string())?;
    cfg.seed = f.seed;
    let mut vehicle = SimVehicle::new(cfg);
    if f.autopilot == AutopilotKind::ArduPilot {
        // The simulated ArduPilot is set up as a real one must be for thrust control.
        vehicle
            .autopilot
            .params
            .set("GUID_OPTIONS", f.guid_options)
            .map_err(|e| e.to_string())?;
    }
    let links = vec![LinkSpec::UdpOut(to)];
    let cfg = ServerConfig {
        links,
        speed: f.speed,
        record: f.record.clone(),
        duration_s: None,
        send_v1: false,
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
    let (_stop_tx, stop_rx) = watch::channel(false);
    let flight = flight::fly(fly_options(f, addr), stop_rx).await;
    let sim = sitl.stop().await;
    Ok((flight?, sim))
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, value_enum, default_value = "px4")]
    autopilot: AutopilotArg,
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
}

/// Fly the default windy mission against the bundled simulator; write the tlog, CSV and plots.
pub fn run(a: Args, rt: &tokio::runtime::Runtime) -> ExitCode {
    let Args {
        autopilot,
        wind,
        out,
        speed,
        json,
    } = a;
    if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
        return fail(format!("--speed {speed}: must be in (0, 100]"), 2);
    }
    if let Err(e) = parse_wind_spec(&wind, 1) {
        return fail(e, 2);
    }
    if let Err(e) = std::fs::create_dir_all(&out) {
        return fail(format!("--out {}: {e}", out.display()), 2);
    }
    let kind = match autopilot {
        AutopilotArg::Ardupilot => AutopilotKind::ArduPilot,
        _ => AutopilotKind::Px4,
    };
    let mut f = SimFlight::new(kind, &wind);
    f.speed = speed;
    f.record = Some(out.join("flight.tlog"));
    f.progress = true;
    rt.block_on(async move {
        let (flight, sim) = match fly_simulated(&f).await {
            Ok(x) => x,
            Err(e) => return fail(e, 1),
        };
        let csv = out.join("flight.csv");
        if let Err(e) = plots::write_csv(&flight.log, &csv) {
            return fail(e, 1);
        }
        let pngs = match plots::write_flight_plots(&flight.log, &out, &format!("{kind:?}, wind {wind}")) {
            Ok(p) => p,
            Err(e) => return fail(format!("plots: {e}"), 1),
        };
        let mut summary = flight.summary;
        summary.crashed |= sim.crash.is_some();
        let extra = serde_json::json!({
            "wind": wind,
            "tlog": out.join("flight.tlog").display().to_string(),
            "csv": csv.display().to_string(),
            "plots": pngs,
            "sim_time_s": sim.sim_time_s,
        });
        print_summary(&summary, json, &extra);
        outcome(&summary)
    })
}
