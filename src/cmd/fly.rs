//! `wind-driver fly`: fly a mission on a real (or simulated) autopilot over MAVLink.

use super::{AutopilotArg, fail, load_config, outcome, print_summary};
use crate::config::load_world;
use crate::flight::mission::Mission;
use crate::flight::{self, Flight, FlyOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use tokio::sync::watch;

#[derive(clap::Args)]
pub struct Args {
    /// udpin:HOST:PORT (where PX4 SITL sends), udpout:HOST:PORT, tcpin:HOST:PORT,
    /// tcpout:HOST:PORT, serial:PATH:BAUD; MAVSDK's udp://:14540, tcp://HOST:PORT,
    /// serial:///dev/ttyUSB0:57600 and MAVProxy's udp:HOST:PORT, PATH,BAUD are accepted too.
    #[arg(long, default_value = "udpin:0.0.0.0:14540")]
    connect: String,
    /// Autopilot type; auto detects it from the HEARTBEAT.
    #[arg(long, value_enum, default_value = "auto")]
    autopilot: AutopilotArg,
    /// Companion configuration (default: the bundled config/companion.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Mission file (default: the bundled config/missions/default.toml).
    #[arg(long)]
    mission: Option<PathBuf>,
    /// World file (obstacles, bounds; ENU relative to the takeoff point): the planner connects the
    /// mission's waypoints around its obstacles. Without it the mission flies straight lines.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Do not arm: wait for the pilot to arm the vehicle.
    #[arg(long)]
    no_arm: bool,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Give up when no autopilot HEARTBEAT arrives within this many seconds; 0 waits for ever.
    #[arg(long, default_value_t = 60.0)]
    heartbeat_wait_s: f64,
}

/// Check every input before anything is sent, then fly until done, aborted or Ctrl-C.
pub fn run(a: Args, rt: &tokio::runtime::Runtime) -> ExitCode {
    let json = a.json;
    let opts = match options(a) {
        Ok(o) => o,
        Err(e) => return fail(e, 2),
    };
    rt.block_on(async move {
        let (stop_tx, stop_rx) = watch::channel(None);
        tokio::spawn(async move {
            let name = stop_signal().await;
            let _ = stop_tx.send(Some(name.to_string()));
        });
        match flight::fly(opts, stop_rx).await {
            Ok(Flight { summary, .. }) => {
                print_summary(&summary, json, &serde_json::json!({}));
                outcome(&summary)
            }
            Err(e) => fail(e, 2),
        }
    })
}

/// The first of SIGINT (Ctrl-C), SIGTERM (systemd stop, `kill`) and SIGHUP (an SSH hang-up):
/// each hands the vehicle back the same way.
async fn stop_signal() -> &'static str {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let (Ok(mut term), Ok(mut hup)) = (signal(SignalKind::terminate()), signal(SignalKind::hangup())) else {
            let _ = tokio::signal::ctrl_c().await;
            return "SIGINT";
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => "SIGINT",
            _ = term.recv() => "SIGTERM",
            _ = hup.recv() => "SIGHUP",
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "Ctrl-C"
    }
}

fn options(a: Args) -> Result<FlyOptions, String> {
    let heartbeat_wait_s = a.heartbeat_wait_s;
    if !(heartbeat_wait_s.is_finite() && (0.0..=86_400.0).contains(&heartbeat_wait_s)) {
        return Err(format!("--heartbeat-wait-s {heartbeat_wait_s}: must be in [0, 86400]"));
    }
    let config = load_config(a.config)?;
    let mission = match a.mission {
        Some(p) => Mission::load(&p).map_err(|e| e.to_string())?,
        None => Mission::default_mission(),
    };
    let world = a.world.as_deref().map(load_world).transpose()?;
    let connect = crate::link::url::normalize(&a.connect).map_err(|e| e.to_string())?;
    Ok(FlyOptions {
        connect,
        autopilot: a.autopilot.kind(),
        config,
        mission,
        arm: !a.no_arm,
        linger_after_fault_s: 30.0,
        heartbeat_wait_s,
        progress: true,
        world,
    })
}
