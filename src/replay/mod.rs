//! Replay of a recorded .tlog through the code that flies (stage 6, beside `flight`): decode with
//! `link::tlog`, rebuild the state and run the observer in shadow mode (`shadow`), and report
//! what the log holds and what the companion would have estimated from it. Pure: bytes in, a
//! report out; `cmd::replay` reads the file, writes CSV and plots, and re-emits to a link.

pub mod clock;
pub mod identify_log;
pub mod shadow;

use crate::config::CompanionConfig;
use crate::link::tlog::{self, TlogCounts};
use clock::{Clock, ClockJump, Clocks};
use mavlink::Message;
use shadow::{Shadow, ShadowRow};
use std::collections::BTreeMap;

/// What a replay found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    pub file: String,
    /// Decoded messages (within --from/--to).
    pub messages: u64,
    pub by_type: BTreeMap<String, u64>,
    pub mavlink1: u64,
    pub mavlink2: u64,
    pub bad_frames: u64,
    pub unknown_ids: u64,
    pub signed: u64,
    pub truncated_tail: bool,
    /// From the first to the last record replayed (s, on the log's clock: the recorder's
    /// stamps; a flight against a simulator faster than real time is compressed on it).
    pub duration_s: f64,
    /// The first and last vehicle time replayed (s, the autopilot's time since boot, the clock
    /// of the plots and of `--clock vehicle`); `null` when the log carries none.
    pub vehicle_time_s: Option<[f64; 2]>,
    /// The clock `--from`/`--to` were taken on.
    pub window_clock: Clock,
    /// Per message type: its rate (Hz, on `rates_clock`), only for the types that were streamed:
    /// at least 10 messages spread over at least half the replayed span. Counts for all are in
    /// `by_type`.
    pub rates_hz: BTreeMap<String, f64>,
    /// The vehicle's clock when the log carries one that runs unbroken, else the log's.
    pub rates_clock: Clock,
    /// Where the vehicle's clock went back (a reboot) or leapt ahead (a spliced log) within the
    /// replayed records.
    pub vehicle_clock_jumps: Vec<ClockJump>,
    /// The largest silences of any message from the autopilot (s) and where they began (s, on
    /// the log's clock).
    pub largest_gaps: Vec<Gap>,
    /// "sys/comp" -> messages.
    pub systems: BTreeMap<String, u64>,
    /// State rebuilt as the companion does: samples, rejections.
    pub state_samples: u64,
    pub rejected: crate::estimation::state::RejectionCounts,
    /// The companion's commands in the log (SET_ATTITUDE_TARGET) and the autopilot's targets.
    pub set_attitude_target: u64,
    pub attitude_target: u64,
    /// Commanded against recorded: each ATTITUDE_TARGET (what the autopilot tracked) against the
    /// last SET_ATTITUDE_TARGET before it; RMS and largest attitude difference (deg) and RMS
    /// normalised-thrust difference. `null` without both.
    pub target_vs_command: Option<TargetVsCommand>,
    /// Observer steps run, and the wind estimate over them.
    pub observer_samples: u64,
    pub wind_mean_ne_m_s: Option<[f64; 2]>,
    pub wind_max_m_s: Option<f64>,
    /// Why the observer could not run, when it did not.
    pub observer_not_run: Option<String>,
    /// The controller re-run on the recorded references against the commands recorded; `null`
    /// when the log holds no reference (`controller_not_run` says why).
    pub controller: Option<ControllerReport>,
    pub controller_not_run: Option<String>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ControllerReport {
    /// Steps re-run.
    pub samples: usize,
    /// Steps whose command came out the same as recorded (thrust to 1e-6, attitude to 1e-3°).
    pub identical: usize,
    pub thrust_max_diff: f64,
    pub attitude_max_diff_deg: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct TargetVsCommand {
    pub samples: usize,
    pub attitude_rms_deg: f64,
    pub attitude_max_deg: f64,
    pub thrust_rms: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Gap {
    pub gap_s: f64,
    pub at_s: f64,
}

/// The replay's result: the report and the observer's rows (for the CSV and plots).
pub struct Replay {
    pub report: ReplayReport,
    pub rows: Vec<ShadowRow>,
    /// The controller's re-run steps (empty without recorded references).
    pub controller: Vec<shadow::ControllerRow>,
}

/// The replayed span: `from_s` to `to_s` (s) on `clock`.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    pub clock: Clock,
    pub from_s: f64,
    pub to_s: f64,
}

impl Window {
    pub const ALL: Window = Window {
        clock: Clock::Log,
        from_s: 0.0,
        to_s: f64::INFINITY,
    };
}

/// Replay `data` (the bytes of `file`) within `window`.
pub fn replay(file: &str, data: &[u8], cfg: CompanionConfig, window: Window) -> Replay {
    let mut shadow = Shadow::new(cfg, shadow::has_markers(data));
    let (tally, counts) = read_log(data, window, &mut shadow);
    let duration_s = if tally.first.is_nan() {
        0.0
    } else {
        tally.last - tally.first
    };
    let vehicle_time_s = tally.vehicle_span;
    let rates_clock = if vehicle_time_s.is_some_and(|[a, b]| b > a) && tally.clock_jumps.is_empty() {
        Clock::Vehicle
    } else {
        Clock::Log
    };
    let rates_hz = rates_hz(&tally.by_type, rates_clock);
    let gaps = largest_gaps(&tally.autopilot_times);
    let rows = std::mem::take(&mut shadow.rows);
    let n = rows.len();
    let (wind_mean, wind_max) = wind_summary(&rows);
    let observer_not_run = (n == 0).then(|| observer_not_run(&tally.by_type, &shadow));
    let target_vs_command = target_vs_command(&shadow.target_vs_command);
    let c = &shadow.controller;
    let controller = controller_report(c);
    let controller_not_run = c.is_empty().then(|| controller_not_run(&tally.by_type));
    let Tally {
        by_type,
        systems,
        messages,
        attitude_target,
        v1,
        v2,
        clock_jumps,
        ..
    } = tally;
    let report = ReplayReport {
        controller,
        controller_not_run,
        target_vs_command,
        file: file.to_string(),
        messages,
        by_type: by_type.iter().map(|(k, v)| (k.to_string(), v.n)).collect(),
        mavlink1: v1,
        mavlink2: v2,
        bad_frames: counts.bad_frames,
        unknown_ids: counts.unknown_ids,
        signed: counts.signed,
        truncated_tail: counts.truncated_tail,
        duration_s,
        vehicle_time_s,
        window_clock: window.clock,
        rates_hz,
        rates_clock,
        vehicle_clock_jumps: clock_jumps,
        largest_gaps: gaps,
        systems,
        state_samples: shadow.states,
        rejected: shadow.asm.rejected,
        set_attitude_target: shadow.commands,
        attitude_target,
        observer_samples: n as u64,
        wind_mean_ne_m_s: wind_mean,
        wind_max_m_s: wind_max,
        observer_not_run,
    };
    Replay {
        report,
        rows,
        controller: std::mem::take(&mut shadow.controller),
    }
}

/// What one pass over the log counts, within --from/--to.
struct Tally {
    /// Per message name: its count and span.
    by_type: BTreeMap<&'static str, Seen>,
    /// The first and last vehicle time replayed (s).
    vehicle_span: Option<[f64; 2]>,
    /// "sys/comp" -> messages.
    systems: BTreeMap<String, u64>,
    /// The first and last record's time (s; NaN when none).
    first: f64,
    last: f64,
    messages: u64,
    attitude_target: u64,
    v1: u64,
    v2: u64,
    /// When each message from an autopilot (component 1) came (s).
    autopilot_times: Vec<f64>,
    /// Breaks of the vehicle's clock among the replayed records.
    clock_jumps: Vec<ClockJump>,
}

/// Decode the log, count what is in it between `from_s` and `to_s`, and feed each message to
/// the shadow companion.
fn read_log(data: &[u8], window: Window, shadow: &mut Shadow) -> (Tally, TlogCounts) {
    let mut t = Tally {
        by_type: BTreeMap::new(),
        vehicle_span: None,
        systems: BTreeMap::new(),
        first: f64::NAN,
        last: f64::NAN,
        messages: 0,
        attitude_target: 0,
        v1: 0,
        v2: 0,
        autopilot_times: Vec::new(),
        clock_jumps: Vec::new(),
    };
    let mut clocks = Clocks::default();
    let counts: TlogCounts = tlog::read(data, |e| {
        let jumps = clocks.jumps.len();
        let stamp = clocks.on_record(e.unix_us, e.header.component_id, &e.msg);
        if !stamp.inside(window.clock, window.from_s, window.to_s) {
            return;
        }
        // A break counts when the record that shows it is replayed (and the one before was).
        if clocks.jumps.len() > jumps && t.messages > 0 {
            t.clock_jumps.extend_from_slice(&clocks.jumps[jumps..]);
        }
        let now = stamp.log_s;
        if let Some(v) = stamp.vehicle_s {
            let span = t.vehicle_span.get_or_insert([v, v]);
            span[1] = v;
        }
        t.messages += 1;
        match e.version {
            mavlink::MavlinkVersion::V1 => t.v1 += 1,
            mavlink::MavlinkVersion::V2 => t.v2 += 1,
        }
        if t.first.is_nan() {
            t.first = now;
        }
        t.last = now;
        t.by_type
            .entry(e.msg.message_name())
            .or_default()
            .add(now, stamp.vehicle_s);
        *t.systems
            .entry(format!("{}/{}", e.header.system_id, e.header.component_id))
            .or_insert(0) += 1;
        if e.header.component_id == 1 {
            t.autopilot_times.push(now);
        }
        if matches!(e.msg, mavlink::dialects::ardupilotmega::MavMessage::ATTITUDE_TARGET(_)) {
            t.attitude_target += 1;
        }
        shadow.on_message(e.header.system_id, e.header.component_id, &e.msg, now);
    });
    (t, counts)
}

/// One message type's count and the span it was seen over, on both clocks (s).
#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    n: u64,
    log: Option<[f64; 2]>,
    vehicle: Option<[f64; 2]>,
}

