//! State conditioning before the observer and the controller: the autopilot's velocity,
//! corrected by the velocity its own position shows.
//!
//! An EKF's velocity carries a slow error of its own (PX4 SIH: 0.15 m/s, correlated over ~3 s,
//! docs/maths.md §10), and the observer reads it twice: in the drag it models, one to one as
//! wind, and in the momentum m v, whose drift it takes for a force. The reported position drifts
//! too (0.10 m over ~4 s), but it is smooth: differentiated sample to sample it is off by
//! 0.06-0.08 m/s horizontally, against 0.18-0.23 for the EKF's velocity, and by ~0.05 m/s once
//! low-passed over 0.5 s (measured on PX4 SIH, `tests/real_px4_estimate.rs`, §10). What position
//! differentiation lacks is the short term: a millimetre of noise over a 20 ms sample is
//! 0.05 m/s, and a link's stamps are whole milliseconds. So the EKF velocity keeps the short term
//! and the position the long: the EKF's bias b = v_ekf - dp/dt is low-passed over `tau_s`, and `v = v_ekf - b̂`.
//! With exact telemetry both agree and b̂ stays at zero (to the trapezoid's error in a changing
//! acceleration).
//!
//! Each new position sample (a new `position_t`) updates b̂ once, whatever the attitude rate;
//! the difference uses the mean of the two EKF velocities, which is exact in constant
//! acceleration. Pure: values in, values out.

use super::state::VehicleState;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// A gap between position samples longer than this (s) restarts the correction: a difference
/// over it says nothing about the bias of today.
const MAX_GAP_S: f64 = 0.5;
/// An innovation this far from the bias (m/s) is a jump of the position, not a velocity: an EKF
/// reset (a GNSS glitch, a new origin) moves the position by metres in one sample. It is skipped
/// and the difference restarts from the new position. The position's own noise makes under
/// 0.1 m/s per sample on PX4 (0.3 m/s for 2 mm of white noise over 20 ms), so a real sample is
/// well inside.
const MAX_INNOVATION_M_S: f64 = 2.0;
/// The correction never exceeds this (m/s): an EKF off by more is not flying, and a wrong
/// correction must stay small.
const MAX_BIAS_M_S: f64 = 1.0;

/// The correction of the EKF's velocity by its position.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityConditioner {
    /// Low-pass time constant of the bias (s); 0 = off: the EKF's velocity is used as it is.
    tau_s: f64,
    /// The previous position sample: its stamp (s), position (m) and EKF velocity (m/s).
    last: Option<(f64, V3, V3)>,
    /// The EKF velocity's bias estimate (m/s).
    bias: V3,
}

impl VelocityConditioner {
    pub fn new(tau_s: f64) -> Self {
        VelocityConditioner {
            tau_s: tau_s.max(0.0),
            last: None,
            bias: V3::zeros(),
        }
    }

    /// The bias now removed from the EKF's velocity (m/s).
    pub fn bias(&self) -> V3 {
        self.bias
    }

