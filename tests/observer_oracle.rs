//! The observers against the reference figures of docs/maths.md §3.4 and §3.6 (the oracles of
//! its §9), in the same idealised plant: m v' = u + F, u = −F̂ − 2 m v.

use nalgebra::Vector3;
use wind_driver::cmd::experiment::idealised_errors;
use wind_driver::estimation::observer::{ObserverConfig, ObserverKind};
use wind_sitl::physics::wind::{R15Wind, WindField, r3_polynomial};

/// Errors F − F̂ over `t_end` seconds for a disturbance F(t), on the oracles' idealised plant.
fn run(cfg: &ObserverConfig, dt: f64, t_end: f64, prior: f64, force: impl FnMut(f64) -> f64) -> Vec<(f64, f64)> {
    let force = std::cell::RefCell::new(force);
    idealised_errors(cfg, dt, t_end, prior, |t| (force.borrow_mut())(t))
}

fn rmse(e: &[(f64, f64)]) -> f64 {
    (e.iter().map(|(_, x)| x * x).sum::<f64>() / e.len() as f64).sqrt()
}

#[test]
fn iwso_reproduces_table_r4() {
    // Table R4 and the oracle's IWSO (t_w = 3 s, A = 0.615) figures.
    let paper = [0.05, 0.09, 0.13, 0.17, 0.21, 0.25, 0.29, 0.33];
    let oracle = [0.051, 0.086, 0.124, 0.162, 0.202, 0.241, 0.280, 0.320];
    let cfg = ObserverConfig::paper_iwso();
    for (i, vmax) in (1..=8).map(f64::from).enumerate() {
        let mut wind = R15Wind::new(vmax, 0.05, 7 + i as u64);
        let e = run(&cfg, 0.01, 25.0, 0.0, |t| 0.615 * wind.velocity(t, &Vector3::zeros()).x);
        let r = rmse(&e);
        println!(
            "v_max {vmax}: IWSO force RMSE {r:.4} N (paper {}, oracle {})",
            paper[i], oracle[i]
        );
        assert!(
            (r - paper[i]).abs() <= 0.2 * paper[i],
            "v_max {vmax}: {r} vs paper {}",
            paper[i]
        );
        assert!(
            (r - oracle[i]).abs() <= 0.1 * oracle[i] + 0.003,
            "v_max {vmax}: {r} vs oracle {}",
            oracle[i]
        );
    }
}

#[test]
fn wso_is_about_six_times_worse() {
    let mut wind = R15Wind::new(5.0, 0.05, 3);
    let iwso = rmse(&run(&ObserverConfig::paper_iwso(), 0.01, 25.0, 0.0, |t| {
        0.615 * wind.velocity(t, &Vector3::zeros()).x
    }));
    let mut wind = R15Wind::new(5.0, 0.05, 3);
    let wso = rmse(&run(&ObserverConfig::paper_wso(), 0.01, 25.0, 0.0, |t| {
        0.615 * wind.velocity(t, &Vector3::zeros()).x
    }));
    assert!(wso / iwso > 4.5 && wso / iwso < 7.0, "WSO {wso} IWSO {iwso}");
}

#[test]
fn zero_window_degenerates_to_wso_with_gain_l2() {
    let mut cfg = ObserverConfig::paper_iwso();
    cfg.window_s = Some(0.0);
    let wso = ObserverConfig {
        kind: ObserverKind::Wso,
        gains: Some(vec![1.5]),
        ..ObserverConfig::paper_wso()
    };
    let a = run(&cfg, 0.01, 20.0, 0.0, |t| (0.3 * t).sin());
    let b = run(&wso, 0.01, 20.0, 0.0, |t| (0.3 * t).sin());
    for (x, y) in a.iter().zip(&b) {
        assert!((x.1 - y.1).abs() < 1e-12);
    }
}

#[test]
fn repeated_roots_converge_at_half_per_second() {
    // Constant disturbance from a wrong start: e ~ t^2 e^{-0.5 t}; log(|e| / t^2) falls at 0.5 /s.
    let cfg = ObserverConfig {
        window_s: None,
        ..ObserverConfig::paper_iwso()
    };
    let e = run(&cfg, 0.001, 60.0, 0.0, |_| 2.0);
    let at = |t: f64| {
        let (tt, x) = e[(t / 0.001) as usize];
        (x.abs() / (tt * tt)).ln()
    };
    let rate = (at(30.0) - at(50.0)) / 20.0;
    println!("decay rate {rate:.4} /s");
    assert!((rate - 0.5).abs() < 0.03, "rate {rate}");
}

#[test]
fn r3_sixth_order_diverges_seventh_stays_bounded() {
    let cfg = |n: usize| ObserverConfig {
        kind: ObserverKind::Iwso,
        order: n,
        root_per_s: 1.0,
        window_s: None,
        ..ObserverConfig::paper_iwso()
    };
    let p0 = r3_polynomial(0.0);
    let e6 = run(&cfg(6), 0.001, 25.0, p0, r3_polynomial);
    let e7 = run(&cfg(7), 0.001, 25.0, p0, r3_polynomial);
    let end = |e: &[(f64, f64)]| e.last().unwrap().1;
    println!("e(25): n=6 {:.4}, n=7 {:.5}", end(&e6), end(&e7));
    // highorder.py: n=6 -0.062 and growing; n=7 bias -0.0098 (= F^(7) / λ^7).
    assert!((end(&e6) + 0.06246).abs() < 0.001, "n=6 {}", end(&e6));
    assert!(
        end(&e6).abs() > e6[(20.0 / 0.001) as usize].1.abs(),
        "n=6 still growing"
    );
    assert!((end(&e7) + 0.009776).abs() < 0.0003, "n=7 {}", end(&e7));
}
