//! Reference trajectories: rest-to-rest minimum-jerk segments between points, and holds.
//! A minimum-jerk segment of length d and duration T peaks at 1.875 d/T and 5.77 d/T^2, so T is
//! the smallest duration that keeps both under the limits.

use crate::control::Reference;
use nalgebra::Vector3;

type V3 = Vector3<f64>;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    start: V3,
    end: V3,
    t0: f64,
    duration: f64,
}

/// A sequence of segments and holds, sampled by time since its start.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    segments: Vec<Segment>,
    yaw: f64,
    end_time: f64,
}

/// Duration of a rest-to-rest minimum-jerk move of `d` metres under speed and acceleration limits.
pub fn min_jerk_duration(d: f64, v_max: f64, a_max: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    (1.875 * d / v_max).max((5.7735 * d / a_max).sqrt())
}

impl Trajectory {
    /// Start at rest at `start`, heading `yaw` (rad from north).
    pub fn new(start: V3, yaw: f64) -> Self {
        Trajectory {
            segments: vec![Segment {
                start,
                end: start,
                t0: 0.0,
                duration: 0.0,
            }],
            yaw,
            end_time: 0.0,
        }
    }

    fn last_point(&self) -> V3 {
        self.segments.last().map(|s| s.end).unwrap_or_else(V3::zeros)
    }

    /// Move to `to` with a minimum-jerk profile.
    pub fn move_to(&mut self, to: V3, v_max: f64, a_max: f64) -> &mut Self {
        let from = self.last_point();
        let duration = min_jerk_duration((to - from).norm(), v_max, a_max);
        self.segments.push(Segment {
            start: from,
            end: to,
            t0: self.end_time,
            duration,
        });
        self.end_time += duration;
        self
    }

    /// Stay where the last segment ended for `seconds`.
    pub fn hold(&mut self, seconds: f64) -> &mut Self {
        let p = self.last_point();
        self.segments.push(Segment {
            start: p,
            end: p,
            t0: self.end_time,
            duration: seconds.max(0.0),
        });
        self.end_time += seconds.max(0.0);
        self
    }

    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.end_time
    }

    /// The reference at time `t` (s since the start); held at the end point after the end.
    pub fn sample(&self, t: f64) -> Reference {
        let seg = self
            .segments
            .iter()
            .rev()
            .find(|s| t >= s.t0)
            .unwrap_or(&self.segments[0]);
        let (position, velocity, acceleration) = if seg.duration <= 0.0 || t >= seg.t0 + seg.duration {
            (seg.end, V3::zeros(), V3::zeros())
        } else {
            let tau = (t - seg.t0) / seg.duration;
            let d = seg.end - seg.start;
            let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / seg.duration;
            let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (seg.duration * seg.duration);
            (seg.start + d * s, d * ds, d * dds)
        };
        Reference {
            position,
            velocity,
            acceleration,
            yaw: self.yaw,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn respects_limits_and_reaches_the_end() {
        let mut tr = Trajectory::new(V3::zeros(), 0.0);
        tr.move_to(V3::new(4.0, 0.0, -2.0), 1.0, 1.0).hold(2.0);
        let mut vmax: f64 = 0.0;
        let mut amax: f64 = 0.0;
        let n = 10_000;
        for k in 0..=n {
            let r = tr.sample(tr.duration() * k as f64 / n as f64);
            vmax = vmax.max(r.velocity.norm());
            amax = amax.max(r.acceleration.norm());
        }
        assert!(vmax <= 1.0 + 1e-3 && amax <= 1.0 + 1e-3, "v {vmax} a {amax}");
        let end = tr.sample(1e9);
        assert!((end.position - V3::new(4.0, 0.0, -2.0)).norm() < 1e-12 && end.velocity.norm() == 0.0);
        // Velocity is the derivative of position.
        let (t, h) = (3.0, 1e-5);
        let fd = (tr.sample(t + h).position - tr.sample(t - h).position) / (2.0 * h);
        assert!((fd - tr.sample(t).velocity).norm() < 1e-6);
    }
}
