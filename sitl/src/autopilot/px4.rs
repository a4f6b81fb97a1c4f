//! PX4 personality: custom_mode packing, mode numbers and parameters.
//!
//! PX4 packs `custom_mode = main_mode << 16 | sub_mode << 24`.

use super::Mode;
use super::params::{Param, int, real};

const MAIN_MANUAL: u32 = 1;
const MAIN_POSCTL: u32 = 3;
const MAIN_AUTO: u32 = 4;
const MAIN_OFFBOARD: u32 = 6;
const SUB_TAKEOFF: u32 = 2;
const SUB_LOITER: u32 = 3;
const SUB_RTL: u32 = 5;
const SUB_LAND: u32 = 6;

fn pack(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

/// HEARTBEAT custom_mode of an internal mode.
pub fn encode(mode: Mode) -> u32 {
    match mode {
        Mode::Manual => pack(MAIN_MANUAL, 0),
        Mode::Position => pack(MAIN_POSCTL, 0),
        Mode::Hold => pack(MAIN_AUTO, SUB_LOITER),
        Mode::Takeoff => pack(MAIN_AUTO, SUB_TAKEOFF),
        Mode::Land => pack(MAIN_AUTO, SUB_LAND),
        Mode::Rtl => pack(MAIN_AUTO, SUB_RTL),
        Mode::Offboard => pack(MAIN_OFFBOARD, 0),
        // ArduPilot-only modes never occur with this personality; report them as Hold.
        _ => pack(MAIN_AUTO, SUB_LOITER),
    }
}

/// Internal mode for (main, sub) as DO_SET_MODE carries them (param2, param3).
pub fn decode(main: u32, sub: u32) -> Option<Mode> {
    match (main, sub) {
        (MAIN_MANUAL, _) => Some(Mode::Manual),
        (MAIN_POSCTL, _) => Some(Mode::Position),
        (MAIN_AUTO, SUB_LOITER) => Some(Mode::Hold),
        (MAIN_AUTO, SUB_TAKEOFF) => Some(Mode::Takeoff),
        (MAIN_AUTO, SUB_LAND) => Some(Mode::Land),
        (MAIN_AUTO, SUB_RTL) => Some(Mode::Rtl),
        (MAIN_OFFBOARD, _) => Some(Mode::Offboard),
        _ => None,
    }
}

/// Internal mode for a packed custom_mode (SET_MODE).
pub fn decode_packed(custom_mode: u32) -> Option<Mode> {
    decode((custom_mode >> 16) & 0xff, (custom_mode >> 24) & 0xff)
}

/// The parameters this personality serves.
pub fn params() -> Vec<Param> {
    vec![
        real("MPC_THR_HOVER", 0.5, 0.1, 0.8),
        real("COM_OF_LOSS_T", 1.0, 0.0, 60.0),
        // Offboard-loss action; 0 (Position) needs RC, which this vehicle lacks: Return.
        int("COM_OBL_RC_ACT", 0.0, 0.0, 7.0),
        real("COM_DISARM_LAND", 2.0, -1.0, 20.0),
        real("MIS_TAKEOFF_ALT", 2.5, 0.0, 100.0),
        real("MPC_LAND_SPEED", 0.7, 0.2, 3.0),
        real("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0),
        int("MAV_SYS_ID", 1.0, 1.0, 250.0),
        int("COM_RC_IN_MODE", 4.0, 0.0, 4.0),
    ]
}
