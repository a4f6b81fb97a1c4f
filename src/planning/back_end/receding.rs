//! Receding horizon (docs/maths.md §7): a chain of local plans whose terminal velocity is free except at
//! the final goal, so a tailwind shortens the flight. Also the bench scenario.

use super::bspline::{EndState, Sample, polyline_length, split_polyline};
use super::config::BackendConfig;
use super::optimise::{Plan, PlanRequest, SolveStats, TerminalCondition, TimeAllocation, evaluate, plan, prepare};
use super::{BoxObstacles, Clearance, PlanError, Wind, invalid};
use nalgebra::Vector3;

/// Receding-horizon settings (docs/maths.md §7).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct RecedingConfig {
    /// Length of one local plan along the path, m (EGO planning horizon 7.5 m).
    pub horizon_m: f64,
    /// Upper bound on the number of horizons.
    pub max_segments: usize,
}

impl Default for RecedingConfig {
    fn default() -> Self {
        RecedingConfig {
            horizon_m: 7.5,
            max_segments: 64,
        }
    }
}

/// Fly the path as a chain of local plans: every horizon but the last ends with a free velocity
/// (so a tailwind is used to go faster); the last uses `req.terminal`. Each horizon starts from
/// the previous end state (p, v, a), so the chain is C². The path is cut into equal pieces no
/// longer than `horizon_m` (no tiny last piece). Executes every horizon fully (offline model).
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
        let sub = PlanRequest {
            path: local,
            start,
            terminal: if last { req.terminal } else { TerminalCondition::Free },
            time: req.time,
            wind: req.wind,
            initial_yaw: yaw,
        };
        let p = plan(&sub, cfg, map).map_err(|e| match e {
            PlanError::Solver(m) => PlanError::Solver(format!("horizon {k}: {m}")),
            other => other,
        })?;
        stats.solves += p.stats.solves;
        stats.solver_ms += p.stats.solver_ms;
        stats.v_nom = p.stats.v_nom;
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

/// The Table R3 scenario (lee path round a 2 m × 3 m box) at ds = 0.4 m: 26 control points, one
/// Clarabel solve (fixed speed, no re-linearisation). For benches: `plan(&req, &cfg, &map)`.
pub fn bench_scenario() -> (PlanRequest, BoxObstacles, BackendConfig) {
    let path = R3_LEE_PATH
        .iter()
        .map(|&(x, y)| Vector3::new(x, y, 0.0))
        .collect::<Vec<_>>();
    let req = PlanRequest {
        start: EndState::rest(path[0]),
        path,
        terminal: TerminalCondition::Rest,
        time: TimeAllocation::FixedSpeed(2.0),
        wind: Wind::default(),
        initial_yaw: 0.0,
    };
    let map = BoxObstacles::new([(Vector3::new(4.0, 3.5, -10.0), Vector3::new(6.0, 6.5, 10.0))]);
    let cfg = BackendConfig {
        ds: 0.4,
        relinearise: 0,
        ..BackendConfig::default()
    };
    (req, map, cfg)
}

/// W-A* lee path of the Table R3 scenario (`wastar.py`, cell centres, collinear cells pruned).
pub const R3_LEE_PATH: [(f64, f64); 9] = [
    (2.05, 4.05),
    (3.85, 5.85),
    (3.85, 6.55),
    (3.95, 6.65),
    (3.95, 6.75),
    (4.05, 6.85),
    (5.95, 6.85),
    (7.75, 5.05),
    (8.05, 5.05),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::back_end::TerminalCondition;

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

    #[test]
    fn bench_scenario_is_one_solve() {
        let (req, map, cfg) = bench_scenario();
        let p = plan(&req, &cfg, &map).unwrap();
        println!(
            "bench scenario: {} control points, {} solve, {:.2} ms",
            p.control_points().len(),
            p.stats.solves,
            p.stats.solver_ms
        );
        assert_eq!(p.stats.solves, 1);
        assert!((20..=30).contains(&p.control_points().len()));
    }
}
