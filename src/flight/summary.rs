//! What a flight is given and what it gives back: the options, the per-step log row, the
//! summary `--json` prints, and plain words for the autopilot's refusals.

use super::engage::{AutopilotKind, Phase};
use super::mission::Mission;
use crate::config::CompanionConfig;
use crate::estimation::state::RejectionCounts;
use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};
use wind_common::world::WorldFile;

/// What to fly and how.
#[derive(Debug, Clone)]
pub struct FlyOptions {
    pub connect: String,
    /// Force the autopilot type instead of detecting it from its HEARTBEAT.
    pub autopilot: Option<AutopilotKind>,
    pub config: CompanionConfig,
    pub mission: Mission,
    /// Arm the vehicle (otherwise wait for someone else to).
    pub arm: bool,
    /// After a failsafe, keep listening this long (wall s) for the link to come back, to report
    /// it and re-request streams; the companion never re-engages by itself.
    pub linger_after_fault_s: f64,
    /// Give up when no autopilot HEARTBEAT has arrived this long (wall s) after start; 0 waits
    /// for ever. A wrong port or address then ends with a reason instead of a silent wait.
    pub heartbeat_wait_s: f64,
    /// Show a progress line on stderr (phase and mission progress; hidden when not a terminal).
    pub progress: bool,
    /// The known obstacles: with a world the planner connects the mission's waypoints.
    pub world: Option<WorldFile>,
    /// Record every frame sent and received to this tlog.
    pub record: Option<std::path::PathBuf>,
    /// Let the autopilot's own position controller fly the reference (SET_POSITION_TARGET_LOCAL_NED,
    /// PX4 only) instead of the companion's: the baseline to compare the companion with, on the
    /// same reference and the same error metric.
    pub track_with_autopilot: bool,
    /// The flight runs on a paused virtual clock (`sweep`): replans are planned in the control
    /// loop, taking no simulated time, so that a seed gives the same flight every time.
    pub lockstep: bool,
}

/// One logged control step.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct LogRow {
    /// Vehicle clock (s).
    pub t: f64,
    pub phase: &'static str,
    /// The row counts toward `rmse_m` (from 2 s after the takeoff to the mission's end).
    pub judged: bool,
    pub ref_n: f64,
    pub ref_e: f64,
    pub ref_d: f64,
    pub n: f64,
    pub e: f64,
    pub d: f64,
    pub vn: f64,
    pub ve: f64,
    pub vd: f64,
    pub thrust_n: f64,
    pub thrust_normalised: f64,
    /// Disturbance-force estimate (NED, N), 0 while the observer is off.
    pub force_n_est: f64,
    pub force_e_est: f64,
    pub force_d_est: f64,
    /// The slow wind product (NED, m/s): what WIND_COV sends and the planner takes.
    pub wind_n_est: f64,
    pub wind_e_est: f64,
    /// The observer's fast wind estimate (NED, m/s), the force the feed-forward cancels.
    pub wind_n_fast: f64,
    pub wind_e_fast: f64,
}

