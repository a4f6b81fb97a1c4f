//! The planner experiments' trends with numbers: r1, r2, r5 (back end), r3, r6 (front end).

use serde_json::Value;
use wind_driver::cmd::experiment::{r1, r2, r3, r5, r6};

fn col(rows: &[Value], key: &str) -> Vec<f64> {
    rows.iter()
        .map(|r| r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}")))
        .collect()
}

#[test]
fn r1_sweeps_k_e_on_the_lee_path() {
    let rows = r1().unwrap();
    assert_eq!(rows.len(), 8);
    assert_eq!(col(&rows, "k_e"), [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]);
    assert!(col(&rows, "max_acc").iter().all(|a| a.is_finite() && *a > 0.0));
    let d = col(&rows, "max_distance_m");
    assert!(d.iter().all(|d| *d > 0.0 && *d < 2.0), "lee side, near the face: {d:?}");
    // Table R1: from k_e = 0.5 on the distance falls with k_e, by a fifth or more over the sweep
    // (the paper: 0.78 -> 0.49 m); the acceleration gets smoother with k_e.
    assert!(d[1..].windows(2).all(|w| w[1] < w[0]), "{d:?}");
    assert!(d[7] < 0.8 * d[1], "{d:?}");
    let jerk = col(&rows, "mean_sq_jerk");
    assert!(jerk.windows(2).all(|w| w[1] < w[0]), "{jerk:?}");
}

#[test]
fn r2_max_acc_falls_with_k_f_and_stays_above_the_soft_limit() {
    let rows = r2().unwrap();
    assert_eq!(col(&rows, "k_f"), [0.5, 1.0, 1.5, 2.0, 2.5]);
    let a = col(&rows, "max_acc");
    assert!(a.iter().all(|a| *a > 3.0), "the soft limit is exceeded: {a:?}");
    assert!(a.windows(2).all(|w| w[1] < w[0]), "falls as k_f grows: {a:?}");
    assert!(col(&rows, "max_distance_m").iter().all(|d| *d > 0.0));
}

#[test]
fn r5_tailwind_is_faster_harder_cheaper() {
    let rows = r5().unwrap();
    assert_eq!(col(&rows, "v_w_x"), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    let up = |k: &str| col(&rows, k).windows(2).all(|w| w[1] > w[0]);
    assert!(up("max_vel"), "{:?}", col(&rows, "max_vel"));
    assert!(up("max_acc"), "{:?}", col(&rows, "max_acc"));
    let e = col(&rows, "energy_j");
    assert!(e.windows(2).all(|w| w[1] < w[0]), "{e:?}");
    let t = col(&rows, "duration_s");
    assert!(t.windows(2).all(|w| w[1] < w[0]), "{t:?}");
    // At rest at the goal: soft-feasible, at most 15 % slower than the time-optimal bound, and
    // like the bound fastest at 2-3 m/s of tailwind, dearer at 6 than at 1.
    let (rest, bound) = (col(&rows, "rest_duration_s"), col(&rows, "bound_duration_s"));
    assert!(rows.iter().all(|r| r["rest_soft_feasible"] == true));
    for (t, b) in rest.iter().zip(&bound) {
        assert!(t >= b && *t < 1.15 * b, "{rest:?} against {bound:?}");
    }
    let e = col(&rows, "rest_energy_j");
    assert!(e[1] < e[0] && e[5] > e[0], "{e:?}");
    assert!(bound[1] < bound[0] && bound[5] > bound[2], "{bound:?}");
}

#[test]
fn r3_sides_follow_the_table() {
    let rows = r3().unwrap();
    assert_eq!(rows.len(), 9);
    let side: Vec<&str> = rows.iter().map(|r| r["side"].as_str().unwrap()).collect();
    assert_eq!(
        side,
        ["lee", "lee", "lee", "lee", "lee", "lee", "windward", "lee", "windward"]
    );
    assert_eq!(col(&rows, "k5")[..7], [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]);
    assert_eq!(rows[8]["v_w_y"].as_f64(), Some(0.0));
}

#[test]
fn r6_lee_rate_grows_with_the_wind() {
    let rows = r6(3).unwrap();
    assert_eq!(col(&rows, "v_w_y"), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    let rate = col(&rows, "lee_rate");
    assert!(rate.windows(2).all(|w| w[1] >= w[0]), "{rate:?}");
    assert!(rate[2] >= 0.8, "{rate:?}");
    assert!(rate[3..].iter().all(|r| *r == 1.0), "{rate:?}");
}
