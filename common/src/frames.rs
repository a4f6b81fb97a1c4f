//! Frame conventions of the simulator.
//!
//! Inside, the world frame is ENU (x east, y north, z up) and the body frame is FLU (x forward,
//! y left, z up), as in RotorPy, so thrust is `+z` body and gravity is `-z` world.
//! On the wire (MAVLink) the world is local NED and the body is FRD. Every conversion goes
//! through this module so no other file flips a sign.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Home (the origin of the local frame) as a geodetic position: telemetry reports it, the
/// autopilot converts altitude setpoints with it.
pub const HOME_LAT_DEG: f64 = 47.397_742;
pub const HOME_LON_DEG: f64 = 8.545_594;
pub const HOME_ALT_AMSL_M: f64 = 488.0;

/// ENU world vector -> NED world vector (the swap is its own inverse).
pub fn enu_to_ned(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// NED world vector -> ENU world vector.
pub fn ned_to_enu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// FLU body vector <-> FRD body vector (a rotation of pi about x, its own inverse).
pub fn flu_to_frd(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, -v.y, -v.z)
}

/// FRD body vector -> FLU body vector.
pub fn frd_to_flu(v: &Vector3<f64>) -> Vector3<f64> {
    flu_to_frd(v)
}

fn q_ned_enu() -> UnitQuaternion<f64> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, h, h, 0.0))
}

fn q_flu_frd() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0))
}

/// Attitude of the FLU body in ENU -> attitude of the FRD body in NED.
pub fn q_enu_flu_to_ned_frd(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_ned_enu() * q * q_flu_frd()
}

/// Attitude of the FRD body in NED -> attitude of the FLU body in ENU.
pub fn q_ned_frd_to_enu_flu(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    q_ned_enu().inverse() * q * q_flu_frd().inverse()
}

/// MAVLink quaternion order (w, x, y, z) of an attitude, in the usual form with w >= 0.
pub fn wxyz(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [(s * q.w) as f32, (s * q.i) as f32, (s * q.j) as f32, (s * q.k) as f32]
}

/// Roll, pitch, yaw (rad) of an FRD-in-NED attitude, the MAVLink ATTITUDE convention.
pub fn euler_ned(q_ned_frd: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q_ned_frd.euler_angles()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_north_facing_is_identity_on_the_wire() {
        // A level FLU body facing north in ENU is yaw +90 deg about up.
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let w = q_enu_flu_to_ned_frd(&q);
        assert!(w.angle() < 1e-12, "got {w:?}");
        let back = q_ned_frd_to_enu_flu(&w);
        assert!(back.angle_to(&q) < 1e-12);
    }

    #[test]
    fn body_vectors_map_consistently() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let v_flu = Vector3::new(0.4, -1.0, 2.0);
        let world_enu = q * v_flu;
        let qn = q_enu_flu_to_ned_frd(&q);
        let world_ned = qn * flu_to_frd(&v_flu);
        assert!((enu_to_ned(&world_enu) - world_ned).norm() < 1e-12);
    }
}
