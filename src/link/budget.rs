//! What the link can carry, and the telemetry rates that fit it. A 57600-baud telemetry radio
//! moves about 5.7 kB/s; ATTITUDE_QUATERNION at 100 Hz alone needs 4-6 kB/s. The companion asks
//! for rates that leave room for the ground station's own traffic and warns when what fits is
//! too slow to control the vehicle.

/// Bytes a MAVLink 2 frame adds to its payload (10 header + 2 CRC, unsigned).
const FRAME_OVERHEAD: f64 = 12.0;
/// ATTITUDE_QUATERNION: 32-byte payload + the 16-byte repr_offset_q extension.
pub const ATTITUDE_QUATERNION_BYTES: f64 = 48.0 + FRAME_OVERHEAD;
/// LOCAL_POSITION_NED: 28-byte payload.
pub const LOCAL_POSITION_NED_BYTES: f64 = 28.0 + FRAME_OVERHEAD;
/// SET_ATTITUDE_TARGET: 39-byte payload + the 12-byte thrust_body extension (the uplink).
pub const SET_ATTITUDE_TARGET_BYTES: f64 = 51.0 + FRAME_OVERHEAD;
/// Share of a limited link the companion's own telemetry may take: the rest is for the
/// heartbeats, status, GPS and the ground station on the same radio.
const TELEMETRY_SHARE: f64 = 0.6;
/// Below this attitude rate the position loop (bandwidth ~1 Hz) has too little margin.
pub const MIN_SAFE_ATTITUDE_HZ: f64 = 20.0;

/// The rates to ask for, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamRates {
    pub attitude_hz: f64,
    pub position_hz: f64,
    /// The link's capacity (bytes/s) when it is limited (a serial baud rate or the config).
    pub link_bytes_per_s: Option<f64>,
    /// Set when the link cannot carry a safe attitude rate.
    pub warning: Option<String>,
}

/// The capacity of a `--connect` URL (serial: baud / 10, 8N1), or the configured one, which
/// wins (a radio behind a UDP bridge). None: unlimited (loopback, Ethernet, USB CDC at > 1 Mbaud).
pub fn link_bytes_per_s(url: &str, configured: Option<f64>) -> Option<f64> {
    if configured.is_some() {
        return configured;
    }
    let rest = url.strip_prefix("serial:")?;
    let baud: f64 = rest.rsplit_once(':')?.1.parse().ok()?;
    // A USB serial port at 921600 baud or more is not a radio.
    (baud < 921_600.0).then_some(baud / 10.0)
}

/// The attitude and position rates for a link of `bytes_per_s` (None: what is wanted), with
/// position at half the attitude rate as wanted.
pub fn choose(bytes_per_s: Option<f64>, want_attitude_hz: f64, want_position_hz: f64) -> StreamRates {
    let Some(b) = bytes_per_s else {
        return StreamRates {
            attitude_hz: want_attitude_hz,
            position_hz: want_position_hz,
            link_bytes_per_s: None,
            warning: None,
        };
    };
    let ratio = want_position_hz / want_attitude_hz;
    let per_attitude = ATTITUDE_QUATERNION_BYTES + ratio * LOCAL_POSITION_NED_BYTES;
    let down = (TELEMETRY_SHARE * b / per_attitude).floor();
    // The uplink carries one command per attitude sample.
    let up = (TELEMETRY_SHARE * b / SET_ATTITUDE_TARGET_BYTES).floor();
    let attitude_hz = want_attitude_hz.min(down).min(up).max(1.0);
    let position_hz = (attitude_hz * ratio).max(1.0).min(want_position_hz);
    let warning = (attitude_hz < MIN_SAFE_ATTITUDE_HZ).then(|| {
        format!(
            "the link carries {b:.0} B/s: only {attitude_hz:.0} Hz of attitude fits (under {MIN_SAFE_ATTITUDE_HZ:.0} Hz); control will be poor and state may go stale: use a faster link"
        )
    });
    StreamRates {
        attitude_hz,
        position_hz,
        link_bytes_per_s: Some(b),
        warning,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_57600_radio_gets_rates_that_fit_and_loopback_gets_what_is_wanted() {
        assert_eq!(link_bytes_per_s("udpin:0.0.0.0:14540", None), None);
        assert_eq!(link_bytes_per_s("serial:/dev/ttyUSB0:921600", None), None);
        assert_eq!(link_bytes_per_s("serial:/dev/ttyUSB0:57600", None), Some(5760.0));
        assert_eq!(link_bytes_per_s("udpin:0.0.0.0:14550", Some(5760.0)), Some(5760.0));
        let r = choose(Some(5760.0), 100.0, 50.0);
        let down = r.attitude_hz * ATTITUDE_QUATERNION_BYTES + r.position_hz * LOCAL_POSITION_NED_BYTES;
        assert!(down <= 0.6 * 5760.0 + 1.0, "{down} B/s");
        assert!((40.0..=45.0).contains(&r.attitude_hz), "{r:?}");
        assert_eq!(r.position_hz, r.attitude_hz / 2.0);
        assert!(r.warning.is_none());
        assert_eq!(choose(None, 100.0, 50.0).attitude_hz, 100.0);
        let slow = choose(Some(960.0), 100.0, 50.0);
        assert!(slow.attitude_hz < 20.0 && slow.warning.is_some(), "{slow:?}");
    }
}
