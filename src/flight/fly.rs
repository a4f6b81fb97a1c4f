//! The flight loop: link events and a 50 Hz tick feed the runtime; after each, the engagement
//! advances, the companion's HEARTBEAT goes out (not while faulted), and the loop decides whether
//! the flight is over. Policy lives here, the maths in the stages.

use super::engage::{AutopilotKind, Phase, mode_name};
use super::runtime::Runtime;
use super::summary::{Flight, FlyOptions, LogRow, phase_name};
use crate::link::{self, LinkEvent, messages, modes};
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::MavCmd;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::sync::watch;

/// The checks `fly` makes before anything is sent (the route over a world, the geofence
/// around the mission), alone: for a caller that must tell bad input (exit 2) from a flight
/// that failed, before it starts a simulator or makes a folder.
pub fn preflight(opts: &FlyOptions) -> Result<(), String> {
    Runtime::new(opts.clone()).map(drop)
}

/// Fly the mission over the link until it completes, aborts, or `stop` turns true.
/// `stop` turning `Some(why)` (a signal's name) hands the vehicle back to the autopilot.
pub async fn fly(opts: FlyOptions, mut stop: watch::Receiver<Option<String>>) -> Result<Flight, String> {
    let header = MavHeader {
        system_id: u32::from(opts.config.link.target_system),
        component_id: opts.config.link.component_id,
        sequence: 0,
    };
    // Plan first: a world that cannot be flown stops here, before anything is sent.
    let world_given = opts.world.is_some();
    let mut rt = Runtime::new(opts)?;
    if world_given {
        log_planned_legs(&rt);
    }
    note_stream_rates(&mut rt);
    // The recording's folder is made only now, once the flight is known to be flyable: a
    // refused flight leaves nothing behind.
    let (recorder, made_dir) = open_recorder(&rt)?;
    let opened = open_link(&mut rt, header, recorder.as_ref()).await;
    let Ok(Some(mut link)) = opened else {
        // Nothing flew: a recording of nothing received is not kept, nor the folder made for it.
        let mut f = finish(rt);
        f.recording = keep_if_received(recorder.map(|r| r.finish()), received(&f), &made_dir);
        return opened.map(|_| f);
    };
    rt.restart_clock();
    run_loop(&mut rt, &mut link, &mut stop).await;
    take_link_counts(&mut rt, &link);
    drop(link);
    let mut f = finish(rt);
    f.recording = keep_if_received(recorder.map(|r| r.finish()), received(&f), &made_dir);
    if let Some(r) = f.recording.as_ref().filter(|r| r.dropped + r.write_errors > 0) {
        tracing::warn!(
            "the recording lost {} frames ({} behind, {} to write errors)",
            r.dropped + r.write_errors,
            r.dropped,
            r.write_errors
        );
    }
    Ok(f)
}

/// Log each planned leg's still-air figures (duration, clearance, accelerations, tilt).
fn log_planned_legs(rt: &Runtime) {
    for (i, leg) in rt.route.iter().flat_map(|r| r.legs.iter()).enumerate() {
        let p = &leg.planned.plan;
        tracing::info!(
            "leg {i} planned in still air: {:.1} s, clearance {:.2} m, max |a - F_w/m| {:.2} m/s^2 (soft), \
             max thrust acceleration {:.2} m/s^2 at {:.1} deg tilt (hard limit)",
            p.duration,
            p.min_clearance,
            p.max_ctrl_acc,
            p.max_thrust_acc,
            p.max_tilt_deg
        );
    }
}

/// Put the stream rates to be asked for into the summary, and log a limited link or a warning.
fn note_stream_rates(rt: &mut Runtime) {
    let r = rt.streams.rates().clone();
    rt.summary.attitude_rate_requested_hz = r.attitude_hz;
    rt.summary.position_rate_requested_hz = r.position_hz;
    if let Some(b) = r.link_bytes_per_s {
        tracing::info!(
            "limited link ({b:.0} B/s): asking for attitude at {:.0} Hz, position at {:.0} Hz",
            r.attitude_hz,
            r.position_hz
        );
    }
    if let Some(w) = &r.warning {
        tracing::warn!("{w}");
    }
}

