//! Back-end planner: initial guess → convex sub-problems (re-linearised) → time allocation →
//! post-checks → [`Plan`]. The receding-horizon driver lives in [`super::receding`].

use super::bspline::{EndState, Sample, UniformBSpline, resample_polyline};
use super::config::BackendConfig;
use super::socp::{self, HalfSpace, Subproblem};
use super::{Clearance, PlanError, Wind, finite3, invalid};
use nalgebra::Vector3;

/// How the trajectory must end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TerminalCondition {
    /// At rest at the last waypoint (triple control point).
    Rest,
    /// Only the end position is fixed; velocity and acceleration are free (receding horizon).
    Free,
    /// As `Free`, with the end speed at most this, m/s: a receding horizon that must leave the
    /// next ones room to stop at the goal.
    FreeBelow(f64),
    /// A given end velocity and acceleration at the last waypoint.
    State { v: Vector3<f64>, a: Vector3<f64> },
}

/// How the knot span is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeAllocation {
    /// The fastest soft-feasible plan, searched from v_nom_max.
    MinTime,
    /// The same, searched from this v_nom (m/s), for example the last plan's: a replan whose
    /// speed barely moved then takes a few solves.
    MinTimeFrom(f64),
    /// Δt = ds / v_nom for the given v_nom (m/s): the plan may exceed a_max softly.
    FixedSpeed(f64),
}

/// One planning query.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Front-end polyline; its first waypoint is replaced by `start.p`, its last is the goal.
    pub path: Vec<Vector3<f64>>,
    pub start: EndState,
    pub terminal: TerminalCondition,
    pub time: TimeAllocation,
    pub wind: Wind,
    /// Yaw held until the vehicle moves, rad.
    pub initial_yaw: f64,
}

/// Solver bookkeeping of a plan.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolveStats {
    /// Clarabel solves (all candidates, all re-linearisations).
    pub solves: usize,
    /// Time Clarabel reports for its solves, ms (the caller times the whole plan).
    pub solver_ms: f64,
    /// Clarabel's iterations over all solves: the plan's work, the same on any machine.
    pub iterations: usize,
    /// Solves that stopped at Clarabel's iteration limit (their speed counts as rejected).
    pub iteration_limited: usize,
    /// Knot spans (nominal speeds) the time allocation tried.
    pub candidates: usize,
    /// Nominal speed ds/Δt of the last segment, m/s.
    pub v_nom: f64,
}

impl SolveStats {
    /// Add another plan's work (a receding horizon's) to this one.
    pub fn add(&mut self, o: &SolveStats) {
        self.solves += o.solves;
        self.solver_ms += o.solver_ms;
        self.iterations += o.iterations;
        self.iteration_limited += o.iteration_limited;
        self.candidates += o.candidates;
        self.v_nom = o.v_nom;
    }
}

/// A planned trajectory with its soft and hard figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// One spline per horizon (a single one from [`plan`]); segment k starts where k−1 ends.
    pub segments: Vec<UniformBSpline>,
    pub samples: Vec<Sample>,
    pub duration: f64,
    pub max_speed: f64,
    /// max |a| of the samples (Table R2's figure).
    pub max_acc: f64,
    /// max |a − F̂_w/m|: the soft figure compared with a_max.
    pub max_ctrl_acc: f64,
    /// max |a − F̂_w/m − g|: specific thrust, compared with thrust_max_weights·g (hard).
    pub max_thrust_acc: f64,
    /// max tilt of the thrust vector, degrees (hard).
    pub max_tilt_deg: f64,
    /// Smallest sampled distance to an obstacle (∞ if none within clearance_query_m).
    pub min_clearance: f64,
    /// Largest soft excess over a_max at the knots; `soft_feasible` iff below slack_tol.
    pub max_excess: f64,
    pub soft_feasible: bool,
    pub stats: SolveStats,
}

impl Plan {
    /// Control points of the first (for [`plan`]: the only) segment.
    pub fn control_points(&self) -> &[Vector3<f64>] {
        self.segments.first().map_or(&[], |s| &s.control_points)
    }
    /// Knot span of the first segment, s.
    pub fn dt(&self) -> f64 {
        self.segments.first().map_or(0.0, |s| s.dt)
    }
}

