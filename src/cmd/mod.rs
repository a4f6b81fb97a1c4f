//! The applications, one file (or folder) a subcommand: `fly` (a real or simulated autopilot
//! over MAVLink), `demo` (the bundled simulator in-process), `experiment` (the paper's
//! experiments, headless), `bench` (timings as JSON). Each has its clap `Args` and a `run`;
//! `main.rs` only parses and dispatches. The helpers below are what they share: one-line
//! failures, the summary printout, the exit code of a flight.
//!
//! May use everything in the crate; nothing in the crate uses `cmd` except `main.rs`.

pub mod bench;
pub mod bench_planner;
pub mod cli;
pub mod demo;
pub mod experiment;
pub mod fly;
pub mod identify;
pub mod planner_scenarios;
pub mod replay;
pub mod sweep;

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
        println!("{}", summary_json(s, extra));
    } else {
        print!("{}", summary_text(s, extra));
    }
}

/// The autopilot as `--autopilot` spells it: the one spelling of the CLI, the JSON, the text
/// summary, the experiments' tables and the plots.
pub fn autopilot_name(k: AutopilotKind) -> &'static str {
    match k {
        AutopilotKind::Px4 => "px4",
        AutopilotKind::ArduPilot => "ardupilot",
    }
}

/// `x` rounded to `digits` significant digits (non-finite values unchanged).
pub fn round_sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    let r = (x * scale).round() / scale;
    // Print-exact: the shortest decimal of that many digits.
    format!("{r:.*e}", (digits - 1).max(0) as usize).parse().unwrap_or(r)
}

/// The summary as one JSON object, `extra` merged in, floats to 6 significant digits (the
/// vehicle clock's 1 ms in a minute's flight; no `60.92399999994871`). Field names unchanged.
pub fn summary_json(s: &FlightSummary, extra: &serde_json::Value) -> serde_json::Value {
    fn round(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Number(n) if n.is_f64() => {
                if let Some(x) = n.as_f64().map(|x| round_sig(x, 6))
                    && let Some(r) = serde_json::Number::from_f64(x)
                {
                    *n = r;
                }
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(round),
            serde_json::Value::Object(o) => o.values_mut().for_each(round),
            _ => {}
        }
    }
    let mut v = serde_json::to_value(s).unwrap_or_default();
    if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    round(&mut v);
    v
}

