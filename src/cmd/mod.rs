//! The applications, one file (or folder) a subcommand: `fly` (a real or simulated autopilot
//! over MAVLink), `demo` (the bundled simulator in-process), `experiment` (the paper's
//! experiments, headless), `bench` (timings as JSON). Each has its clap `Args` and a `run`;
//! `main.rs` only parses and dispatches. The helpers below are what they share: one-line
//! failures, the summary printout, the exit code of a flight.
//!
//! May use everything in the crate; nothing in the crate uses `cmd` except `main.rs`.

pub mod bench;
pub mod bench_planner;
pub mod demo;
pub mod experiment;
pub mod fly;
pub mod replay;

use crate::config::CompanionConfig;
use crate::flight::FlightSummary;
use crate::flight::engage::AutopilotKind;
use std::path::PathBuf;
use std::process::ExitCode;

/// `--autopilot` as the user spells it.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum AutopilotArg {
    Auto,
    Px4,
    Ardupilot,
}

impl AutopilotArg {
    /// The forced kind; `None` detects it from the HEARTBEAT.
    pub fn kind(self) -> Option<AutopilotKind> {
        match self {
            AutopilotArg::Auto => None,
            AutopilotArg::Px4 => Some(AutopilotKind::Px4),
            AutopilotArg::Ardupilot => Some(AutopilotKind::ArduPilot),
        }
    }
}

/// Print `wind-driver: MSG` on stderr and return `code` (1 failed, 2 bad input).
pub fn fail(msg: impl std::fmt::Display, code: u8) -> ExitCode {
    eprintln!("wind-driver: {msg}");
    ExitCode::from(code)
}

/// The flight summary, as text or as one JSON object with `extra` merged in.
pub fn print_summary(s: &FlightSummary, json: bool, extra: &serde_json::Value) {
    if json {
        let mut v = serde_json::to_value(s).unwrap_or_default();
        if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
            o.extend(e.clone());
        }
        println!("{v}");
        return;
    }
    println!("completed:      {}", s.completed);
    println!("crashed:        {}", s.crashed);
    let metres = |v: Option<f64>| v.map_or("not measured".to_string(), |v| format!("{v:.3} m"));
    println!(
        "position RMSE:  {} over {} samples (from 2 s after the takeoff to the mission's end)",
        metres(s.rmse_m),
        s.tracking_samples
    );
    println!("max error:      {}", metres(s.max_error_m));
    match s.flight_time_s {
        Some(t) => println!("flight time:    {t:.1} s"),
        None => println!("flight time:    never armed"),
    }
    if let Some(r) = &s.reason {
        println!("reason:         {r}");
    }
    if let Some(o) = extra.as_object() {
        for (k, v) in o {
            println!("{:<15} {}", format!("{k}:"), v);
        }
    }
}

/// `--config PATH`, or the bundled configuration.
pub fn load_config(path: Option<PathBuf>) -> Result<CompanionConfig, String> {
    path.map_or_else(|| Ok(CompanionConfig::bundled()), |p| CompanionConfig::load(&p))
        .map_err(|e| e.to_string())
}

/// Exit code of a flight: 0 only when the mission completed (the reason is in the summary).
pub fn outcome(s: &FlightSummary) -> ExitCode {
    if s.completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
