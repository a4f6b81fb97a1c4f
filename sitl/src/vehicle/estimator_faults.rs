//! Faults of the autopilot's estimator, injected on command (`wind-sitl --fault`), and what the
//! telemetry then reports, as a real EKF does:
//!
//! - `ekf-reset@T[:N,E]`: at T s the estimate's horizontal position steps by (N, E) m (default
//!   (1.5, 1.0)), as EKF2 or EKF3 do when they reset their position onto the GNSS, and the
//!   reset counter of ODOMETRY counts one more.
//! - `gps-glitch@T:D`: from T s for D s the GNSS is rejected. The flags say so (PX4's
//!   ESTIMATOR_STATUS GPS_GLITCH and its absolute position not valid; ArduPilot's
//!   EKF_STATUS_REPORT GPS_GLITCHING), and the estimate dead-reckons, drifting at
//!   `GLITCH_DRIFT_M_S`. At the end the estimator resets onto the GNSS: the drift steps back
//!   out and the reset counter counts one more.
//!
//! The offset is part of the estimate: the emulated autopilot's own position control flies on it
//! too, as a real one does.

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// The dead-reckoning drift during a GNSS glitch (ENU, m/s): 0.4 m/s toward north-east.
pub const GLITCH_DRIFT_M_S: [f64; 3] = [0.3, 0.3, 0.0];
/// An `ekf-reset` without a step given: 1.5 m north, 1 m east.
const DEFAULT_RESET_NE_M: [f64; 2] = [1.5, 1.0];

/// One fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorFault {
    /// At `at_s`, the estimate steps by `step_ne_m` (north, east; m).
    Reset { at_s: f64, step_ne_m: [f64; 2] },
    /// From `at_s` for `duration_s`, the GNSS is rejected.
    GpsGlitch { at_s: f64, duration_s: f64 },
}

impl EstimatorFault {
    /// `ekf-reset@20`, `ekf-reset@20:2,-1`, `gps-glitch@20:3`. Errors name the spec.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let bad = |why: &str| format!("--fault `{spec}`: {why} (ekf-reset@T[:N,E] or gps-glitch@T:D, s and m)");
        let (kind, rest) = spec.split_once('@').ok_or_else(|| bad("no @"))?;
        let (at, arg) = match rest.split_once(':') {
            Some((a, b)) => (a, Some(b)),
            None => (rest, None),
        };
        let num = |s: &str| s.trim().parse::<f64>().ok().filter(|x| x.is_finite());
        let at_s = num(at)
            .filter(|t| (0.0..=1e6).contains(t))
            .ok_or_else(|| bad("bad time"))?;
        match kind {
            "ekf-reset" => {
                let step_ne_m = match arg {
                    None => DEFAULT_RESET_NE_M,
                    Some(a) => {
                        let v: Vec<f64> = a.split(',').filter_map(num).collect();
                        match v.as_slice() {
                            [n, e] if n.abs() <= 1000.0 && e.abs() <= 1000.0 => [*n, *e],
                            _ => return Err(bad("bad step")),
                        }
                    }
                };
                Ok(EstimatorFault::Reset { at_s, step_ne_m })
            }
            "gps-glitch" => {
                let duration_s = arg
                    .and_then(num)
                    .filter(|d| *d > 0.0 && *d <= 600.0)
                    .ok_or_else(|| bad("bad duration"))?;
                Ok(EstimatorFault::GpsGlitch { at_s, duration_s })
            }
            _ => Err(bad("unknown fault")),
        }
    }
}

/// The faults' effect at an instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultState {
    /// Added to the estimate's position (ENU, m).
    pub offset_enu: V3,
    /// Resets so far (ODOMETRY's reset_counter).
    pub resets: u8,
    /// The GNSS is being rejected now.
    pub gps_glitch: bool,
}

/// The faults of a run; their effect is a function of the time alone.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimatorFaults(pub Vec<EstimatorFault>);

impl EstimatorFaults {
    pub fn at(&self, t: f64) -> FaultState {
        let mut s = FaultState::default();
        let drift = V3::from(GLITCH_DRIFT_M_S);
        for f in &self.0 {
            match *f {
                EstimatorFault::Reset { at_s, step_ne_m } if t >= at_s => {
                    // North, east -> ENU x east, y north.
                    s.offset_enu += V3::new(step_ne_m[1], step_ne_m[0], 0.0);
                    s.resets = s.resets.wrapping_add(1);
                }
                EstimatorFault::GpsGlitch { at_s, duration_s } if t >= at_s => {
                    if t < at_s + duration_s {
                        s.gps_glitch = true;
                        s.offset_enu += drift * (t - at_s);
                    } else {
                        s.resets = s.resets.wrapping_add(1);
                    }
                }
                _ => {}
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_name_themselves() {
        assert_eq!(
            EstimatorFault::parse("ekf-reset@20"),
            Ok(EstimatorFault::Reset {
                at_s: 20.0,
                step_ne_m: [1.5, 1.0]
            })
        );
        assert_eq!(
            EstimatorFault::parse("ekf-reset@5:2,-1"),
            Ok(EstimatorFault::Reset {
                at_s: 5.0,
                step_ne_m: [2.0, -1.0]
            })
        );
        assert_eq!(
            EstimatorFault::parse("gps-glitch@20:3"),
            Ok(EstimatorFault::GpsGlitch {
                at_s: 20.0,
                duration_s: 3.0
            })
        );
        for bad in [
            "ekf-reset",
            "gps-glitch@20",
            "gps-glitch@20:-1",
            "ekf-reset@x",
            "mag@3",
            "ekf-reset@1:1",
        ] {
            let e = EstimatorFault::parse(bad).unwrap_err();
            assert!(e.contains(bad) && !e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn a_reset_steps_once_and_a_glitch_drifts_then_steps_back() {
        let f = EstimatorFaults(vec![
            EstimatorFault::Reset {
                at_s: 10.0,
                step_ne_m: [2.0, 0.0],
            },
            EstimatorFault::GpsGlitch {
                at_s: 20.0,
                duration_s: 3.0,
            },
        ]);
        assert_eq!(f.at(9.99), FaultState::default());
        let after = f.at(10.0);
        assert_eq!(
            (after.offset_enu, after.resets, after.gps_glitch),
            (V3::new(0.0, 2.0, 0.0), 1, false)
        );
        let mid = f.at(22.0);
        assert!(mid.gps_glitch && mid.resets == 1);
        assert!((mid.offset_enu - V3::new(0.6, 2.6, 0.0)).norm() < 1e-12, "{mid:?}");
        let end = f.at(23.0);
        assert_eq!(
            (end.offset_enu, end.resets, end.gps_glitch),
            (V3::new(0.0, 2.0, 0.0), 2, false)
        );
    }
}
