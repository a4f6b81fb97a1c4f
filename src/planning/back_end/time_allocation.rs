//! Minimum-time knot span: the largest nominal speed v_nom = ds/Δt whose plan is accepted
//! (solved, safe, soft-feasible), found in a few solves.
//!
//! Each solve predicts the next speed. Stretching a spline's time by 1/s leaves its control
//! points alone and scales each knot's acceleration by s² and velocity by s. So the largest s
//! at which every knot's control acceleration `s²·A_i + s·k·V_i − F̂_w/m` stays within a_max
//! follows from the solution alone, without solving again (`feasible_scale`). The optimiser then
//! reshapes the path at the new speed, so the prediction is a guess, and each guess is checked by
//! a solve. The search keeps the fastest accepted and the slowest rejected speed above it, and it
//! stops when the two are within `speed_rel_tol` of each other. A guess outside that bracket is
//! clamped into its inner part, so the bracket shrinks at every step.
//!
//! Every step depends only on the solves' results. There is no clock, so the same request gives
//! the same plan.

use super::config::BackendConfig;
use super::optimise::{Plan, PlanRequest, Planes, Setup, SolveStats, TerminalCondition, solve_fixed};
use super::{Clearance, PlanError, Wind};
use nalgebra::Vector3;

/// The time scales `feasible_scale` considers, as factors on the solved speed.
const SCALE_RANGE: (f64, f64) = (0.05, 4.0);
/// Aim this far below a predicted limit: an accepted speed just under it beats a rejected one
/// just over it.
const AIM_BELOW: f64 = 0.99;

