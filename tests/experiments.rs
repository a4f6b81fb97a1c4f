//! The paper's observer experiments, headless on the simulator through the companion's own code
//! path (`wind-driver experiment ...` prints the same rows).

use wind_driver::cmd::experiment::{PAPER_R4, delay, r4, r7, r10};
use wind_driver::config::CompanionConfig;
use wind_driver::estimation::observer::{Coordinates, ObserverConfig};

fn col(rows: &[serde_json::Value], key: &str) -> Vec<f64> {
    rows.iter().map(|r| r[key].as_f64().unwrap()).collect()
}

#[test]
fn r4_paper_gains_reproduce_table_r4() {
    let c = CompanionConfig::paper();
    let rmse = col(&r4(&c.observer.observer, &c, 3).unwrap(), "rmse_force_n");
    println!("r4 paper gains: {rmse:.3?}");
    // Through an EKF's telemetry (the PX4 SIH figures) the estimator's own errors dominate in
    // light wind: measured 0.23 N at 1 m/s against 0.05 N, 0.35 against 0.38 N at 8 m/s.
    let est = col(&r4(&c.observer.observer, &c, 3).unwrap(), "rmse_force_estimator_n");
    println!("r4 paper gains through the estimator: {est:.3?}");
    assert!(est[0] > 3.0 * rmse[0], "{est:?} vs {rmse:?}");
    assert!(est.iter().all(|e| (0.15..0.5).contains(e)), "{est:?}");
    for (i, (r, p)) in rmse.iter().zip(PAPER_R4).enumerate() {
        assert!((r - p).abs() <= 0.2 * p, "v_max {}: {r} vs {p}", i + 1);
    }
    assert!(rmse.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn r4_wind_coordinates_undo_the_tilt_of_the_drag() {
    // Tilted into 8 m/s wind, R A Rᵀ mixes the 2x larger axial drag into the horizontal force, so
    // the force itself is not piecewise quadratic though the wind is.
    let mut c = CompanionConfig::paper();
    let wind = col(&r4(&c.observer.observer, &c, 3).unwrap(), "rmse_force_n")[7];
    c.observer.observer.coordinates = Coordinates::Force;
    let force = col(&r4(&c.observer.observer, &c, 3).unwrap(), "rmse_force_n")[7];
    println!("r4 8 m/s: wind coordinates {wind:.3} N, force coordinates {force:.3} N");
    assert!(wind < 0.85 * force, "{wind} vs {force}");
    assert!(force > 1.2 * PAPER_R4[7], "{force}");
}

#[test]
fn r4_default_observer_beats_the_paper() {
    let c = CompanionConfig::bundled();
    let rows = r4(&c.observer.observer, &c, 3).unwrap();
    let (rmse, floor, smooth) = (
        col(&rows, "rmse_force_n"),
        col(&rows, "noise_floor_n"),
        col(&rows, "rmse_noise_free_n"),
    );
    println!(
        "r4 default (roots 3, t_w 0.5): {rmse:.4?}\n  noise floor {floor:.4?}\n  vs noise-free truth {smooth:.4?}"
    );
    // v_max = 1: the truth carries the 0.05 m/s white wind noise, 0.031 N, itself above 0.6 x
    // 0.05 N; the estimate comes within 10 % of that floor and is 0.6x against the smooth truth.
    assert!(
        floor[0] > 0.6 * PAPER_R4[0] && rmse[0] <= 1.1 * floor[0],
        "{} vs {}",
        rmse[0],
        floor[0]
    );
    assert!(smooth.iter().zip(PAPER_R4).all(|(s, p)| *s <= 0.6 * p), "{smooth:?}");
    for (i, (r, p)) in rmse.iter().zip(PAPER_R4).enumerate().skip(1) {
        assert!(*r <= 0.6 * p, "v_max {}: {r} vs 0.6 x {p}", i + 1);
    }
}

#[test]
fn r4_faster_observers_do_not_get_under_the_noise_floor() {
    // Raising the roots only passes more of the white noise (and, fed forward, destabilises).
    let c = CompanionConfig::bundled();
    let at = |root: f64| {
        let obs = ObserverConfig {
            root_per_s: root,
            ..c.observer.observer.clone()
        };
        r4(&obs, &c, 3).unwrap()[0]["rmse_force_n"].as_f64().unwrap()
    };
    let (r3, r6, r10) = (at(3.0), at(6.0), at(10.0));
    println!("r4 v_max 1, roots 3 / 6 / 10 per s: {r3:.4} / {r6:.4} / {r10:.4} N");
    assert!(r6 > r3 && r10 > 2.0 * r3, "{r3} {r6} {r10}");
}

#[test]
fn r10_iwso_feedforward_is_under_a_third_of_the_baseline() {
    let c = CompanionConfig::paper();
    let rows = r10(&c.observer.observer, &c, 3).unwrap();
    let (base, ff) = (col(&rows, "rmse_baseline_m"), col(&rows, "rmse_iwso_m"));
    println!("r10 paper gains: baseline {base:.3?} IWSO-FF {ff:.4?}");
    for (b, f) in base.iter().zip(&ff) {
        assert!(*f <= b / 3.0, "{f} vs {b}");
    }
    // Through an EKF's telemetry feed-forward wins at every wind, by least where it is weak
    // (measured 2026-12-25: 0.069 against 0.091 m at 1 m/s, 0.121 against 0.731 m at 8 m/s): the
    // estimator's slow errors, not the wind, are then what the loop fights.
    let (base_e, ff_e) = (
        col(&rows, "rmse_baseline_estimator_m"),
        col(&rows, "rmse_iwso_estimator_m"),
    );
    println!("r10 paper gains through the estimator: baseline {base_e:.3?} IWSO-FF {ff_e:.3?}");
    assert!(ff_e[7] <= 0.3 * base_e[7], "{ff_e:?} vs {base_e:?}");
    assert!(ff_e.iter().all(|f| (0.04..0.2).contains(f)), "{ff_e:?}");
    let c = CompanionConfig::bundled();
    let ff_tuned = col(&r10(&c.observer.observer, &c, 3).unwrap(), "rmse_iwso_m");
    println!("r10 default IWSO-FF {ff_tuned:.4?}");
    assert!(ff_tuned[7] <= 0.05, "8 m/s: {}", ff_tuned[7]);
}

#[test]
fn r7_sixth_order_diverges_seventh_is_bounded() {
    let rows = r7(&CompanionConfig::paper(), 3).unwrap();
    let f = |i: usize, k: &str| rows[i][k].as_f64().unwrap();
    assert_eq!((&rows[0]["plant"], &rows[0]["order"]), (&"idealised".into(), &6.into()));
    assert_eq!(rows[0]["diverged"], true);
    assert_eq!(rows[1]["diverged"], false);
    assert!((f(1, "final_error") + 0.009776).abs() < 3e-4);
    // On the simulator pushed by 0.3 R3(t) N: against the exact 8th order, the 6th's excess
    // error grows about 4x over the last 5 s, the 7th's stays put near 0.3 x -0.0098 N.
    assert_eq!((&rows[2]["plant"], &rows[2]["order"]), (&"sitl".into(), &6.into()));
    assert_eq!(rows[2]["diverged"], true);
    assert!(
        f(2, "excess_final").abs() > 3.0 * f(2, "excess_at_20s").abs(),
        "{:?}",
        rows[2]
    );
    assert_eq!(rows[3]["diverged"], false);
    assert!(f(3, "excess_final").abs() < 0.004, "{:?}", rows[3]);
}

#[test]
fn delay_shrinks_with_the_window() {
    let rows = delay(&CompanionConfig::paper(), 3).unwrap();
    let d = col(&rows, "delay_s");
    println!("delays: {d:?}");
    // docs/maths.md §3.3: WSO 1.77 s, IWSO t_w = 0: 0.65 s, t_w = 3 s: 0.23 s.
    assert!(
        (d[0] - 1.77).abs() < 0.1 && (d[1] - 0.65).abs() < 0.05 && (d[4] - 0.23).abs() < 0.05,
        "{d:?}"
    );
    assert!(d.windows(2).all(|w| w[1] < w[0]), "{d:?}");
}
