//! One convex sub-problem of the back end (docs/maths.md §6.2) for a fixed knot span, solved by Clarabel.
//!
//! Variables `x = [vec Q (N·d); s (N−2); σ (N)]`, `d = 2` in planar mode (z held) and 3 otherwise.
//!
//! ```text
//! min  k_e‖D3 Q‖² + ε‖Q − Q⁰‖² + (k_f+ε)‖s‖² + (k_c+ε)‖σ‖²
//! s.t. fixed end control points / end position                 Zero cone
//!      n_k·p(t_k) ≥ c_k + r_hard (curve samples, linear in Q)     Nonnegative cone
//!      nᵢ·Qᵢ + σᵢ ≥ cᵢ + s_f,  s, σ ≥ 0                          Nonnegative cone
//!      ‖a_c,i‖ ≤ a_max + sᵢ                                      SOC (soft, wind-aware)
//!      thrust/tilt of a_c,i − g e_z inside the real envelope      SOC (hard, no slack)
//!      ‖Vᵢ‖ ≤ v_max                                              SOC (optional)
//!      ‖v(t_end)‖ ≤ v_end (free end only)                         SOC (optional)
//! ```
//! `a_c,i = A_i − F̂_w/m(V̄_i)` is the thrust-produced part of the knot acceleration: the wind's
//! force is free acceleration. D3 uses EGO's unscaled third differences: scaling them by Δt⁻⁶
//! would swamp the clearance slacks and let the path cut through the obstacle (docs/maths.md §6.2).
//! ε (small) keeps the problem bounded at k_e = 0 and fixes otherwise undetermined slacks.
//!
//! Hard envelope: with specific thrust `τ = a_c − g e_z` (NED, up is −z), the tilt limit
//! `‖τ_xy‖ ≤ tanθ·(−τ_z)` is a second-order cone and `‖τ‖ ≤ T_max/m` a ball, so the real limit is
//! imposed exactly, not approximated (a minimum thrust would be non-convex and is left out). In
//! planar mode both collapse to one radius on `‖a_c,xy‖`. The cones act at the knots; acceleration
//! is linear between knots, so without self-drag they hold on the whole curve (with self-drag
//! the velocity term is quadratic between knots: the sampled post-check decides).
//!
//! Hard clearance deviates from the per-control-point form of docs/maths.md §6.2 on purpose: it is imposed on
//! points of the curve itself (a few per knot span; `p(t)` is a fixed weighting of 4 control
//! points). With the per-point form the curve dipped to 0.09 m between control points in the
//! Table R2 scenario; one plane per span on all its 4 control points (convex-hull guarantee) was
//! tried and is far too conservative round corners.

use super::config::BackendConfig;
use super::{PlanError, Wind};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::Vector3;

/// Linearised obstacle: `n·Q ≥ c` is the obstacle's supporting plane (`c = n·o`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfSpace {
    pub n: Vector3<f64>,
    pub c: f64,
}

/// Everything that changes between solves; the rest comes from [`BackendConfig`].
pub struct Subproblem<'a> {
    /// Linearisation point and regulariser target (N control points).
    pub q0: &'a [Vector3<f64>],
    /// Control points held exactly, by index.
    pub fixed: &'a [(usize, Vector3<f64>)],
    /// Free terminal velocity: only the end position `(Q_{N−3}+4Q_{N−2}+Q_{N−1})/6` is fixed.
    pub end_position: Option<Vector3<f64>>,
    /// With a free end: its speed `‖Q_{N−1} − Q_{N−3}‖/(2Δt)` at most this, m/s.
    pub end_speed_max: Option<f64>,
    /// Soft-clearance plane per control point (N entries).
    pub point_planes: &'a [Option<HalfSpace>],
    /// Hard-clearance planes on curve points: (span j, u ∈ [0,1), plane).
    pub curve_planes: &'a [(usize, f64, HalfSpace)],
    pub dt: f64,
    pub wind: &'a Wind,
}