impl Seen {
    fn add(&mut self, log_s: f64, vehicle_s: Option<f64>) {
        self.n += 1;
        let widen = |span: &mut Option<[f64; 2]>, t: f64| {
            let s = span.get_or_insert([t, t]);
            s[1] = t;
        };
        widen(&mut self.log, log_s);
        if let Some(v) = vehicle_s {
            widen(&mut self.vehicle, v);
        }
    }

    fn span(&self, clock: Clock) -> Option<[f64; 2]> {
        match clock {
            Clock::Log => self.log,
            Clock::Vehicle => self.vehicle,
        }
    }
}

/// Each streamed message type's rate (Hz, to 0.01, on `clock`): at least 10 messages spread
/// over at least half of the span of all, or over a second or more on to its end. A burst (100 in the first second, then turned off) or
/// a few requests has a count, not a rate: a rate over its own short span would read
/// 83333 Hz.
fn rates_hz(by_type: &BTreeMap<&'static str, Seen>, clock: Clock) -> BTreeMap<String, f64> {
    let spans = || by_type.values().filter_map(|s| s.span(clock));
    let start = spans().map(|s| s[0]).fold(f64::INFINITY, f64::min);
    let end = spans().map(|s| s[1]).fold(f64::NEG_INFINITY, f64::max);
    by_type
        .iter()
        .filter_map(|(k, s)| {
            let [a, b] = s.span(clock)?;
            (s.n >= 10 && b > a && crate::flight::streams::lasted([a, b], [start, end]))
                .then(|| (k.to_string(), ((s.n - 1) as f64 / (b - a) * 100.0).round() / 100.0))
        })
        .collect()
}

