//! The autopilot's own word on its estimator: PX4's ESTIMATOR_STATUS and ArduPilot's
//! EKF_STATUS_REPORT flags, read into one verdict the engagement acts on.
//!
//! Unhealthy means the position the companion flies on cannot be trusted: the attitude, the
//! horizontal velocity or the relative horizontal position is not valid, or the estimator says
//! the GNSS is glitching (its position then drifts, and steps back at the recovery), or reports
//! an accelerometer error. The constant-position bit is not read: upstream PX4 SIH reports 0x3ff,
//! every bit up to PRED_POS_HORIZ_ABS and that one included, while healthy (measured on
//! `../shared/px4-sitl`, 2026-12-21, on the ground).
//!
//! Policy (`engage`): before engaging, an unhealthy estimator is a refusal; in flight, the
//! companion keeps flying through `UNHEALTHY_GRACE_S` of it (a short glitch ends in a step that
//! `StateAssembler` takes out), then stops commanding and leaves the vehicle to the autopilot's
//! failsafe. An autopilot that sends neither message is taken as healthy.

use super::observed::Observed;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};

/// Unhealthy this long in flight (vehicle s) ends the companion's control.
pub const UNHEALTHY_GRACE_S: f64 = 2.0;
/// Before engaging, the companion waits this long (vehicle s) for a healthy estimator.
pub const ENGAGE_WAIT_S: f64 = 30.0;

/// Before engaging, `waited_s` into the wait: None to go on, `Ok(say)` to wait, `Err(why)` to
/// refuse.
pub fn before_engaging(o: &Observed, waited_s: f64) -> Option<Result<String, String>> {
    let (why, _) = o.estimator_unhealthy.as_ref()?;
    Some(if waited_s >= ENGAGE_WAIT_S {
        Err(format!(
            "not engaging: the autopilot's estimator reports itself unhealthy ({why}) after {ENGAGE_WAIT_S:.0} s"
        ))
    } else {
        Ok(format!("waiting for a healthy estimator: {why}"))
    })
}

/// Engaged and airborne: why to stop commanding, if the estimator has been unhealthy too long.
pub fn in_flight(o: &Observed) -> Option<String> {
    let (why, since) = o.estimator_unhealthy.as_ref()?;
    (o.now - since >= UNHEALTHY_GRACE_S).then(|| {
        format!(
            "the autopilot's estimator reported itself unhealthy for {UNHEALTHY_GRACE_S:.0} s ({why}): stopped commanding, the autopilot's failsafe has control"
        )
    })
}

/// What one health message says: None when the message is no health report.
pub fn verdict(m: &MavMessage) -> Option<Result<(), String>> {
    match m {
        MavMessage::ESTIMATOR_STATUS(e) => Some(px4(e.flags)),
        MavMessage::EKF_STATUS_REPORT(e) => Some(ardupilot(e.flags)),
        _ => None,
    }
}

fn missing(names: &[(&str, bool)]) -> Vec<String> {
    names
        .iter()
        .filter(|(_, ok)| !ok)
        .map(|(n, _)| format!("no valid {n}"))
        .collect()
}

fn px4(f: apm::EstimatorStatusFlags) -> Result<(), String> {
    use apm::EstimatorStatusFlags as F;
    let mut why = missing(&[
        ("attitude", f.contains(F::ESTIMATOR_ATTITUDE)),
        ("horizontal velocity", f.contains(F::ESTIMATOR_VELOCITY_HORIZ)),
        ("relative horizontal position", f.contains(F::ESTIMATOR_POS_HORIZ_REL)),
    ]);
    if f.contains(F::ESTIMATOR_GPS_GLITCH) {
        why.push("GPS glitch".into());
    }
    if f.contains(F::ESTIMATOR_ACCEL_ERROR) {
        why.push("accelerometer error".into());
    }
    judged("ESTIMATOR_STATUS", f.bits(), why)
}

