//! Benchmarks printed as JSON by `wind-driver bench`:
//! one control cycle (state update -> IWSO + controller -> encoded SET_ATTITUDE_TARGET), and the latency
//! from a telemetry sample leaving the simulator to the command it caused arriving back, through
//! the whole companion runtime flying a mission with its observer on, on loopback UDP at 250 Hz.
//! The planner's timings (`bench_planner`) join the JSON at its top level.

use super::fail;
use crate::config::CompanionConfig;
use crate::control::step::{ControlStep, Demand};
use crate::control::{PositionController, Reference};
use crate::estimation::state::StateAssembler;
use crate::flight;
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use nalgebra::Vector3;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use tokio::sync::watch;
use wind_common::framing::encode;

/// Percentiles of a set of durations (µs).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Percentiles {
    pub samples: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

fn percentiles(mut us: Vec<f64>) -> Percentiles {
    us.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| {
        us.get(((us.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    Percentiles {
        samples: us.len(),
        p50_us: at(0.5),
        p99_us: at(0.99),
        max_us: us.last().copied().unwrap_or(f64::NAN),
    }
}

/// One control step with the bundled IWSO running, timed `n` times.
pub fn control_cycle(n: usize) -> Percentiles {
    let cfg = CompanionConfig::bundled();
    let mut asm = StateAssembler::new(1.0);
    let ctrl = PositionController::new(cfg.control.clone(), cfg.vehicle.mass_kg);
    let mut step = ControlStep::new(
        ctrl,
        cfg.observer.observer.clone(),
        cfg.observer.feedforward,
        0.01,
        Some(0.5),
        cfg.observer.smoothing(),
    );
    let _ = step.set_airborne(true);
    let header = MavHeader {
        system_id: 1,
        component_id: 191,
        sequence: 0,
    };
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t_ms = 1000 + 10 * k as u32;
        let ph = k as f32 * 0.01;
        let start = Instant::now();
        let _ = asm.on_local_position(t_ms, [ph.sin(), ph.cos(), -2.0], [0.1, 0.0, 0.0], 0.0);
        let _ = asm.on_attitude_quaternion(t_ms + 1, [0.999, 0.02, -0.03, 0.01], [0.01, 0.02, 0.0], 0.0);
        if let Some(s) = asm.current(0.0) {
            let r = Reference {
                position: Vector3::new(0.0, 0.0, -2.0),
                ..Default::default()
            };
            let sample = step.on_sample(&s);
            let out = step.step(
                &sample,
                Demand::Track {
                    reference: r,
                    integrate: true,
                },
            );
            let msg = step.attitude_target((1, 1), t_ms, &out.command);
            std::hint::black_box(encode(header, &msg, false));
        }
        out.push(start.elapsed().as_secs_f64() * 1e6);
    }
    percentiles(out)
}

/// What the flying-path latency bench measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinkLatency {
    #[serde(flatten)]
    pub percentiles: Percentiles,
    /// Distinct ATTITUDE_QUATERNION samples sent to the companion (the state's clock).
    pub telemetry_samples: u64,
    /// Of those, the ones no SET_ATTITUDE_TARGET answered within 0.5 s.
    pub unanswered: u64,
}

/// Latency of the flying path through real sockets: the bundled simulator (PX4, estimator
/// telemetry, R15 wind at 6 m/s, real time) streams ATTITUDE_QUATERNION at `hz` to the
/// companion through a timing relay; once the companion is flying the default mission with the
/// observer on (its first WIND_COV), each sample sent in the next `seconds` is timed until the
/// SET_ATTITUDE_TARGET that answers it (the same time_boot_ms) passes back through the relay.
pub async fn link_latency(hz: f64, seconds: f64) -> Result<LinkLatency, String> {
    use crate::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
    use wind_testkit::relay::{Faults, Relay};
    let mut f = SimFlight::new(crate::flight::engage::AutopilotKind::Px4, "r15:6");
    f.speed = 1.0;
    f.telemetry =
        wind_sitl::vehicle::estimator::Telemetry::Estimator(wind_sitl::vehicle::estimator::EstimatorModel::px4_sih());
    f.config.link.attitude_rate_hz = hz;
    let listen = free_loopback_addr()?;
    let relay = Relay::start(listen, Faults::default(), 1)
        .await
        .map_err(|e| format!("relay: {e}"))?;
    let sitl = start_sim(&f, relay.vehicle_side).await?;
    let (stop_tx, stop_rx) = watch::channel(None);
    let mut opts = fly_options(&f, listen);
    opts.linger_after_fault_s = 0.0;
    let companion = tokio::spawn(flight::fly(opts, stop_rx));
    let wind_cov = 231; // WIND_COV: the observer is running
    let deadline = Instant::now() + Duration::from_secs(60);
    while !relay.to_vehicle().by_id.contains_key(&wind_cov) {
        if Instant::now() > deadline || companion.is_finished() {
            let _ = stop_tx.send(Some("the bench gave up".into()));
            let _ = sitl.stop().await;
            return Err("the companion did not start flying within 60 s".into());
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    relay.time_samples(Duration::from_secs_f64(seconds));
    tokio::time::sleep(Duration::from_secs_f64(seconds + 0.6)).await;
    let timing = relay.timing();
    let _ = stop_tx.send(Some("the bench is done".into()));
    let _ = companion.await;
    let _ = sitl.stop().await;
    if timing.answered == 0 {
        return Err("the companion answered no telemetry sample".into());
    }
    Ok(LinkLatency {
        percentiles: percentiles(timing.latencies_us),
        telemetry_samples: timing.samples,
        unanswered: timing.unanswered,
    })
}

#[derive(clap::Args)]
pub struct Args {
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Telemetry rate of the latency test (Hz).
    #[arg(long, default_value_t = 250.0)]
    rate_hz: f64,
    /// Measured seconds of the latency test.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Time only the tlog decoder, on this file (to compare with pymavlink on the same bytes:
    /// benches/tlog_vs_pymavlink.py).
    #[arg(long)]
    tlog: Option<std::path::PathBuf>,
}

/// Decode throughput of `link::tlog` on `data`: the best of 10 runs over the whole buffer.
pub fn tlog_decode(data: &[u8]) -> serde_json::Value {
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..10 {
        let t = Instant::now();
        let mut k = 0u64;
        let c = crate::link::tlog::read(data, |e| {
            k += 1;
            std::hint::black_box(&e.msg);
        });
        best = best.min(t.elapsed().as_secs_f64());
        n = c.messages;
        debug_assert_eq!(k, n);
    }
    serde_json::json!({
        "messages": n,
        "bytes": data.len(),
        "best_ms": best * 1e3,
        "msgs_per_s": (n as f64 / best).round(),
        "samples": 10,
    })
}

/// A 60 000-message log of a flight's own traffic (attitude, position, IMU, commands, heartbeats).
fn synthetic_tlog() -> Vec<u8> {
    let mut out = Vec::new();
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    for k in 0..12_000u32 {
        let t_ms = k * 10;
        let msgs = [
            MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
                time_boot_ms: t_ms,
                q1: 1.0,
                ..Default::default()
            }),
            MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
                time_boot_ms: t_ms,
                z: -2.0,
                ..Default::default()
            }),
            MavMessage::HIGHRES_IMU(apm::HIGHRES_IMU_DATA::default()),
            MavMessage::SET_ATTITUDE_TARGET(apm::SET_ATTITUDE_TARGET_DATA {
                time_boot_ms: t_ms,
                thrust: 0.5,
                ..Default::default()
            }),
            MavMessage::ATTITUDE(apm::ATTITUDE_DATA::default()),
        ];
        for m in &msgs {
            out.extend_from_slice(&(1_700_000_000_000_000u64 + u64::from(t_ms) * 1000).to_be_bytes());
            out.extend_from_slice(&encode(h, m, false));
        }
    }
    out
}