/// The largest time scale s in `SCALE_RANGE` at which the plan's first spline, flown s times
/// faster, keeps every knot's control acceleration within `a_max` (None if no scale does, for
/// example when the wind alone needs more than a_max).
pub(crate) fn feasible_scale(p: &Plan, wind: &Wind, a_max: f64, planar: bool) -> Option<f64> {
    let seg = p.segments.first()?;
    let (q, dt) = (&seg.control_points, seg.dt);
    if q.len() < 3 || dt.is_nan() || dt <= 0.0 {
        return None;
    }
    let k = wind.self_drag_per_mass;
    let knots: Vec<(Vector3<f64>, Vector3<f64>)> = (0..q.len() - 2)
        .map(|i| {
            let acc = (q[i] - 2.0 * q[i + 1] + q[i + 2]) / (dt * dt);
            let drag = (q[i + 2] - q[i]) * (k / (2.0 * dt));
            (acc, drag)
        })
        .collect();
    let within = |s: f64| {
        knots.iter().all(|(acc, drag)| {
            let ac = acc * (s * s) + drag * s - wind.acc;
            let norm = if planar { ac.xy().norm() } else { ac.norm() };
            norm <= a_max
        })
    };
    // From the fastest scale down, on a geometric grid; then bisect between the first scale
    // within the limit and the grid point above it.
    let (lo, hi) = SCALE_RANGE;
    let steps = 96;
    let at = |j: usize| hi * (lo / hi).powf(j as f64 / steps as f64);
    let j = (0..=steps).find(|&j| within(at(j)))?;
    if j == 0 {
        return Some(hi);
    }
    let (mut ok, mut bad) = (at(j), at(j - 1));
    for _ in 0..40 {
        let mid = 0.5 * (ok + bad);
        if within(mid) {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    Some(ok)
}

/// What one candidate speed gave.
struct Tried {
    v: f64,
    result: Result<Plan, PlanError>,
    /// The speed its solution predicts as the limit (None: it did not solve, or no speed fits).
    predicted: Option<f64>,
    /// The planes its solve ended on, and whether they are the ones it was solved on.
    planes: Option<Planes>,
    converged: bool,
}

/// Largest acceptable v_nom in `[v_nom_min, v_nom_max]`, searched from `start_speed` (v_nom_max,
/// or a hint such as the last plan's speed).
///
/// From an accepted start the search goes up by 1/scan_ratio until a speed is rejected. Going
/// down, each rejected speed is followed by its prediction (or, without one, by `scan_ratio` of
/// it), down to v_nom_min. With a moving start the acceptable speeds form an
/// interval (too slow fights the initial velocity as much as too fast), so the start speed and,
/// for a capped end, its mean with the cap are tried when the step passes them. Once a speed is
/// accepted, the bracket between it and the rejected speed above is narrowed to `speed_rel_tol`.
///
/// If no speed is soft-feasible and `soft_fallback` is set, the threshold is relaxed to
/// (smallest excess seen + slack_tol) and the same narrowing returns the fastest plan within it.
pub(crate) fn min_time(
    s: &Setup,
    req: &PlanRequest,
    cfg: &BackendConfig,
    map: &dyn Clearance,
    start_speed: f64,
    stats: &mut SolveStats,
) -> Result<Plan, PlanError> {
    let mut tried: Vec<Tried> = vec![];
    // Each candidate starts from the planes the last one ended on (its path is close) and is
    // solved once; the chosen speed is re-linearised in full at the end.
    let search_cfg = BackendConfig {
        relinearise: 0,
        ..cfg.clone()
    };
    let mut warm: Option<Planes> = None;
    let mut attempt = |v: f64, stats: &mut SolveStats| {
        stats.candidates += 1;
        let used_planes = warm.clone();
        let result = solve_fixed(s, req, &search_cfg, map, v, stats, &mut warm);
        let planes = warm.clone();
        // Solved on the planes it ended on: a full re-linearisation would change nothing.
        let converged = match (&used_planes, &planes) {
            (Some(a), Some(b)) => a.close_to(b),
            _ => false,
        };
        let predicted = result
            .as_ref()
            .ok()
            .and_then(|p| feasible_scale(p, &req.wind, cfg.a_max, cfg.planar))
            .map(|k| v * k);
        Tried {
            v,
            result,
            predicted,
            planes,
            converged,
        }
    };
    let accepted = |t: &Tried, tol: f64| t.result.as_ref().is_ok_and(|p| p.max_excess < tol);
    let budget = cfg.max_time_candidates;

    // Extra candidates, descending: the start speed and, when the end speed is capped below it,
    // the mean of the two (a horizon that must slow down flies near that mean).
    let v0 = s.start.v.norm();
    let mut extra: Vec<f64> = vec![v0];
    if let TerminalCondition::FreeBelow(cap) = req.terminal
        && cap < v0
    {
        extra.push(0.5 * (v0 + cap));
    }
    // From the start speed: up by 1/scan_ratio while accepted, or down (to the prediction, at
    // least by scan_ratio) while rejected, until the two sides meet.
    let mut v = start_speed.clamp(cfg.v_nom_min, cfg.v_nom_max);
    let first_accepted = loop {
        let t = attempt(v, stats);
        let ok = accepted(&t, cfg.slack_tol);
        let guess = t.predicted.map(|p| p * AIM_BELOW);
        tried.push(t);
        let first = tried.len() == 1;
        if first && ok && v < cfg.v_nom_max {
            break Some(true);
        }
        if ok || v <= cfg.v_nom_min || tried.len() >= budget {
            break None;
        }
        // The prediction when it is a real step down (it is usually a little low: the optimiser
        // reshapes the path at the slower speed), else a step of scan_ratio.
        // With two rejected speeds that solved, the secant to half the tolerance on their
        // excess (kept within two scan steps).
        let step = (v * cfg.scan_ratio).max(cfg.v_nom_min);
        let solved: Vec<(f64, f64)> = tried
            .iter()
            .rev()
            .filter_map(|t| t.result.as_ref().ok().map(|p| (t.v, p.max_excess)))
            .take(2)
            .collect();
        let secant = match solved.as_slice() {
            [(v1, e1), (v2, e2)] if e2 > e1 && v2 > v1 => {
                Some((v1 - (e1 - 0.5 * cfg.slack_tol) * (v2 - v1) / (e2 - e1)).max(step * cfg.scan_ratio))
            }
            _ => None,
        };
        let next = secant
            .or(guess)
            .filter(|&g| g < v * (1.0 - cfg.speed_rel_tol))
            .map_or(step, |g| g.max(cfg.v_nom_min));
        v = extra.iter().copied().find(|&x| x > next && x < v).unwrap_or(next);
    };
    if first_accepted.is_some() {
        while tried.len() < budget && v < cfg.v_nom_max {
            v = (v / cfg.scan_ratio).min(cfg.v_nom_max);
            let t = attempt(v, stats);
            let ok = accepted(&t, cfg.slack_tol);
            tried.push(t);
            if !ok {
                break;
            }
        }
    }

    let mut tol = cfg.slack_tol;
    if !tried.iter().any(|t| accepted(t, tol)) {
        let why = tried
            .iter()
            .find_map(|t| t.result.as_ref().err())
            .map_or_else(String::new, |e| format!(" ({e})"));
        let least = tried
            .iter()
            .filter_map(|t| t.result.as_ref().ok())
            .map(|p| p.max_excess)
            .fold(f64::INFINITY, f64::min);
        if !cfg.soft_fallback || !least.is_finite() {
            return Err(PlanError::Solver(format!(
                "no {}speed in [{}, {}] m/s{why}",
                if least.is_finite() {
                    "soft-feasible "
                } else {
                    "solvable "
                },
                cfg.v_nom_min,
                cfg.v_nom_max
            )));
        }
        tol = least + cfg.slack_tol;
    }
    // The fastest accepted speed, and the slowest rejected one above it.
    let Some(best) = tried
        .iter()
        .enumerate()
        .filter(|(_, t)| accepted(t, tol))
        .max_by(|a, b| a.1.v.total_cmp(&b.1.v))
        .map(|(i, _)| i)
    else {
        return Err(PlanError::Solver("time allocation found no plan".into()));
    };
    let mut lo = tried.swap_remove(best);
    // The rejected speeds above the accepted one that solved: the excess grows about linearly
    // with the speed past the limit, so two of them place the limit (a secant to zero excess).
    let rejected_above: Vec<&Tried> = tried.iter().filter(|t| t.v > lo.v && !accepted(t, tol)).collect();
    let mut over: Vec<(f64, f64)> = rejected_above
        .iter()
        .filter_map(|t| t.result.as_ref().ok().map(|p| (t.v, p.max_excess)))
        .collect();
    let mut hi = rejected_above.iter().map(|t| t.v).fold(f64::INFINITY, f64::min);
    let mut used = tried.len() + 1;
    let rel = cfg.speed_rel_tol;
    let mut since_halved = 0;
    let mut halved_at = hi - lo.v;
    let mut probe_armed = true;
    while hi.is_finite() && hi > lo.v * (1.0 + rel) && used < budget {
        over.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Two rejected speeds place the limit by a secant to half the tolerance. How the excess
        // grows past the limit shows below it. Where the accepted speed already has a fair part
        // of the tolerance, the soft cones trade slack for jerk and the excess rises smoothly:
        // its square root is close to linear in the speed (bench replan: √e 0.12, 0.13, 0.19,
        // 0.41, 0.56, 1.47 at 1.52, 1.55, 1.61, 1.83, 2.00, 3.00 m/s, where e bends by 20x).
        // Where it has none, the excess rises from a corner, about linearly (Table R5: 0 up to
        // 3.21 m/s, then 0.25 at 3.32, 0.89 at 3.55, 2.58 at 4.12). Without two, bisection.
        let smooth = lo.result.as_ref().is_ok_and(|p| p.max_excess > 0.1 * tol);
        let shape = |e: f64| if smooth { e.max(0.0).sqrt() } else { e };
        let secant = match over.as_slice() {
            [(v1, e1), (v2, e2), ..] if e2 > e1 => {
                let (s1, s2) = (shape(*e1), shape(*e2));
                Some(v1 - (s1 - shape(0.5 * tol)) * (v2 - v1) / (s2 - s1))
            }
            _ => None,
        };
        let (lower, upper) = (lo.v * (1.0 + rel / 2.0), hi / (1.0 + rel / 2.0));
        let guess = secant.map(|g| g * (1.0 - rel / 3.0)).filter(|_| since_halved < 2);
        let v = match guess {
            Some(g) if g > lower && g < upper => g,
            // The smooth excess places the limit at the accepted speed: a probe just above it
            // closes the bracket if it is rejected, and moves the accepted speed up if not.
            // One probe per estimate: a second would creep up by the tolerance.
            Some(g) if smooth && g <= lower && probe_armed => {
                probe_armed = false;
                (lo.v * (1.0 + 0.9 * rel)).min(upper)
            }
            // No guess, a guess past the bracket, or two guesses that did not halve it.
            _ => (lo.v * hi).sqrt(),
        };
        let t = attempt(v, stats);
        used += 1;
        if accepted(&t, tol) {
            lo = t;
        } else {
            if let Ok(p) = &t.result {
                over.push((v, p.max_excess));
                probe_armed = true;
            }
            hi = v;
        }
        if hi - lo.v <= 0.5 * halved_at {
            halved_at = hi - lo.v;
            since_halved = 0;
        } else {
            since_halved += 1;
        }
    }
    // The chosen speed in full, from its own planes; if the full re-linearisation is no longer
    // accepted, a little slower, and at worst the once-solved plan (it passed the same checks).
    if lo.converged {
        return lo.result;
    }
    let mut v = lo.v;
    for _ in 0..3 {
        let mut planes = lo.planes.clone();
        let full = solve_fixed(s, req, cfg, map, v, stats, &mut planes);
        if full.as_ref().is_ok_and(|p| p.max_excess < tol) {
            return full;
        }
        v = (v / (1.0 + rel)).max(cfg.v_nom_min);
    }
    lo.result
}

#[cfg(test)]
mod tests {
    use super::super::{BoxObstacles, EndState, TimeAllocation, plan};
    use super::*;

    fn v3(x: f64, y: f64) -> Vector3<f64> {
        Vector3::new(x, y, 0.0)
    }

    /// 20 m along +x in a 3 m/s tailwind with the self-drag (Table R5's physics), from rest.
    fn tailwind(time: TimeAllocation, terminal: TerminalCondition) -> PlanRequest {
        PlanRequest {
            path: vec![v3(0.0, 0.0), v3(7.5, 0.0)],
            start: EndState::rest(v3(0.0, 0.0)),
            terminal,
            time,
            wind: Wind::with_self_drag(Vector3::new(3.0, 0.0, 0.0), 0.41),
            initial_yaw: 0.0,
        }
    }

    fn accepted(p: &Result<Plan, PlanError>, cfg: &BackendConfig) -> bool {
        p.as_ref().is_ok_and(|p| p.max_excess < cfg.slack_tol)
    }

    #[test]
    fn the_fastest_accepted_speed_in_a_few_solves() {
        let cfg = BackendConfig {
            v_nom_max: 12.0,
            ..BackendConfig::default()
        };
        let map = BoxObstacles::default();
        for terminal in [TerminalCondition::Free, TerminalCondition::Rest] {
            let p = plan(&tailwind(TimeAllocation::MinTime, terminal), &cfg, &map).unwrap();
            let v = p.stats.v_nom;
            assert!(p.soft_feasible, "{terminal:?}: excess {}", p.max_excess);
            // The limit is within twice the search's tolerance: 1 % faster is rejected.
            let faster = plan(&tailwind(TimeAllocation::FixedSpeed(v * 1.01), terminal), &cfg, &map);
            assert!(!accepted(&faster, &cfg), "{terminal:?}: {v} m/s is not the limit");
            // Open air: one solve a candidate, 10 (free end) and 13 (at rest). The scan and bisection this
            // replaced solved about 10 speeds 3 times each (Table R5: 93 solves, 3 horizons).
            assert!(p.stats.solves == p.stats.candidates, "{:?}", p.stats);
            assert!(p.stats.candidates <= 14, "{terminal:?}: {:?}", p.stats);
            // From a hint near the answer, fewer still, and the same speed within the tolerance.
            let hinted = plan(&tailwind(TimeAllocation::MinTimeFrom(v * 0.98), terminal), &cfg, &map).unwrap();
            assert!(
                (hinted.stats.v_nom / v - 1.0).abs() <= 2.0 * cfg.speed_rel_tol,
                "{hinted:?}"
            );
            assert!(
                hinted.stats.candidates < p.stats.candidates,
                "{:?} {:?}",
                hinted.stats,
                p.stats
            );
        }
    }

    #[test]
    fn the_scaled_plan_keeps_the_knots_within_a_max() {
        let cfg = BackendConfig::default();
        let req = tailwind(TimeAllocation::FixedSpeed(1.0), TerminalCondition::Rest);
        let p = plan(&req, &cfg, &BoxObstacles::default()).unwrap();
        let s = feasible_scale(&p, &req.wind, cfg.a_max, true).unwrap();
        assert!(s > 1.0, "a slow plan has room: {s}");
        // A wind whose push alone exceeds a_max leaves no scale at all.
        let gale = Wind::with_self_drag(Vector3::new(0.0, 9.0, 0.0), 0.41);
        assert_eq!(feasible_scale(&p, &gale, cfg.a_max, true), None);
    }
}