/// A solved sub-problem.
pub struct SubSolution {
    pub q: Vec<Vector3<f64>>,
    /// Largest soft-cone excess `max(‖a_c,i‖ − a_max, 0)`, recomputed from Q (not read off `s`).
    pub max_excess: f64,
    /// Clarabel's own solve time (s): the planner reads no clock of its own.
    pub solve_time_s: f64,
    /// Clarabel's interior-point iterations: the solve's work, the same on any machine.
    pub iterations: u32,
}

/// Sparse rows of `A x + z = b` in cone order, plus the cone list.
#[derive(Default)]
struct Rows {
    i: Vec<usize>,
    j: Vec<usize>,
    v: Vec<f64>,
    b: Vec<f64>,
}

impl Rows {
    fn push(&mut self, entries: &[(usize, f64)], b: f64) {
        let r = self.b.len();
        for &(j, v) in entries {
            if v != 0.0 {
                self.i.push(r);
                self.j.push(j);
                self.v.push(v);
            }
        }
        self.b.push(b);
    }
}

/// Uniform cubic B-spline weights of `Q_j..Q_{j+3}` at `u` of span j.
pub fn basis(u: f64) -> [f64; 4] {
    let (u2, u3, w) = (u * u, u * u * u, 1.0 - u);
    [
        w * w * w / 6.0,
        (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0,
        (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0,
        u3 / 6.0,
    ]
}

/// Knot coefficients of `a_c,i` on `Q_i, Q_{i+1}, Q_{i+2}`: `A_i` plus the self-drag `k·V̄_i`.
fn ctrl_acc_coeffs(dt: f64, wind: &Wind) -> [f64; 3] {
    let (a, k) = (1.0 / (dt * dt), wind.self_drag_per_mass / (2.0 * dt));
    [a - k, -2.0 * a, a + k]
}

/// Horizontal thrust-acceleration radius allowed in planar mode (z acceleration is zero there).
pub fn planar_hard_radius(cfg: &BackendConfig, wind: &Wind) -> Result<f64, PlanError> {
    let up = cfg.gravity + wind.acc.z; // upward specific thrust needed to hold altitude
    let tmax = cfg.thrust_max_weights * cfg.gravity;
    if !(up > 0.0 && tmax > up) {
        return Err(PlanError::InvalidInput(format!(
            "cannot hold altitude: needs {up:.2} m/s² of {tmax:.2}"
        )));
    }
    let tilt = cfg.tilt_max_deg.to_radians().tan() * up;
    Ok(tilt.min((tmax * tmax - up * up).sqrt()))
}

/// Where each variable sits in x = [Q (n x d); s (n - 2 acceleration slacks); sigma (n clearance slacks)].
#[derive(Clone, Copy)]
struct Layout {
    n: usize,
    d: usize,
    nq: usize,
    ns: usize,
    nx: usize,
}

impl Layout {
    fn q(&self, i: usize, k: usize) -> usize {
        i * self.d + k
    }
    fn s(&self, i: usize) -> usize {
        self.nq + i
    }
    fn sigma(&self, i: usize) -> usize {
        self.nq + self.ns + i
    }
}

/// The cost's upper-triangular P as triplets (duplicates are summed by Clarabel) and q:
/// k_e ||D3 Q||^2 + k_f ||s||^2 + k_c ||sigma||^2 + eps ||x - x0||^2.
fn cost(sp: &Subproblem, cfg: &BackendConfig, l: Layout) -> (Vec<usize>, Vec<usize>, Vec<f64>, Vec<f64>) {
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    let mut q = vec![0.0; l.nx];
    let eps = cfg.regulariser;
    const D3: [f64; 4] = [-1.0, 3.0, -3.0, 1.0];
    for w in 0..l.n.saturating_sub(3) {
        for k in 0..l.d {
            for (a, ca) in D3.iter().enumerate() {
                for (b, cb) in D3.iter().enumerate().skip(a) {
                    pi.push(l.q(w + a, k));
                    pj.push(l.q(w + b, k));
                    pv.push(2.0 * cfg.k_e * cfg.jerk_scale * ca * cb);
                }
            }
        }
    }
    for i in 0..l.n {
        for k in 0..l.d {
            pi.push(l.q(i, k));
            pj.push(l.q(i, k));
            pv.push(2.0 * eps);
            q[l.q(i, k)] = -2.0 * eps * sp.q0[i][k];
        }
        pi.push(l.sigma(i));
        pj.push(l.sigma(i));
        pv.push(2.0 * (cfg.k_c + eps));
    }
    for i in 0..l.ns {
        pi.push(l.s(i));
        pj.push(l.s(i));
        pv.push(2.0 * (cfg.k_f + eps));
    }
    (pi, pj, pv, q)
}

/// Zero cone (end conditions) and nonnegative cone (slacks, hard curve half-spaces, soft point
/// half-spaces: b - A x >= 0).
fn linear_rows(
    sp: &Subproblem,
    cfg: &BackendConfig,
    l: Layout,
    rows: &mut Rows,
    cones: &mut Vec<SupportedConeT<f64>>,
) -> Result<(), PlanError> {
    let (n, d) = (l.n, l.d);
    for &(i, p) in sp.fixed {
        if i >= n {
            return Err(PlanError::InvalidInput(format!("fixed index {i} out of range")));
        }
        for k in 0..d {
            rows.push(&[(l.q(i, k), 1.0)], p[k]);
        }
    }
    if let Some(p) = sp.end_position {
        for k in 0..d {
            let e = [
                (l.q(n - 3, k), 1.0 / 6.0),
                (l.q(n - 2, k), 4.0 / 6.0),
                (l.q(n - 1, k), 1.0 / 6.0),
            ];
            rows.push(&e, p[k]);
        }
    }
    cones.push(SupportedConeT::ZeroConeT(rows.b.len()));
    let nn0 = rows.b.len();
    for i in 0..l.ns {
        rows.push(&[(l.s(i), -1.0)], 0.0);
    }
    for i in 0..n {
        rows.push(&[(l.sigma(i), -1.0)], 0.0);
    }
    for &(j, u, h) in sp.curve_planes {
        if j + 3 >= n {
            return Err(PlanError::InvalidInput(format!("curve plane on span {j} out of range")));
        }
        let w = basis(u);
        let e: Vec<(usize, f64)> = (0..4)
            .flat_map(|m| (0..d).map(move |k| (l.q(j + m, k), -w[m] * h.n[k])))
            .collect();
        rows.push(&e, -(h.c + cfg.hard_clearance_m));
    }
    for (i, h) in sp.point_planes.iter().enumerate() {
        let Some(h) = h else { continue };
        let mut e: Vec<(usize, f64)> = (0..d).map(|k| (l.q(i, k), -h.n[k])).collect();
        e.push((l.sigma(i), -1.0));
        rows.push(&e, -(h.c + cfg.soft_clearance_m));
    }
    cones.push(SupportedConeT::NonnegativeConeT(rows.b.len() - nn0));
    Ok(())
}

/// Second-order cones on the thrust-produced knot accelerations (soft at a_max, hard at the
/// vehicle's tilt and thrust limits) and, if asked, on the velocity control points.
fn cone_rows(
    sp: &Subproblem,
    cfg: &BackendConfig,
    l: Layout,
    c: &[f64; 3],
    rows: &mut Rows,
    cones: &mut Vec<SupportedConeT<f64>>,
) -> Result<(), PlanError> {
    let d = l.d;
    let w = sp.wind.acc;
    let lin =
        |i: usize, k: usize, sign: f64| -> Vec<(usize, f64)> { (0..3).map(|j| (l.q(i + j, k), sign * c[j])).collect() };
    let shrink = 1.0 - cfg.hard_margin;
    let tan = cfg.tilt_max_deg.to_radians().tan();
    let planar_r = if cfg.planar {
        planar_hard_radius(cfg, sp.wind)? * shrink
    } else {
        0.0
    };
    let tmax = cfg.thrust_max_weights * cfg.gravity * shrink;
    for i in 0..l.ns {
        // Soft: ‖a_c‖ ≤ a_max + s_i.
        rows.push(&[(l.s(i), -1.0)], cfg.a_max);
        for k in 0..d {
            rows.push(&lin(i, k, -1.0), -w[k]);
        }
        cones.push(SupportedConeT::SecondOrderConeT(1 + d));
        if cfg.planar {
            // Hard: horizontal thrust acceleration within the tilt/thrust radius.
            rows.push(&[], planar_r);
            for k in 0..2 {
                rows.push(&lin(i, k, -1.0), -w[k]);
            }
            cones.push(SupportedConeT::SecondOrderConeT(3));
        } else {
            // Hard tilt: ‖τ_xy‖ ≤ tanθ·(g − a_c,z), τ = a_c − g e_z (NED, up is −z). Exact and convex.
            rows.push(&lin(i, 2, tan * shrink), tan * shrink * (cfg.gravity + w.z));
            for k in 0..2 {
                rows.push(&lin(i, k, -1.0), -w[k]);
            }
            cones.push(SupportedConeT::SecondOrderConeT(3));
            // Hard magnitude: ‖a_c − g e_z‖ ≤ thrust_max/m.
            rows.push(&[], tmax);
            for k in 0..3 {
                let g = if k == 2 { cfg.gravity } else { 0.0 };
                rows.push(&lin(i, k, -1.0), -w[k] - g);
            }
            cones.push(SupportedConeT::SecondOrderConeT(4));
        }
    }
    if let Some(vmax) = cfg.v_max {
        // ‖V_i‖ ≤ v_max on the velocity control points bounds the whole curve (convex hull).
        for i in 0..l.n - 1 {
            rows.push(&[], vmax);
            for k in 0..d {
                rows.push(&[(l.q(i + 1, k), -1.0 / sp.dt), (l.q(i, k), 1.0 / sp.dt)], 0.0);
            }
            cones.push(SupportedConeT::SecondOrderConeT(1 + d));
        }
    }
    if let (Some(vend), Some(_)) = (sp.end_speed_max, sp.end_position) {
        // End velocity of a uniform cubic B-spline: (Q_{N−1} − Q_{N−3}) / 2Δt.
        let n = l.n;
        rows.push(&[], 2.0 * sp.dt * vend);
        for k in 0..d {
            rows.push(&[(l.q(n - 1, k), -1.0), (l.q(n - 3, k), 1.0)], 0.0);
        }
        cones.push(SupportedConeT::SecondOrderConeT(1 + d));
    }
    Ok(())
}

/// Run Clarabel quietly within its iteration limit (no time limit: a plan is a function of its
/// inputs, not of how busy the computer is); its internal asserts must not take the planner
/// down. Returns the status, x, Clarabel's own solve time (s) and its iterations.
fn run_clarabel(
    p: (Vec<usize>, Vec<usize>, Vec<f64>, Vec<f64>),
    rows: Rows,
    cones: &[SupportedConeT<f64>],
    nx: usize,
    cfg: &BackendConfig,
) -> Result<(SolverStatus, Vec<f64>, f64, u32), PlanError> {
    let (pi, pj, pv, q) = p;
    if !pv.iter().chain(&q).chain(&rows.v).chain(&rows.b).all(|x| x.is_finite()) {
        return Err(PlanError::InvalidInput("non-finite number in the conic problem".into()));
    }
    let m = rows.b.len();
    let p_mat = CscMatrix::new_from_triplets(nx, nx, pi, pj, pv);
    let a_mat = CscMatrix::new_from_triplets(m, nx, rows.i, rows.j, rows.v);
    // Tolerances for a trajectory, not a certificate: 1e-6 on the gap and residuals (Clarabel's
    // default 1e-8), and the KKT refinement stopped at 1e-8 (1e-13), are far inside what the
    // plan is judged on (slack_tol on the soft excess, recomputed from the solution; the hard
    // limits' own margin). On the bench's replan: the same plan (duration within 1e-5 s) in 147
    // interior-point iterations instead of 176, 18 ms instead of 22-24 (2-core, 2026-12-24).
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(cfg.solver_max_iter)
        .tol_gap_abs(1e-6)
        .tol_gap_rel(1e-6)
        .tol_feas(1e-6)
        .iterative_refinement_reltol(1e-8)
        .iterative_refinement_abstol(1e-9)
        .build()
        .map_err(|e| PlanError::InvalidInput(format!("solver settings: {e}")))?;
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut s = DefaultSolver::new(&p_mat, &q, &a_mat, &rows.b, cones, settings)
            .map_err(|e| PlanError::Solver(format!("setup: {e}")))?;
        s.solve();
        Ok::<_, PlanError>((
            s.solution.status,
            s.solution.x,
            s.solution.solve_time,
            s.solution.iterations,
        ))
    }));
    match run {
        Ok(r) => r,
        Err(_) => Err(PlanError::Solver("Clarabel panicked".into())),
    }
}