/// Prepared geometry shared by all candidate knot spans.
pub(crate) struct Setup {
    interior: Vec<Vector3<f64>>, // resampled path without its first and last point
    pub(crate) start: EndState,
    goal: Vector3<f64>,
}

pub(crate) fn prepare(req: &PlanRequest, cfg: &BackendConfig) -> Result<Setup, PlanError> {
    cfg.validate()?;
    if !req.start.is_finite() || !req.wind.is_finite() || !req.initial_yaw.is_finite() {
        return invalid("non-finite start state, wind or yaw");
    }
    if let TerminalCondition::State { v, a } = req.terminal
        && !(finite3(&v) && finite3(&a))
    {
        return invalid("non-finite terminal state");
    }
    if let TerminalCondition::FreeBelow(v) = req.terminal
        && !(v.is_finite() && v >= 0.0)
    {
        return invalid(format!("terminal speed bound must be finite and ≥ 0, got {v}"));
    }
    if req.path.len() < 2 {
        return invalid(format!("path needs at least 2 waypoints, got {}", req.path.len()));
    }
    let mut path = req.path.clone();
    path[0] = req.start.p;
    let mut start = req.start;
    if cfg.planar {
        // Hold the start altitude; vertical motion is not a variable.
        let z = start.p.z;
        path.iter_mut().for_each(|p| p.z = z);
        start.v.z = 0.0;
        start.a.z = 0.0;
    }
    let pts = resample_polyline(&path, cfg.ds)?;
    let goal = pts[pts.len() - 1];
    Ok(Setup {
        interior: pts[1..pts.len() - 1].to_vec(),
        start,
        goal,
    })
}

/// Half-space from the nearest obstacle point (None if none in range or no defined normal).
fn halfspace(map: &dyn Clearance, p: &Vector3<f64>, cfg: &BackendConfig) -> Option<HalfSpace> {
    let (o, d) = map.nearest_within(p, cfg.clearance_query_m)?;
    // Signed maps report inside points with d < 0: the outward normal is then o − p.
    let mut n = if d < 0.0 { o - p } else { p - o };
    let mut o = o;
    if cfg.planar {
        n.z = 0.0;
        o.z = 0.0;
    }
    let len = n.norm();
    if len.is_nan() || len <= 1e-9 || !finite3(&o) {
        return None; // on/inside the surface: no normal, keep the previous one
    }
    n /= len;
    Some(HalfSpace { n, c: n.dot(&o) })
}

/// The obstacle half-spaces a solve was linearised on: per control point, and per curve point
/// (span, parameter).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Planes {
    points: Vec<Option<HalfSpace>>,
    curve: Vec<(usize, f64, HalfSpace)>,
}

/// A plane moved by less than this (unit normal, offset in m) counts as the same plane: the
/// re-linearisation has converged.
const PLANE_TOL: f64 = 1e-4;

impl Planes {
    pub(crate) fn close_to(&self, o: &Planes) -> bool {
        let same = |a: &HalfSpace, b: &HalfSpace| (a.n - b.n).norm() < PLANE_TOL && (a.c - b.c).abs() < PLANE_TOL;
        self.points.len() == o.points.len()
            && self.curve.len() == o.curve.len()
            && self.points.iter().zip(&o.points).all(|(a, b)| match (a, b) {
                (None, None) => true,
                (Some(a), Some(b)) => same(a, b),
                _ => false,
            })
            && self
                .curve
                .iter()
                .zip(&o.curve)
                .all(|(a, b)| a.0 == b.0 && a.1 == b.1 && same(&a.2, &b.2))
    }
}