/// The flight's outcome (what `--json` prints).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FlightSummary {
    pub completed: bool,
    pub crashed: bool,
    /// Position RMSE against the companion's own reference (m), judged from 2 s after the
    /// takeoff's end to the mission's end: the takeoff climb and the landing are left out.
    /// `null` when no sample was judged (nothing flew).
    pub rmse_m: Option<f64>,
    /// The largest of the same errors (m); `null` likewise.
    pub max_error_m: Option<f64>,
    /// From arming to disarming (or to the companion's end while still armed), vehicle clock
    /// (s); `null` if the vehicle was never armed.
    pub flight_time_s: Option<f64>,
    pub tracking_samples: usize,
    pub commands_sent: u64,
    pub autopilot: Option<AutopilotKind>,
    /// Why the flight did not complete.
    pub reason: Option<String>,
    pub rejected: RejectionCounts,
    /// Messages from other systems, ignored.
    pub foreign_messages: u64,
    /// The autopilot's frames as its sequence numbers tell: lost (or failed their CRC),
    /// duplicated, reordered.
    pub link_quality: crate::link::sources::LinkQuality,
    /// On `udpin:`, datagrams from addresses other than the autopilot's, dropped.
    pub foreign_datagrams: u64,
    /// On a signed link, the frames refused (absent: the link is not signed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signing: Option<SigningSummary>,
    /// Messages the companion could not queue for sending (the link's queue was full).
    pub commands_dropped_queue_full: u64,
    pub reconnects: u64,
    /// After a failsafe the link came back (streams were requested again; no re-engagement).
    pub link_restored: bool,
    /// Every message the link delivered, from anyone.
    pub messages_received: u64,
    /// The engagement phase the companion ended in.
    pub final_phase: String,
    /// Smallest distance from a measured position to an obstacle once airborne (m; with a world).
    pub min_clearance_m: Option<f64>,
    /// Plans that replaced the flown one in flight, and replans that failed or came too late.
    pub replans: u64,
    pub plan_failures: u64,
    /// Wall time of the in-flight replans (ms): median and worst.
    pub replan_ms_p50: Option<f64>,
    pub replan_ms_max: Option<f64>,
    /// The attitude and position rates asked for (Hz; lowered to fit a limited link).
    pub attitude_rate_requested_hz: f64,
    pub position_rate_requested_hz: f64,
    /// The rates that arrived (Hz on the vehicle clock), by message name, for the streams that
    /// lasted (over half the flight's telemetry): a stream the companion turned off has none.
    pub telemetry_hz: std::collections::BTreeMap<String, f64>,
    /// Messages received by name, over the whole flight, the short-lived streams included.
    pub telemetry_messages: std::collections::BTreeMap<String, u64>,
    /// The disarm after the landing had to be forced (the autopilot never reported landed).
    pub forced_disarm: bool,
    /// Horizontal distance flown during the mission (m).
    pub path_length_m: f64,
    /// Who tracked the reference: `companion` (attitude and thrust) or `autopilot` (its own
    /// position controller, `fly --track-with autopilot`).
    pub position_control: &'static str,
    /// Propulsion energy from the commanded thrust while airborne (J; momentum theory, see
    /// `planning::back_end::energy`).
    pub energy_j: f64,
    /// The autopilot's position estimate stepped (a reset or a GNSS glitch's recovery): how
    /// often, and the largest step (m). Each was taken out of the companion's frame, so the
    /// reference did not move with it.
    pub estimator_steps: u64,
    pub largest_estimator_step_m: f64,
    /// Seconds of flight the autopilot's estimator reported itself unhealthy (ESTIMATOR_STATUS
    /// or EKF_STATUS_REPORT).
    pub estimator_unhealthy_s: f64,
}

/// A finished flight.
pub struct Flight {
    pub summary: FlightSummary,
    /// The control log, thinned on a long flight (`flight_log`).
    pub log: Vec<LogRow>,
    /// Vehicle time of the first and last control step of the mission phase (s), exact.
    pub mission_span_s: Option<(f64, f64)>,
    /// The route over the world, with every plan flown or replaced (takeoff-relative NED).
    pub route: Option<super::route::Route>,
    /// Where the mission started (local NED): the route's origin.
    pub origin: nalgebra::Vector3<f64>,
    /// The tlog of every frame sent and received, when recorded.
    pub recording: Option<crate::link::recorder::RecordingReport>,
}

pub fn phase_name(p: &Phase) -> &'static str {
    match p {
        Phase::WaitHeartbeat => "wait-heartbeat",
        Phase::WaitPosition => "wait-position",
        Phase::ReadParams => "read-params",
        Phase::Prestream => "prestream",
        Phase::SwitchMode => "switch-mode",
        Phase::Arm => "arm",
        Phase::SpoolUp => "spool-up",
        Phase::Mission => "mission",
        Phase::Land => "land",
        Phase::Idle => "idle",
        Phase::Disarm => "disarm",
        Phase::Done => "done",
        Phase::Aborted(_) => "aborted",
    }
}

/// Plain words for a refused command.
pub fn explain_ack(cmd: MavCmd, result: MavResult, kind: Option<AutopilotKind>) -> String {
    let what = match cmd {
        MavCmd::MAV_CMD_DO_SET_MODE => match kind {
            Some(AutopilotKind::ArduPilot) => "GUIDED_NOGPS refused",
            _ => "offboard refused",
        },
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => "arm/disarm refused",
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => "stream request refused",
        _ => "command refused",
    };
    let why = match result {
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED if cmd == MavCmd::MAV_CMD_DO_SET_MODE => {
            "no setpoint stream yet, or no position"
        }
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => "not now (temporarily rejected)",
        MavResult::MAV_RESULT_DENIED => "denied by the autopilot's checks",
        MavResult::MAV_RESULT_UNSUPPORTED => "not supported by this autopilot",
        MavResult::MAV_RESULT_FAILED => "failed",
        _ => "unexpected result",
    };
    format!("{what}: {why} ({cmd:?} -> {result:?})")
}

/// Frames a signed link refused, by reason.
#[derive(Debug, Clone, Default, serde::Serialize, PartialEq)]
pub struct SigningSummary {
    pub unsigned: u64,
    pub bad_signature: u64,
    pub replayed: u64,
}

impl SigningSummary {
    pub fn of(c: &crate::link::signing::SigningCounts) -> Self {
        use std::sync::atomic::Ordering::Relaxed;
        SigningSummary {
            unsigned: c.unsigned.load(Relaxed),
            bad_signature: c.bad_signature.load(Relaxed),
            replayed: c.replayed.load(Relaxed),
        }
    }
}
