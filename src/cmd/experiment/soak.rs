//! `experiment soak`: an hour of simulated flight (the default mission's square flown over and
//! over, R15 wind at 6 m/s with Ornstein-Uhlenbeck gusts on top) against the bundled PX4 in this
//! process, at a high speed factor. It samples this process's resident memory (companion and
//! simulator together) as it flies, and reports, a row each simulated minute: the resident
//! memory, the tracking error of that minute, and how far the companion's clock (the vehicle's
//! time it tracks the mission on) has moved from the simulator's.

use super::bar;
use crate::cmd::demo::{SimFlight, fly_simulated};
use crate::config::CompanionConfig;
use crate::flight::engage::AutopilotKind;
use crate::flight::mission::Mission;
use crate::flight::{Flight, LogRow};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use wind_sitl::server::RunSummary;

/// The wind: R15 at 6 m/s plus gusts of 1 m/s (1 sigma) with a 5 s time constant.
pub const WIND: &str = "r15:6+ou:0,0,0,1.0,5";

/// The default mission with its square repeated until the flight lasts `minutes`.
pub fn repeated_mission(minutes: f64) -> Mission {
    let mut m = Mission::default_mission();
    let square = m.waypoints.clone();
    let duration = |m: &Mission| m.flight(nalgebra::Vector3::zeros(), 0.0).0.duration();
    let one = duration(&m);
    m.waypoints.extend(square.iter().cloned());
    let lap = duration(&m) - one;
    let laps = ((minutes * 60.0 - one) / lap).ceil().max(0.0) as usize + 1;
    m.waypoints = (0..laps).flat_map(|_| square.iter().cloned()).collect();
    m
}

/// This process's resident memory (kB), from /proc (None where there is no /proc).
pub fn rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Fly the soak; one row a simulated minute.
pub fn soak(
    config: &CompanionConfig,
    minutes: f64,
    speed: f64,
    seed: u64,
    record: Option<std::path::PathBuf>,
) -> Result<Vec<Value>, String> {
    if !(minutes.is_finite() && (1.0..=600.0).contains(&minutes)) {
        return Err(format!("--minutes {minutes}: must be 1..=600"));
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let f = soak_flight(config, minutes, speed, seed, record);
    let b = bar((minutes * 60.0) as usize, "soak (simulated s)");
    let flown = fly_sampling_memory(&rt, &f, speed, b)?;
    let (samples, wall_s) = (flown.samples, flown.wall_s);
    let (flight, sim) = flown.flight?;
    let s = &flight.summary;
    if !s.completed {
        return Err(format!("the soak did not complete: {:?}", s.reason));
    }
    // The companion flies the mission on the vehicle's clock: the planned mission and the one
    // flown agree if neither clock drifts from the other.
    let Some((t0, t_end)) = flight.mission_span_s else {
        return Err("no mission phase in the log".into());
    };
    let (trajectory, takeoff) = f.mission.flight(nalgebra::Vector3::zeros(), 0.0);
    let clock = MissionClock {
        t0,
        // Tracking is judged from 2 s after the takeoff's end, as in every flight's summary.
        judged_from: t0 + takeoff + 2.0,
        planned: trajectory.duration(),
        flown: t_end - t0,
    };
    let baseline = samples.iter().find(|(t, _)| *t >= 60.0).map(|(_, kb)| *kb as f64);
    let mut rows = minute_rows(&flight.log, &samples, baseline, &clock);
    rows.push(total_row(&flight, &sim, &samples, baseline, wall_s, &clock));
    Ok(rows)
}

/// The soak's flight: bundled PX4 in the soak's wind, the mission repeated for `minutes`, no truth kept.
fn soak_flight(
    config: &CompanionConfig,
    minutes: f64,
    speed: f64,
    seed: u64,
    record: Option<std::path::PathBuf>,
) -> SimFlight {
    let mut f = SimFlight::new(AutopilotKind::Px4, WIND);
    f.config = config.clone();
    f.speed = speed;
    f.seed = seed;
    f.mission = repeated_mission(minutes);
    f.keep_truth = false;
    // The recorder runs as in any flight: its queue is one of the buffers that must not grow.
    f.record = record;
    f
}

/// Resident memory samples: (simulated s since the run's start, kB).
type RssSamples = Vec<(f64, u64)>;

/// A soak flown: the flight (or why it failed), the memory sampled during it, the wall time (s).
struct Flown {
    flight: Result<(Flight, RunSummary), String>,
    samples: RssSamples,
    wall_s: f64,
}

/// Fly `f` on `rt` while sampling resident memory every 0.25 s of wall time (moving `b` along).
fn fly_sampling_memory(
    rt: &tokio::runtime::Runtime,
    f: &SimFlight,
    speed: f64,
    b: indicatif::ProgressBar,
) -> Result<Flown, String> {
    let started = Instant::now();
    // Resident memory every 0.25 s of wall time, stamped in simulated seconds.
    let samples = std::sync::Arc::new(std::sync::Mutex::new(RssSamples::new()));
    let flight = rt.block_on(async {
        let into = samples.clone();
        let sampler = tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_millis(250));
            loop {
                tick.tick().await;
                let t = started.elapsed().as_secs_f64() * speed;
                if let (Some(kb), Ok(mut v)) = (rss_kb(), into.lock()) {
                    v.push((t, kb));
                }
                b.set_position(t as u64);
            }
        });
        let flight = fly_simulated(f).await;
        sampler.abort();
        flight
    });
    let samples = std::mem::take(&mut *samples.lock().map_err(|e| e.to_string())?);
    let wall_s = started.elapsed().as_secs_f64();
    Ok(Flown {
        flight,
        samples,
        wall_s,
    })
}

