//! The studies ported onto `sweep` print the tables their old loops printed. Before the port
//! (commit 829d4cd) `experiment defaults` and `experiment mismatch` flew their flights in loops
//! of their own; now they fly `config/sweeps/defaults.toml` and `mismatch.toml` on the sweep
//! engine. Here the old loops are kept as they were, one flight after another from a
//! `SimFlight` they build themselves, with one change: each flight is flown in lockstep
//! (`fly_lockstep`), as the sweep engine flies it, instead of in real time, whose host latency
//! made no two runs equal. Both must print the same table, digit for digit: the port changed
//! which code flies the grid, not what is flown or how it is summed up.

use serde_json::{Value, json};
use wind_driver::cmd::demo::{SimFlight, fly_lockstep};
use wind_driver::cmd::experiment::{CASES, SCENARIOS, defaults, hover_rmse, mismatch, mismatched};
use wind_driver::cmd::{autopilot_name, round_sig};
use wind_driver::config::CompanionConfig;
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::summary::LogRow;
use wind_sitl::autopilot::Personality;
use wind_sitl::vehicle::estimator::Telemetry;

fn round(x: f64) -> Value {
    if x.is_finite() {
        json!(round_sig(x, 3))
    } else {
        Value::Null
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The old loop's landing figures: RMSE against the reference while landing, and the horizontal
/// distance from the landing point at the last landing sample (m).
fn landing(log: &[LogRow]) -> (f64, f64) {
    let land: Vec<&LogRow> = log.iter().filter(|r| r.phase == "land").collect();
    let Some(last) = land.last() else {
        return (f64::NAN, f64::NAN);
    };
    let sq = |r: &&LogRow| (r.n - r.ref_n).powi(2) + (r.e - r.ref_e).powi(2) + (r.d - r.ref_d).powi(2);
    let rmse = (land.iter().map(sq).sum::<f64>() / land.len() as f64).sqrt();
    (rmse, (last.n - last.ref_n).hypot(last.e - last.ref_e))
}

/// One flight as the old loops flew it: (completed, rmse, max error, landing RMSE, touchdown).
fn fly_once(
    autopilot: AutopilotKind,
    wind: &str,
    config: &CompanionConfig,
    seed: u64,
    telemetry: Telemetry,
) -> [f64; 5] {
    let mut f = SimFlight::new(autopilot, wind);
    f.config = config.clone();
    f.seed = seed;
    f.telemetry = telemetry;
    let (flight, sim) = fly_lockstep(&f).unwrap();
    let s = &flight.summary;
    let (land_rmse, touchdown) = landing(&flight.log);
    let completed = s.completed && sim.crash.is_none();
    [
        f64::from(u8::from(completed)),
        s.rmse_m.unwrap_or(f64::NAN),
        s.max_error_m.unwrap_or(f64::NAN),
        land_rmse,
        touchdown,
    ]
}

#[test]
fn experiment_defaults_prints_the_old_loops_table() {
    // The default configuration, one seed: 6 winds x 2 personalities x 2 telemetries.
    let configs = [("default", CompanionConfig::bundled())];
    let repeats = 1;
    let ported = defaults(&configs, repeats).unwrap();
    let gps = Telemetry::parse("gps").unwrap();
    let mut old = Vec::new();
    for (scenario, wind) in SCENARIOS {
        for autopilot in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
            for (tel_name, telemetry) in [("gps", gps), ("ideal", Telemetry::Ideal)] {
                for (name, config) in &configs {
                    let runs: Vec<[f64; 5]> = (1..=repeats as u64)
                        .map(|seed| fly_once(autopilot, wind, config, seed, telemetry))
                        .collect();
                    let col = |k: usize| runs.iter().map(|r| r[k]).collect::<Vec<f64>>();
                    let rmse = col(1);
                    old.push(json!({
                        "scenario": scenario,
                        "autopilot": autopilot_name(autopilot),
                        "telemetry": tel_name,
                        "config": name,
                        "completed": format!("{}/{}", runs.iter().filter(|r| r[0] == 1.0).count(), runs.len()),
                        "rmse_m": round(median(rmse.clone())),
                        "rmse_worst_m": round(rmse.iter().cloned().fold(f64::NAN, f64::max)),
                        "max_error_m": round(median(col(2))),
                        "land_rmse_m": round(median(col(3))),
                        "touchdown_m": round(median(col(4))),
                    }));
                }
            }
        }
    }
    // The flights' rows come first; the headless hovers after them were never flights.
    assert_eq!(old.len(), 24);
    for (o, p) in old.iter().zip(&ported) {
        assert_eq!(o, p, "the old loop's row against the ported one");
    }
    assert!(old.iter().all(|r| r["completed"] == "1/1"), "every flight completes");
    println!("{} rows equal, e.g. {}", old.len(), old[old.len() - 1]);
}

#[test]
fn experiment_mismatch_prints_the_old_loops_table() {
    let base = CompanionConfig::bundled();
    let (repeats, seed) = (1, 3);
    let ported = mismatch(&base, repeats, seed).unwrap();
    // The old loop: each case's four hovers, then its mission in R15 6 m/s on each personality,
    // the median of seeds 1..=repeats on the exact state, with the personality's own wrong model.
    let hovers = [
        ("hover_r15_4_m", 4.0, false),
        ("hover_r15_8_m", 8.0, false),
        ("hover_r15_4_estimator_m", 4.0, true),
        ("hover_r15_8_estimator_m", 8.0, true),
    ];
    let mut figures: Vec<Vec<(String, f64)>> = Vec::new();
    for case in &CASES {
        let px4 = mismatched(&base, case, Personality::Px4);
        let mut row = Vec::new();
        for (key, vmax, est) in hovers {
            let t = if est {
                Telemetry::parse("gps").unwrap()
            } else {
                Telemetry::Ideal
            };
            row.push((key.to_string(), hover_rmse(&px4, vmax, t, seed).unwrap()));
        }
        for (key, kind, p) in [
            ("flight_px4_m", AutopilotKind::Px4, Personality::Px4),
            ("flight_ardupilot_m", AutopilotKind::ArduPilot, Personality::ArduPilot),
        ] {
            let config = mismatched(&base, case, p);
            let runs: Vec<f64> = (1..=repeats as u64)
                .map(|s| {
                    let r = fly_once(kind, "r15:6", &config, s, Telemetry::Ideal);
                    assert_eq!(r[0], 1.0, "{}: {key} seed {s} completes", case.name);
                    r[1]
                })
                .collect();
            row.push((key.to_string(), median(runs)));
        }
        figures.push(row);
    }
    let matched = figures[0].clone();
    let old: Vec<Value> = CASES
        .iter()
        .zip(&figures)
        .map(|(case, row)| {
            let mut o = serde_json::Map::new();
            o.insert("case".into(), json!(case.name));
            let mut worst = 0.0f64;
            for ((k, v), (_, m)) in row.iter().zip(&matched) {
                o.insert(k.clone(), round(*v));
                o.insert(format!("{}_x", k.trim_end_matches("_m")), round(v / m));
                worst = worst.max(v / m);
            }
            o.insert("worst_ratio".into(), round(worst));
            Value::Object(o)
        })
        .collect();
    assert_eq!(old.len(), CASES.len());
    assert_eq!(old, ported, "the old loop's table against the ported one");
    println!("{} rows equal, e.g. {}", old.len(), old[old.len() - 1]);
}

/// Whether the sweep's full-precision `x` prints as `demo`'s `shown`, which keeps at least three
/// significant digits: within half a unit of `shown`'s third one.
fn prints_as(x: f64, shown: f64) -> bool {
    let unit = 10f64.powf(shown.abs().max(1e-9).log10().floor() - 2.0);
    (x - shown).abs() <= 0.5 * unit + 1e-12
}

#[test]
fn the_forest_study_rows_are_the_demo_flights_it_was_flown_as() {
    // Before `config/sweeps/forest.toml` the forest study was a loop of `demo --lockstep`
    // flights; a row of the sweep must be that flight's summary.
    let dir = std::env::temp_dir().join(format!("wd-ported-forest-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let (world, mission) = (
        root.join("config/worlds/forest.toml"),
        root.join("config/missions/forest.toml"),
    );
    let spec = dir.join("forest.toml");
    std::fs::write(
        &spec,
        format!(
            "winds = [\"const:0,6,0\", \"const:0,-6,0\"]\nautopilots = [\"px4\"]\ntelemetry = [\"gps\"]\nseeds = [2]\n\
             [[configs]]\nname = \"default\"\n[[worlds]]\nname = \"forest\"\nworld = {:?}\nmission = {:?}\n",
            world.display().to_string(),
            mission.display().to_string()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_wind-driver");
    let out = dir.join("sweep");
    let s = std::process::Command::new(exe)
        .args(["-q", "sweep"])
        .arg(&spec)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", "2"])
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let table = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    // Quoted winds hold a comma: split a row on commas outside quotes.
    let split = |l: &str| -> Vec<String> {
        let (mut cells, mut cur, mut quoted) = (Vec::new(), String::new(), false);
        for ch in l.chars() {
            match ch {
                '"' => quoted = !quoted,
                ',' if !quoted => cells.push(std::mem::take(&mut cur)),
                _ => cur.push(ch),
            }
        }
        cells.push(cur);
        cells
    };
    let rows: Vec<Vec<String>> = lines.map(split).collect();
    assert_eq!(rows.len(), 2);
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    for row in &rows {
        let wind = &row[col("wind")];
        let d = std::process::Command::new(exe)
            .args(["-q", "demo", "--lockstep", "--seed", "2", "--json", "--wind", wind])
            .arg("--world")
            .arg(&world)
            .arg("--mission")
            .arg(&mission)
            .arg("--out")
            .arg(dir.join("demo"))
            .output()
            .unwrap();
        assert!(d.status.success(), "{}", String::from_utf8_lossy(&d.stderr));
        let demo: Value = serde_json::from_slice(&d.stdout).unwrap();
        for k in ["completed", "crashed"] {
            assert_eq!(row[col(k)], demo[k].to_string(), "{wind}: {k}");
        }
        for k in ["replans", "plan_failures"] {
            assert_eq!(row[col(k)], demo[k].to_string(), "{wind}: {k}");
        }
        for k in [
            "rmse_m",
            "rmse_truth_m",
            "estimator_rmse_m",
            "max_error_m",
            "true_surface_clearance_m",
            "flight_time_s",
            "path_length_m",
            "energy_j",
        ] {
            let x: f64 = row[col(k)].parse().unwrap();
            let shown = demo[k].as_f64().unwrap();
            assert!(prints_as(x, shown), "{wind}: {k} {x} in the sweep, {shown} in demo");
        }
        println!(
            "{wind}: sweep rmse {} clearance {} = demo {} {}",
            row[col("rmse_m")],
            row[col("true_surface_clearance_m")],
            demo["rmse_m"],
            demo["true_surface_clearance_m"]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