    /// The state with its velocity corrected, and its position re-extrapolated with it.
    pub fn condition(&mut self, s: &VehicleState) -> VehicleState {
        if self.tau_s <= 0.0 {
            return *s;
        }
        // The position as it was sampled: the assembler extrapolated it to the attitude's time
        // with the EKF's velocity.
        let lead = s.t - s.position_t;
        let p = s.position - s.velocity * lead;
        match self.last {
            Some((t0, _, _)) if s.position_t <= t0 => {}
            Some((t0, p0, v0)) if s.position_t - t0 <= MAX_GAP_S => {
                let dt = s.position_t - t0;
                let innovation = (v0 + s.velocity) * 0.5 - (p - p0) / dt;
                if (innovation - self.bias).norm() <= MAX_INNOVATION_M_S {
                    self.bias += (innovation - self.bias) * (dt / (self.tau_s + dt));
                    self.bias = self.bias.cap_magnitude(MAX_BIAS_M_S);
                }
                self.last = Some((s.position_t, p, s.velocity));
            }
            _ => {
                self.bias = V3::zeros();
                self.last = Some((s.position_t, p, s.velocity));
            }
        }
        let velocity = s.velocity - self.bias;
        VehicleState {
            position: p + velocity * lead,
            velocity,
            ..*s
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn sample(t: f64, p: V3, v: V3) -> VehicleState {
        VehicleState {
            t,
            position_t: t,
            position: p,
            velocity: v,
            attitude: UnitQuaternion::identity(),
            body_rates: V3::zeros(),
        }
    }

    #[test]
    fn exact_telemetry_passes_through_in_constant_acceleration() {
        let mut c = VelocityConditioner::new(0.5);
        let a = V3::new(2.0, -1.0, 0.5);
        for k in 0..200 {
            let t = f64::from(k) * 0.02;
            let s = sample(t, a * (0.5 * t * t), a * t);
            let out = c.condition(&s);
            assert!(
                (out.velocity - s.velocity).norm() < 1e-9,
                "{k}: {}",
                out.velocity - s.velocity
            );
        }
    }

    #[test]
    fn a_biased_ekf_velocity_is_corrected_by_the_position_and_noise_stays_small() {
        // Hovering still; the EKF says 0.15 m/s north; the position has 2 mm of white noise.
        let mut c = VelocityConditioner::new(0.5);
        let mut rng = 0x2545_f491_4f6c_dd1d_u64;
        let mut noise = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng as f64 / u64::MAX as f64 - 0.5) * 2.0 * 0.002 * 3f64.sqrt()
        };
        let bias = V3::new(0.15, 0.0, 0.0);
        let mut worst: f64 = 0.0;
        for k in 0..500 {
            let t = f64::from(k) * 0.02;
            let p = V3::new(noise(), noise(), noise());
            let out = c.condition(&sample(t, p, bias));
            if t > 3.0 {
                worst = worst.max(out.velocity.norm());
            }
        }
        // Six time constants in: the bias is gone; what is left is the position's noise through
        // the 0.5 s filter (0.28 m/s per 20 ms sample, x sqrt(0.02 / 1.0) = 0.04 m/s peak-ish).
        assert!(worst < 0.06, "worst {worst} m/s");
        assert!((c.bias() - bias).norm() < 0.03, "{}", c.bias());
    }

    #[test]
    fn repeated_samples_gaps_and_off_are_handled() {
        let mut c = VelocityConditioner::new(0.5);
        let v = V3::new(0.2, 0.0, 0.0);
        for k in 0..100 {
            c.condition(&sample(f64::from(k) * 0.02, V3::zeros(), v));
        }
        let b = c.bias();
        assert!(b.x > 0.15, "{b}");
        // The same position sample seen at a later attitude time: no update, the position
        // re-extrapolated with the corrected velocity.
        let mut s = sample(1.98, V3::zeros(), v);
        s.t = 1.99;
        s.position = v * 0.01;
        let out = c.condition(&s);
        assert_eq!(c.bias(), b);
        assert!((out.position - (v - b) * 0.01).norm() < 1e-12);
        // A position reset (1 m in one sample) is not taken for a velocity.
        c.condition(&sample(2.0, V3::new(1.0, 0.0, 0.0), v));
        assert_eq!(c.bias(), b);
        let out = c.condition(&sample(2.02, V3::new(1.0, 0.0, 0.0) + v * 0.02, v));
        assert!((out.velocity - v).norm() < 0.2, "{}", out.velocity);
        // A gap of a second restarts it.
        c.condition(&sample(3.0, V3::zeros(), v));
        assert_eq!(c.bias(), V3::zeros());
        let mut off = VelocityConditioner::new(0.0);
        let s = sample(0.0, V3::zeros(), v);
        assert_eq!(off.condition(&s), s);
    }
}