fn ardupilot(f: apm::EkfStatusFlags) -> Result<(), String> {
    use apm::EkfStatusFlags as F;
    let mut why = missing(&[
        ("attitude", f.contains(F::EKF_ATTITUDE)),
        ("horizontal velocity", f.contains(F::EKF_VELOCITY_HORIZ)),
        ("relative horizontal position", f.contains(F::EKF_POS_HORIZ_REL)),
    ]);
    if f.contains(F::EKF_GPS_GLITCHING) {
        why.push("GPS glitching".into());
    }
    if f.contains(F::EKF_UNINITIALIZED) {
        why.push("never initialised".into());
    }
    judged("EKF_STATUS_REPORT", f.bits(), why)
}

fn judged(name: &str, bits: u16, why: Vec<String>) -> Result<(), String> {
    if why.is_empty() {
        Ok(())
    } else {
        Err(format!("{name} flags {bits:#06x}: {}", why.join(", ")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use apm::{EkfStatusFlags as K, EstimatorStatusFlags as F};

    fn px4_msg(flags: F) -> MavMessage {
        MavMessage::ESTIMATOR_STATUS(apm::ESTIMATOR_STATUS_DATA {
            flags,
            ..Default::default()
        })
    }

    fn ap_msg(flags: K) -> MavMessage {
        MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
            flags,
            ..Default::default()
        })
    }

    #[test]
    fn a_healthy_solution_passes_and_a_glitch_or_a_lost_position_does_not() {
        let good = F::ESTIMATOR_ATTITUDE
            | F::ESTIMATOR_VELOCITY_HORIZ
            | F::ESTIMATOR_VELOCITY_VERT
            | F::ESTIMATOR_POS_HORIZ_REL
            | F::ESTIMATOR_POS_HORIZ_ABS
            | F::ESTIMATOR_POS_VERT_ABS;
        assert_eq!(verdict(&px4_msg(good)), Some(Ok(())));
        let e = verdict(&px4_msg(good | F::ESTIMATOR_GPS_GLITCH)).unwrap().unwrap_err();
        assert!(e.contains("GPS glitch") && e.starts_with("ESTIMATOR_STATUS"), "{e}");
        let e = verdict(&px4_msg(F::ESTIMATOR_ATTITUDE | F::ESTIMATOR_CONST_POS_MODE))
            .unwrap()
            .unwrap_err();
        assert!(e.contains("no valid horizontal velocity"), "{e}");
        // What upstream PX4 SIH sends while healthy: 0x3ff, the constant-position bit included.
        assert_eq!(verdict(&px4_msg(F::from_bits_truncate(0x3ff))), Some(Ok(())));
        let good = K::EKF_ATTITUDE | K::EKF_VELOCITY_HORIZ | K::EKF_POS_HORIZ_REL | K::EKF_POS_HORIZ_ABS;
        assert_eq!(verdict(&ap_msg(good)), Some(Ok(())));
        let e = verdict(&ap_msg(good | K::EKF_GPS_GLITCHING)).unwrap().unwrap_err();
        assert!(e.contains("GPS glitching") && !e.contains('\n'), "{e}");
        assert_eq!(verdict(&MavMessage::HEARTBEAT(Default::default())), None);
    }

    #[test]
    fn wait_then_refuse_before_engaging_and_stop_after_the_grace_in_flight() {
        let mut o = Observed {
            now: 100.0,
            ..Default::default()
        };
        assert_eq!(before_engaging(&o, 50.0), None);
        assert_eq!(in_flight(&o), None);
        o.estimator_unhealthy = Some(("ESTIMATOR_STATUS flags 0x0407: GPS glitch".into(), 99.0));
        assert!(matches!(before_engaging(&o, 1.0), Some(Ok(s)) if s.contains("GPS glitch")));
        let e = before_engaging(&o, ENGAGE_WAIT_S).unwrap().unwrap_err();
        assert!(e.starts_with("not engaging") && e.contains("GPS glitch"), "{e}");
        assert_eq!(in_flight(&o), None, "1 s of it is within the grace");
        o.now = 99.0 + UNHEALTHY_GRACE_S;
        let e = in_flight(&o).unwrap();
        assert!(e.contains("stopped commanding") && e.contains("GPS glitch"), "{e}");
    }
}
