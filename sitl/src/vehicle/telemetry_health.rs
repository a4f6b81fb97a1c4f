//! The estimator's health as the autopilots report it: ArduPilot's EKF_STATUS_REPORT and PX4's
//! ESTIMATOR_STATUS, with a GNSS glitch (`estimator_faults`) shown as each shows one.

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};

/// EKF_STATUS_REPORT as ArduPilot streams it: every solution valid once the estimator has an
/// origin; during a GNSS glitch, no valid absolute position and the glitching bit.
pub fn ekf_status(ready: bool, glitch: bool) -> MavMessage {
    use apm::EkfStatusFlags as F;
    let flags = if ready && glitch {
        // GNSS rejected: dead reckoning, its absolute position no longer valid.
        F::EKF_ATTITUDE
            | F::EKF_VELOCITY_HORIZ
            | F::EKF_VELOCITY_VERT
            | F::EKF_POS_HORIZ_REL
            | F::EKF_POS_VERT_ABS
            | F::EKF_PRED_POS_HORIZ_REL
            | F::EKF_GPS_GLITCHING
    } else if ready {
        F::EKF_ATTITUDE
            | F::EKF_VELOCITY_HORIZ
            | F::EKF_VELOCITY_VERT
            | F::EKF_POS_HORIZ_REL
            | F::EKF_POS_HORIZ_ABS
            | F::EKF_POS_VERT_ABS
            | F::EKF_PRED_POS_HORIZ_REL
            | F::EKF_PRED_POS_HORIZ_ABS
    } else {
        F::EKF_ATTITUDE | F::EKF_VELOCITY_VERT | F::EKF_CONST_POS_MODE
    };
    MavMessage::EKF_STATUS_REPORT(apm::EKF_STATUS_REPORT_DATA {
        velocity_variance: 0.05,
        pos_horiz_variance: if ready { 0.05 } else { 1.0 },
        pos_vert_variance: 0.05,
        compass_variance: 0.02,
        terrain_alt_variance: 0.0,
        flags,
        airspeed_variance: 0.0,
    })
}

/// ESTIMATOR_STATUS, as PX4 streams it: the solution's flags, and during a GNSS glitch the
/// glitch bit, no valid absolute position and the position test ratio over 1 (rejected).
pub fn estimator_status(t: f64, ready: bool, glitch: bool) -> MavMessage {
    use apm::EstimatorStatusFlags as F;
    let glitch = ready && glitch;
    // Upstream PX4 SIH reports 0x3ff while healthy: every bit up to PRED_POS_HORIZ_ABS, the
    // constant-position one included (measured on ../shared/px4-sitl).
    let mut flags = F::ESTIMATOR_ATTITUDE
        | F::ESTIMATOR_VELOCITY_VERT
        | F::ESTIMATOR_POS_VERT_ABS
        | F::ESTIMATOR_POS_VERT_AGL
        | F::ESTIMATOR_CONST_POS_MODE;
    if ready {
        flags |= F::ESTIMATOR_VELOCITY_HORIZ | F::ESTIMATOR_POS_HORIZ_REL | F::ESTIMATOR_PRED_POS_HORIZ_REL;
        if !glitch {
            flags |= F::ESTIMATOR_POS_HORIZ_ABS | F::ESTIMATOR_PRED_POS_HORIZ_ABS;
        }
    }
    if glitch {
        flags |= F::ESTIMATOR_GPS_GLITCH;
    }
    MavMessage::ESTIMATOR_STATUS(apm::ESTIMATOR_STATUS_DATA {
        time_usec: (t * 1e6) as u64,
        vel_ratio: 0.1,
        pos_horiz_ratio: if glitch { 3.0 } else { 0.1 },
        pos_vert_ratio: 0.1,
        mag_ratio: 0.1,
        hagl_ratio: 0.0,
        tas_ratio: 0.0,
        pos_horiz_accuracy: if glitch { 2.0 } else { 0.5 },
        pos_vert_accuracy: 0.8,
        flags,
    })
}