/// The `--out` recorder, its folder made first; `None` when no recording was asked for. Also the
/// folders this call made, deepest first, so that a flight that received nothing removes them.
fn open_recorder(rt: &Runtime) -> Result<(Option<link::recorder::Recorder>, Vec<PathBuf>), String> {
    let Some(p) = &rt.opts.record else {
        return Ok((None, Vec::new()));
    };
    let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
    let made: Vec<PathBuf> = dir
        .map(|d| d.ancestors().take_while(|a| !a.as_os_str().is_empty() && !a.exists()))
        .into_iter()
        .flatten()
        .map(Path::to_path_buf)
        .collect();
    let opened = dir
        .map_or(Ok(()), std::fs::create_dir_all)
        .and_then(|()| link::recorder::Recorder::create_with(p, rt.opts.lockstep));
    match opened {
        Ok(r) => Ok((Some(r), made)),
        Err(e) => {
            remove_if_empty(&made);
            Err(format!("--out {}: {e}", dir.unwrap_or(p).display()))
        }
    }
}

/// Messages that arrived from anyone, ours or not.
fn received(f: &Flight) -> u64 {
    f.summary.messages_received + f.summary.foreign_messages
}

/// The recording, or `None` after deleting its file (and the folders `made`, if left empty) when
/// nothing was received: a connect failure leaves no tlog of our own heartbeats and no new
/// `logs/...` folder.
fn keep_if_received(
    r: Option<link::recorder::RecordingReport>,
    received: u64,
    made: &[PathBuf],
) -> Option<link::recorder::RecordingReport> {
    let r = r?;
    if r.frames > 0 && received > 0 {
        return Some(r);
    }
    if let Err(e) = std::fs::remove_file(&r.path) {
        tracing::warn!("{}: an empty recording could not be removed: {e}", r.path);
        return Some(r);
    }
    remove_if_empty(made);
    tracing::info!("nothing was received: no recording kept");
    None
}

fn remove_if_empty(made: &[PathBuf]) {
    // `remove_dir` refuses a folder that holds anything: only empty ones of ours go.
    for d in made {
        if std::fs::remove_dir(d).is_err() {
            return;
        }
    }
}

/// Open the link (signed if a key is configured). Opening waits for a peer on tcpin: bounded by
/// the same wait as the first HEARTBEAT; `None` (the reason in the summary) when that ran out.
async fn open_link(
    rt: &mut Runtime,
    header: MavHeader,
    recorder: Option<&link::recorder::Recorder>,
) -> Result<Option<link::Link>, String> {
    let target = (rt.opts.config.link.target_system, rt.opts.config.link.target_component);
    let link_cfg = &rt.opts.config.link;
    let signing = link_cfg
        .signing_key
        .clone()
        .map(|k| std::sync::Arc::new(link::signing::Signing::new(k, link_cfg.signing_link_id)));
    if signing.is_some() {
        tracing::info!("MAVLink 2 signing on: frames sent are signed, unsigned ones received are dropped");
    }
    let opening = link::open(&rt.opts.connect, header, target, recorder.map(|r| r.sender()), signing);
    let wait = rt.opts.heartbeat_wait_s;
    if wait > 0.0 {
        match tokio::time::timeout(Duration::from_secs_f64(wait), opening).await {
            Ok(l) => Ok(Some(l.map_err(|e| e.to_string())?)),
            Err(_) => {
                let why = format!("no autopilot connected to {} within {wait:.0} s", rt.opts.connect);
                tracing::error!("{why}");
                rt.summary.reason = Some(why);
                Ok(None)
            }
        }
    } else {
        Ok(Some(opening.await.map_err(|e| e.to_string())?))
    }
}