/// The five largest silences between the autopilot's messages, largest first.
fn largest_gaps(autopilot_times: &[f64]) -> Vec<Gap> {
    let mut gaps: Vec<Gap> = autopilot_times
        .windows(2)
        .map(|w| Gap {
            gap_s: w[1] - w[0],
            at_s: w[0],
        })
        .collect();
    gaps.sort_by(|a, b| b.gap_s.total_cmp(&a.gap_s));
    gaps.truncate(5);
    gaps
}

/// The observer's mean wind estimate (north, east) and its largest speed; `None` without rows.
fn wind_summary(rows: &[ShadowRow]) -> (Option<[f64; 2]>, Option<f64>) {
    let n = rows.len();
    if n > 0 {
        let (sn, se) = rows
            .iter()
            .fold((0.0, 0.0), |a, r| (a.0 + r.wind_n_est, a.1 + r.wind_e_est));
        let max = rows
            .iter()
            .map(|r| r.wind_n_est.hypot(r.wind_e_est))
            .fold(0.0, f64::max);
        (Some([sn / n as f64, se / n as f64]), Some(max))
    } else {
        (None, None)
    }
}

/// Why the observer never ran: the messages the log lacks, or that none of its commands met a
/// fresh state.
fn observer_not_run(by_type: &BTreeMap<&'static str, Seen>, shadow: &Shadow) -> String {
    let has = |k: &str| by_type.contains_key(k);
    let mut why = Vec::new();
    if !has("ATTITUDE_QUATERNION") && !has("ATTITUDE") {
        why.push("no attitude (ATTITUDE_QUATERNION or ATTITUDE)".to_string());
    }
    if !has("LOCAL_POSITION_NED") && !has("ODOMETRY") {
        why.push("no local position or velocity (LOCAL_POSITION_NED or ODOMETRY): a ground-station log".to_string());
    }
    if !has("SET_ATTITUDE_TARGET") {
        why.push(
            "no commanded thrust (SET_ATTITUDE_TARGET): the observer needs the thrust the vehicle was given"
                .to_string(),
        );
    }
    if why.is_empty() {
        why.push(format!(
            "no commanded sample met a fresh state ({} state samples, {} commands)",
            shadow.states, shadow.commands
        ));
    }
    why.join("; ")
}

