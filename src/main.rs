//! `wind-driver`: fly a PX4 or ArduPilot vehicle over MAVLink (`fly`), or fly the bundled
//! simulator in-process (`demo`).

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;
use tokio::sync::watch;
use wind_driver::companion::{self, Flight, FlightSummary, FlyOptions};
use wind_driver::config::CompanionConfig;
use wind_driver::demo::{SimFlight, fly_simulated};
use wind_driver::engage::AutopilotKind;
use wind_driver::mission::Mission;
use wind_driver::plots;

#[derive(Parser)]
#[command(
    name = "wind-driver",
    version,
    about = "Wind-aware MAVLink offboard companion for quadrotors"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum AutopilotArg {
    Auto,
    Px4,
    Ardupilot,
}

#[derive(Subcommand)]
enum Command {
    /// Fly a mission on a real (or simulated) autopilot.
    Fly {
        /// udpin:HOST:PORT (where PX4 SITL sends), udpout:HOST:PORT, tcpout:HOST:PORT, serial:PATH:BAUD.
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
        /// Do not arm: wait for the pilot to arm the vehicle.
        #[arg(long)]
        no_arm: bool,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Give up when no autopilot HEARTBEAT arrives within this many seconds; 0 waits for ever.
        #[arg(long, default_value_t = 60.0)]
        heartbeat_wait_s: f64,
    },
    /// Time one control cycle and the telemetry-to-command latency through loopback sockets.
    Bench {
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Telemetry rate of the latency test (Hz).
        #[arg(long, default_value_t = 250.0)]
        rate_hz: f64,
        /// Measured seconds of the latency test.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// Run one of the paper's observer experiments headless (r4, r10, r7, delay).
    Experiment {
        /// r4 | r10 | r7 | delay
        name: String,
        /// Print one JSON object {"experiment": NAME, "rows": [...]}.
        #[arg(long)]
        json: bool,
        /// Where to write NAME.csv.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Companion configuration whose [observer] and gains are used (default: bundled).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Seed of the wind noise.
        #[arg(long, default_value_t = 3)]
        seed: u64,
    },
    /// Fly the default windy mission against the bundled simulator, in-process, faster than real time.
    Demo {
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
    },
}

fn fail(msg: impl std::fmt::Display, code: u8) -> ExitCode {
    eprintln!("wind-driver: {msg}");
    ExitCode::from(code)
}

fn print_summary(s: &FlightSummary, json: bool, extra: &serde_json::Value) {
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
    println!(
        "position RMSE:  {:.3} m over {} samples (after takeoff)",
        s.rmse_m, s.tracking_samples
    );
    println!("max error:      {:.3} m", s.max_error_m);
    println!("flight time:    {:.1} s", s.flight_time_s);
    if let Some(r) = &s.reason {
        println!("reason:         {r}");
    }
    if let Some(o) = extra.as_object() {
        for (k, v) in o {
            println!("{:<15} {}", format!("{k}:"), v);
        }
    }
}

fn load_config(path: Option<PathBuf>) -> Result<CompanionConfig, String> {
    path.map_or_else(|| Ok(CompanionConfig::bundled()), |p| CompanionConfig::load(&p))
        .map_err(|e| e.to_string())
}

fn outcome(s: &FlightSummary) -> ExitCode {
    if s.completed {
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "wind-driver: mission not completed: {}",
            s.reason.as_deref().unwrap_or("unknown reason")
        );
        ExitCode::from(1)
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if e.use_stderr() => return fail(wind_driver::sitl::cli_error::one_line(&e), 2),
        Err(e) => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    match cli.command {
        Command::Fly {
            connect,
            autopilot,
            config,
            mission,
            no_arm,
            json,
            heartbeat_wait_s,
        } => {
            if !(heartbeat_wait_s.is_finite() && (0.0..=86_400.0).contains(&heartbeat_wait_s)) {
                return fail(
                    format!("--heartbeat-wait-s {heartbeat_wait_s}: must be in [0, 86400]"),
                    2,
                );
            }
            let config = match load_config(config) {
                Ok(c) => c,
                Err(e) => return fail(e, 2),
            };
            let mission = match mission
                .map(|p| Mission::load(&p))
                .unwrap_or_else(|| Ok(Mission::default_mission()))
            {
                Ok(m) => m,
                Err(e) => return fail(e, 2),
            };
            if let Err(e) = wind_driver::link::check_url(&connect) {
                return fail(e, 2);
            }
            let autopilot = match autopilot {
                AutopilotArg::Auto => None,
                AutopilotArg::Px4 => Some(AutopilotKind::Px4),
                AutopilotArg::Ardupilot => Some(AutopilotKind::ArduPilot),
            };
            let opts = FlyOptions {
                connect,
                autopilot,
                config,
                mission,
                arm: !no_arm,
                linger_after_fault_s: 30.0,
                heartbeat_wait_s,
                progress: true,
            };
            rt.block_on(async move {
                let (stop_tx, stop_rx) = watch::channel(false);
                tokio::spawn(async move {
                    if tokio::signal::ctrl_c().await.is_ok() {
                        let _ = stop_tx.send(true);
                    }
                });
                match companion::fly(opts, stop_rx).await {
                    Ok(Flight { summary, .. }) => {
                        print_summary(&summary, json, &serde_json::json!({}));
                        outcome(&summary)
                    }
                    Err(e) => fail(e, 2),
                }
            })
        }
        Command::Experiment {
            name,
            json,
            out,
            config,
            seed,
        } => {
            let config = match load_config(config) {
                Ok(c) => c,
                Err(e) => return fail(e, 2),
            };
            let obs = config.observer.observer.clone();
            let mut panels = None;
            let rows = match name.as_str() {
                "r4" => wind_driver::experiment::r4(&obs, &config, seed),
                "r10" => wind_driver::experiment::r10(&obs, &config, seed),
                "r7" => wind_driver::experiment::r7_with_series(&config, seed).map(|(rows, p)| {
                    panels = Some(p);
                    rows
                }),
                "delay" => wind_driver::experiment::delay(&config, seed),
                other => return fail(format!("experiment `{other}`: unknown (r4, r10, r7, delay)"), 2),
            };
            let rows = match rows {
                Ok(r) => r,
                Err(e) => return fail(e, 1),
            };
            if let Err(e) = std::fs::create_dir_all(&out)
                .map_err(|e| e.to_string())
                .and_then(|_| plots::write_rows_csv(&rows, &out.join(format!("{name}.csv"))))
            {
                return fail(format!("--out {}: {e}", out.display()), 1);
            }
            let x_key = match name.as_str() {
                "r7" => "order",
                "delay" => "t_w_s",
                _ => "v_w_max",
            };
            let png = out.join(format!("{name}.png"));
            let title = format!("experiment {name}");
            let plotted = match &panels {
                Some(p) => plots::write_series_panels(p, &png, &title, "t (s)", "N"),
                None => plots::write_rows_plot(&rows, x_key, &png, &title),
            };
            if let Err(e) = plotted {
                return fail(format!("plot {}: {e}", png.display()), 1);
            }
            if json {
                println!("{}", serde_json::json!({ "experiment": name, "rows": rows }));
            } else {
                println!("{}", wind_driver::experiment::table(&rows, x_key));
            }
            ExitCode::SUCCESS
        }
        Command::Bench { json, rate_hz, seconds } => {
            if !(rate_hz.is_finite() && (10.0..=1000.0).contains(&rate_hz)) {
                return fail(format!("--rate-hz {rate_hz}: must be in [10, 1000]"), 2);
            }
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 600.0) {
                return fail(format!("--seconds {seconds}: must be in (0, 600]"), 2);
            }
            let cycle = wind_driver::bench::control_cycle(100_000);
            let latency = match rt.block_on(wind_driver::bench::link_latency(rate_hz, seconds)) {
                Ok(l) => l,
                Err(e) => return fail(e, 1),
            };
            let v = serde_json::json!({
                "bench": "wind-driver",
                "control_cycle": cycle,
                "link_to_command": latency,
                "telemetry_rate_hz": rate_hz,
            });
            if json {
                println!("{v}");
            } else {
                println!(
                    "control cycle:   p50 {:.2} us, p99 {:.2} us, max {:.1} us ({} cycles)",
                    cycle.p50_us, cycle.p99_us, cycle.max_us, cycle.samples
                );
                println!(
                    "link to command: p50 {:.0} us, p99 {:.0} us, max {:.0} us ({} samples at {rate_hz} Hz)",
                    latency.p50_us, latency.p99_us, latency.max_us, latency.samples
                );
            }
            ExitCode::SUCCESS
        }
        Command::Demo {
            autopilot,
            wind,
            out,
            speed,
            json,
        } => {
            if !(speed.is_finite() && speed > 0.0 && speed <= 100.0) {
                return fail(format!("--speed {speed}: must be in (0, 100]"), 2);
            }
            if let Err(e) = wind_driver::sitl::wind::parse_wind_spec(&wind, 1) {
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
    }
}
