//! `experiment defaults`: the bundled default configuration against the paper's gains (the
//! default before it), in every bundled scenario. Two kinds of rows:
//! - flights: the default mission (take-off, hover, 4 m square, landing) against the bundled
//!   simulator over loopback UDP, both personalities, the median and the worst of seeded
//!   repeats: the grid of `config/sweeps/defaults.toml`, flown as `sweep` flies it (lockstep);
//! - headless hovers in gusts with a command delay (deterministic): how much loop delay each
//!   setting stands, since a faster observer leaves less margin for it.
//!
//! Every row is flown twice: on the simulator's default telemetry (`gps`, an EKF's estimate,
//! where the defaults are chosen) and on the exact state (`ideal`, the paper's setting).

use super::bar;
use super::observer::{HoverSetup, hover};
use crate::cmd::sweep::flights::{fly_grid, header};
use crate::cmd::sweep::spec::Spec;
use crate::config::CompanionConfig;
use crate::flight::engage::AutopilotKind;
use serde_json::{Value, json};
use wind_sitl::vehicle::estimator::Telemetry;

/// The bundled scenarios: (name, wind as `--wind` takes it).
pub const SCENARIOS: [(&str, &str); 6] = [
    ("calm", "calm"),
    ("constant 5 m/s", "const:0,5,0"),
    ("R15 2 m/s", "r15:2"),
    ("R15 4 m/s", "r15:4"),
    ("R15 6 m/s", "r15:6"),
    ("gusts 5+2 m/s", "const:0,5,0+ou:0,0,0,2,1"),
];

/// The telemetry columns: the default one first.
fn telemetries() -> [(&'static str, Telemetry); 2] {
    let gps = Telemetry::parse("gps").unwrap_or(Telemetry::Ideal);
    [("gps", gps), ("ideal", Telemetry::Ideal)]
}

/// The gusts of the headless hovers, and the command delays they are flown with (s).
const HOVER_WIND: &str = "const:0,5,0+ou:0,0,0,2,1";
const HOVER_DELAYS_S: [f64; 4] = [0.0, 0.02, 0.05, 0.08];

/// The flights' spec: `config/sweeps/defaults.toml`, built in (its configurations are the built-in
/// ones), so that the experiment and `sweep` fly the same grid.
const SPEC: &str = include_str!("../../../config/sweeps/defaults.toml");

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn round(x: f64) -> Value {
    if x.is_finite() {
        json!(crate::cmd::round_sig(x, 3))
    } else {
        Value::Null
    }
}

/// The rows: every scenario, both personalities, each named configuration, `repeats` seeds a
/// flight (seeds 1..=repeats), flown as `sweep` flies `config/sweeps/defaults.toml` (lockstep,
/// on the machine's cores); then the headless hovers.
pub fn defaults(configs: &[(&str, CompanionConfig)], repeats: usize) -> Result<Vec<Value>, String> {
    let mut spec = Spec::parse(
        "config/sweeps/defaults.toml",
        SPEC,
        std::path::Path::new("config/sweeps"),
    )?;
    spec.seeds = (1..=repeats as u64).collect();
    spec.configs = configs.iter().map(|(n, c)| (n.to_string(), c.clone())).collect();
    spec.models = vec![None; spec.configs.len()];
    let columns = telemetries();
    // The table's loops below name the spec's axes: the two must not drift apart.
    let winds: Vec<&str> = SCENARIOS.iter().map(|(_, w)| *w).collect();
    let tels: Vec<&str> = columns.iter().map(|(n, _)| *n).collect();
    if spec.winds != winds
        || spec.autopilots != [AutopilotKind::Px4, AutopilotKind::ArduPilot]
        || spec.telemetry.iter().map(|(n, _)| n.as_str()).ne(tels)
    {
        return Err("config/sweeps/defaults.toml: its winds, autopilots or telemetry are not the table's".into());
    }
    let b = bar(
        spec.flights() + configs.len() * HOVER_DELAYS_S.len() * columns.len(),
        "defaults",
    );
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let flown = fly_grid(&spec, jobs, || b.inc(1))?;
    let cols = header(&spec.metrics);
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap_or(0);
    let mut rows = Vec::new();
    for (scenario, wind) in SCENARIOS {
        for autopilot in ["px4", "ardupilot"] {
            for (tel_name, _) in columns {
                for (name, _) in configs {
                    let runs: Vec<&Vec<String>> = flown
                        .values()
                        .filter(|r| {
                            [
                                &r[col("wind")],
                                &r[col("autopilot")],
                                &r[col("telemetry")],
                                &r[col("config")],
                            ] == [wind, autopilot, tel_name, name]
                        })
                        .collect();
                    let figure =
                        |k: &str| -> Vec<f64> { runs.iter().map(|r| r[col(k)].parse().unwrap_or(f64::NAN)).collect() };
                    let completed = runs
                        .iter()
                        .filter(|r| r[col("completed")] == "true" && r[col("crashed")] == "false")
                        .count();
                    let rmse = figure("rmse_m");
                    rows.push(json!({
                        "scenario": scenario,
                        "autopilot": autopilot,
                        "telemetry": tel_name,
                        "config": name,
                        "completed": format!("{completed}/{}", runs.len()),
                        "rmse_m": round(median(rmse.clone())),
                        "rmse_worst_m": round(rmse.iter().cloned().fold(f64::NAN, f64::max)),
                        "max_error_m": round(median(figure("max_error_m"))),
                        "land_rmse_m": round(median(figure("land_rmse_m"))),
                        "touchdown_m": round(median(figure("touchdown_m"))),
                    }));
                }
            }
        }
    }
    for d in HOVER_DELAYS_S {
        for ((tel_name, telemetry), (name, config)) in columns.iter().flat_map(|t| configs.iter().map(move |c| (t, c)))
        {
            let run = hover(&HoverSetup {
                wind: HOVER_WIND.into(),
                seed: 3,
                duration_s: 30.0,
                observer: config.observer.observer.clone(),
                feedforward: config.observer.feedforward,
                prior_from_truth: false,
                config: config.clone(),
                r15_smooth_v_max: None,
                push: None,
                command_delay_s: d,
                telemetry: *telemetry,
            })?;
            b.inc(1);
            rows.push(json!({
                "scenario": format!("hover gusts, {:.0} ms delay", d * 1000.0),
                "autopilot": "px4 (headless)",
                "telemetry": tel_name,
                "config": name,
                "completed": "1/1",
                "rmse_m": round(run.position_rmse()),
                "rmse_worst_m": Value::Null,
                "max_error_m": Value::Null,
                "land_rmse_m": Value::Null,
                "touchdown_m": Value::Null,
            }));
        }
    }
    b.finish_and_clear();
    Ok(rows)
}
