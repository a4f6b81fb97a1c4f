//! Receding horizon (docs/maths.md §7): a chain of local plans whose terminal velocity is free except at
//! the final goal, so a tailwind shortens the flight. Also the bench scenario.

use super::bspline::{Sample, polyline_length, split_polyline};
use super::config::BackendConfig;
use super::optimise::{Plan, PlanRequest, SolveStats, TerminalCondition, evaluate, plan, prepare};
use super::{Clearance, PlanError, Wind, invalid};
use nalgebra::Vector3;

/// Receding-horizon settings (docs/maths.md §7).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct RecedingConfig {
    /// Length of one local plan along the path, m (EGO planning horizon 7.5 m).
    pub horizon_m: f64,
    /// Upper bound on the number of horizons.
    pub max_segments: usize,
    /// Share of the net braking deceleration (a_max against the wind, see `stopping_speed`) a
    /// horizon's end speed counts on, in (0, 1]: braking at this share still stops by the goal.
    /// Below 1 because a uniform B-spline cannot brake bang-bang (0.8 left the 6 m/s tailwind
    /// chain of r5 soft-infeasible; 0.6 keeps every row within 12 % of the time-optimal bound).
    pub brake_fraction: f64,
}

impl Default for RecedingConfig {
    fn default() -> Self {
        RecedingConfig {
            horizon_m: 7.5,
            max_segments: 64,
            brake_fraction: 0.6,
        }
    }
}

/// Fly the path as a chain of local plans: every horizon but the last ends with a free velocity
/// (so a tailwind is used to go faster); the last uses `req.terminal`. Each horizon starts from
/// the previous end state (p, v, a), so the chain is C². The path is cut into equal pieces no
/// longer than `horizon_m` (no tiny last piece). Executes every horizon fully (offline model).
///
/// When the chain must end at rest, a free end is capped at the speed from which the rest of the
/// route can still stop (`stopping_speed`): without the cap a greedy horizon arrives too fast for
/// the last one, which then cannot brake within a_max (in a tailwind, where braking fights the
/// wind, the whole chain turned soft-infeasible and twice as slow).
pub fn plan_receding(
    req: &PlanRequest,
    cfg: &BackendConfig,
    rh: &RecedingConfig,
    map: &dyn Clearance,
) -> Result<Plan, PlanError> {
    prepare(req, cfg)?; // validates everything once
    if !(rh.horizon_m.is_finite() && rh.horizon_m > 0.0) {
        return invalid(format!("horizon_m must be finite and > 0, got {}", rh.horizon_m));
    }
    if !(rh.brake_fraction > 0.0 && rh.brake_fraction <= 1.0) {
        return invalid(format!("brake_fraction must be in (0, 1], got {}", rh.brake_fraction));
    }
    let mut path = req.path.clone();
    path[0] = req.start.p;
    let pieces = (polyline_length(&path) / rh.horizon_m).ceil().max(1.0);
    if pieces.is_nan() || pieces > rh.max_segments as f64 {
        return invalid(format!("{pieces} horizons needed, max_segments is {}", rh.max_segments));
    }
    let piece_len = polyline_length(&path) / pieces;
    let (mut rest, mut start, mut yaw) = (path, req.start, req.initial_yaw);
    let (mut segments, mut samples, mut stats, mut excess) = (vec![], vec![], SolveStats::default(), 0.0f64);
    for k in 0..pieces as usize {
        let last = k + 1 == pieces as usize;
        let (local, tail) = if last {
            (rest.clone(), vec![])
        } else {
            split_polyline(&rest, piece_len)
        };
        let terminal = match req.terminal {
            _ if last => req.terminal,
            TerminalCondition::Free => TerminalCondition::Free,
            // Rest (what flights ask for), or a given end state, which is capped as if it were a
            // stop: conservative.
            _ => TerminalCondition::FreeBelow(stopping_speed(&tail, cfg.a_max, rh.brake_fraction, &req.wind)),
        };
        let sub = PlanRequest {
            path: local,
            start,
            terminal,
            time: req.time,
            wind: req.wind,
            initial_yaw: yaw,
        };
        let p = plan(&sub, cfg, map).map_err(|e| match e {
            PlanError::Solver(m) => PlanError::Solver(format!("horizon {k}: {m}")),
            other => other,
        })?;
        stats.add(&p.stats);
        excess = excess.max(p.max_excess);
        let t_off = samples.last().map_or(0.0, |s: &Sample| s.t);
        let skip = usize::from(!samples.is_empty()); // the joint sample is shared
        samples.extend(p.samples.iter().skip(skip).map(|s| Sample { t: s.t + t_off, ..*s }));
        yaw = samples.last().map_or(yaw, |s| s.yaw);
        let seg = p
            .segments
            .into_iter()
            .next()
            .ok_or_else(|| PlanError::Solver("empty plan".into()))?;
        start = seg.end_state();
        segments.push(seg);
        rest = tail;
    }
    let mut out = evaluate(segments, samples, &req.wind, cfg, map, excess)?;
    out.stats = stats;
    Ok(out)
}

