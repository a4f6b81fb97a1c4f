//! Contact after each physics step: the ground (`physics::ground`: level or sloped, with
//! friction) and the obstacles, and the crashes they make.

use super::{CLEARANCE_WITHIN_M, CRASH_IMPACT_SPEED, SimVehicle};
use crate::autopilot::yaw_of;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

impl SimVehicle {
    /// Ground and obstacle contact after a step from `before` (position, velocity).
    pub(super) fn contact(&mut self, before: (V3, V3)) {
        let ground = self.ground;
        let impact_speed = -before.1.dot(&ground.normal());
        if ground.height(&self.state.position) <= 0.0 {
            if !self.on_ground && impact_speed > CRASH_IMPACT_SPEED {
                self.crashed(format!("hit the ground at {impact_speed:.1} m/s"));
                return;
            }
            let s = &mut self.state;
            s.position = ground.project(&s.position);
            if s.velocity.dot(&ground.normal()) <= 0.0 {
                // On the ground the legs hold it to the plane; friction acts along it.
                let v = ground.contact_velocity(s.velocity, self.params.ground_friction_coeff);
                if v == V3::zeros() && before.1 == V3::zeros() {
                    // Held: it did not move during the step either.
                    s.position = ground.project(&before.0);
                }
                s.velocity = v;
                s.body_rates = V3::zeros();
                s.attitude = ground.resting_attitude(yaw_of(&s.attitude));
            }
            self.on_ground = true;
        } else {
            self.on_ground = false;
        }
        if let Some(c) = self
            .world
            .clearance(&self.state.position, self.params.collision_radius_m, CLEARANCE_WITHIN_M)
        {
            self.min_clearance_m = Some(self.min_clearance_m.map_or(c, |m| m.min(c)));
        }
        let hit = self
            .world
            .collision(&self.state.position, self.params.collision_radius_m)
            .map(str::to_string);
        if let Some(label) = hit {
            self.crashed(format!("collided with {label}"));
        }
    }
}
