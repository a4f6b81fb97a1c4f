//! `wind-driver fly`: fly a mission on a real (or simulated) autopilot over MAVLink.

use super::{AutopilotArg, fail, load_config, outcome, print_summary};
use crate::config::load_world;
use crate::flight::engage::AutopilotKind;
use crate::flight::mission::Mission;
use crate::flight::{self, Flight, FlyOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use tokio::sync::watch;

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum TrackWith {
    Companion,
    Autopilot,
}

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
    /// Who tracks the mission's reference: the companion (attitude and thrust, the default), or
    /// the autopilot's own position controller fed the same reference as position, velocity and
    /// acceleration setpoints (PX4 only; a baseline to compare with, same error metric).
    #[arg(long, value_enum, default_value = "companion")]
    track_with: TrackWith,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Give up when no autopilot HEARTBEAT arrives within this many seconds; 0 waits for ever.
    #[arg(long, default_value_t = 60.0)]
    heartbeat_wait_s: f64,
    /// Where to write the recording: flight.tlog (every frame sent and received), flight.csv and
    /// the plots. Default: a new folder logs/YYYYMMDD-HHMMSS.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record nothing.
    #[arg(long)]
    no_record: bool,
    /// The autopilot's MAVLink system id (default: the configuration's `link.target_system`, 1).
    #[arg(long, value_name = "ID")]
    target_system: Option<u8>,
    /// The autopilot's component id (default: the configuration's `link.target_component`, 1).
    #[arg(long, value_name = "ID")]
    target_component: Option<u8>,
}

/// Check every input before anything is sent, then fly until done, aborted or Ctrl-C.
pub fn run(a: Args, rt: &tokio::runtime::Runtime) -> ExitCode {
    let json = a.json;
    let out = if a.no_record {
        None
    } else {
        Some(a.out.clone().unwrap_or_else(|| PathBuf::from("logs").join(utc_stamp())))
    };
    let opts = match options(a, out.as_ref().map(|d| d.join("flight.tlog"))) {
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
            Ok(f) => {
                let extra = match (&out, &f.recording) {
                    (Some(d), Some(_)) => write_outputs(&f, d),
                    _ => serde_json::json!({}),
                };
                print_summary(&f.summary, json, &extra);
                outcome(&f.summary)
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

/// The flight's CSV and plots beside its tlog; what was written (or why not) for the summary.
/// A failure here is reported, never fatal: the flight is over and its tlog is on disk.
fn write_outputs(f: &Flight, dir: &std::path::Path) -> serde_json::Value {
    let csv = dir.join("flight.csv");
    let mut v = serde_json::json!({ "recording": f.recording });
    if f.log.is_empty() {
        return v;
    }
    match crate::plots::write_csv(&f.log, &csv) {
        Ok(()) => v["csv"] = csv.display().to_string().into(),
        Err(e) => tracing::error!("{e}"),
    }
    let title = f
        .summary
        .autopilot
        .map_or("unknown autopilot", super::autopilot_name)
        .to_string();
    match crate::plots::write_flight_plots(&f.log, &crate::plots::flight_obstacles(f), dir, &title) {
        Ok(p) => v["plots"] = p.into(),
        Err(e) => tracing::error!("plots: {e}"),
    }
    v
}

/// UTC now as YYYYMMDD-HHMMSS (the default recording folder's name).
fn utc_stamp() -> String {
    let s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

fn options(a: Args, record: Option<PathBuf>) -> Result<FlyOptions, String> {
    let heartbeat_wait_s = a.heartbeat_wait_s;
    if !(heartbeat_wait_s.is_finite() && (0.0..=86_400.0).contains(&heartbeat_wait_s)) {
        return Err(format!("--heartbeat-wait-s {heartbeat_wait_s}: must be in [0, 86400]"));
    }
    if a.track_with == TrackWith::Autopilot && a.autopilot.kind() == Some(AutopilotKind::ArduPilot) {
        return Err(
            "--track-with autopilot --autopilot ardupilot: the baseline is PX4's own OFFBOARD position control; \
             on ArduPilot the run would be the companion's"
                .into(),
        );
    }
    let mut config = load_config(a.config)?;
    if let Some(id) = a.target_system {
        if id == 0 {
            return Err("--target-system 0: must be 1..255 (0 is broadcast)".into());
        }
        config.link.target_system = id;
    }
    if let Some(id) = a.target_component {
        if id == 0 {
            return Err("--target-component 0: must be 1..255 (0 is broadcast)".into());
        }
        config.link.target_component = id;
    }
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
        record,
        track_with_autopilot: a.track_with == TrackWith::Autopilot,
        lockstep: false,
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_default_folder_is_named_by_the_utc_time() {
        let s = super::utc_stamp();
        assert_eq!(s.len(), 15, "{s}");
        assert!(s.starts_with("20") && s.as_bytes()[8] == b'-', "{s}");
    }
}