/// Fastest speed from which braking with thrust acceleration `a_max` stops within the length of
/// `route`, against the wind wherever on it the wind is worst: its push along a segment
/// (`wind.acc·d`, which braking must overcome) and across it (which takes thrust off the budget:
/// `√(a_max² − cross²)` is left). Along-track motion obeys `dv/dt = −f·(c + k·v)`, c the worst net
/// deceleration at rest, k the self-drag (the airspeed's drag helps to brake) and f the share
/// `fraction` kept as a reserve, so the stopping distance from v is
/// `(v/k − (c/k²)·ln(1 + k·v/c))/f` (`v²/2fc` without drag), inverted by bisection. 0 if the wind
/// is too strong to stop against at all.
pub fn stopping_speed(route: &[Vector3<f64>], a_max: f64, fraction: f64, wind: &Wind) -> f64 {
    let length = polyline_length(route);
    let mut c = f64::INFINITY;
    for w in route.windows(2) {
        let seg = w[1] - w[0];
        let len = seg.norm();
        if len < 1e-9 {
            continue;
        }
        let d = seg / len;
        let along = wind.acc.dot(&d);
        let cross = (wind.acc - d * along).norm();
        c = c.min((a_max * a_max - cross * cross).max(0.0).sqrt() - along);
    }
    if !c.is_finite() || c <= 1e-9 || length.is_nan() || length <= 0.0 {
        return 0.0;
    }
    let k = wind.self_drag_per_mass.max(0.0);
    let distance = |v: f64| {
        let d = if k * v < 1e-6 * c {
            v * v / (2.0 * c)
        } else {
            v / k - c / (k * k) * (k * v / c).ln_1p()
        };
        d / fraction
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    while distance(hi) < length && hi < 1e4 {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if distance(mid) <= length {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The time-optimal rest-to-rest flight along a straight line of `length` m in a wind along it
/// (`v_w` m/s, `k` = A/m the linear rotor drag, so the wind's push is `k·(v_w − v)`) with the
/// thrust-produced acceleration at most `a_max`: full thrust forward, then full thrust back, one
/// switch (Pontryagin; no speed limit). A lower bound on any plan's duration, and the physics of
/// Table R5 with a stop at the goal: braking against a tailwind leaves only `a_max − k·v_w`
/// at low speed. None if that is ≤ 0 (the vehicle cannot stop at all).
pub fn rest_to_rest_min_time(length: f64, a_max: f64, k: f64, v_w: f64) -> Option<f64> {
    let (push, brake) = (a_max + k * v_w, a_max - k * v_w);
    if !(length > 0.0 && brake > 0.0 && push > 0.0 && k > 0.0 && length.is_finite()) {
        return None;
    }
    // Speeding up: dv/dt = push − k·v; slowing down: dv/dt = −(brake + k·v).
    let x_up = |v: f64| -v / k - push / (k * k) * (-k * v / push).ln_1p();
    let x_down = |v: f64| v / k - brake / (k * k) * (k * v / brake).ln_1p();
    let (mut lo, mut hi) = (0.0, push / k * (1.0 - 1e-12));
    if x_up(hi) + x_down(hi) < length {
        return None; // only with a cruise phase at the drag-limited speed: not modelled
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if x_up(mid) + x_down(mid) < length {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let v = 0.5 * (lo + hi);
    Some(-(-k * v / push).ln_1p() / k + (k * v / brake).ln_1p() / k)
}

/// The fastest timing of a plan's own path (`samples`, its horizontal part) from rest to rest
/// in the wind `wind` (m/s), with the wind's push `k·(w − v)` and the thrust-produced
/// acceleration at most `a_max` at every sample: the same geometry flown on a time-optimal
/// speed profile (forward pass at full thrust, backward pass at full braking, the speed at each
/// sample capped where the turn's centripetal demand and the cross wind use up `a_max`). On a
/// straight line it is [`rest_to_rest_min_time`]. A plan's duration over it is what its time
/// allocation (one knot span for the whole spline) costs on the path it chose. None if some
/// sample cannot be passed at any speed, or the vehicle cannot stop at the end.
pub fn timed_path_min_time(samples: &[Sample], a_max: f64, k: f64, wind: &Vector3<f64>) -> Option<f64> {
    if !(a_max > 0.0 && k > 0.0 && a_max.is_finite() && k.is_finite()) || samples.len() < 2 {
        return None;
    }
    let w = wind.xy();
    // Per step between samples: length h, unit tangent, and the curvature vector (1/m) of the
    // plan at its start (zero where the plan barely moves: no direction to curve from).
    let mut steps = vec![];
    for pair in samples.windows(2) {
        let d = (pair[1].p - pair[0].p).xy();
        let h = d.norm();
        if !h.is_finite() {
            return None;
        }
        if h < 1e-9 {
            continue;
        }
        let t = d / h;
        let (v, acc) = (pair[0].v.xy(), pair[0].a.xy());
        let speed = v.norm();
        let curv = if speed > 0.05 {
            (acc - t * acc.dot(&t)) / (speed * speed)
        } else {
            t * 0.0
        };
        steps.push((h, t, curv));
    }
    if steps.is_empty() {
        return None;
    }
    // Thrust left along the tangent at speed u on step i (None: the lateral demand alone is over).
    let along = |i: usize, u: f64| {
        let (_, t, curv) = steps[i];
        let w_t = w.dot(&t);
        let lateral = curv * (u * u) - (w - t * w_t) * k;
        let r2 = a_max * a_max - lateral.norm_squared();
        (r2 >= 0.0).then(|| (r2.sqrt(), w_t))
    };
    // The highest speed passable on each step, on a 1 cm/s scan down from 30 m/s.
    let caps: Vec<f64> = (0..steps.len())
        .map(|i| {
            (0..=3000)
                .rev()
                .map(|j| j as f64 * 0.01)
                .find(|&u| along(i, u).is_some())
                .unwrap_or(-1.0)
        })
        .collect();
    if caps.iter().any(|&c| c < 0.0) {
        return None;
    }
    let m = steps.len();
    let mut fwd = vec![0.0f64; m + 1];
    for i in 0..m {
        let v = fwd[i].min(caps[i]);
        let (r, w_t) = along(i, v)?;
        let next = (v * v + 2.0 * (r + k * (w_t - v)) * steps[i].0).max(0.0).sqrt();
        fwd[i + 1] = next.min(caps.get(i + 1).copied().unwrap_or(f64::INFINITY));
    }
    let mut bwd = vec![0.0f64; m + 1];
    for i in (0..m).rev() {
        let v = bwd[i + 1].min(caps[i]);
        let (r, w_t) = along(i, v)?;
        bwd[i] = (v * v + 2.0 * (r - k * (w_t - v)) * steps[i].0)
            .max(0.0)
            .sqrt()
            .min(caps[i]);
    }
    let v: Vec<f64> = fwd.iter().zip(&bwd).map(|(a, b)| a.min(*b)).collect();
    if v[1..m].iter().any(|&x| x <= 0.0) {
        return None; // it cannot stop at the end, or not keep moving on the way
    }
    Some((0..m).map(|i| 2.0 * steps[i].0 / (v[i] + v[i + 1])).sum())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::back_end::{BoxObstacles, EndState, TerminalCondition, TimeAllocation};

    /// Samples of a path at 1 cm, with the direction and curvature a plan would give them
    /// (speed 1 m/s, so the acceleration's normal part is the curvature).
    fn path_samples(points: impl Fn(f64) -> Vector3<f64>, length: f64) -> Vec<Sample> {
        let n = (length / 0.01) as usize;
        (0..=n)
            .map(|i| {
                let s = i as f64 * 0.01;
                let (p, ahead, behind) = (points(s), points(s + 1e-3), points(s - 1e-3));
                let v = (ahead - behind) / 2e-3;
                let a = (ahead - 2.0 * p + behind) / 1e-6;
                Sample {
                    t: s,
                    p,
                    v,
                    a,
                    yaw: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn the_timed_path_bound_is_the_line_bound_on_a_line_and_slower_round_a_bend() {
        let (a, k) = (4.0, 0.41);
        let line = path_samples(|s| v3(s, 0.0), 6.0);
        for w in [v3(0.0, 0.0), v3(3.0, 0.0), v3(-3.0, 0.0), v3(2.0, 5.0)] {
            let r = (a * a - (k * w.y).powi(2)).sqrt();
            let exact = rest_to_rest_min_time(6.0, r, k, w.x).unwrap();
            let got = timed_path_min_time(&line, a, k, &w).unwrap();
            assert!((got / exact - 1.0).abs() < 5e-3, "wind {w}: {got} against {exact}");
        }
        // Three quarters of a circle of radius 1 m in still air: at most sqrt(a·R) = 2 m/s on the bend,
        // so slower than the same length straight.
        let arc = path_samples(|s| v3(s.sin(), 1.0 - s.cos()), std::f64::consts::FRAC_PI_2 * 3.0);
        let straight = path_samples(|s| v3(s, 0.0), std::f64::consts::FRAC_PI_2 * 3.0);
        let (bend, flat) = (
            timed_path_min_time(&arc, a, k, &v3(0.0, 0.0)).unwrap(),
            timed_path_min_time(&straight, a, k, &v3(0.0, 0.0)).unwrap(),
        );
        assert!(bend > flat * 1.05, "{bend} {flat}");
        // A cross wind that takes the whole of a_max, and a head wind faster than a_max/k.
        assert_eq!(timed_path_min_time(&line, a, k, &v3(0.0, 10.0)), None);
        assert_eq!(timed_path_min_time(&line, a, k, &v3(-10.0, 0.0)), None);
    }

    fn v3(x: f64, y: f64) -> Vector3<f64> {
        Vector3::new(x, y, 0.0)
    }

    #[test]
    fn free_terminal_and_state_terminal() {
        let cfg = BackendConfig::default();
        let map = BoxObstacles::default();
        let path = vec![v3(0.0, 0.0), v3(10.0, 0.0)];
        let mut req = PlanRequest {
            path,
            start: EndState::rest(v3(0.0, 0.0)),
            terminal: TerminalCondition::Free,
            time: TimeAllocation::MinTime,
            wind: Wind::default(),
            initial_yaw: 0.3,
        };
        let p = plan(&req, &cfg, &map).unwrap();
        let e = p.segments[0].end_state();
        assert!(
            (e.p - v3(10.0, 0.0)).norm() < 1e-6 && e.v.x > 1.0,
            "free end keeps speed: {e:?}"
        );
        assert!((p.samples[0].yaw - 0.3).abs() < 1e-12 && p.samples.last().unwrap().yaw.abs() < 1e-6);
        req.terminal = TerminalCondition::State {
            v: Vector3::new(2.0, 0.0, 0.0),
            a: Vector3::zeros(),
        };
        let p = plan(&req, &cfg, &map).unwrap();
        let e = p.segments[0].end_state();
        assert!((e.v - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-6 && (e.p - v3(10.0, 0.0)).norm() < 1e-6);
        // Receding chain is C²: states match at the joints.
        req.terminal = TerminalCondition::Rest;
        req.path = vec![v3(0.0, 0.0), v3(20.0, 0.0), v3(20.0, 10.0)];
        let p = plan_receding(&req, &cfg, &RecedingConfig::default(), &map).unwrap();
        assert_eq!(p.segments.len(), 4);
        for w in p.segments.windows(2) {
            let (a, b) = (w[0].end_state(), w[1].eval(0.0));
            assert!((a.p - b.p).norm() < 1e-6 && (a.v - b.v).norm() < 1e-6 && (a.a - b.a).norm() < 1e-5);
        }
        assert!(p.samples.windows(2).all(|w| w[1].t > w[0].t));
        assert!(p.segments.last().unwrap().end_state().v.norm() < 1e-6);
    }
}
