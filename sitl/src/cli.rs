//! `wind-sitl`'s command line, in the library so that tests can parse the commands the
//! documentation shows.

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "wind-sitl",
    version,
    about = "MAVLink quadrotor simulator with wind (PX4 / ArduPilot personalities)"
)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Subcommand)]
pub enum Command {
    /// Serve the vehicle on MAVLink links (the default).
    Run(Box<RunArgs>),
    /// Measure headless physics throughput.
    Bench {
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Simulated seconds per measurement.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
pub enum AutopilotArg {
    Px4,
    Ardupilot,
}

#[derive(clap::Args, Clone)]
pub struct RunArgs {
    /// Autopilot personality.
    #[arg(long, value_enum, default_value = "px4")]
    pub autopilot: AutopilotArg,
    /// Vehicle: `default`, `hummingbird` or a path to a vehicle TOML file.
    #[arg(long, default_value = "default")]
    pub vehicle: String,
    /// Wind: calm | const:N,E,D | r15:VMAX | poly7[:GAIN] | regional:SPEED | ou:N,E,D,SIGMA,TAU | file:PATH.toml, joined by `+`.
    #[arg(long, default_value = "calm")]
    pub wind: String,
    /// World file with obstacles (TOML).
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// MAVLink link, repeatable: udpout:H:P, udpin:H:P, tcpin:H:P, tcpout:H:P, serial:PATH:BAUD, serial:pty.
    /// Default: udpout:127.0.0.1:14540 and udpout:127.0.0.1:14550.
    #[arg(long = "link")]
    pub links: Vec<String>,
    /// A ground-station link, repeatable, same forms as --link: served, after the --link ones,
    /// with PX4's ground-station streams (PX4 SITL's UDP 18570) instead of its onboard ones.
    #[arg(long = "gcs-link")]
    pub gcs_links: Vec<String>,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Record every frame sent and received to this .tlog.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Seed of the wind and sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Seconds of simulated time from boot until the estimator has an origin, a local position
    /// and allows arming, whoever is connected (default: PX4 3, ArduPilot 5).
    #[arg(long)]
    pub ekf_delay: Option<f64>,
    /// What the position, velocity and attitude telemetry carries (the emulated autopilot
    /// flies on it too): `gps` (an EKF on a GNSS fix and a barometer: decimetre slow errors, a
    /// 3 ms link delay, measured on upstream PX4 SITL), `rtk` (an RTK fix: cm), `mocap` (motion
    /// capture: mm, 15 ms late), `ideal` (the exact rigid-body state, the paper's setting), or
    /// `estimator`, the older name of `gps`.
    #[arg(long, default_value = "gps")]
    pub telemetry: String,
    /// MAVLink system id of the vehicle.
    #[arg(long, default_value_t = 1)]
    pub sysid: u8,
    /// Send MAVLink 1 frames (MAVLink 2 is the default; both are always accepted).
    #[arg(long)]
    pub mavlink1: bool,
    /// Set an autopilot parameter at boot, repeatable: `--param GUID_OPTIONS=8`. Unknown names
    /// and out-of-range values are errors. Applied after `--param-file`.
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// Autopilot parameters from a file: `.parm` lines (`NAME VALUE` or `NAME,VALUE`, as Mission
    /// Planner and MAVProxy save them) or QGroundControl's tab-separated export.
    #[arg(long, value_name = "FILE")]
    pub param_file: Option<PathBuf>,
    /// MAVLink 2 signing key: a file of 64 hexadecimal characters, readable by its owner alone.
    /// Everything sent is signed; unsigned or wrongly signed commands and setpoints are dropped
    /// (PX4's rules). Without it, the first SETUP_SIGNING sets a key.
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// A fault of the estimator, repeatable: `ekf-reset@T[:N,E]` (at T s the position estimate
    /// steps by N, E m, default 1.5, 1; ODOMETRY's reset_counter counts it) or `gps-glitch@T:D`
    /// (from T s for D s the GNSS is rejected: ESTIMATOR_STATUS / EKF_STATUS_REPORT say so and
    /// the estimate drifts, then resets onto the GNSS).
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<String>,
    /// The ground the vehicle stands on: `DEG` of slope, falling toward `TOWARD` (deg from north,
    /// clockwise; default 0 = north), as `DEG[:TOWARD]`, at most 30. Level by default.
    #[arg(long, value_name = "DEG[:TOWARD]")]
    pub ground_slope: Option<String>,
}

/// `--ground-slope DEG[:TOWARD]` as (slope, downhill direction) in degrees, checked.
pub fn parse_ground_slope(spec: &str) -> Result<[f64; 2], String> {
    let bad = |why: &str| format!("--ground-slope {spec}: {why} (DEG[:TOWARD], e.g. 10:90 falls 10 deg toward east)");
    let mut parts = spec.split(':');
    let num = |p: Option<&str>| p.map(|x| x.trim().parse::<f64>());
    let slope = match num(parts.next()) {
        Some(Ok(v)) => v,
        _ => return Err(bad("the slope is not a number")),
    };
    let toward = match num(parts.next()) {
        None => 0.0,
        Some(Ok(v)) if v.is_finite() => v,
        Some(_) => return Err(bad("the direction is not a number")),
    };
    if parts.next().is_some() {
        return Err(bad("too many parts"));
    }
    crate::physics::ground::Ground::sloped(nalgebra::Vector3::zeros(), slope, toward)
        .map(|_| [slope, toward])
        .map_err(|e| bad(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ground_slope_is_degrees_and_a_direction_checked() {
        assert_eq!(parse_ground_slope("10:90"), Ok([10.0, 90.0]));
        assert_eq!(parse_ground_slope("5"), Ok([5.0, 0.0]));
        for bad in ["45", "x", "10:y", "10:90:1", "-3", "nan"] {
            let e = parse_ground_slope(bad).expect_err(bad);
            assert!(e.starts_with("--ground-slope ") && !e.contains('\n'), "{e}");
        }
    }
}
