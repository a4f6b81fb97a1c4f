//! Scenario tests: Table R3 scenario vs the Python oracle, Tables R1/R2/R5 trends, hard limits,
//! degenerate inputs. Rows are printed (`cargo test --release -- --nocapture`).

use super::*;
use crate::cmd::planner_scenarios::{R3_LEE_PATH, r3_box};
use nalgebra::Vector3;

fn v3(x: f64, y: f64) -> Vector3<f64> {
    Vector3::new(x, y, 0.0)
}

/// The R3 obstacle as the oracle sees it: the 0.1 m cell centres of the occupied grid.
struct CellCloud(Vec<Vector3<f64>>);

impl CellCloud {
    fn r3() -> Self {
        let mut pts = vec![];
        for i in 40..60 {
            for j in 35..65 {
                pts.push(v3((i as f64 + 0.5) * 0.1, (j as f64 + 0.5) * 0.1));
            }
        }
        CellCloud(pts)
    }
}

impl Clearance for CellCloud {
    fn nearest_within(&self, p: &Vector3<f64>, max_m: f64) -> Option<(Vector3<f64>, f64)> {
        let (o, d) = self
            .0
            .iter()
            .map(|o| (*o, (p - o).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        (d <= max_m).then_some((o, d))
    }
}

fn r3_request(time: TimeAllocation) -> PlanRequest {
    let path: Vec<_> = R3_LEE_PATH.iter().map(|&(x, y)| v3(x, y)).collect();
    PlanRequest {
        start: EndState::rest(path[0]),
        path,
        terminal: TerminalCondition::Rest,
        time,
        wind: Wind::default(),
        initial_yaw: 0.0,
    }
}

/// Oracle settings: no re-linearisation, the oracle's 1e-9 regulariser, no thrust limit in play.
fn oracle_cfg(k_e: f64, k_f: f64) -> BackendConfig {
    BackendConfig {
        k_e,
        k_f,
        k_c: 1.0,
        relinearise: 0,
        regulariser: 1e-9,
        ..BackendConfig::default()
    }
}

/// (max of y − 6.5 over samples with 4 < x < 6, max |a|): the oracle's figures.
fn lee_dist_and_acc(p: &Plan) -> (f64, f64) {
    let d = p
        .samples
        .iter()
        .filter(|s| s.p.x > 4.0 && s.p.x < 6.0)
        .map(|s| s.p.y - 6.5)
        .fold(f64::MIN, f64::max);
    (d, p.max_acc)
}

/// Mean squared jerk over the knot spans (smoothness of the acceleration).
fn mean_sq_jerk(p: &Plan) -> f64 {
    let s = &p.segments[0];
    let n = s.control_points.len() - 3;
    (0..n)
        .map(|j| s.eval((j as f64 + 0.5) * s.dt).jerk.norm_squared())
        .sum::<f64>()
        / n as f64
}

const ORACLE_Q_BASE: [(f64, f64); 33] = [
    (2.050000, 4.050000),
    (2.050000, 4.050000),
    (2.050000, 4.050000),
    (2.057893, 4.080259),
    (2.080664, 4.160179),
    (2.124356, 4.299674),
    (2.194037, 4.500546),
    (2.293771, 4.757848),
    (2.426582, 5.061261),
    (2.594420, 5.396463),
    (2.798135, 5.746496),
    (3.037437, 6.093143),
    (3.310868, 6.418295),
    (3.615768, 6.705321),
    (3.948241, 6.940442),
    (4.303127, 7.114099),
    (4.674117, 7.222203),
    (5.054619, 7.263478),
    (5.437999, 7.237311),
    (5.817338, 7.143765),
    (6.185378, 6.986777),
    (6.534821, 6.775414),
    (6.858550, 6.523800),
    (7.150040, 6.249376),
    (7.403767, 5.971155),
    (7.615619, 5.707979),
    (7.783306, 5.476779),
    (7.906769, 5.290829),
    (7.988590, 5.158005),
    (8.033577, 5.080094),
    (8.050000, 5.050000),
    (8.050000, 5.050000),
    (8.050000, 5.050000),
];

#[test]
fn r3_matches_oracle_control_points() {
    // backend_socp2.solve2(ke=2.5, kf=2, kc=1, vnom=2, Am=0): Solved, maxdist 0.7527, max|a| 3.0001.
    let p = plan(
        &r3_request(TimeAllocation::FixedSpeed(2.0)),
        &oracle_cfg(2.5, 2.0),
        &CellCloud::r3(),
    )
    .unwrap();
    let q = p.control_points();
    assert_eq!(q.len(), ORACLE_Q_BASE.len());
    let err = q
        .iter()
        .zip(ORACLE_Q_BASE)
        .map(|(a, (x, y))| (a - v3(x, y)).norm())
        .fold(0.0, f64::max);
    let (d, a) = lee_dist_and_acc(&p);
    println!("oracle comparison: max |Q − Q_py| = {err:.2e} m, maxdist {d:.4} (py 0.7527), max|a| {a:.4} (py 3.0001)");
    assert!(err < 1e-4, "{err}");
    assert!((d - 0.7527).abs() < 0.01 && (a - 3.0001).abs() < 0.03);
}

#[test]
fn r3_box_min_time_is_safe() {
    // Default config (3 solves per speed, re-linearised half-spaces), analytic box map.
    let cfg = BackendConfig::default();
    let map = r3_box();
    for time in [TimeAllocation::FixedSpeed(2.0), TimeAllocation::MinTime] {
        let p = plan(&r3_request(time), &cfg, &map).unwrap();
        let (d, a) = lee_dist_and_acc(&p);
        let inside = p
            .samples
            .iter()
            .filter(|s| {
                map.nearest_within(&s.p, 1.0)
                    .is_some_and(|(_, d)| d < cfg.hard_clearance_m)
            })
            .count();
        println!(
            "R3 {time:?}: v_nom {:.3} T {:.2} s maxdist {d:.3} max|a| {a:.3} max|a_c| {:.3} thrust {:.2} tilt {:.1}° \
             clearance {:.3} excess {:.1e} solves {} solver {:.1} ms",
            p.stats.v_nom,
            p.duration,
            p.max_ctrl_acc,
            p.max_thrust_acc,
            p.max_tilt_deg,
            p.min_clearance,
            p.max_excess,
            p.stats.solves,
            p.stats.solver_ms
        );
        assert_eq!(inside, 0, "samples inside the box inflated by r_hard");
        let r = cfg.hard_clearance_m; // the stricter, rectangular inflation as well
        let in_rect = |p: &Vector3<f64>| p.x > 4.0 - r && p.x < 6.0 + r && p.y > 3.5 - r && p.y < 6.5 + r;
        assert!(!p.samples.iter().any(|s| in_rect(&s.p)));
        assert!(p.min_clearance >= cfg.hard_clearance_m);
        assert!(d > 0.0, "must pass on the lee side");
    }
}

#[test]
fn r1_k_e_sweep() {
    let (map, mut rows) = (CellCloud::r3(), vec![]);
    println!("Table R1 (k_f=0, k_c=1, v_nom=2): k_e, max dist to side, max|a|, mean jerk²");
    for k in 0..8 {
        let k_e = 0.5 * k as f64;
        let cfg = BackendConfig {
            regulariser: 1e-6,
            ..oracle_cfg(k_e, 0.0)
        };
        let p = plan(&r3_request(TimeAllocation::FixedSpeed(2.0)), &cfg, &map).unwrap();
        let (d, a) = lee_dist_and_acc(&p);
        let j = mean_sq_jerk(&p);
        let py = [1.2118, 0.7805, 0.7798, 0.7791, 0.7784, 0.7777, 0.7770, 0.7763][k];
        println!("  k_e={k_e:.1}: dist {d:.4} (py {py:.4}) max|a| {a:.4} jerk² {j:.2}");
        rows.push((k_e, d, a, j));
    }
    for w in rows.windows(2) {
        if w[0].0 >= 2.5 {
            assert!(w[1].1 < w[0].1, "distance must decrease for k_e > 2.5: {w:?}");
        }
        if w[0].0 >= 0.5 {
            assert!(w[1].3 < w[0].3, "jerk must decrease with k_e: {w:?}");
        }
    }
}

#[test]
fn r2_k_f_sweep() {
    let map = CellCloud::r3();
    let mut prev = f64::INFINITY;
    println!("Table R2 (k_e=2.5, k_c=1, v_nom=3): k_f, max|a|, max dist");
    for k_f in [0.5, 1.0, 1.5, 2.0, 2.5] {
        let p = plan(
            &r3_request(TimeAllocation::FixedSpeed(3.0)),
            &oracle_cfg(2.5, k_f),
            &map,
        )
        .unwrap();
        let (d, a) = lee_dist_and_acc(&p);
        let py = [
            (0.5, 6.2522, 0.3219),
            (1.0, 6.2594, 0.3220),
            (1.5, 6.2618, 0.3220),
            (2.0, 6.2631, 0.3220),
            (2.5, 6.2639, 0.3220),
        ];
        let (_, pa, pd) = py.iter().find(|r| r.0 == k_f).copied().unwrap_or_default();
        println!(
            "  k_f={k_f:.1}: max|a| {a:.4} (py {pa:.4}) dist {d:.4} (py {pd:.4}) hard: thrust {:.2} m/s² tilt {:.1}°",
            p.max_thrust_acc, p.max_tilt_deg
        );
        assert!(a > 3.0 && a <= prev + 0.05, "{a} vs {prev}");
        prev = a;
    }
}

/// Thrust envelope figures must stay inside the real limit.
fn assert_within_hard_limit(p: &Plan, cfg: &BackendConfig) {
    let tmax = cfg.thrust_max_weights * cfg.gravity;
    for s in &p.samples {
        let tau = s.a - Vector3::new(0.0, 0.0, cfg.gravity); // no wind in these cases
        assert!(tau.norm() <= tmax * (1.0 + 1e-6), "thrust {} > {tmax}", tau.norm());
        let tilt = tau.xy().norm().atan2(-tau.z).to_degrees();
        assert!(tilt <= cfg.tilt_max_deg + 1e-4, "tilt {tilt}");
    }
}

#[test]
fn hard_cone_holds_at_aggressive_speeds() {
    let cfg = BackendConfig::default();
    let map = r3_box();
    let mut bound = false;
    println!("hard cone, R3 scenario, fixed v_nom (planar, tilt ≤ 35° ⇒ |a_c| ≤ 6.87 m/s²):");
    for v in [3.0, 3.2, 3.4, 3.6, 3.8, 4.0, 8.0] {
        match plan(&r3_request(TimeAllocation::FixedSpeed(v)), &cfg, &map) {
            Ok(p) => {
                println!(
                    "  v_nom {v}: max|a| {:.3} tilt {:.2}° thrust {:.2} excess {:.2}",
                    p.max_acc, p.max_tilt_deg, p.max_thrust_acc, p.max_excess
                );
                assert_within_hard_limit(&p, &cfg);
                bound |= p.max_tilt_deg > 34.9;
            }
            Err(e) => {
                println!("  v_nom {v}: {e}");
                assert!(matches!(e, PlanError::Solver(_) | PlanError::Unsafe(_)));
            }
        }
    }
    assert!(bound, "the hard cone never became active");

    // 3D: a fast climb (NED: up is −z). Thrust magnitude bounds the climb, tilt the turn.
    let cfg3 = BackendConfig {
        planar: false,
        ..BackendConfig::default()
    };
    let path = vec![
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(6.0, 0.0, -6.0),
        Vector3::new(12.0, 4.0, -6.0),
    ];
    let (mut solved, mut active) = (0, false);
    for v in [3.0, 4.0, 5.0, 6.0, 7.0] {
        let req = PlanRequest {
            start: EndState::rest(path[0]),
            path: path.clone(),
            terminal: TerminalCondition::Rest,
            time: TimeAllocation::FixedSpeed(v),
            wind: Wind::default(),
            initial_yaw: 0.0,
        };
        match plan(&req, &cfg3, &BoxObstacles::default()) {
            Ok(p) => {
                println!(
                    "  3D climb v_nom {v}: max|a| {:.2} thrust {:.2} (≤ {:.2}) tilt {:.2}°",
                    p.max_acc,
                    p.max_thrust_acc,
                    1.8 * 9.81,
                    p.max_tilt_deg
                );
                assert_within_hard_limit(&p, &cfg3);
                solved += 1;
                active |= p.max_thrust_acc > 0.99 * 1.8 * 9.81 || p.max_tilt_deg > 34.9;
            }
            Err(e) => println!("  3D climb v_nom {v}: {e}"),
        }
    }
    assert!(solved > 0 && active, "3D hard limit never active");
}

#[test]
fn r5_tailwind_receding_free_end() {
    // 20 m straight along +x, tailwind +x, A/m = 0.41 with the self-drag term: the wind helps only
    // while faster than the vehicle and airspeed costs thrust, which also bounds the speed.
    let path = vec![v3(0.0, 0.0), v3(20.0, 0.0)];
    let cfg = BackendConfig {
        v_nom_max: 12.0,
        ..BackendConfig::default()
    };
    let ecfg = EnergyConfig::default();
    let run = |vw: f64, terminal| {
        let wind = Wind::with_self_drag(Vector3::new(vw, 0.0, 0.0), 0.41);
        let req = PlanRequest {
            path: path.clone(),
            start: EndState::rest(path[0]),
            terminal,
            time: TimeAllocation::MinTime,
            wind,
            initial_yaw: 0.0,
        };
        let p = plan_receding(&req, &cfg, &RecedingConfig::default(), &BoxObstacles::default()).unwrap();
        let e = propulsion_energy(&p.samples, &wind, &ecfg).unwrap();
        (p, e)
    };
    println!("Table R5 (receding 7.5 m horizons, free end velocity): v_w, T, max vel, max acc, energy");
    let mut prev: Option<(f64, f64, f64)> = None;
    for vw in 1..=6 {
        let (p, e) = run(vw as f64, TerminalCondition::Free);
        println!(
            "  v_w={vw}: T {:.2} s max vel {:.2} max acc {:.2} (ctrl {:.2}) E {:.1} J ({} horizons, {} solves, {:.0} ms)",
            p.duration,
            p.max_speed,
            p.max_acc,
            p.max_ctrl_acc,
            e.energy_j,
            p.segments.len(),
            p.stats.solves,
            p.stats.solver_ms
        );
        assert_within_hard_limit_wind(&p, &cfg, vw as f64);
        if let Some((v, a, en)) = prev {
            assert!(
                p.max_speed > v && p.max_acc > a && e.energy_j < en,
                "trend broken at v_w={vw}"
            );
        }
        prev = Some((p.max_speed, p.max_acc, e.energy_j));
    }
    // At rest at the goal: every horizon's end speed leaves room to stop, so the chain stays
    // soft-feasible and near the time-optimal bound, which itself is fastest at 2-3 m/s: braking
    // against a strong tailwind (a_max − 0.41·v_w at low speed) costs more than it gave.
    println!("  at rest at the goal: v_w, T, the time-optimal bound, max vel, E");
    let mut durations = vec![];
    for vw in 0..=6 {
        let (p, e) = run(vw as f64, TerminalCondition::Rest);
        let bound = rest_to_rest_min_time(20.0, cfg.a_max, 0.41, vw as f64).unwrap();
        println!(
            "  v_w={vw}: T {:.2} s (bound {bound:.2}) max vel {:.2} E {:.1} J",
            p.duration, p.max_speed, e.energy_j
        );
        assert!(p.soft_feasible, "v_w={vw}: excess {:.3}", p.max_excess);
        assert!(p.segments.last().unwrap().end_state().v.norm() < 1e-6);
        assert!(
            p.duration >= bound && p.duration < 1.15 * bound,
            "v_w={vw}: T {:.2} s against the bound {bound:.2} s",
            p.duration
        );
        assert_within_hard_limit_wind(&p, &cfg, vw as f64);
        durations.push((p.duration, bound));
    }
    assert!(
        durations[2].0 < durations[0].0 && durations[6].0 > durations[3].0,
        "{durations:?}"
    );
}

#[test]
fn stopping_speed_and_the_time_optimal_bound() {
    let line = [v3(0.0, 0.0), v3(10.0, 0.0)];
    // No wind, no drag: v = √(2·f·a·d).
    let v = stopping_speed(&line, 3.0, 0.5, &Wind::default());
    assert!((v - (2.0f64 * 0.5 * 3.0 * 10.0).sqrt()).abs() < 1e-6, "{v}");
    // With the same drag, a tailwind lowers it and a headwind raises it; one too strong to brake
    // against gives 0.
    let calm = stopping_speed(&line, 3.0, 1.0, &Wind::with_self_drag(Vector3::zeros(), 0.41));
    assert!(calm > 60f64.sqrt(), "the drag helps to brake: {calm}");
    let tail = stopping_speed(
        &line,
        3.0,
        1.0,
        &Wind::with_self_drag(Vector3::new(4.0, 0.0, 0.0), 0.41),
    );
    let head = stopping_speed(
        &line,
        3.0,
        1.0,
        &Wind::with_self_drag(Vector3::new(-4.0, 0.0, 0.0), 0.41),
    );
    assert!(tail < calm && head > calm, "{tail} {calm} {head}");
    assert_eq!(
        stopping_speed(
            &line,
            3.0,
            1.0,
            &Wind::with_self_drag(Vector3::new(8.0, 0.0, 0.0), 0.41)
        ),
        0.0
    );
    // A crosswind takes thrust off braking; the worst segment of a turn decides.
    let cross = stopping_speed(
        &line,
        3.0,
        1.0,
        &Wind::with_self_drag(Vector3::new(0.0, 4.0, 0.0), 0.41),
    );
    assert!(cross < calm && cross > tail, "{cross}");
    let turn = [v3(0.0, 0.0), v3(5.0, 0.0), v3(5.0, 5.0)];
    let wind = Wind::with_self_drag(Vector3::new(0.0, 4.0, 0.0), 0.41);
    assert!(stopping_speed(&turn, 3.0, 1.0, &wind) < stopping_speed(&line, 3.0, 1.0, &wind));
    // The bound: no wind and no drag gives 2√(D/a); with drag the numbers of a 1D integration.
    let t0 = rest_to_rest_min_time(20.0, 3.0, 1e-9, 0.0).unwrap();
    assert!((t0 - 2.0 * (20.0f64 / 3.0).sqrt()).abs() < 1e-3, "{t0}");
    let t: Vec<f64> = (0..=6)
        .map(|w| rest_to_rest_min_time(20.0, 3.0, 0.41, w as f64).unwrap())
        .collect();
    for (got, want) in t.iter().zip([5.66, 5.45, 5.34, 5.34, 5.48, 5.81, 6.55]) {
        assert!((got - want).abs() < 0.02, "{t:?}");
    }
    assert_eq!(rest_to_rest_min_time(20.0, 3.0, 0.41, 7.4), None);
}

fn assert_within_hard_limit_wind(p: &Plan, cfg: &BackendConfig, vw: f64) {
    let wind = Wind::with_self_drag(Vector3::new(vw, 0.0, 0.0), 0.41);
    for s in &p.samples {
        let tau = s.a - wind.accel_at(&s.v) - Vector3::new(0.0, 0.0, cfg.gravity);
        assert!(tau.xy().norm().atan2(-tau.z).to_degrees() <= cfg.tilt_max_deg + 1e-3);
        assert!(tau.norm() <= cfg.thrust_max_weights * cfg.gravity * (1.0 + 1e-6));
    }
}

#[test]
fn degenerate_inputs_are_errors() {
    let cfg = BackendConfig::default();
    let map = r3_box();
    let good = r3_request(TimeAllocation::FixedSpeed(2.0));
    let nan = f64::NAN;
    let mut cases: Vec<(&str, PlanRequest, BackendConfig)> = vec![];
    let mut add = |name, f: &dyn Fn(&mut PlanRequest, &mut BackendConfig)| {
        let (mut r, mut c) = (good.clone(), cfg.clone());
        f(&mut r, &mut c);
        cases.push((name, r, c));
    };
    add("empty path", &|r, _| r.path.clear());
    add("one waypoint", &|r, _| r.path.truncate(1));
    add("two identical waypoints", &|r, _| {
        r.path = vec![v3(2.05, 4.05), v3(2.05, 4.05)]
    });
    add("NaN waypoint", &|r, _| r.path[3].x = nan);
    add("infinite waypoint", &|r, _| r.path[3].y = f64::INFINITY);
    add("NaN start", &|r, _| r.start.v.x = nan);
    add("NaN wind", &|r, _| r.wind.acc.y = nan);
    add("NaN terminal", &|r, _| {
        r.terminal = TerminalCondition::State {
            v: Vector3::new(nan, 0.0, 0.0),
            a: Vector3::zeros(),
        }
    });
    add("zero speed", &|r, _| r.time = TimeAllocation::FixedSpeed(0.0));
    add("NaN speed", &|r, _| r.time = TimeAllocation::FixedSpeed(nan));
    add("zero ds", &|_, c| c.ds = 0.0);
    add("huge path", &|r, _| r.path = vec![v3(0.0, 0.0), v3(1e12, 0.0)]);
    add("k_e = 0 without regulariser", &|_, c| {
        c.k_e = 0.0;
        c.regulariser = 0.0;
    });
    add("r_hard < vehicle radius", &|_, c| c.vehicle_radius_m = 0.3);
    add("NaN weight", &|_, c| c.k_c = nan);
    add("tilt ≥ 90°", &|_, c| c.tilt_max_deg = 90.0);
    add("start beyond the hard limit", &|r, _| {
        r.start.a = Vector3::new(20.0, 0.0, 0.0)
    });
    add("start inside the obstacle", &|r, _| {
        r.start = EndState::rest(v3(5.0, 5.0));
    });
    add("wind stronger than thrust", &|r, _| {
        r.wind.acc = Vector3::new(0.0, 0.0, 9.0)
    });
    for (name, req, c) in &cases {
        let r = plan(req, c, &map);
        println!(
            "  {name}: {}",
            r.as_ref().map(|_| "Ok".to_string()).unwrap_or_else(|e| e.to_string())
        );
        assert!(r.is_err(), "{name} should fail");
        let rr = plan_receding(req, c, &RecedingConfig::default(), &map);
        assert!(rr.is_err(), "{name} (receding) should fail");
    }
    assert!(
        plan_receding(
            &good,
            &cfg,
            &RecedingConfig {
                horizon_m: 0.0,
                ..Default::default()
            },
            &map
        )
        .is_err()
    );
    // A path straight through the box: either refused or provably clear, never a collision.
    let mut through = good.clone();
    through.path = vec![v3(2.0, 5.0), v3(8.0, 5.0)];
    through.start = EndState::rest(through.path[0]);
    match plan(&through, &cfg, &map) {
        Ok(p) => assert!(p.min_clearance >= cfg.vehicle_radius_m),
        Err(e) => println!("  path through obstacle: {e}"),
    }
}
