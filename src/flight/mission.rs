//! Missions from `config/missions/*.toml`: takeoff, hover, waypoints with holds, landing.
//! Waypoints are relative to the takeoff point: metres north and east of it, altitude above it.

use crate::control::trajectory::Trajectory;
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::Path;
use wind_common::config_file::{ConfigError, check_range, load_with, parse_toml};

/// A mission file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Mission {
    /// Climb to this height above the takeoff point first (m).
    pub takeoff_altitude_m: f64,
    /// Hover there this long before the waypoints (s).
    pub hover_s: f64,
    /// Cruise speed limit between waypoints (m/s).
    pub speed_m_s: f64,
    /// Acceleration limit of the reference (m/s^2).
    #[serde(default = "default_accel")]
    pub accel_m_s2: f64,
    /// Descent speed at the end (m/s).
    #[serde(default = "default_land_speed")]
    pub land_speed_m_s: f64,
    /// Land after the last waypoint.
    #[serde(default = "default_true")]
    pub land: bool,
    #[serde(default, rename = "waypoint")]
    pub waypoints: Vec<Waypoint>,
}

/// One waypoint.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    pub north_m: f64,
    pub east_m: f64,
    /// Height above the takeoff point (m).
    pub alt_m: f64,
    /// Time to stay there (s).
    #[serde(default)]
    pub hold_s: f64,
}

fn default_accel() -> f64 {
    1.0
}
fn default_land_speed() -> f64 {
    0.5
}
fn default_true() -> bool {
    true
}

const DEFAULT_MISSION: &str = include_str!("../../config/missions/default.toml");

impl Mission {
    /// The bundled default: takeoff to 2 m, hover 10 s, a square of four waypoints, land.
    pub fn default_mission() -> Self {
        Self::from_toml("config/missions/default.toml", DEFAULT_MISSION).expect("bundled mission is valid")
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        load_with(path, Self::from_toml)
    }

    pub fn from_toml(file: &str, text: &str) -> Result<Self, ConfigError> {
        let m: Mission = parse_toml(file, text)?;
        check_range(file, "takeoff_altitude_m", &[m.takeoff_altitude_m], 0.5, 500.0)?;
        check_range(file, "hover_s", &[m.hover_s], 0.0, 3600.0)?;
        check_range(file, "speed_m_s", &[m.speed_m_s], 0.05, 20.0)?;
        check_range(file, "accel_m_s2", &[m.accel_m_s2], 0.05, 10.0)?;
        check_range(file, "land_speed_m_s", &[m.land_speed_m_s], 0.1, 3.0)?;
        for (i, w) in m.waypoints.iter().enumerate() {
            check_range(file, &format!("waypoint[{i}].north_m"), &[w.north_m], -1e4, 1e4)?;
            check_range(file, &format!("waypoint[{i}].east_m"), &[w.east_m], -1e4, 1e4)?;
            check_range(file, &format!("waypoint[{i}].alt_m"), &[w.alt_m], 0.5, 500.0)?;
            check_range(file, &format!("waypoint[{i}].hold_s"), &[w.hold_s], 0.0, 3600.0)?;
        }
        Ok(m)
    }

    /// The flight part (takeoff, hover, waypoints) from `start` (NED) at heading `yaw`; the time
    /// at which the takeoff is over is returned too (tracking is judged after it).
    pub fn flight(&self, start: Vector3<f64>, yaw: f64) -> (Trajectory, f64) {
        let mut t = Trajectory::new(start, yaw);
        let climb_speed = self.speed_m_s.min(1.0);
        t.move_to(
            start - Vector3::new(0.0, 0.0, self.takeoff_altitude_m),
            climb_speed,
            self.accel_m_s2,
        );
        let takeoff_done = t.duration();
        t.hold(self.hover_s);
        for w in &self.waypoints {
            t.move_to(
                start + Vector3::new(w.north_m, w.east_m, -w.alt_m),
                self.speed_m_s,
                self.accel_m_s2,
            );
            t.hold(w.hold_s);
        }
        (t, takeoff_done)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_mission_is_takeoff_hover_square() {
        let m = Mission::default_mission();
        assert_eq!(m.takeoff_altitude_m, 2.0);
        assert_eq!(m.hover_s, 10.0);
        assert_eq!(m.waypoints.len(), 4);
        let (t, takeoff) = m.flight(Vector3::zeros(), 0.0);
        assert!(takeoff > 2.0 && t.duration() > takeoff + 10.0);
        let end = t.sample(t.duration() + 1.0).position;
        assert!(
            (end - Vector3::new(0.0, 0.0, -2.0)).norm() < 1e-9,
            "the square closes: {end}"
        );
    }

    #[test]
    fn bad_waypoint_is_named() {
        let text = DEFAULT_MISSION.replacen("alt_m = 2.0", "alt_m = -1.0", 1);
        let e = Mission::from_toml("m.toml", &text).unwrap_err().to_string();
        assert!(e.contains("waypoint[0].alt_m"), "{e}");
    }
}
