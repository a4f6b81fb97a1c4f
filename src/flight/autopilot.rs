//! The autopilot on the other end: which one, the names of its modes, the modes and options the
//! engagement needs.

/// The operator's name of a mode of this autopilot.
pub fn mode_name(kind: AutopilotKind, custom_mode: u32) -> String {
    match kind {
        AutopilotKind::Px4 => crate::link::modes::px4_mode_name(custom_mode),
        AutopilotKind::ArduPilot => crate::link::modes::copter_mode_name(custom_mode),
    }
}

/// The autopilot on the other end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")] // as `--autopilot` spells it
pub enum AutopilotKind {
    Px4,
    ArduPilot,
}

/// PX4 custom_mode of OFFBOARD; ArduPilot Copter GUIDED_NOGPS.
pub const PX4_OFFBOARD: u32 = 6 << 16;
pub const APM_GUIDED_NOGPS: u32 = 20;
/// GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust (not a climb rate).
pub const GUID_OPTIONS_THRUST: u32 = 8;
