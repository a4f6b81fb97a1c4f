//! `wind-sitl`: run the simulated quadrotor on MAVLink links, or benchmark its physics.

use std::process::ExitCode;
use wind_sitl::autopilot::{AutopilotConfig, Personality, params};
use wind_sitl::cli::{AutopilotArg, Cli, Command, RunArgs};
use wind_sitl::physics::vehicle_params::VehicleParams;
use wind_sitl::physics::wind::parse_wind_spec;
use wind_sitl::physics::world::World;
use wind_sitl::server::link::LinkSpec;
use wind_sitl::server::{self, ServerConfig, StreamProfile};
use wind_sitl::vehicle::{SimConfig, SimVehicle};

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("wind-sitl: {msg}");
    ExitCode::from(2)
}

fn build(args: &RunArgs) -> Result<(SimVehicle, ServerConfig), String> {
    let personality = match args.autopilot {
        AutopilotArg::Px4 => Personality::Px4,
        AutopilotArg::Ardupilot => Personality::ArduPilot,
    };
    let vehicle = VehicleParams::load(&args.vehicle).map_err(|e| e.to_string())?;
    let mut ap = AutopilotConfig::new(personality);
    if let Some(d) = args.ekf_delay {
        if !(0.0..=600.0).contains(&d) {
            return Err(format!("--ekf-delay {d}: must be within [0, 600] s"));
        }
        ap.ekf_delay_s = d;
    }
    if args.sysid == 0 {
        return Err("--sysid 0: must be 1..255".into());
    }
    ap.system_id = args.sysid;
    let mut cfg = SimConfig::new(personality);
    cfg.vehicle = vehicle;
    cfg.autopilot = ap;
    cfg.wind = parse_wind_spec(&args.wind, args.seed).map_err(|e| e.to_string())?;
    cfg.seed = args.seed;
    cfg.telemetry = wind_sitl::vehicle::estimator::Telemetry::parse(&args.telemetry)?;
    cfg.faults = wind_sitl::vehicle::estimator_faults::EstimatorFaults(
        args.faults
            .iter()
            .map(|s| wind_sitl::vehicle::estimator_faults::EstimatorFault::parse(s))
            .collect::<Result<_, _>>()?,
    );
    if let Some(w) = &args.world {
        cfg.world = World::load(w).map_err(|e| e.to_string())?;
    }
    if let Some(g) = &args.ground_slope {
        cfg.ground_slope_deg = wind_sitl::cli::parse_ground_slope(g)?;
    }
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 1000.0) {
        return Err(format!("--speed {}: must be in (0, 1000]", args.speed));
    }
    if let Some(d) = args.duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(format!("--duration {d}: must be > 0 s"));
    }
    let mut server = ServerConfig {
        speed: args.speed,
        record: args.record.clone(),
        duration_s: args.duration,
        send_v1: args.mavlink1,
        truth_hz: None,
        signing_key: match &args.signing_key {
            Some(p) => Some(server::signing::read_key_file(p)?),
            None => None,
        },
        ..Default::default()
    };
    if args.mavlink1 && server.signing_key.is_some() {
        return Err("--mavlink1 with --signing-key: MAVLink 1 frames cannot be signed".into());
    }
    if !args.links.is_empty() || !args.gcs_links.is_empty() {
        let parse = |u: &String| LinkSpec::parse(u).map_err(|e| e.to_string());
        server.links = args.links.iter().map(parse).collect::<Result<_, _>>()?;
        server.link_profiles = vec![StreamProfile::Onboard; server.links.len()];
        for u in &args.gcs_links {
            server
                .links
                .push(parse(u).map_err(|e| e.replacen("--link", "--gcs-link", 1))?);
            server.link_profiles.push(StreamProfile::GroundStation);
        }
    }
    let mut vehicle = SimVehicle::new(cfg);
    set_params(&mut vehicle, args)?;
    Ok((vehicle, server))
}

/// `--param-file`, then every `--param`, into the autopilot's parameter table.
fn set_params(vehicle: &mut SimVehicle, args: &RunArgs) -> Result<(), String> {
    let mut assignments = Vec::new();
    if let Some(path) = &args.param_file {
        let text = std::fs::read_to_string(path).map_err(|e| format!("--param-file {}: {e}", path.display()))?;
        let file = params::parse_param_file(&text).map_err(|e| format!("--param-file {}: {e}", path.display()))?;
        assignments.extend(
            file.into_iter()
                .map(|(n, v)| (n, v, format!("--param-file {}", path.display()))),
        );
    }
    for a in &args.params {
        let (n, v) = params::parse_assignment(a)?;
        assignments.push((n, v, format!("--param {a}")));
    }
    for (name, value, origin) in assignments {
        vehicle.autopilot.params.set(&name, value).map_err(|e| match e {
            params::ParamError::Unknown(_) => {
                let known: Vec<&str> = vehicle.autopilot.params.iter().map(|p| p.name).collect();
                format!("{origin}: {e} (this autopilot has {})", known.join(", "))
            }
            _ => format!("{origin}: {e}"),
        })?;
        tracing::info!("parameter {name} = {value} ({origin})");
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = match wind_common::cli::parse::<Cli>() {
        Ok(c) => c,
        Err(wind_common::cli::Stop::Error(usage)) => return fail(usage),
        Err(wind_common::cli::Stop::Printed(code)) => return ExitCode::from(code),
    };
    wind_common::cli::init_log();
    let args = match cli.command {
        Some(Command::Bench { json, seconds }) => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
                return fail(format!("--seconds {seconds}: must be in (0, 3600]"));
            }
            let results = wind_sitl::bench::run_all(seconds);
            if json {
                println!(
                    "{}",
                    serde_json::json!({ "bench": "wind-sitl", "physics_rate_hz": 1000, "results": results })
                );
            } else {
                for r in &results {
                    println!(
                        "{:<24} {:>10.0}x real time  {:>8.0} ns/step",
                        r.name, r.realtime_factor, r.ns_per_step
                    );
                }
            }
            return ExitCode::SUCCESS;
        }
        Some(Command::Run(a)) => *a,
        None => cli.run,
    };
    let (vehicle, server_cfg) = match build(&args) {
        Ok(x) => x,
        Err(e) => return fail(e),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    rt.block_on(async move {
        let running = match server::start(vehicle, server_cfg).await {
            Ok(r) => r,
            Err(e) => return fail(e),
        };
        for l in &running.links {
            println!("link {:?} on {}", l.spec, l.local);
        }
        let mut running = running;
        // Ctrl-C or SIGTERM: stop the loop so the tlog is flushed and the summary printed.
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        let terminated = async {
            match term.as_mut() {
                Some(t) => {
                    t.recv().await;
                }
                None => std::future::pending().await,
            }
        };
        let summary = tokio::select! {
            s = &mut running.handle => s.unwrap_or_default(),
            _ = tokio::signal::ctrl_c() => running.stop().await,
            _ = terminated => running.stop().await,
        };
        tracing::info!(
            "stopped after {:.1} s simulated: {} frames sent, {} received, {} undecodable, {} for another system, \
             {} refused by signing{}",
            summary.sim_time_s,
            summary.frames_sent,
            summary.frames_received,
            summary.undecodable,
            summary.foreign,
            {
                let r = summary.signing_rejected;
                r.unsigned + r.bad_signature + r.replayed
            },
            summary.crash.map(|c| format!(", crashed: {c}")).unwrap_or_default()
        );
        ExitCode::SUCCESS
    })
}