/// One segment at a fixed knot span: solve, re-linearise, sample, check. `warm`: the planes of
/// a solve at a nearby span (the time allocation's last candidate) to start from instead of the
/// initial guess's; on return, this solve's last planes.
pub(crate) fn solve_fixed(
    s: &Setup,
    req: &PlanRequest,
    cfg: &BackendConfig,
    map: &dyn Clearance,
    v_nom: f64,
    stats: &mut SolveStats,
    warm: &mut Option<Planes>,
) -> Result<Plan, PlanError> {
    let dt = cfg.ds / v_nom;
    let head = s.start.control_points(dt);
    let tail = match req.terminal {
        TerminalCondition::Rest | TerminalCondition::Free | TerminalCondition::FreeBelow(_) => {
            EndState::rest(s.goal).control_points(dt)
        }
        TerminalCondition::State { v, a } => {
            let (mut v, mut a) = (v, a);
            if cfg.planar {
                v.z = 0.0;
                a.z = 0.0;
            }
            EndState { p: s.goal, v, a }.control_points(dt)
        }
    };
    let mut q0: Vec<Vector3<f64>> = head.to_vec();
    q0.extend_from_slice(&s.interior);
    q0.extend_from_slice(&tail);
    let n = q0.len();
    let mut fixed: Vec<(usize, Vector3<f64>)> = (0..3).map(|i| (i, head[i])).collect();
    let end_speed_max = match req.terminal {
        TerminalCondition::FreeBelow(v) => Some(v),
        _ => None,
    };
    let end_position = match req.terminal {
        TerminalCondition::Free | TerminalCondition::FreeBelow(_) => Some(s.goal),
        _ => {
            fixed.extend((0..3).map(|i| (n - 3 + i, tail[i])));
            None
        }
    };
    let is_fixed = |i: usize| fixed.iter().any(|&(j, _)| j == i);
    // Soft planes per free control point; hard planes on curve points (k per span, the start
    // and goal points themselves excluded: nothing can move them).
    let point_planes = |q: &[Vector3<f64>], i: usize| if is_fixed(i) { None } else { halfspace(map, &q[i], cfg) };
    let per_span = cfg.clearance_samples_per_span.max(1);
    let curve_planes = |q: &[Vector3<f64>], old: &[(usize, f64, HalfSpace)]| {
        let mut out = vec![];
        for j in 0..n - 3 {
            for k in 0..per_span {
                let u = k as f64 / per_span as f64;
                if j == 0 && k == 0 {
                    continue;
                }
                let w = socp::basis(u);
                let p = (0..4).map(|m| q[j + m] * w[m]).sum::<Vector3<f64>>();
                let h = halfspace(map, &p, cfg)
                    .or_else(|| old.iter().find(|&&(oj, ou, _)| oj == j && ou == u).map(|o| o.2));
                if let Some(h) = h {
                    out.push((j, u, h));
                }
            }
        }
        out
    };
    let (mut pp, mut cp) = match warm.take() {
        Some(w) if w.points.len() == n => (w.points, w.curve),
        _ => ((0..n).map(|i| point_planes(&q0, i)).collect(), curve_planes(&q0, &[])),
    };
    // q0 stays the regulariser target; only the planes move with the iterate.
    let mut sol = None;
    for _ in 0..=cfg.relinearise {
        let sp = Subproblem {
            q0: &q0,
            fixed: &fixed,
            end_position,
            end_speed_max,
            point_planes: &pp,
            curve_planes: &cp,
            dt,
            wind: &req.wind,
        };
        stats.solves += 1;
        let r = match socp::solve(&sp, cfg) {
            Ok(r) => r,
            Err(e) => {
                stats.iteration_limited += usize::from(matches!(e, PlanError::IterationLimit(_)));
                return Err(e);
            }
        };
        stats.solver_ms += r.solve_time_s * 1e3;
        stats.iterations += r.iterations as usize;
        // Keep the old plane where the new point sees no obstacle (avoids oscillation).
        let (old_pp, old_cp) = (pp.clone(), std::mem::take(&mut cp));
        for (i, h) in pp.iter_mut().enumerate() {
            if let Some(new) = point_planes(&r.q, i) {
                *h = Some(new);
            }
        }
        cp = curve_planes(&r.q, &old_cp);
        sol = Some(r);
        // The same planes would give the same solve again (open air: no plane at all).
        let before = Planes {
            points: old_pp,
            curve: old_cp,
        };
        let converged = before.close_to(&Planes {
            points: pp.clone(),
            curve: cp.clone(),
        });
        if converged {
            break;
        }
    }
    *warm = Some(Planes { points: pp, curve: cp });
    let sol = sol.ok_or_else(|| PlanError::Solver("no solve ran".into()))?;
    let spline = UniformBSpline::new(sol.q, dt)?;
    let samples = spline.sample(cfg.sample_rate_hz, req.initial_yaw)?;
    let mut plan = evaluate(vec![spline], samples, &req.wind, cfg, map, sol.max_excess)?;
    plan.stats.v_nom = v_nom;
    Ok(plan)
}

