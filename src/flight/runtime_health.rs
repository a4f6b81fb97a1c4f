//! The runtime's part of the autopilot's estimator: its health reports (`estimator_health`)
//! and the steps of its position estimate (`StateAssembler`), counted and said.

use super::runtime::Runtime;
use mavlink::dialects::ardupilotmega::MavMessage;

impl Runtime {
    /// A step of the autopilot's position estimate that the state assembler took out: count it,
    /// say it.
    pub(super) fn take_position_step(&mut self) {
        let Some((t, step)) = self.asm.take_position_step() else {
            return;
        };
        self.summary.estimator_steps += 1;
        self.summary.largest_estimator_step_m = self.summary.largest_estimator_step_m.max(step.norm());
        tracing::warn!(
            "the autopilot's position estimate stepped by ({:.2}, {:.2}, {:.2}) m at {t:.1} s (a reset, or a GNSS glitch's recovery): taken out of the companion's frame, the reference did not move",
            step.x,
            step.y,
            step.z
        );
    }

    /// ESTIMATOR_STATUS or EKF_STATUS_REPORT: healthy, or unhealthy since when and why now
    /// (said once a spell).
    pub(super) fn on_estimator_health(&mut self, m: &MavMessage) {
        let Some(v) = super::estimator_health::verdict(m) else {
            return;
        };
        let now = self.vehicle_t;
        match (v, self.obs.estimator_unhealthy.take()) {
            (Ok(()), Some((why, since))) => {
                if self.obs.armed {
                    self.summary.estimator_unhealthy_s += now - since;
                }
                tracing::info!(
                    "the autopilot's estimator is healthy (for the {:.1} s before it said: {why})",
                    now - since
                );
            }
            (Ok(()), None) => {}
            // On the ground an estimator that has no position yet is waited for (see
            // `before_engaging`), not a fault: said at info, and at warn once armed.
            (Err(why), None) if !self.obs.armed => {
                tracing::info!("the autopilot's estimator is not ready yet: {why}");
                self.obs.estimator_unhealthy = Some((why, now));
            }
            (Err(why), None) => {
                tracing::warn!("the autopilot's estimator reports itself unhealthy: {why}");
                self.obs.estimator_unhealthy = Some((why, now));
            }
            // The spell goes on, with what the estimator says now.
            (Err(why), Some((_, since))) => self.obs.estimator_unhealthy = Some((why, since)),
        }
    }
}
