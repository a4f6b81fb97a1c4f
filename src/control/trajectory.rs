//! Reference trajectories: rest-to-rest minimum-jerk segments between points, and holds.
//! A minimum-jerk segment of length d and duration T peaks at 1.875 d/T and 5.77 d/T^2, so T is
//! the smallest duration that keeps both under the limits.

use crate::control::Reference;
use nalgebra::Vector3;
use std::sync::Arc;

type V3 = Vector3<f64>;

#[derive(Debug, Clone, PartialEq)]
struct Segment {
    start: V3,
    end: V3,
    t0: f64,
    duration: f64,
    /// A planned segment: (p, v, a) every `step` seconds from t0, linearly interpolated; empty
    /// for a minimum-jerk move or a hold.
    samples: Arc<[(V3, V3, V3)]>,
    step: f64,
}

impl Segment {
    fn min_jerk(start: V3, end: V3, t0: f64, duration: f64) -> Self {
        Segment {
            start,
            end,
            t0,
            duration,
            samples: Arc::from(Vec::new()),
            step: 0.0,
        }
    }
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
            segments: vec![Segment::min_jerk(start, start, 0.0, 0.0)],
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
        self.segments.push(Segment::min_jerk(from, to, self.end_time, duration));
        self.end_time += duration;
        self
    }

    /// Stay where the last segment ended for `seconds`.
    pub fn hold(&mut self, seconds: f64) -> &mut Self {
        let p = self.last_point();
        self.segments
            .push(Segment::min_jerk(p, p, self.end_time, seconds.max(0.0)));
        self.end_time += seconds.max(0.0);
        self
    }

    /// Total duration (s).
    /// Follow planned (p, v, a) samples, `step` seconds apart; the first is where the trajectory
    /// is now (a planner starts from the reference state, so the joint is continuous).
    pub fn follow(&mut self, samples: &[(V3, V3, V3)], step: f64) -> &mut Self {
        if samples.len() < 2 || !(step.is_finite() && step > 0.0) {
            return self;
        }
        let duration = step * (samples.len() - 1) as f64;
        self.segments.push(Segment {
            start: samples[0].0,
            end: samples[samples.len() - 1].0,
            t0: self.end_time,
            duration,
            samples: Arc::from(samples.to_vec()),
            step,
        });
        self.end_time += duration;
        self
    }

    /// The same trajectory up to time `t` and no further: a segment running at `t` ends there (a
    /// planned one at its last sample before `t`, a hold shortened). Minimum-jerk moves are kept
    /// whole, since they cannot stop half-way.
    pub fn truncated(&self, t: f64) -> Trajectory {
        let mut out = Trajectory {
            segments: Vec::new(),
            yaw: self.yaw,
            end_time: 0.0,
        };
        for seg in &self.segments {
            if seg.t0 >= t && !out.segments.is_empty() {
                break;
            }
            let mut seg = seg.clone();
            if seg.t0 + seg.duration > t {
                if !seg.samples.is_empty() {
                    let keep = (((t - seg.t0) / seg.step + 1e-9).floor().max(0.0) as usize + 1).min(seg.samples.len());
                    seg.samples = Arc::from(seg.samples[..keep].to_vec());
                    seg.duration = seg.step * (keep - 1) as f64;
                    seg.end = seg.samples[keep - 1].0;
                } else if seg.start == seg.end {
                    seg.duration = (t - seg.t0).max(0.0);
                }
            }
            out.end_time = seg.t0 + seg.duration;
            out.segments.push(seg);
        }
        out
    }

    pub fn duration(&self) -> f64 {
        self.end_time
    }

    /// The reference at time `t` (s since the start); held at the end point after the end.
    pub fn sample(&self, t: f64) -> Reference {
        let seg = self.segments.iter().rev().find(|s| t >= s.t0).or(self.segments.first());
        let Some(seg) = seg else {
            return Reference {
                yaw: self.yaw,
                ..Reference::default()
            };
        };
        let (position, velocity, acceleration) = if seg.duration <= 0.0 || t >= seg.t0 + seg.duration {
            match seg.samples.last() {
                Some(&(p, v, a)) if t < seg.t0 + seg.duration + 1e-9 => (p, v, a),
                _ => (seg.end, V3::zeros(), V3::zeros()),
            }
        } else if !seg.samples.is_empty() {
            let x = (t - seg.t0) / seg.step;
            let i = (x.floor() as usize).min(seg.samples.len() - 2);
            let f = (x - i as f64).clamp(0.0, 1.0);
            let ((p0, v0, a0), (p1, v1, a1)) = (seg.samples[i], seg.samples[i + 1]);
            (p0 + (p1 - p0) * f, v0 + (v1 - v0) * f, a0 + (a1 - a0) * f)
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
    fn a_planned_segment_is_followed_and_cut() {
        let step = 0.01;
        // 1 m at a constant 0.5 m/s north, after a 1 s hold.
        let samples: Vec<(V3, V3, V3)> = (0..=200)
            .map(|k| {
                (
                    V3::new(0.5 * step * k as f64, 0.0, -2.0),
                    V3::new(0.5, 0.0, 0.0),
                    V3::zeros(),
                )
            })
            .collect();
        let mut tr = Trajectory::new(V3::new(0.0, 0.0, -2.0), 0.0);
        tr.hold(1.0).follow(&samples, step).hold(1.0);
        assert!((tr.duration() - 4.0).abs() < 1e-9);
        let r = tr.sample(2.005);
        assert!(
            (r.position.x - 0.5025).abs() < 1e-9 && (r.velocity.x - 0.5).abs() < 1e-12,
            "{r:?}"
        );
        assert!((tr.sample(3.5).position.x - 1.0).abs() < 1e-9);
        let cut = tr.truncated(2.0);
        assert!((cut.duration() - 2.0).abs() < 1e-9, "{}", cut.duration());
        assert!((cut.sample(2.0).position.x - 0.5).abs() < 1e-9);
    }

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
