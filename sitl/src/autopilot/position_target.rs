//! SET_POSITION_TARGET_LOCAL_NED for PX4's offboard position control, validated and converted to
//! the simulator's frames: position, with optional velocity and acceleration feed-forward and
//! yaw, in MAV_FRAME_LOCAL_NED. Other frames, force setpoints and a target without a position
//! are refused (the companion never sends them; PX4 supports more).

use crate::frames::ned_to_enu;
use mavlink::dialects::ardupilotmega::{self as apm, PositionTargetTypemask as M};
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// An accepted position target (ENU world, yaw in ENU: rad from east, counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionTarget {
    pub position: V3,
    pub velocity: V3,
    pub acceleration: V3,
    pub yaw: Option<f64>,
}

impl PositionTarget {
    pub fn from_message(d: &apm::SET_POSITION_TARGET_LOCAL_NED_DATA) -> Result<Self, &'static str> {
        if d.coordinate_frame != apm::MavFrame::MAV_FRAME_LOCAL_NED {
            return Err("Position target rejected: only MAV_FRAME_LOCAL_NED");
        }
        let m = d.type_mask;
        let pos_ignored = M::POSITION_TARGET_TYPEMASK_X_IGNORE
            | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | M::POSITION_TARGET_TYPEMASK_Z_IGNORE;
        if m.intersects(pos_ignored) || m.contains(M::POSITION_TARGET_TYPEMASK_FORCE_SET) {
            return Err("Position target rejected: needs a position, no force");
        }
        let v = |x: f32, y: f32, z: f32| ned_to_enu(&V3::new(f64::from(x), f64::from(y), f64::from(z)));
        let vel_used = !m.intersects(
            M::POSITION_TARGET_TYPEMASK_VX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
        );
        let acc_used = !m.intersects(
            M::POSITION_TARGET_TYPEMASK_AX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
        );
        let t = PositionTarget {
            position: v(d.x, d.y, d.z),
            velocity: if vel_used { v(d.vx, d.vy, d.vz) } else { V3::zeros() },
            acceleration: if acc_used { v(d.afx, d.afy, d.afz) } else { V3::zeros() },
            // NED yaw is clockwise from north; ENU yaw counter-clockwise from east.
            yaw: (!m.contains(M::POSITION_TARGET_TYPEMASK_YAW_IGNORE))
                .then(|| std::f64::consts::FRAC_PI_2 - f64::from(d.yaw)),
        };
        let finite = t
            .position
            .iter()
            .chain(t.velocity.iter())
            .chain(t.acceleration.iter())
            .all(|x| x.is_finite());
        if !finite || t.yaw.is_some_and(|y| !y.is_finite()) {
            return Err("Position target rejected: non-finite field");
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converts_ned_to_enu_and_refuses_what_it_does_not_fly() {
        let mut d = apm::SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.5,
            afz: 1.0,
            yaw: 0.0,
            type_mask: M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            coordinate_frame: apm::MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        let t = PositionTarget::from_message(&d).unwrap();
        assert_eq!(t.position, V3::new(2.0, 1.0, 3.0));
        assert_eq!(t.velocity, V3::new(0.0, 0.5, 0.0));
        assert_eq!(t.acceleration, V3::new(0.0, 0.0, -1.0));
        assert_eq!(t.yaw, Some(std::f64::consts::FRAC_PI_2), "north is +90 deg from east");
        d.type_mask |= M::POSITION_TARGET_TYPEMASK_X_IGNORE;
        assert!(PositionTarget::from_message(&d).is_err());
        d.type_mask = M::empty();
        d.z = f32::NAN;
        assert!(PositionTarget::from_message(&d).is_err());
        d.z = 0.0;
        d.coordinate_frame = apm::MavFrame::MAV_FRAME_BODY_FRD;
        assert!(PositionTarget::from_message(&d).is_err());
    }
}