/// Assemble and solve. Any status other than `Solved` is an error (`AlmostSolved` too: its
/// reduced tolerances could hide a violated hard limit).
pub fn solve(sp: &Subproblem, cfg: &BackendConfig) -> Result<SubSolution, PlanError> {
    let n = sp.q0.len();
    if n < 6 || sp.point_planes.len() != n {
        return Err(PlanError::InvalidInput(format!(
            "sub-problem needs ≥ 6 control points, got {n}"
        )));
    }
    let d = if cfg.planar { 2 } else { 3 };
    let l = Layout {
        n,
        d,
        nq: n * d,
        ns: n - 2,
        nx: n * d + (n - 2) + n,
    };
    let (ns, iq) = (l.ns, |i: usize, k: usize| l.q(i, k));
    let mut rows = Rows::default();
    let mut cones: Vec<SupportedConeT<f64>> = vec![];
    linear_rows(sp, cfg, l, &mut rows, &mut cones)?;
    let c = ctrl_acc_coeffs(sp.dt, sp.wind);
    let w = sp.wind.acc;
    cone_rows(sp, cfg, l, &c, &mut rows, &mut cones)?;
    let (status, x, solve_time_s, iterations) = run_clarabel(cost(sp, cfg, l), rows, &cones, l.nx, cfg)?;
    if status == SolverStatus::MaxIterations {
        return Err(PlanError::IterationLimit(cfg.solver_max_iter));
    }
    if status != SolverStatus::Solved {
        return Err(PlanError::Solver(format!(
            "Clarabel status {status:?} (dt {:.4} s)",
            sp.dt
        )));
    }
    let mut out = sp.q0.to_vec();
    for (i, p) in out.iter_mut().enumerate() {
        for k in 0..d {
            p[k] = x[iq(i, k)];
        }
    }
    if !out.iter().all(super::finite3) {
        return Err(PlanError::Solver("non-finite solution".into()));
    }
    let max_excess = (0..ns)
        .map(|i| {
            let ac: Vector3<f64> = (0..3).map(|j| out[i + j] * c[j]).sum::<Vector3<f64>>() - w;
            let norm = if cfg.planar { ac.xy().norm() } else { ac.norm() };
            (norm - cfg.a_max).max(0.0)
        })
        .fold(0.0, f64::max);
    Ok(SubSolution {
        q: out,
        max_excess,
        solve_time_s,
        iterations,
    })
}
