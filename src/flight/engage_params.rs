//! The engagement's parameter reads: the hover throttle (unless configured) and, on ArduPilot,
//! GUID_OPTIONS, then whether the vehicle is on the ground.

use super::{AIRBORNE_START, Action, AutopilotKind, Engagement, GUID_OPTIONS_THRUST, Observed, Phase};

/// Parameter reads get more: each is a round trip of two datagrams that a radio link can lose,
/// and a read changes nothing on the vehicle. On a link losing 20% each way one try fails with
/// p = 0.36; 6 tries left 0.2% of engagements aborted (seen in CI), 12 leave 5e-6.
const PARAM_TRIES: u32 = 12;

impl Engagement {
    /// The hover throttle (unless configured) and, on ArduPilot, GUID_OPTIONS with bit 3.
    pub(super) fn read_params(&mut self, o: &Observed) -> Vec<Action> {
        let now = o.now;
        let kind = o.autopilot.unwrap_or(AutopilotKind::Px4);
        let hover_ok = !self.need_hover_param || o.hover_throttle.is_some();
        let guid_ok = kind == AutopilotKind::Px4 || o.guid_options.is_some();
        if hover_ok && guid_ok {
            let problem = o
                .hover_throttle
                .filter(|_| self.need_hover_param)
                .and_then(|h| crate::control::position::thrust_limit_problem(self.thrust_max_weights, h));
            if let Some(why) = problem {
                return self.abort(now, format!("the autopilot's hover throttle: {why}"));
            }
            let lacks_thrust_bit = |g: &f64| (*g as u32) & GUID_OPTIONS_THRUST == 0;
            if let Some(g) = o
                .guid_options
                .filter(|g| kind == AutopilotKind::ArduPilot && lacks_thrust_bit(g))
            {
                return self.abort(
                    now,
                    format!("GUID_OPTIONS = {g} lacks bit 3 (8): thrust would be read as climb rate; set GUID_OPTIONS to include 8"),
                );
            }
            if o.armed && o.on_ground.is_none() && now - self.since < 2.0 {
                // Armed: whether it is in the air decides; the landed state streams at 5 Hz.
                return Vec::new();
            }
            if o.armed && o.on_ground == Some(false) {
                // Its mission, fence floor and landing would all be taken from a point in the air.
                return self.abort(now, AIRBORNE_START.into());
            }
            self.go(Phase::Prestream, now);
            return Vec::new();
        }
        let mut out = Vec::new();
        match self.retry_up_to(now, PARAM_TRIES) {
            Some(true) => {
                if !hover_ok {
                    out.push(Action::ReadParam(if kind == AutopilotKind::Px4 {
                        "MPC_THR_HOVER"
                    } else {
                        "MOT_THST_HOVER"
                    }));
                }
                if !guid_ok {
                    out.push(Action::ReadParam("GUID_OPTIONS"));
                }
            }
            Some(false) => return self.abort(now, "the autopilot did not answer parameter reads".into()),
            None => {}
        }
        out
    }
}