/// Time the control cycle and the link-to-command latency; print them (or one JSON object).
pub fn run(a: Args, rt: &tokio::runtime::Runtime) -> ExitCode {
    let Args {
        json,
        rate_hz,
        seconds,
        tlog,
    } = a;
    if let Some(p) = tlog {
        return match std::fs::read(&p) {
            Ok(d) => {
                println!(
                    "{}",
                    serde_json::json!({ "tlog_decode": tlog_decode(&d), "file": p.display().to_string() })
                );
                ExitCode::SUCCESS
            }
            Err(e) => fail(format!("--tlog {}: {e}", p.display()), 2),
        };
    }
    if !(rate_hz.is_finite() && (10.0..=1000.0).contains(&rate_hz)) {
        return fail(format!("--rate-hz {rate_hz}: must be in [10, 1000]"), 2);
    }
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 600.0) {
        return fail(format!("--seconds {seconds}: must be in (0, 600]"), 2);
    }
    let cycle = control_cycle(100_000);
    let planner = match super::bench_planner::planner_benches() {
        Ok(p) => p,
        Err(e) => return fail(e, 1),
    };
    let latency = match rt.block_on(link_latency(rate_hz, seconds)) {
        Ok(l) => l,
        Err(e) => return fail(e, 1),
    };
    let mut v = serde_json::json!({
        "bench": "wind-driver",
        "tlog_decode": tlog_decode(&synthetic_tlog()),
        "control_cycle": cycle,
        "link_to_command": latency,
        "telemetry_rate_hz": rate_hz,
    });
    if let (Some(o), Some(p)) = (v.as_object_mut(), planner.as_object()) {
        o.extend(p.clone()); // wastar_r3, wastar_3d, pathfinding_3d, backend, replan
    }
    if json {
        println!("{v}");
    } else {
        println!(
            "control cycle:   p50 {:.2} us, p99 {:.2} us, max {:.1} us ({} cycles)",
            cycle.p50_us, cycle.p99_us, cycle.max_us, cycle.samples
        );
        println!(
            "link to command: p50 {:.0} us, p99 {:.0} us, max {:.0} us ({} answered of {} samples at {rate_hz} Hz, {} unanswered)",
            latency.percentiles.p50_us,
            latency.percentiles.p99_us,
            latency.percentiles.max_us,
            latency.percentiles.samples,
            latency.telemetry_samples,
            latency.unanswered
        );
        println!("tlog decode:     {} msg/s", v["tlog_decode"]["msgs_per_s"]);
        for (k, b) in planner.as_object().into_iter().flatten() {
            let p50 = b["p50_ms"].as_f64().unwrap_or(f64::NAN);
            let verdict = b["target_ms"].as_f64().map_or(String::new(), |t| {
                let met = if b["meets_target"] == true { "met" } else { "MISSED" };
                format!(", target {t} ms: {met}")
            });
            println!(
                "{:<16} p50 {p50:.3} ms ({} samples{verdict})",
                format!("{k}:"),
                b["samples"]
            );
        }
    }
    ExitCode::SUCCESS
}
