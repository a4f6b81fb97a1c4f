//! What each flight mode asks of the inner loop: the attitude and thrust for this control step.

use super::control::{AttitudeSetpoint, acceleration_to_attitude};
use super::{Autopilot, Mode, Personality, ardupilot, yaw_of};
use crate::physics::dynamics::{GRAVITY, RigidState};
use nalgebra::{UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

impl Autopilot {
    /// Rotor speed commands for this control step. The modes fly on the estimate `est`; the
    /// inner loop holds the estimated attitude with the true body rates (a gyro at kHz), so an
    /// attitude error of the estimator tilts the real thrust.
    pub fn control(&mut self, t: f64, s: &RigidState, est: &RigidState, on_ground: bool, dt: f64) -> [f64; 4] {
        if !self.armed {
            self.applied = AttitudeSetpoint {
                attitude: s.attitude,
                thrust_n: 0.0,
                rates_ff: V3::zeros(),
            };
            return [0.0; 4];
        }
        let idle = AttitudeSetpoint {
            attitude: s.attitude,
            thrust_n: 0.05 * self.max_thrust,
            rates_ff: V3::zeros(),
        };
        // ArduPilot ignores thrust for the first 2 s after arming while the motors spool up.
        let spooling = self.cfg.personality == Personality::ArduPilot && t - self.arm_time < 2.0;
        let sp = if spooling {
            idle
        } else {
            self.setpoint_for_mode(t, est, dt)
        };
        // A landing (Land, or Return over home) winds the throttle down once it touches, as
        // ArduCopter's land mode and PX4's position control on ground contact do: the land
        // detector sees the motors at their lower limit.
        let landing = self.mode == Mode::Land || (self.mode == Mode::Rtl && self.over_home(est));
        self.demand = if on_ground && landing {
            AttitudeSetpoint { thrust_n: 0.0, ..sp }
        } else {
            sp
        };
        // On the ground with no intent to climb: level, controllers reset (no wind-up), and only
        // the demand's vertical part: the legs keep the vehicle level, and autopilots zero the
        // horizontal thrust on ground contact. Its horizontal part, pushed into the thrust, made
        // a vehicle sliding in wind speed up as its position loop chased it. Landing: idle.
        let resting = on_ground && (landing || sp.thrust_n < self.mass * GRAVITY * 0.95);
        if resting {
            self.att.reset();
            self.pos.reset();
            self.climb_integral = 0.0;
        }
        let sp = if resting && landing {
            idle
        } else if resting {
            let vertical = (sp.attitude * V3::z()).z.max(0.0);
            AttitudeSetpoint {
                thrust_n: sp.thrust_n * vertical,
                ..idle
            }
        } else {
            sp
        };
        self.applied = sp;
        let inner = RigidState {
            attitude: est.attitude,
            ..*s
        };
        self.att.rotor_commands(&inner, &sp, dt)
    }

    fn max_tilt(&self) -> f64 {
        match self.cfg.personality {
            Personality::Px4 => self.params.value("MPC_TILTMAX_AIR").to_radians(),
            Personality::ArduPilot => (self.params.value("ANGLE_MAX") / 100.0).to_radians(),
        }
    }

    fn hold(&mut self, s: &RigidState, target: V3, dt: f64) -> AttitudeSetpoint {
        let v = self.pos.velocity_toward(s, &target);
        let a = self.pos.acceleration(s, &v, dt);
        acceleration_to_attitude(self.mass, &a, self.hold_yaw, self.max_tilt(), self.max_thrust)
    }

    /// Level attitude at `yaw` with thrust from a vertical-speed PI loop (ArduPilot climb-rate mode).
    fn climb_rate(&mut self, s: &RigidState, attitude: UnitQuaternion<f64>, climb: f64, dt: f64) -> AttitudeSetpoint {
        let err = climb - s.velocity.z;
        self.climb_integral = (self.climb_integral + err * dt).clamp(-5.0, 5.0);
        let acc = 4.0 * err + 2.0 * self.climb_integral;
        let tilt_cos = (s.attitude * V3::z()).z.max(0.5);
        let thrust = (self.mass * (GRAVITY + acc) / tilt_cos).clamp(0.0, self.max_thrust);
        AttitudeSetpoint {
            attitude,
            thrust_n: thrust,
            rates_ff: V3::zeros(),
        }
    }

    /// Within 0.3 m of home horizontally (where a return descends).
    pub(super) fn over_home(&self, s: &RigidState) -> bool {
        s.position.x.hypot(s.position.y) < 0.3
    }

    /// Descend at the landing speed over `target`'s horizontal position.
    fn descend(&mut self, s: &RigidState, target: V3, dt: f64) -> AttitudeSetpoint {
        let speed = match self.cfg.personality {
            Personality::Px4 => self.params.value("MPC_LAND_SPEED"),
            Personality::ArduPilot => self.params.value("LAND_SPEED") / 100.0,
        };
        let mut v = self.pos.velocity_toward(s, &target);
        v.z = -speed;
        let a = self.pos.acceleration(s, &v, dt);
        acceleration_to_attitude(self.mass, &a, self.hold_yaw, self.max_tilt(), self.max_thrust)
    }

    fn setpoint_for_mode(&mut self, t: f64, s: &RigidState, dt: f64) -> AttitudeSetpoint {
        match self.mode {
            Mode::Offboard => match (self.setpoint, self.position_sp) {
                (Some(sp), _) => sp.to_inner(s, self.thrust_from_normalised(sp.thrust)),
                (None, Some(p)) => {
                    // PX4's position control: P on position plus the velocity feed-forward, PI
                    // on velocity plus the acceleration feed-forward.
                    let v = self.pos.velocity_toward(s, &p.position) + p.velocity;
                    let a = self.pos.acceleration(s, &v, dt) + p.acceleration;
                    let yaw = p.yaw.unwrap_or(self.hold_yaw);
                    acceleration_to_attitude(self.mass, &a, yaw, self.max_tilt(), self.max_thrust)
                }
                (None, None) => self.hold(s, self.hold_target, dt),
            },
            Mode::Guided | Mode::GuidedNoGps => {
                let level = UnitQuaternion::from_euler_angles(0.0, 0.0, self.hold_yaw);
                match self.setpoint {
                    Some(sp) if !self.guided_timed_out => {
                        let thrust_mode =
                            self.params.value("GUID_OPTIONS") as u32 & ardupilot::GUID_OPTIONS_THRUST_AS_THRUST != 0;
                        if thrust_mode {
                            sp.to_inner(s, self.thrust_from_normalised(sp.thrust))
                        } else {
                            // Thrust is a climb-rate command: 0.5 holds, 1 climbs at WPNAV_SPEED_UP, 0 sinks at WPNAV_SPEED_DN.
                            let climb = if sp.thrust >= 0.5 {
                                (sp.thrust - 0.5) * 2.0 * self.params.value("WPNAV_SPEED_UP") / 100.0
                            } else {
                                (sp.thrust - 0.5) * 2.0 * self.params.value("WPNAV_SPEED_DN") / 100.0
                            };
                            let mut inner = self.climb_rate(s, sp.attitude.unwrap_or(s.attitude), climb, dt);
                            inner.rates_ff = sp.rates.unwrap_or_else(V3::zeros);
                            inner
                        }
                    }
                    _ if self.mode == Mode::Guided => self.hold(s, self.hold_target, dt),
                    _ => self.climb_rate(s, level, 0.0, dt),
                }
            }
            Mode::Hold | Mode::Position | Mode::Brake | Mode::Takeoff => self.hold(s, self.hold_target, dt),
            // PX4's Return lands at home without leaving the mode ("RTL: land at destination").
            Mode::Rtl if self.over_home(s) => {
                let above_home = V3::new(0.0, 0.0, s.position.z);
                self.descend(s, above_home, dt)
            }
            Mode::Rtl => {
                let home = V3::new(0.0, 0.0, s.position.z.max(3.0));
                if self.cfg.personality == Personality::ArduPilot && self.over_home(s) {
                    self.set_mode(t, Mode::Land, s);
                }
                self.hold(s, home, dt)
            }
            Mode::Land => self.descend(s, self.hold_target, dt),
            Mode::Manual => AttitudeSetpoint {
                attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_of(&s.attitude)),
                thrust_n: self.thrust_from_normalised(0.0),
                rates_ff: V3::zeros(),
            },
        }
    }
}
