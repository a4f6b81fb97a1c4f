//! `wind-driver replay FILE.tlog`: what a recorded log holds and what the companion's observer
//! would have estimated from it (`replay`), as text or JSON, with a CSV and a plot in `--out`;
//! or `--to-link URL`: re-emit the recorded frames at their recorded pace (like mavplayback).

use super::{fail, load_config};
use crate::replay::Window;
use crate::replay::clock::{Clock, Clocks};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    /// The .tlog to replay.
    file: PathBuf,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
    /// Write replay.csv (the observer's estimate at each sample) and wind.png here, and
    /// controller.csv and controller.png (the controller re-run) when the log has references.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replay from this time (s, on --clock).
    #[arg(long, default_value_t = 0.0)]
    from: f64,
    /// Replay up to this time (s, on --clock).
    #[arg(long, default_value_t = f64::INFINITY)]
    to: f64,
    /// The clock of --from/--to: `vehicle`, the autopilot's time since boot, as the plots and
    /// CSV show it; or `log`, seconds from the log's first record on the recorder's stamps.
    #[arg(long, value_enum, default_value = "vehicle")]
    clock: Clock,
    /// Companion configuration whose observer and vehicle model to replay with.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Re-emit the recorded frames to udpout:HOST:PORT or tcpout:HOST:PORT at the recorded pace.
    #[arg(long)]
    to_link: Option<String>,
    /// With --to-link: recorded seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
}

pub fn run(a: Args, rt: &tokio::runtime::Runtime) -> ExitCode {
    if !(a.from.is_finite() && a.from >= 0.0) || a.to.is_nan() || a.to <= a.from {
        return fail(format!("--from {} --to {}: need 0 <= from < to", a.from, a.to), 2);
    }
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 1000.0) {
        return fail(format!("--speed {}: must be in (0, 1000]", a.speed), 2);
    }
    let cfg = match load_config(a.config.clone()) {
        Ok(c) => c,
        Err(e) => return fail(e, 2),
    };
    let data = match std::fs::read(&a.file) {
        Ok(d) => d,
        Err(e) => return fail(format!("{}: {e}", a.file.display()), 2),
    };
    let window = Window {
        clock: a.clock,
        from_s: a.from,
        to_s: a.to,
    };
    if let Err(why) = check_log(&a.file.display().to_string(), &data, window) {
        return fail(why, 2);
    }
    if let Some(url) = &a.to_link {
        return rt.block_on(emit(&data, url, a.speed, window));
    }
    let name = a.file.display().to_string();
    let r = crate::replay::replay(&name, &data, cfg, window);
    let mut report = serde_json::to_value(&r.report).unwrap_or_default();
    if let Some(dir) = a.out.as_ref().filter(|_| r.rows.is_empty() && r.controller.is_empty()) {
        // A ground station's log (no attitude and position at flight rates) gives the observer
        // nothing to run on: say so rather than leave an empty folder.
        tracing::warn!(
            "--out {}: nothing written: the log has no span with both attitude and local position for the observer to run on",
            dir.display()
        );
        report["out"] = "nothing written: no attitude and local position to run the observer on".into();
    } else if let Some(dir) = &a.out {
        if let Err(e) = std::fs::create_dir_all(dir) {
            return fail(format!("--out {}: {e}", dir.display()), 2);
        }
        let rows: Vec<serde_json::Value> = r.rows.iter().filter_map(|x| serde_json::to_value(x).ok()).collect();
        let csv = dir.join("replay.csv");
        let png = dir.join("wind.png");
        if !rows.is_empty() {
            if let Err(e) = crate::plots::write_rows_csv(&rows, &csv)
                .and_then(|()| crate::plots::write_figure(&crate::plots::replay_wind_figure(&r.rows), &png))
            {
                return fail(e, 1);
            }
            report["csv"] = csv.display().to_string().into();
            report["plots"] = serde_json::json!([png.display().to_string()]);
        }
        if !r.controller.is_empty() {
            // The controller re-run: its normalised thrust against the recorded one.
            let rows: Vec<serde_json::Value> = r
                .controller
                .iter()
                .filter_map(|x| serde_json::to_value(x).ok())
                .collect();
            let (csv, png) = (dir.join("controller.csv"), dir.join("controller.png"));
            if let Err(e) = crate::plots::write_rows_csv(&rows, &csv)
                .and_then(|()| crate::plots::write_figure(&crate::plots::replay_controller_figure(&r.controller), &png))
            {
                return fail(e, 1);
            }
            report["controller_csv"] = csv.display().to_string().into();
            if let Some(p) = report["plots"].as_array_mut() {
                p.push(png.display().to_string().into());
            } else {
                report["plots"] = serde_json::json!([png.display().to_string()]);
            }
        }
    }
    if a.json {
        println!("{report}");
    } else {
        print_text(&r.report);
    }
    ExitCode::SUCCESS
}

