//! Frames and constants every stage shares.
//!
//! The companion works in the wire's own convention: local NED (x north, y east, z down, origin
//! where the autopilot's estimator put it) and body FRD, quaternions rotating FRD into NED. Gravity
//! is `+g` along z; thrust pushes along body `-z`. World files (obstacles, bounds) are written in
//! ENU with z up, like the simulator's; `enu_to_ned` is the one place the companion converts them.

use nalgebra::{UnitQuaternion, Vector3};

/// Standard gravity (m/s^2).
pub const GRAVITY: f64 = 9.81;

/// Heading (rad from north, positive toward east) of an FRD-in-NED attitude.
pub fn heading(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.y.atan2(x.x)
}

/// An ENU point or vector (x east, y north, z up) in NED (x north, y east, z down): the
/// simulator's own conversion, so a world file means the same to both.
pub use wind_common::frames::enu_to_ned;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_of_a_vehicle_facing_east_is_a_quarter_turn() {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((heading(&q) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn enu_to_ned_swaps_east_north_and_flips_up() {
        let v = enu_to_ned(&Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(v, Vector3::new(2.0, 1.0, -3.0));
        assert_eq!(enu_to_ned(&v), Vector3::new(1.0, 2.0, 3.0));
    }
}
