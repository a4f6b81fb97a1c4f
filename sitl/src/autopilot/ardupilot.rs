//! ArduPilot Copter personality: mode numbers and parameters.

use super::Mode;
use super::params::{Param, int, real};

/// HEARTBEAT custom_mode of an internal mode (Copter mode numbers).
pub fn encode(mode: Mode) -> u32 {
    match mode {
        Mode::Manual => 0,
        Mode::Guided | Mode::Takeoff => 4,
        Mode::Hold => 5,
        Mode::Rtl => 6,
        Mode::Land => 9,
        Mode::Brake => 17,
        Mode::GuidedNoGps => 20,
        Mode::Position => 16,
        // PX4-only modes never occur with this personality.
        Mode::Offboard => 4,
    }
}

/// Internal mode of a Copter mode number.
pub fn decode(custom_mode: u32) -> Option<Mode> {
    match custom_mode {
        0 => Some(Mode::Manual),
        4 => Some(Mode::Guided),
        5 => Some(Mode::Hold),
        6 => Some(Mode::Rtl),
        9 => Some(Mode::Land),
        16 => Some(Mode::Position),
        17 => Some(Mode::Brake),
        20 => Some(Mode::GuidedNoGps),
        _ => None,
    }
}

/// Bit 3 of GUID_OPTIONS: SET_ATTITUDE_TARGET thrust is thrust, not a climb rate.
pub const GUID_OPTIONS_THRUST_AS_THRUST: u32 = 8;

/// The parameters this personality serves.
pub fn params() -> Vec<Param> {
    vec![
        real("MOT_THST_HOVER", 0.35, 0.125, 0.6875),
        int("GUID_OPTIONS", 0.0, 0.0, 65535.0),
        real("GUID_TIMEOUT", 3.0, 0.1, 5.0),
        int("LAND_SPEED", 50.0, 30.0, 200.0),
        real("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0),
        real("WPNAV_SPEED_DN", 150.0, 10.0, 500.0),
        int("ANGLE_MAX", 3000.0, 1000.0, 8000.0),
        int("SYSID_THISMAV", 1.0, 1.0, 255.0),
        real("DISARM_DELAY", 10.0, 0.0, 127.0),
    ]
}