/// Refuse what would replay to nothing: a file with no MAVLink frame in it (not a tlog: random
/// bytes, an empty file, a CSV), or a `--from`/`--to` window that holds no frame on its clock.
fn check_log(file: &str, data: &[u8], w: Window) -> Result<(), String> {
    let (mut clocks, mut seen, mut inside) = (Clocks::default(), false, 0usize);
    let (mut log_end, mut vehicle) = (0.0f64, None::<[f64; 2]>);
    let counts = crate::link::tlog::read(data, |e| {
        let s = clocks.on_record(e.unix_us, e.header.component_id, &e.msg);
        seen = true;
        log_end = s.log_s;
        if let Some(v) = s.vehicle_s {
            vehicle.get_or_insert([v, v])[1] = v;
        }
        inside += usize::from(s.inside(w.clock, w.from_s, w.to_s));
    });
    if !seen {
        return Err(format!(
            "{file}: not a tlog: no MAVLink frame in its {} bytes (losses of sync: {})",
            data.len(),
            counts.bad_frames
        ));
    }
    if inside == 0 {
        let (from, to) = (w.from_s, w.to_s);
        let spans = match vehicle {
            Some([a, b]) => format!("{a:.1} to {b:.1} s on the vehicle's clock, 0 to {log_end:.1} s on the log's"),
            None => format!("0 to {log_end:.1} s on the log's clock (it carries no vehicle time)"),
        };
        return Err(format!(
            "--from {from} --to {to} (--clock {}): no frame in that window; {file} spans {spans}",
            clock_name(w.clock)
        ));
    }
    Ok(())
}

fn clock_name(c: Clock) -> &'static str {
    match c {
        Clock::Vehicle => "vehicle",
        Clock::Log => "log",
    }
}