/// The mission's clock (vehicle time, s): its start, where tracking is judged from, planned and flown.
struct MissionClock {
    t0: f64,
    judged_from: f64,
    planned: f64,
    flown: f64,
}

/// A row per simulated minute of the mission: the memory at its end and that minute's tracking error.
fn minute_rows(log: &[LogRow], samples: &[(f64, u64)], baseline: Option<f64>, clock: &MissionClock) -> Vec<Value> {
    let mission_rows: Vec<_> = log.iter().filter(|r| r.phase == "mission").collect();
    let (t0, judged_from) = (clock.t0, clock.judged_from);
    let mut rows = Vec::new();
    let n_min = (clock.flown / 60.0).ceil() as usize;
    for minute in 0..n_min {
        let (a, z) = (t0 + minute as f64 * 60.0, t0 + (minute + 1) as f64 * 60.0);
        let errs: Vec<f64> = mission_rows
            .iter()
            .filter(|r| r.t >= a.max(judged_from) && r.t < z)
            .map(|r| ((r.n - r.ref_n).powi(2) + (r.e - r.ref_e).powi(2) + (r.d - r.ref_d).powi(2)).sqrt())
            .collect();
        // Memory at the end of the minute (the sampler's clock is wall time x speed, from the
        // start of the run rather than of the mission: within seconds).
        let rss = samples
            .iter()
            .rfind(|(t, _)| *t <= (minute + 1) as f64 * 60.0)
            .map(|(_, kb)| *kb as f64 / 1024.0);
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len().max(1) as f64).sqrt();
        rows.push(json!({
            "minute": minute + 1,
            "rss_mb": rss.map(|v| crate::cmd::round_sig(v, 4)),
            "rss_vs_minute_1": rss.zip(baseline).map(|(v, b)| crate::cmd::round_sig(v * 1024.0 / b, 4)),
            "rmse_m": crate::cmd::round_sig(rms, 3),
            "max_error_m": crate::cmd::round_sig(errs.iter().cloned().fold(0.0, f64::max), 3),
            "samples": errs.len(),
        }));
    }
    rows
}

/// The row of the whole soak ("all"): peak memory, tracking, clocks, and the link's and queues' counts.
fn total_row(
    flight: &Flight,
    sim: &RunSummary,
    samples: &[(f64, u64)],
    baseline: Option<f64>,
    wall_s: f64,
    clock: &MissionClock,
) -> Value {
    let s = &flight.summary;
    let (planned, flown) = (clock.planned, clock.flown);
    let peak = samples.iter().filter(|(t, _)| *t >= 60.0).map(|(_, kb)| *kb).max();
    let held = flight.log.len();
    json!({
        "minute": "all",
        "rss_mb": peak.map(|kb| crate::cmd::round_sig(kb as f64 / 1024.0, 4)),
        "rss_vs_minute_1": peak.zip(baseline).map(|(p, b)| crate::cmd::round_sig(p as f64 / b, 4)),
        "rmse_m": s.rmse_m.map(|v| crate::cmd::round_sig(v, 3)),
        "max_error_m": s.max_error_m.map(|v| crate::cmd::round_sig(v, 3)),
        "samples": s.tracking_samples,
        "simulated_s": crate::cmd::round_sig(sim.sim_time_s, 5),
        "wall_s": crate::cmd::round_sig(wall_s, 4),
        "slipped_s": crate::cmd::round_sig(sim.slipped_s, 3),
        "mission_planned_s": crate::cmd::round_sig(planned, 6),
        "mission_flown_s": crate::cmd::round_sig(flown, 6),
        "clock_drift_s": crate::cmd::round_sig(flown - planned, 3),
        "log_rows_held": held,
        "commands_sent": s.commands_sent,
        "commands_dropped_queue_full": s.commands_dropped_queue_full,
        "recording_dropped": flight.recording.as_ref().map_or(0, |r| r.dropped + r.write_errors),
        "link_quality": serde_json::to_value(s.link_quality).unwrap_or(Value::Null),
        "rejected": serde_json::to_value(s.rejected).unwrap_or(Value::Null),
    })
}

/// The figure: resident memory and the tracking error, a point a simulated minute.
pub fn figure(rows: &[Value]) -> crate::plots::Figure {
    use crate::plots::figure::{OURS, SECOND};
    use crate::plots::{Curve, Figure, Mark, Plot};
    let col = |key: &str| -> Vec<(f64, f64)> {
        rows.iter()
            .filter_map(|r| Some((r["minute"].as_f64()?, r[key].as_f64()?)))
            .collect()
    };
    let mut mem = Plot::new(
        "resident memory of the process (companion and simulator)",
        "RSS (MB)",
        vec![Curve::new("RSS", col("rss_mb"), OURS, Mark::LineDots)],
    );
    mem.include_zero = true;
    let mut err = Plot::new(
        "tracking error, each simulated minute",
        "error (m)",
        vec![
            Curve::new("RMSE", col("rmse_m"), OURS, Mark::LineDots),
            Curve::new("largest", col("max_error_m"), SECOND, Mark::LineDots),
        ],
    );
    err.include_zero = true;
    Figure::new(
        "Soak: the default mission's square over and over, R15 6 m/s + gusts, bundled PX4",
        "simulated minute",
        vec![mem, err],
    )
}