/// RMS and largest attitude difference and RMS thrust difference of the autopilot's targets
/// against the commands; `None` without pairs.
fn target_vs_command(tv: &[(f64, f64)]) -> Option<TargetVsCommand> {
    (!tv.is_empty()).then(|| {
        let k = tv.len() as f64;
        TargetVsCommand {
            samples: tv.len(),
            attitude_rms_deg: (tv.iter().map(|d| d.0 * d.0).sum::<f64>() / k).sqrt(),
            attitude_max_deg: tv.iter().map(|d| d.0).fold(0.0, f64::max),
            thrust_rms: (tv.iter().map(|d| d.1 * d.1).sum::<f64>() / k).sqrt(),
        }
    })
}

/// How the controller's re-run compares with the commands recorded; `None` without steps.
fn controller_report(c: &[shadow::ControllerRow]) -> Option<ControllerReport> {
    (!c.is_empty()).then(|| ControllerReport {
        samples: c.len(),
        identical: c
            .iter()
            .filter(|r| (r.thrust_shadow - r.thrust_recorded).abs() <= 1e-6 && r.attitude_diff_deg <= 1e-3)
            .count(),
        thrust_max_diff: c
            .iter()
            .map(|r| (r.thrust_shadow - r.thrust_recorded).abs())
            .fold(0.0, f64::max),
        attitude_max_diff_deg: c.iter().map(|r| r.attitude_diff_deg).fold(0.0, f64::max),
    })
}

/// Why the controller could not be re-run: no companion reference in the log, or none that met
/// a commanded sample.
fn controller_not_run(by_type: &BTreeMap<&'static str, Seen>) -> String {
    if by_type.contains_key("POSITION_TARGET_LOCAL_NED") {
        "no reference of the companion's own (POSITION_TARGET_LOCAL_NED from its component) met a \
         commanded sample"
            .to_string()
    } else {
        "no reference in the log: the companion writes its reference into its own recordings only \
         (POSITION_TARGET_LOCAL_NED); without it only the observer can be replayed"
            .to_string()
    }
}