fn print_text(r: &crate::replay::ReplayReport) {
    println!("file:           {}", r.file);
    println!(
        "messages:       {} (MAVLink 1: {}, 2: {}; {} losses of sync, {} unknown ids{})",
        r.messages,
        r.mavlink1,
        r.mavlink2,
        r.bad_frames,
        r.unknown_ids,
        if r.truncated_tail { ", cut-off tail" } else { "" }
    );
    println!(
        "duration:       {:.1} s on the log's clock (the recorder's stamps)",
        r.duration_s
    );
    if let Some([a, b]) = r.vehicle_time_s {
        println!("vehicle time:   {a:.1} to {b:.1} s (the autopilot's time since boot, as the plots show)");
    }
    if let Some(j) = r.vehicle_clock_jumps.first() {
        println!(
            "                the vehicle's clock breaks {} time(s), first from {:.1} to {:.1} s at {:.1} s on the log's clock (a reboot or a spliced log): rates are on the log's clock",
            r.vehicle_clock_jumps.len(),
            j.from_s,
            j.to_s,
            j.at_log_s
        );
    }
    let mut top: Vec<_> = r.by_type.iter().collect();
    top.sort_by(|a, b| b.1.cmp(a.1));
    println!(
        "  {:<24} {:>7}  rate on the {} clock (streamed types only)",
        "message",
        "count",
        clock_name(r.rates_clock)
    );
    for (k, n) in top.iter().take(8) {
        let rate = r
            .rates_hz
            .get(*k)
            .map_or("-".to_string(), |hz| format!("{} Hz", super::human_number(*hz)));
        println!("  {k:<24} {n:>7}  {rate}");
    }
    let systems: Vec<String> = r.systems.iter().map(|(k, n)| format!("{k}: {n}")).collect();
    println!("systems:        {} (system/component: messages)", systems.join(", "));
    let j = &r.rejected;
    println!(
        "state samples:  {} (rejected: {} not finite, {} out of order, {} not a unit quaternion, {} stale; {} repeats of the last sample ignored)",
        r.state_samples, j.non_finite, j.out_of_order, j.not_unit_quaternion, j.stale, j.repeated
    );
    match (&r.observer_not_run, r.wind_mean_ne_m_s) {
        (Some(why), _) => println!("observer:       not run: {why}"),
        (None, Some(w)) => println!(
            "observer:       {} samples; mean wind N {:.2} E {:.2} m/s, max {:.2} m/s",
            r.observer_samples,
            w[0],
            w[1],
            r.wind_max_m_s.unwrap_or(0.0)
        ),
        _ => {}
    }
    match (&r.controller, &r.controller_not_run) {
        (Some(c), _) => println!(
            "controller:     {} steps re-run, {} identical to the recorded command; largest differences \
             thrust {} (normalised), attitude {} deg",
            c.samples,
            c.identical,
            super::human_number(c.thrust_max_diff),
            super::human_number(c.attitude_max_diff_deg)
        ),
        (None, Some(why)) => println!("controller:     not run: {why}"),
        _ => {}
    }
}

/// Re-emit the raw frames at the recorded pace (scaled by `speed`) to a UDP or TCP peer.
/// The window is on its own clock; the pace is the log's (when the recorder wrote each frame).
async fn emit(data: &[u8], url: &str, speed: f64, w: Window) -> ExitCode {
    let canonical = match crate::link::url::normalize(url) {
        Ok(u) => u,
        Err(e) => return fail(e, 2),
    };
    let (kind, addr) = canonical.split_once(':').unwrap_or(("", ""));
    let mut frames = Vec::new();
    let mut clocks = Clocks::default();
    crate::link::tlog::read(data, |e| {
        let s = clocks.on_record(e.unix_us, e.header.component_id, &e.msg);
        if s.inside(w.clock, w.from_s, w.to_s) {
            frames.push((s.log_s, e.frame));
        }
    });
    enum Out {
        Udp(tokio::net::UdpSocket, String),
        Tcp(tokio::net::TcpStream),
    }
    let mut out = match kind {
        "udpout" => match tokio::net::UdpSocket::bind("0.0.0.0:0").await {
            Ok(s) => Out::Udp(s, addr.to_string()),
            Err(e) => return fail(format!("--to-link {url}: {e}"), 1),
        },
        "tcpout" => match tokio::net::TcpStream::connect(addr).await {
            Ok(s) => Out::Tcp(s),
            Err(e) => return fail(format!("--to-link {url}: {e}"), 1),
        },
        _ => {
            return fail(
                format!("--to-link {url}: re-emitting needs udpout:HOST:PORT or tcpout:HOST:PORT"),
                2,
            );
        }
    };
    let start = Instant::now();
    let first = frames.first().map_or(0.0, |f| f.0);
    let mut sent = 0u64;
    for (t, (at, len)) in &frames {
        let due = start + Duration::from_secs_f64((t - first) / speed);
        tokio::time::sleep_until(due.into()).await;
        let bytes = &data[*at..at + len];
        let ok = match &mut out {
            Out::Udp(s, a) => s.send_to(bytes, a.as_str()).await.is_ok(),
            Out::Tcp(s) => tokio::io::AsyncWriteExt::write_all(s, bytes).await.is_ok(),
        };
        sent += u64::from(ok);
    }
    eprintln!(
        "wind-driver: re-emitted {sent} of {} frames to {canonical} in {:.1} s",
        frames.len(),
        start.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}