/// Metrics over samples plus the safety post-checks (clearance, hard thrust envelope).
pub(crate) fn evaluate(
    segments: Vec<UniformBSpline>,
    samples: Vec<Sample>,
    wind: &Wind,
    cfg: &BackendConfig,
    map: &dyn Clearance,
    max_excess: f64,
) -> Result<Plan, PlanError> {
    let g = Vector3::new(0.0, 0.0, cfg.gravity);
    let (mut vmax, mut amax, mut cmax, mut tmax, mut tilt, mut clear) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, f64::INFINITY);
    for s in &samples {
        let ac = s.a - wind.accel_at(&s.v);
        let tau = ac - g; // specific thrust; hover gives (0, 0, −g)
        vmax = vmax.max(s.v.norm());
        amax = amax.max(s.a.norm());
        cmax = cmax.max(ac.norm());
        tmax = tmax.max(tau.norm());
        tilt = tilt.max(tau.xy().norm().atan2(-tau.z).to_degrees());
        if let Some((_, d)) = map.nearest_within(&s.p, cfg.clearance_query_m) {
            clear = clear.min(d);
        }
    }
    if clear < cfg.vehicle_radius_m {
        return Err(PlanError::Unsafe(format!(
            "clearance {clear:.3} m < vehicle radius {:.3} m",
            cfg.vehicle_radius_m
        )));
    }
    let tlim = cfg.thrust_max_weights * cfg.gravity;
    if tmax > tlim * (1.0 + 1e-6) || tilt > cfg.tilt_max_deg + 1e-4 {
        return Err(PlanError::Unsafe(format!(
            "thrust {tmax:.3} m/s² (limit {tlim:.3}) / tilt {tilt:.2}°"
        )));
    }
    let duration = segments.iter().map(UniformBSpline::duration).sum();
    Ok(Plan {
        segments,
        samples,
        duration,
        max_speed: vmax,
        max_acc: amax,
        max_ctrl_acc: cmax,
        max_thrust_acc: tmax,
        max_tilt_deg: tilt,
        min_clearance: clear,
        max_excess,
        soft_feasible: max_excess < cfg.slack_tol,
        stats: SolveStats::default(),
    })
}

/// Plan one trajectory along `req.path`.
///
/// MinTime searches v_nom in `[v_nom_min, v_nom_max]` (`time_allocation`); a candidate is
/// accepted when it solves, passes the post-checks and is soft-feasible.
pub fn plan(req: &PlanRequest, cfg: &BackendConfig, map: &dyn Clearance) -> Result<Plan, PlanError> {
    let s = prepare(req, cfg)?;
    let mut stats = SolveStats::default();
    let mut result = match req.time {
        TimeAllocation::FixedSpeed(v) => {
            if !(v.is_finite() && v > 0.0) {
                return invalid(format!("fixed speed must be finite and > 0, got {v}"));
            }
            solve_fixed(&s, req, cfg, map, v, &mut stats, &mut None)
        }
        TimeAllocation::MinTime => super::time_allocation::min_time(&s, req, cfg, map, cfg.v_nom_max, &mut stats),
        TimeAllocation::MinTimeFrom(v) => {
            if !(v.is_finite() && v > 0.0) {
                return invalid(format!(
                    "start speed of the time allocation must be finite and > 0, got {v}"
                ));
            }
            super::time_allocation::min_time(&s, req, cfg, map, v, &mut stats)
        }
    }?;
    stats.v_nom = result.stats.v_nom;
    stats.candidates = stats.candidates.max(1);
    result.stats = stats;
    Ok(result)
}