/// A number for people: 3 significant digits under 10 (0.0122, 5.31), at most 2 decimals
/// under 1000 (60.92, 100), none above (8400); trailing zeros dropped; under 0.001, e notation.
pub fn human_number(x: f64) -> String {
    let a = x.abs();
    let s = if !x.is_finite() || x == 0.0 {
        return if x == 0.0 { "0".into() } else { x.to_string() };
    } else if a < 1e-3 {
        return format!("{x:.2e}");
    } else if a >= 1000.0 {
        return format!("{x:.0}");
    } else if a >= 10.0 {
        format!("{x:.2}")
    } else {
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{:.decimals$}", round_sig(x, 3))
    };
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

use crate::plots::figure::label_and_unit;

/// A JSON value for people: strings and paths unquoted, numbers rounded, lists joined.
fn human_value(v: &serde_json::Value, unit: &str) -> String {
    let with_unit = |x: String| if unit.is_empty() { x } else { format!("{x} {unit}") };
    match v {
        serde_json::Value::Null => "none".into(),
        serde_json::Value::Bool(b) => if *b { "yes" } else { "no" }.into(),
        serde_json::Value::Number(n) => {
            with_unit(n.as_f64().map_or(
                n.to_string(),
                |x| {
                    if n.is_f64() { human_number(x) } else { n.to_string() }
                },
            ))
        }
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(|x| human_value(x, "")).collect();
            with_unit(items.join(", "))
        }
        serde_json::Value::Object(o) => o
            .iter()
            .filter(|(_, x)| !x.is_null())
            .map(|(k, x)| {
                let (label, inner) = label_and_unit(k);
                format!(
                    "{label} {}",
                    human_value(x, if inner.is_empty() { unit } else { inner })
                )
            })
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// The summary as the text `fly` and `demo` print: one `name: value` a line, rounded, with units.
pub fn summary_text(s: &FlightSummary, extra: &serde_json::Value) -> String {
    let mut lines: Vec<(String, String)> = Vec::new();
    let mut line = |k: &str, v: String| lines.push((k.to_string(), v));
    let yes = |b: bool| if b { "yes" } else { "no" }.to_string();
    let metres = |v: Option<f64>| v.map_or("not measured".to_string(), |v| format!("{} m", human_number(v)));
    line("completed", yes(s.completed));
    line("crashed", yes(s.crashed));
    if let Some(r) = &s.reason {
        line("reason", r.clone());
    }
    line(
        "autopilot",
        s.autopilot
            .map_or("not seen".to_string(), |k| autopilot_name(k).to_string()),
    );
    line(
        "position RMSE",
        match s.rmse_m {
            Some(_) => format!(
                "{} over {} samples (from 2 s after the takeoff to the mission's end)",
                metres(s.rmse_m),
                s.tracking_samples
            ),
            None => "not measured: the flight never reached 2 s after its takeoff".into(),
        },
    );
    if s.rmse_m.is_some() {
        line("max error", metres(s.max_error_m));
    }
    line(
        "flight time",
        s.flight_time_s
            .map_or("never armed".to_string(), |t| format!("{} s", human_number(t))),
    );
    if s.path_length_m > 0.0 {
        line("path length", format!("{} m", human_number(s.path_length_m)));
    }
    if s.energy_j > 0.0 {
        line("energy", format!("{} J", human_number(s.energy_j)));
    }
    if let Some(c) = s.min_clearance_m {
        line(
            "min clearance",
            format!(
                "{} m (from the vehicle's centre, on its estimated position)",
                human_number(c)
            ),
        );
    }
    if s.replans + s.plan_failures > 0 || s.min_clearance_m.is_some() {
        let took = s.replan_ms_p50.zip(s.replan_ms_max).map_or(String::new(), |(p, m)| {
            format!(", taking {} ms (p50), {} ms (max)", human_number(p), human_number(m))
        });
        line("replans", format!("{}, {} failed{took}", s.replans, s.plan_failures));
    }
    line("commands sent", s.commands_sent.to_string());
    // Rates for the streams that lasted; a count for the rest (a stream turned off early).
    let mut telemetry: Vec<String> = s
        .telemetry_hz
        .iter()
        .map(|(k, v)| format!("{k} {} Hz", human_number(*v)))
        .collect();
    telemetry.extend(
        s.telemetry_messages
            .iter()
            .filter(|(k, _)| !s.telemetry_hz.contains_key(*k))
            .map(|(k, n)| format!("{k} {n} messages (not streamed throughout)")),
    );
    if !telemetry.is_empty() {
        line("telemetry", telemetry.join(", "));
    }
    let r = &s.rejected;
    let rejected: Vec<String> = [
        ("non-finite", r.non_finite),
        ("out of order", r.out_of_order),
        ("not unit quaternion", r.not_unit_quaternion),
        ("stale", r.stale),
    ]
    .iter()
    .filter(|(_, n)| *n > 0)
    .map(|(what, n)| format!("{what} {n}"))
    .collect();
    if !rejected.is_empty() {
        line("rejected", rejected.join(", "));
    }
    if s.foreign_messages > 0 {
        line("foreign messages", s.foreign_messages.to_string());
    }
    if s.reconnects > 0 {
        line("reconnects", s.reconnects.to_string());
    }
    if let Some(o) = extra.as_object() {
        // The known keys in reading order, then the rest by name.
        const ORDER: [&str; 6] = ["wind", "sim_time_s", "tlog", "csv", "plots", "recording"];
        let mut keys: Vec<&String> = o.keys().collect();
        keys.sort_by_key(|k| (ORDER.iter().position(|o| o == k).unwrap_or(ORDER.len()), k.as_str()));
        for k in keys {
            let (label, unit) = label_and_unit(k);
            let v = &o[k.as_str()];
            if k == "recording"
                && let Some(frames) = v["frames"].as_u64()
            {
                // Its path is the tlog line's.
                let lost = v["dropped"].as_u64().unwrap_or(0) + v["write_errors"].as_u64().unwrap_or(0);
                line(&label, format!("{frames} frames, {lost} lost"));
                continue;
            }
            line(&label, human_value(v, unit));
        }
    }
    let w = lines
        .iter()
        .map(|(k, _)| k.chars().count() + 2)
        .max()
        .unwrap_or(0)
        .max(16);
    lines
        .iter()
        .map(|(k, v)| format!("{:<w$}{v}\n", format!("{k}:")))
        .collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    fn summary() -> FlightSummary {
        FlightSummary {
            completed: true,
            rmse_m: Some(0.012_345_678),
            max_error_m: Some(0.032_9),
            flight_time_s: Some(60.923_999_999_948_71),
            tracking_samples: 4200,
            autopilot: Some(AutopilotKind::Px4),
            energy_j: 8_406.123_4,
            path_length_m: 17.018_6,
            telemetry_hz: [("ATTITUDE_QUATERNION".to_string(), 100.000_000_01)].into(),
            telemetry_messages: [("ATTITUDE_QUATERNION".to_string(), 6000), ("ATTITUDE".to_string(), 100)].into(),
            min_clearance_m: Some(0.412_3),
            replans: 3,
            plan_failures: 1,
            replan_ms_p50: Some(21.49),
            replan_ms_max: Some(40.0),
            ..FlightSummary::default()
        }
    }

    #[test]
    fn the_human_summary_is_rounded_with_units_plain_names_and_unquoted_paths() {
        let extra = serde_json::json!({
            "tlog": "/tmp/out dir/flight.tlog",
            "plots": ["/tmp/a.png", "/tmp/b.png"],
            "sim_time_s": 60.959_999_999_948_63,
            "wind": "const:0,5,0",
            "wind_rmse_ne_m_s": [0.022_11, 0.328_7],
            "recording": {"path": "/tmp/out dir/flight.tlog", "frames": 25352, "dropped": 0, "write_errors": 0},
        });
        let text = summary_text(&summary(), &extra);
        let line = |name: &str| {
            text.lines()
                .find(|l| l.starts_with(&format!("{name}:")))
                .unwrap_or_else(|| panic!("no {name} in\n{text}"))
                .split_once(':')
                .map(|(_, v)| v.trim().to_string())
                .unwrap()
        };
        assert_eq!(line("flight time"), "60.92 s");
        assert_eq!(line("sim time"), "60.96 s");
        assert_eq!(line("position RMSE").split(" over ").next(), Some("0.0123 m"));
        assert_eq!(line("energy"), "8406 J");
        assert_eq!(line("autopilot"), "px4");
        assert_eq!(line("min clearance").split(" m ").next(), Some("0.412"));
        assert_eq!(line("replans"), "3, 1 failed, taking 21.49 ms (p50), 40 ms (max)");
        assert_eq!(line("recording"), "25352 frames, 0 lost");
        assert_eq!(
            line("telemetry"),
            "ATTITUDE_QUATERNION 100 Hz, ATTITUDE 100 messages (not streamed throughout)"
        );
        assert_eq!(line("tlog"), "/tmp/out dir/flight.tlog");
        assert_eq!(line("plots"), "/tmp/a.png, /tmp/b.png");
        assert_eq!(line("wind RMSE (N, E)"), "0.0221, 0.329 m/s");
        assert!(
            !text.contains('"') && !text.contains("Px4") && !text.contains("PX4") && !text.contains("99999"),
            "{text}"
        );
        let never = FlightSummary {
            rmse_m: None,
            ..FlightSummary::default()
        };
        let text = summary_text(&never, &serde_json::json!({}));
        assert!(
            text.contains("not measured: the flight never reached") && !text.contains("over 0 samples"),
            "{text}"
        );
        let mut ap = summary();
        ap.autopilot = Some(AutopilotKind::ArduPilot);
        let text = summary_text(&ap, &serde_json::json!({}));
        assert!(
            text.lines()
                .any(|l| l.starts_with("autopilot:") && l.split_whitespace().nth(1) == Some("ardupilot")),
            "{text}"
        );
    }

    #[test]
    fn the_json_summary_keeps_its_fields_and_rounds_floats_to_six_digits() {
        let v = summary_json(&summary(), &serde_json::json!({ "sim_time_s": 60.959_999_999_948_63 }));
        assert_eq!(v["flight_time_s"], 60.924);
        assert_eq!(v["sim_time_s"], 60.96);
        assert_eq!(v["rmse_m"], 0.012_345_7);
        assert_eq!(v["tracking_samples"], 4200);
        // One spelling of the autopilot: the CLI's.
        assert_eq!(v["autopilot"], "px4");
        let fields = serde_json::to_value(summary()).unwrap();
        for k in fields.as_object().unwrap().keys() {
            assert!(v.get(k).is_some(), "{k}");
        }
    }

    #[test]
    fn numbers_for_people() {
        let cases = [
            (60.923_999, "60.92"),
            (0.012_345, "0.0123"),
            (5.312, "5.31"),
            (100.0, "100"),
            (8406.4, "8406"),
            (0.5, "0.5"),
            (-0.000_009_12, "-9.12e-6"),
            (0.0, "0"),
        ];
        for (x, s) in cases {
            assert_eq!(human_number(x), s, "{x}");
        }
        assert_eq!(round_sig(60.923_999_999_948_71, 6), 60.924);
    }
}