/// The flight loop proper: wait for a link event, the tick or `stop`, then advance the
/// engagement, send the heartbeat and decide whether the flight is over.
async fn run_loop(rt: &mut Runtime, link: &mut link::Link, stop: &mut watch::Receiver<Option<String>>) {
    // Telemetry drives the control loop; the tick is for when none arrives (timeouts, the
    // heartbeat, stale state): 50 ms is well inside every timeout, and wakes the loop less.
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    let mut fault_at: Option<f64> = None;
    let progress = if rt.opts.progress {
        indicatif::ProgressBar::new_spinner()
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut last_progress = f64::NEG_INFINITY;
    loop {
        let mut user_stop = None;
        tokio::select! {
            // Ready branches in a fixed order: the same inputs take the same path (lockstep flights).
            biased;
            // A signal first: it is the operator taking the vehicle back.
            _ = stop.changed() => { user_stop = stop.borrow().clone(); }
            ev = link.events.recv() => match ev {
                Some(LinkEvent::Message(h, m, at)) => rt.on_message(&h, &m, at, link),
                Some(LinkEvent::Lost(why)) => tracing::warn!("link error: {why}; reconnecting"),
                Some(LinkEvent::Reconnected) => {
                    rt.summary.reconnects += 1;
                    rt.asm.reset();
                    rt.request_streams(link);
                    tracing::info!("link reconnected; streams requested again");
                }
                None => break,
            },
            _ = tick.tick() => {}
        }
        observe(rt);
        if rt.obs.duplicate.is_none() {
            // On udpin the link sees a second vehicle by its address; the sequence check cannot.
            rt.obs.duplicate = link.udpin.second_vehicle.lock().ok().and_then(|s| s.clone());
        }
        rt.stream_follow_up(link);
        if let (Some(why), Phase::Aborted(first)) = (&user_stop, &rt.eng.phase) {
            // A failsafe already let go and is waiting for the link: its reason stands.
            let why = format!("{first}; then stopped by {why} while waiting for the link to come back");
            tracing::warn!("{why}");
            rt.summary.reason = Some(why);
            break;
        }
        if let Some(why) = user_stop {
            let how = hand_back(rt, link).await;
            let why = format!("stopped by {why}: {how}");
            tracing::warn!("abort: {why}");
            rt.summary.reason = Some(why.clone());
            rt.eng.phase = Phase::Aborted(why);
            break;
        }
        if let Some(why) = rt.fence_breach() {
            let how = hand_back(rt, link).await;
            let why = format!("geofence: {why}: {how}");
            tracing::warn!("abort: {why}");
            rt.summary.reason = Some(why.clone());
            rt.eng.phase = Phase::Aborted(why);
            break;
        }
        let before = phase_name(&rt.eng.phase);
        for a in rt.eng.tick(&rt.obs) {
            rt.act(a, link);
        }
        let after = phase_name(&rt.eng.phase);
        if after != before {
            tracing::info!("phase {before} -> {after} (vehicle t = {:.1} s)", rt.vehicle_t);
        }
        let wall = rt.wall();
        if wall - last_progress >= 0.2 {
            last_progress = wall;
            let line = progress_line(after, rt.mission_progress(), rt.log.last(), rt.origin.z, rt.vehicle_t);
            progress.set_message(line);
            progress.tick();
        }
        if !rt.faulted() {
            rt.replan_step();
        }
        if !rt.faulted() && wall - rt.last_hb_tx >= 1.0 {
            link.send(messages::heartbeat());
            rt.last_hb_tx = wall;
        }
        if supervise(rt, link, &mut fault_at).await.is_break() {
            break;
        }
    }
    progress.finish_and_clear();
}

/// The link's own counts (commands dropped, foreign datagrams, signing) into the summary.
fn take_link_counts(rt: &mut Runtime, link: &link::Link) {
    rt.summary.commands_dropped_queue_full = link.dropped.load(std::sync::atomic::Ordering::Relaxed);
    rt.summary.foreign_datagrams = link.udpin.foreign_datagrams.load(std::sync::atomic::Ordering::Relaxed);
    if let Some(s) = &link.signing {
        rt.summary.signing = Some(crate::flight::summary::SigningSummary::of(&s.counts));
    }
}

/// What the engagement needs to know now, from the runtime's clocks and stores.
fn observe(rt: &mut Runtime) {
    let wall = rt.wall();
    rt.obs.now = rt.vehicle_t;
    // Stale state pauses the commands (none is computed without a fresh sample); only a spell
    // longer than `state_lost_s` is a lost link.
    rt.obs.state_fresh = rt.asm.fresh_within(wall, rt.opts.config.link.state_lost_s);
    rt.obs.link_alive = rt
        .last_hb_rx
        .is_some_and(|t| wall - t < rt.opts.config.link.heartbeat_timeout_s);
    rt.obs.mission_done = rt
        .mission
        .as_ref()
        .is_some_and(|(tr, t0, _)| rt.vehicle_t - t0 >= tr.duration());
}

/// Hand the vehicle back to the autopilot (the `[safety]` mode: PX4 Hold, ArduPilot LAND by
/// default) if the companion had it, and say how that went. The control loop keeps answering
/// telemetry until the autopilot reports the new mode (so PX4 does not see its offboard stream
/// stop first and run its own failsafe); the request is repeated each 0.5 s, for 3 s at most.
/// Only a vehicle still in the companion's mode is handed back: a mode someone else chose,
/// before or during the hand-back, is theirs and is left alone.
pub(super) async fn hand_back(rt: &mut Runtime, link: &mut link::Link) -> String {
    let kind = rt.obs.autopilot.unwrap_or(AutopilotKind::Px4);
    let Some(engaged) = rt.eng.engaged_mode().filter(|_| rt.eng.engaged()) else {
        return "the companion had not taken control; nothing to hand back".into();
    };
    if rt.obs.custom_mode != engaged {
        let now = mode_name(kind, rt.obs.custom_mode);
        return format!("the autopilot was already in {now} (someone else's choice): left it there");
    }
    let s = &rt.opts.config.safety;
    let (params, want, name) = match kind {
        AutopilotKind::ArduPilot => {
            let m = modes::copter_mode_by_name(&s.hand_back_ardupilot).unwrap_or(9);
            ([1.0, m as f32, 0.0, 0.0, 0.0, 0.0, 0.0], m, modes::copter_mode_name(m))
        }
        AutopilotKind::Px4 => {
            let (main, sub) = modes::px4_mode_by_name(&s.hand_back_px4).unwrap_or((4, 3));
            let cm = modes::px4_custom_mode(main, sub);
            (
                [1.0, main as f32, sub as f32, 0.0, 0.0, 0.0, 0.0],
                cm,
                modes::px4_mode_name(cm),
            )
        }
    };
    let deadline = rt.wall() + 3.0;
    let mut last_sent = f64::NEG_INFINITY;
    while rt.wall() < deadline {
        if rt.obs.custom_mode == want {
            return format!("handed back to the autopilot in {name} (confirmed)");
        }
        if rt.obs.custom_mode != engaged {
            let now = mode_name(kind, rt.obs.custom_mode);
            return format!("the operator chose {now} during the hand-back: left it there");
        }
        if rt.wall() - last_sent >= 0.5 {
            link.send(messages::command_long(rt.target, MavCmd::MAV_CMD_DO_SET_MODE, params));
            last_sent = rt.wall();
        }
        tokio::select! {
            // Ready branches in a fixed order: the same inputs take the same path (lockstep flights).
            biased;
            ev = link.events.recv() => match ev {
                Some(LinkEvent::Message(h, m, at)) => rt.on_message(&h, &m, at, link),
                None => break,
                _ => {}
            },
            _ = tokio::time::sleep(Duration::from_millis(20)) => {}
        }
    }
    format!("asked the autopilot for {name}, not confirmed within 3 s: stopped commanding, its failsafe has control")
}

/// Whether the flight is over: done, aborted, no autopilot at all, or a failsafe that has
/// lingered long enough (or seen the link come back).
async fn supervise(rt: &mut Runtime, link: &link::Link, fault_at: &mut Option<f64>) -> ControlFlow<()> {
    let wall = rt.wall();
    if rt.summary.crashed {
        // The autopilot reported a crash: nothing to command any more, and no landing will come.
        rt.summary.reason.get_or_insert_with(|| "the vehicle crashed".into());
        return ControlFlow::Break(());
    }
    let waiting = matches!(rt.eng.phase, Phase::WaitHeartbeat);
    if waiting && rt.opts.heartbeat_wait_s > 0.0 && wall > rt.opts.heartbeat_wait_s {
        let refused = link.signing.as_ref().map_or(0, |s| s.counts.total());
        let hint = rt.other_autopilot.map_or(String::new(), |(sys, comp)| {
            format!(
                "; an autopilot answers as system {sys} (component {comp}), but the target system is {}: \
                 fly --target-system {sys} (or [link] target_system = {sys} in the --config file)",
                rt.target.0
            )
        });
        let hint = if refused > 0 && rt.summary.messages_received == 0 {
            format!(
                "{hint}; {refused} frames arrived but failed signing (unsigned, another key, or replayed): \
                 is the autopilot's key the one in [link] signing_key_file?"
            )
        } else {
            hint
        };
        rt.summary.reason = Some(format!(
            "no autopilot HEARTBEAT on {} within {} s ({} messages received{hint})",
            rt.opts.connect, rt.opts.heartbeat_wait_s, rt.summary.messages_received
        ));
        tracing::error!("{}", rt.summary.reason.as_deref().unwrap_or_default());
        return ControlFlow::Break(());
    }
    match &rt.eng.phase {
        Phase::Done => {
            rt.summary.completed = true;
            ControlFlow::Break(())
        }
        Phase::Aborted(why) if !rt.eng.faulted => {
            rt.summary.reason = Some(why.clone());
            ControlFlow::Break(())
        }
        Phase::Aborted(why) => {
            // Failsafe: silent (no commands, no heartbeat) until the link is back or we give up.
            if fault_at.is_none() {
                tracing::warn!(
                    "waiting up to {:.0} s for the autopilot's link and state to come back, to report it \
                     (the companion will not re-engage; Ctrl-C ends the wait)",
                    rt.opts.linger_after_fault_s
                );
            }
            let since = *fault_at.get_or_insert(wall);
            rt.summary.reason = Some(why.clone());
            let back = rt.last_hb_rx.is_some_and(|t| t > since) && rt.asm.fresh(wall);
            if back {
                rt.request_streams(link);
                rt.summary.link_restored = true;
                tracing::warn!("link restored; streams requested again; not re-engaging (run again to fly)");
                tokio::time::sleep(Duration::from_millis(100)).await;
                return ControlFlow::Break(());
            }
            if wall - since > rt.opts.linger_after_fault_s {
                return ControlFlow::Break(());
            }
            ControlFlow::Continue(())
        }
        _ => ControlFlow::Continue(()),
    }
}

/// The summary's derived figures (flight time, RMSE, rejections) and the log.
fn finish(mut rt: Runtime) -> Flight {
    rt.summary.final_phase = phase_name(&rt.eng.phase).to_string();
    rt.summary.forced_disarm = rt.eng.force_disarm;
    rt.summary.telemetry_hz = rt.streams.received_hz();
    rt.summary.telemetry_messages = rt.streams.received_counts();
    rt.summary.link_quality = rt.sources.quality;
    if let Some(t) = rt.armed_at.filter(|_| rt.summary.flight_time_s.is_none()) {
        rt.summary.flight_time_s = Some(rt.vehicle_t - t);
    }
    rt.summary.tracking_samples = rt.log.tracking_samples;
    rt.summary.rmse_m = rt.log.rmse_m();
    rt.summary.max_error_m = rt.summary.rmse_m.map(|_| rt.log.max_error_m);
    rt.summary.rejected = rt.asm.rejected;
    let mut ms = std::mem::take(&mut rt.replan_ms);
    ms.sort_by(f64::total_cmp);
    rt.summary.replan_ms_p50 = ms.get(ms.len() / 2).copied();
    rt.summary.replan_ms_max = ms.last().copied();
    rt.summary.path_length_m = rt.log.path_length_m;
    rt.summary.energy_j = rt.log.energy_j;
    if rt.summary.crashed {
        rt.summary.completed = false;
        rt.summary.reason.get_or_insert_with(|| "the vehicle crashed".into());
    }
    Flight {
        summary: rt.summary,
        mission_span_s: rt.log.mission_span_s,
        log: rt.log.into_rows(),
        route: rt.route,
        origin: rt.origin,
        recording: None,
    }
}

/// What a pilot watches while flying: phase, mission progress, altitude above the takeoff point,
/// distance from the reference, and the wind estimate (speed, where it blows from) once the
/// observer runs. `origin_down` is the takeoff point's NED down (m).
fn progress_line(phase: &str, mission: f64, row: Option<&LogRow>, origin_down: f64, vehicle_t: f64) -> String {
    let mut line = format!("{phase}: mission {:3.0} %", mission * 100.0);
    if let Some(r) = row {
        let error = ((r.n - r.ref_n).powi(2) + (r.e - r.ref_e).powi(2) + (r.d - r.ref_d).powi(2)).sqrt();
        line += &format!(", alt {:4.1} m, error {:4.2} m", origin_down - r.d, error);
        let speed = r.wind_n_est.hypot(r.wind_e_est);
        if speed > 0.0 {
            // Where the wind blows from, degrees clockwise from north (as a forecast gives it).
            let from = (r.wind_e_est.atan2(r.wind_n_est).to_degrees() + 180.0).rem_euclid(360.0);
            line += &format!(", wind {speed:.1} m/s from {from:03.0}°");
        }
    }
    line + &format!(", vehicle t {vehicle_t:.1} s")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_line_shows_altitude_error_and_wind() {
        assert_eq!(
            progress_line("arm", 0.0, None, 0.0, 3.04),
            "arm: mission   0 %, vehicle t 3.0 s"
        );
        let row = LogRow {
            phase: "mission",
            ref_n: 1.0,
            ref_d: -2.0,
            n: 1.3,
            e: 0.4,
            d: -2.1,
            wind_e_est: 5.04,
            ..Default::default()
        };
        assert_eq!(
            progress_line("mission", 0.426, Some(&row), 0.1, 20.0),
            "mission: mission  43 %, alt  2.2 m, error 0.51 m, wind 5.0 m/s from 270°, vehicle t 20.0 s"
        );
    }
}
