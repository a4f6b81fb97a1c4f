//! The geofence (`[safety]` in the companion's configuration): a cylinder around the takeoff
//! point, from a floor to a ceiling. A mission that leaves it is refused before anything is sent;
//! a measured position outside it in flight hands the vehicle back to the autopilot. Pure: the
//! fly loop asks, this answers. Positions are local NED relative to the takeoff point.

use super::mission::Mission;
use super::route::Route;
use crate::config::SafetySettings;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// How far above the floor the climb must get before the floor is enforced in flight (m).
pub const FLOOR_MARGIN_M: f64 = 0.3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geofence {
    pub max_distance_m: f64,
    pub max_altitude_m: f64,
    pub min_altitude_m: f64,
}

impl Geofence {
    pub fn new(s: &SafetySettings) -> Self {
        Geofence {
            max_distance_m: s.fence_max_distance_m,
            max_altitude_m: s.fence_max_altitude_m,
            min_altitude_m: s.fence_min_altitude_m,
        }
    }

    /// Before takeoff: every waypoint (and the takeoff altitude) between floor and ceiling, and
    /// the whole reference the mission will fly (planned legs included) inside the cylinder and
    /// under the ceiling. Err names the first point that is not, in the mission's own terms.
    pub fn check_mission(&self, mission: &Mission, route: Option<&Route>) -> Result<(), String> {
        let floor = |what: String, alt: f64| -> Result<(), String> {
            if alt < self.min_altitude_m {
                return Err(format!(
                    "geofence: {what} at {alt:.1} m altitude is below safety.fence_min_altitude_m = {:.1} m",
                    self.min_altitude_m
                ));
            }
            Ok(())
        };
        floor("the takeoff".into(), mission.takeoff_altitude_m)?;
        for (i, w) in mission.waypoints.iter().enumerate() {
            floor(format!("waypoint {}", i + 1), w.alt_m)?;
        }
        let (tr, _) = match route {
            Some(r) => {
                let (tr, takeoff, _) = r.flight(mission, V3::zeros(), 0.0);
                (tr, takeoff)
            }
            None => mission.flight(V3::zeros(), 0.0),
        };
        let n = (tr.duration() / 0.1).ceil() as usize;
        for k in 0..=n {
            let t = k as f64 * 0.1;
            if let Some(why) = self.outside(&tr.sample(t).position, false) {
                return Err(format!(
                    "the mission leaves the geofence {t:.1} s into its reference: {why}"
                ));
            }
        }
        Ok(())
    }

    /// In flight: why `p` is outside, or None. The floor is checked only when `with_floor`
    /// (after the takeoff climbed past it, until the landing).
    pub fn outside(&self, p: &V3, with_floor: bool) -> Option<String> {
        let distance = p.xy().norm();
        let altitude = -p.z;
        if distance > self.max_distance_m {
            Some(format!(
                "{distance:.2} m from the takeoff point > safety.fence_max_distance_m = {:.1} m",
                self.max_distance_m
            ))
        } else if altitude > self.max_altitude_m {
            Some(format!(
                "{altitude:.1} m altitude > safety.fence_max_altitude_m = {:.1} m",
                self.max_altitude_m
            ))
        } else if with_floor && altitude < self.min_altitude_m {
            Some(format!(
                "{altitude:.1} m altitude < safety.fence_min_altitude_m = {:.1} m",
                self.min_altitude_m
            ))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fence() -> Geofence {
        Geofence::new(&SafetySettings {
            fence_max_distance_m: 10.0,
            fence_max_altitude_m: 5.0,
            fence_min_altitude_m: 1.0,
            ..Default::default()
        })
    }

    #[test]
    fn the_default_mission_fits_and_a_far_or_high_one_is_refused() {
        let f = fence();
        let m = Mission::default_mission();
        assert_eq!(f.check_mission(&m, None), Ok(()));
        let mut far = m.clone();
        far.waypoints[1].east_m = 4000.0;
        let e = f.check_mission(&far, None).unwrap_err();
        assert!(e.contains("fence_max_distance_m = 10.0"), "{e}");
        let mut high = m.clone();
        high.waypoints[0].alt_m = 500.0;
        let e = f.check_mission(&high, None).unwrap_err();
        assert!(e.contains("fence_max_altitude_m"), "{e}");
        let mut low = m;
        low.waypoints[2].alt_m = 0.5;
        let e = f.check_mission(&low, None).unwrap_err();
        assert!(e.starts_with("geofence: waypoint 3 at 0.5 m"), "{e}");
    }

    #[test]
    fn in_flight_the_floor_counts_only_when_asked() {
        let f = fence();
        assert_eq!(f.outside(&V3::new(3.0, 4.0, -2.0), true), None);
        assert!(f.outside(&V3::new(8.0, 6.1, -2.0), false).is_some());
        assert!(f.outside(&V3::new(0.0, 0.0, -5.5), false).is_some());
        assert_eq!(f.outside(&V3::new(0.0, 0.0, -0.2), false), None);
        assert!(f.outside(&V3::new(0.0, 0.0, -0.2), true).is_some());
    }
}
