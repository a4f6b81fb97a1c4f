//! The paper's observer experiments, headless on the simulator through the companion's own code
//! path (`wind-driver experiment ...` prints the same rows).

use wind_driver::config::CompanionConfig;
use wind_driver::experiment::{delay, r4, r7, r10};

const PAPER_R4: [f64; 8] = [0.05, 0.09, 0.13, 0.17, 0.21, 0.25, 0.29, 0.33];

fn col(rows: &[serde_json::Value], key: &str) -> Vec<f64> {
    rows.iter().map(|r| r[key].as_f64().unwrap()).collect()
}

fn tuned() -> CompanionConfig {
    CompanionConfig::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/companion-tuned-iwso.toml"
    )))
    .unwrap()
}

#[test]
fn r4_paper_gains_reproduce_table_r4_up_to_6_m_s() {
    let c = CompanionConfig::bundled();
    let rmse = col(&r4(&c.observer.observer, &c, 3).unwrap(), "rmse_force_n");
    println!("r4 paper gains: {rmse:.3?}");
    for (i, (r, p)) in rmse.iter().zip(PAPER_R4).enumerate() {
        if i < 6 {
            assert!((r - p).abs() <= 0.2 * p, "v_max {}: {r} vs {p}", i + 1);
        }
    }
    // It grows with the wind throughout (above 6 m/s faster than the paper's linear fit: the
    // simulator's drag is not linear in the airspeed).
    assert!(rmse.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn r4_tuned_observer_beats_the_paper() {
    let c = tuned();
    let rmse = col(&r4(&c.observer.observer, &c, 3).unwrap(), "rmse_force_n");
    println!("r4 tuned: {rmse:.3?}");
    // v_max = 1: the truth carries 0.05 m/s white wind noise (0.031 N), which no observer tracks.
    assert!(rmse[0] <= 0.7 * PAPER_R4[0], "{}", rmse[0]);
    for (i, (r, p)) in rmse.iter().zip(PAPER_R4).enumerate().skip(1) {
        assert!(*r <= 0.6 * p, "v_max {}: {r} vs 0.6 x {p}", i + 1);
    }
}

#[test]
fn r10_iwso_feedforward_is_under_a_third_of_the_baseline() {
    let c = CompanionConfig::bundled();
    let rows = r10(&c.observer.observer, &c, 3).unwrap();
    let (base, ff) = (col(&rows, "rmse_baseline_m"), col(&rows, "rmse_iwso_m"));
    println!("r10 paper gains: baseline {base:.3?} IWSO-FF {ff:.4?}");
    for (b, f) in base.iter().zip(&ff) {
        assert!(*f <= b / 3.0, "{f} vs {b}");
    }
    let c = tuned();
    let ff_tuned = col(&r10(&c.observer.observer, &c, 3).unwrap(), "rmse_iwso_m");
    println!("r10 tuned IWSO-FF {ff_tuned:.4?}");
    assert!(ff_tuned[7] <= 0.05, "8 m/s: {}", ff_tuned[7]);
}

#[test]
fn r7_sixth_order_diverges_seventh_is_bounded() {
    let rows = r7();
    assert_eq!(rows[0]["order"], 6);
    assert_eq!(rows[0]["diverged"], true);
    assert_eq!(rows[1]["diverged"], false);
    assert!((rows[1]["final_error"].as_f64().unwrap() + 0.009776).abs() < 3e-4);
}

#[test]
fn delay_shrinks_with_the_window() {
    let rows = delay(&CompanionConfig::bundled(), 3).unwrap();
    let d = col(&rows, "delay_s");
    println!("delays: {d:?}");
    // Spec §9: WSO 1.77 s, IWSO t_w = 0: 0.65 s, t_w = 3 s: 0.23 s.
    assert!(
        (d[0] - 1.77).abs() < 0.1 && (d[1] - 0.65).abs() < 0.05 && (d[4] - 0.23).abs() < 0.05,
        "{d:?}"
    );
    assert!(d.windows(2).all(|w| w[1] < w[0]), "{d:?}");
}
