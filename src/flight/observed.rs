//! What the runtime observed of the autopilot at an instant: the engagement decides on it.

use super::engage::AutopilotKind;
use mavlink::dialects::ardupilotmega::{MavCmd, MavResult};

/// What the runtime knows at an instant.
#[derive(Debug, Clone, Default)]
pub struct Observed {
    /// Vehicle clock (s).
    pub now: f64,
    pub autopilot: Option<AutopilotKind>,
    pub armed: bool,
    pub custom_mode: u32,
    /// Attitude and position fresh (judged on the local clock).
    pub state_fresh: bool,
    /// Autopilot heartbeat recent (local clock).
    pub link_alive: bool,
    /// EXTENDED_SYS_STATE says on the ground.
    pub on_ground: Option<bool>,
    pub hover_throttle: Option<f64>,
    pub guid_options: Option<f64>,
    /// The mission reference has reached its end.
    pub mission_done: bool,
    /// The HEARTBEAT's system_status is STANDBY (ArduCopter: its land detector says landed).
    pub standby: bool,
    /// The companion's own evidence of touchdown during the landing: the descent reference is
    /// below the vehicle and the vehicle has not moved for half a second.
    pub touchdown: bool,
    /// Seconds the vehicle has kept still while the companion commands zero thrust.
    pub still_at_min_thrust_s: f64,
    /// Two senders answer as the autopilot (see `link::sources`): why.
    pub duplicate: Option<String>,
    /// The autopilot's clock started again (a reboot, see `StateAssembler`): what was seen.
    pub rebooted: Option<String>,
    /// The autopilot's estimator reports itself unhealthy (`estimator_health`): why, and since
    /// when (vehicle s). None: healthy, or no report yet.
    pub estimator_unhealthy: Option<(String, f64)>,
    /// The autopilot's last command answer and warning text.
    pub answers: Answers,
}

/// The autopilot's last answers, on the vehicle clock: when a command the engagement repeats
/// never takes, they say whether it was refused (and why), accepted without effect, or never
/// answered (lost on the link), so the abort names the cause.
#[derive(Debug, Clone, Default)]
pub struct Answers {
    /// The last COMMAND_ACK: command, result, vehicle time (s).
    pub ack: Option<(MavCmd, MavResult, f64)>,
    /// The last STATUSTEXT of severity WARNING or worse, and its vehicle time (s).
    pub warning: Option<(String, f64)>,
}

impl Answers {
    /// Why `cmd`, sent `tries` times since `since` (vehicle s), did not take.
    pub fn why_not(&self, cmd: MavCmd, since: f64, tries: u32, kind: Option<AutopilotKind>) -> String {
        let said = match &self.warning {
            Some((text, t)) if *t >= since => format!("; it said \"{text}\""),
            _ => String::new(),
        };
        match self.ack {
            Some((c, r, t)) if c == cmd && t >= since && r != MavResult::MAV_RESULT_ACCEPTED => {
                format!("refused: {}{said}", super::summary::explain_ack(c, r, kind))
            }
            Some((c, _, t)) if c == cmd && t >= since => {
                format!("accepted, but its HEARTBEAT never showed the change after {tries} requests{said}")
            }
            _ => format!(
                "no answer to {tries} requests{said} (the commands or their answers are being lost on the link)"
            ),
        }
    }
}
