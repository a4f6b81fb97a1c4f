//! The ground: a plane through the start point, level by default or sloped (a pad on a hillside,
//! a ship's deck at rest). A vehicle pressed on it has its motion into the plane stopped, and
//! Coulomb friction takes up to `mu` times that normal impulse from its motion along the plane.
//! On a slope, gravity's along-slope part is held only while the legs carry enough of the
//! weight: in wind or on a slope a vehicle whose thrust nears its weight slides. ENU world, FLU
//! body. Only the contact uses the plane; heights elsewhere (telemetry, land detection) stay
//! on the level through the start, a few cm off on a slope near the pad.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

/// A plane, by a point on it and its upward unit normal (ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    origin: V3,
    normal: V3,
}

/// The steepest slope accepted (deg): beyond it a vehicle on legs would not stand.
pub const MAX_SLOPE_DEG: f64 = 30.0;

impl Ground {
    /// The level ground through `origin` (z = origin.z).
    pub fn level(origin: V3) -> Self {
        Ground {
            origin,
            normal: V3::z(),
        }
    }

    /// Ground through `origin`, falling by `slope_deg` toward the compass direction
    /// `downhill_deg` (deg from north, clockwise: 90 = falls toward east).
    pub fn sloped(origin: V3, slope_deg: f64, downhill_deg: f64) -> Result<Self, String> {
        if !(slope_deg.is_finite() && (0.0..=MAX_SLOPE_DEG).contains(&slope_deg)) {
            return Err(format!("ground slope {slope_deg} deg: must be in [0, {MAX_SLOPE_DEG}]"));
        }
        if !downhill_deg.is_finite() {
            return Err(format!("ground slope direction {downhill_deg} deg: not a number"));
        }
        let (s, c) = slope_deg.to_radians().sin_cos();
        let d = downhill_deg.to_radians();
        // ENU: north is +y, east is +x. The normal leans toward the downhill side.
        let downhill = V3::new(d.sin(), d.cos(), 0.0);
        Ok(Ground {
            origin,
            normal: downhill * s + V3::z() * c,
        })
    }

    pub fn normal(&self) -> V3 {
        self.normal
    }

    /// Signed height of `p` above the plane, along its normal (m).
    pub fn height(&self, p: &V3) -> f64 {
        self.normal.dot(&(p - self.origin))
    }

    /// `p` moved along the normal onto the plane.
    pub fn project(&self, p: &V3) -> V3 {
        p - self.normal * self.height(p)
    }

    /// The attitude of a vehicle standing on the plane with heading `yaw` (rad from east, as
    /// `RigidState`): body z along the normal, body x in the plane, straight above or below the
    /// heading, so that the heading read back from it is `yaw` again (a projection along the
    /// normal would turn a standing vehicle a little every step).
    pub fn resting_attitude(&self, yaw: f64) -> UnitQuaternion<f64> {
        let n = self.normal;
        let heading = V3::new(yaw.cos(), yaw.sin(), 0.0);
        let b1 = (heading - V3::z() * (heading.dot(&n) / n.z)).normalize();
        let b2 = n.cross(&b1);
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[b1, b2, n])))
    }

    /// The velocity after a step that ended pressed on the plane (`v` into it, or along it):
    /// the plane stops the motion into it with a normal impulse of -v.n per unit mass, and
    /// friction takes up to `mu` times that from the motion along the plane. Held (zero) while
    /// the force along the plane stays under `mu` times the load on the legs; sliding, slowed,
    /// above.
    pub fn contact_velocity(&self, v: V3, mu: f64) -> V3 {
        let into = v.dot(&self.normal);
        let normal = (-into).max(0.0);
        let along = v - self.normal * into;
        let speed = along.norm();
        if speed <= mu * normal {
            V3::zeros()
        } else {
            along * (1.0 - mu * normal / speed)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_friction_holds_under_mu_times_the_normal_impulse_and_slows_above_it() {
        let g = Ground::level(V3::zeros());
        // 1 m/s^2 sideways and 9 m/s^2 into the ground over 1 ms, mu 0.5: held.
        assert_eq!(g.contact_velocity(V3::new(1e-3, 0.0, -9e-3), 0.5), V3::zeros());
        // Nearly the whole weight carried by the rotors: 0.5 m/s^2 into the ground, sliding.
        let v = g.contact_velocity(V3::new(0.3, 0.4, -5e-4), 0.5);
        assert!((v.norm() - (0.5 - 2.5e-4)).abs() < 1e-12, "{v}");
        assert!((v.x / v.y - 0.75).abs() < 1e-12 && v.z == 0.0, "{v}");
        // No friction: only the vertical motion stops.
        assert_eq!(g.contact_velocity(V3::new(0.2, 0.0, -1.0), 0.0), V3::new(0.2, 0.0, 0.0));
    }

    #[test]
    fn on_a_slope_gravity_is_held_until_the_legs_carry_too_little() {
        let g = Ground::sloped(V3::zeros(), 10.0, 90.0).unwrap();
        assert!(
            g.normal().x > 0.17 && g.normal().y.abs() < 1e-12,
            "leans east: {}",
            g.normal()
        );
        // It falls toward east: east of the origin the level is above the plane.
        assert!(g.height(&V3::new(1.0, 0.0, 0.0)) > 0.0);
        let dt = 1e-3;
        // A step of gravity at rest, thrust `t` weights along the normal: held iff
        // sin(10) <= mu (cos(10) - t), i.e. t <= 0.637 at mu 0.5.
        let step = |t: f64| g.contact_velocity((-V3::z() * 9.81 + g.normal() * t * 9.81) * dt, 0.5);
        assert_eq!(step(0.1), V3::zeros());
        assert_eq!(step(0.6), V3::zeros());
        let v = step(0.7);
        assert!(
            v.norm() > 0.0 && v.dot(&g.normal()).abs() < 1e-12,
            "slides along the plane: {v}"
        );
        assert!(v.x > 0.0 && v.z < 0.0, "downhill, toward east: {v}");
        // Standing on it: body z along the normal, heading kept (north, pi/2 from east).
        let q = g.resting_attitude(std::f64::consts::FRAC_PI_2);
        assert!((q * V3::z() - g.normal()).norm() < 1e-12);
        assert!((q * V3::x()).y > 0.99);
        // Facing across the slope's diagonal, the heading read back is the heading.
        for yaw in [0.3f64, 2.0, -1.0] {
            let x = g.resting_attitude(yaw) * V3::x();
            assert!((x.y.atan2(x.x) - yaw).abs() < 1e-12, "{yaw}");
        }
        assert!(Ground::sloped(V3::zeros(), 45.0, 0.0).is_err());
        assert!(Ground::sloped(V3::zeros(), f64::NAN, 0.0).is_err());
    }
}
