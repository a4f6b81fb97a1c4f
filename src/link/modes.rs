//! Flight-mode names from a HEARTBEAT's `custom_mode`, as the operator knows them (QGC's and
//! Mission Planner's words), so that a takeover or a refusal is reported in plain words.

/// PX4: main mode in bits 16..24, sub mode in bits 24..32.
pub fn px4_mode_name(custom_mode: u32) -> String {
    let main = (custom_mode >> 16) & 0xff;
    let sub = (custom_mode >> 24) & 0xff;
    let name = match (main, sub) {
        (1, _) => "Manual",
        (2, _) => "Altitude",
        (3, _) => "Position",
        (4, 1) => "Ready",
        (4, 2) => "Takeoff",
        (4, 3) => "Hold",
        (4, 4) => "Mission",
        (4, 5) => "Return",
        (4, 6) => "Land",
        (4, 8) => "Follow Me",
        (4, 9) => "Precision Land",
        (5, _) => "Acro",
        (6, _) => "Offboard",
        (7, _) => "Stabilized",
        _ => return format!("custom mode {main}.{sub}"),
    };
    name.to_string()
}

/// ArduCopter: `custom_mode` is the mode number.
pub fn copter_mode_name(custom_mode: u32) -> String {
    let name = match custom_mode {
        0 => "STABILIZE",
        1 => "ACRO",
        2 => "ALT_HOLD",
        3 => "AUTO",
        4 => "GUIDED",
        5 => "LOITER",
        6 => "RTL",
        7 => "CIRCLE",
        9 => "LAND",
        11 => "DRIFT",
        13 => "SPORT",
        14 => "FLIP",
        15 => "AUTOTUNE",
        16 => "POSHOLD",
        17 => "BRAKE",
        18 => "THROW",
        19 => "AVOID_ADSB",
        20 => "GUIDED_NOGPS",
        21 => "SMART_RTL",
        22 => "FLOWHOLD",
        23 => "FOLLOW",
        24 => "ZIGZAG",
        25 => "SYSTEMID",
        26 => "AUTOROTATE",
        27 => "AUTO_RTL",
        _ => return format!("mode {custom_mode}"),
    };
    name.to_string()
}

/// PX4 (main mode, sub mode) for DO_SET_MODE's param2 and param3, by the name QGC shows
/// (case does not matter). Only the modes a companion may hand the vehicle back to.
pub fn px4_mode_by_name(name: &str) -> Option<(u32, u32)> {
    Some(match name.to_ascii_lowercase().as_str() {
        "hold" | "loiter" => (4, 3),
        "land" => (4, 6),
        "return" | "rtl" => (4, 5),
        "position" | "posctl" => (3, 0),
        "altitude" | "altctl" => (2, 0),
        _ => return None,
    })
}

/// ArduCopter's mode number by name (case does not matter), for the modes a companion may hand
/// the vehicle back to.
pub fn copter_mode_by_name(name: &str) -> Option<u32> {
    Some(match name.to_ascii_uppercase().as_str() {
        "LAND" => 9,
        "LOITER" => 5,
        "RTL" => 6,
        "BRAKE" => 17,
        "POSHOLD" => 16,
        "ALT_HOLD" => 2,
        "SMART_RTL" => 21,
        _ => return None,
    })
}

/// PX4's HEARTBEAT custom_mode of (main, sub).
pub fn px4_custom_mode(main: u32, sub: u32) -> u32 {
    (main << 16) | (sub << 24)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_of_the_modes_a_takeover_uses() {
        assert_eq!(px4_mode_name(6 << 16), "Offboard");
        assert_eq!(px4_mode_name((4 << 16) | (3 << 24)), "Hold");
        assert_eq!(px4_mode_name(3 << 16), "Position");
        assert_eq!(px4_mode_name(99 << 16), "custom mode 99.0");
        assert_eq!(copter_mode_name(20), "GUIDED_NOGPS");
        assert_eq!(copter_mode_name(9), "LAND");
        assert_eq!(copter_mode_name(8), "mode 8");
        assert_eq!(
            px4_mode_by_name("Hold").map(|(m, s)| px4_custom_mode(m, s)),
            Some((4 << 16) | (3 << 24))
        );
        assert_eq!(copter_mode_by_name("land"), Some(9));
        assert_eq!(px4_mode_by_name("offboard"), None);
    }
}
