//! The experiment figures' unit tests.

use super::*;
use serde_json::json;

fn obs() -> ObserverConfig {
    ObserverConfig::paper_iwso()
}

#[test]
fn the_delay_figure_draws_the_wso_row_as_a_level_across_the_windows() {
    let rows = vec![
        json!({ "observer": "wso", "t_w_s": null, "delay_s": 1.71 }),
        json!({ "observer": "iwso", "t_w_s": 0.0, "delay_s": 0.63 }),
        json!({ "observer": "iwso", "t_w_s": 3.0, "delay_s": 0.21 }),
        json!({ "observer": "iwso", "t_w_s": 5.0, "delay_s": 0.11 }),
    ];
    let fig = figure("delay", &rows, &obs(), 3, None).unwrap();
    let curves = &fig.plots[0].curves;
    let wso = curves
        .iter()
        .find(|c| c.label.starts_with("WSO"))
        .expect("the WSO row is drawn");
    assert_eq!(wso.points, vec![(0.0, 1.71), (5.0, 1.71)]);
    assert!(wso.label.contains("1.71 s"), "{}", wso.label);
    let iwso = curves.iter().find(|c| c.label.starts_with("IWSO")).unwrap();
    assert_eq!(iwso.points, vec![(0.0, 0.63), (3.0, 0.21), (5.0, 0.11)]);
    assert_eq!(fig.x_desc, "sliding window t_w (s)");
    assert_eq!(fig.plots[0].y_desc, "delay (s)");
}

#[test]
fn the_paper_values_are_drawn_where_the_tables_give_them() {
    let r4: Vec<Value> = (1..=8)
        .map(|v| {
            json!({ "v_w_max": v as f64, "paper_rmse_n": super::super::PAPER_R4[v - 1], "rmse_force_n": 0.04 * v as f64,
                    "noise_floor_n": 0.03, "rmse_noise_free_n": 0.035 * v as f64 })
        })
        .collect();
    let fig = figure("r4", &r4, &obs(), 3, None).unwrap();
    let paper = fig.plots[0].curves.iter().find(|c| c.mark == Mark::Paper).unwrap();
    assert_eq!(paper.points.len(), 8);
    assert_eq!(paper.points[7], (8.0, 0.33));
    assert_eq!(fig.plots[0].y_desc, "force-estimate RMSE (N)");
    assert!(fig.x_desc.ends_with("(m/s)"), "{}", fig.x_desc);
    assert!(fig.title.contains("Table R4"), "{}", fig.title);
    let r6: Vec<Value> = (1..=6).map(|v| json!({ "v_w_y": v as f64, "lee_rate": 0.5 })).collect();
    let fig = figure("r6", &r6, &obs(), 3, None).unwrap();
    let paper = fig.plots[0].curves.iter().find(|c| c.mark == Mark::Paper).unwrap();
    assert_eq!(paper.points[0], (1.0, 50.0));
    assert_eq!(paper.points[3], (4.0, 100.0));
    assert_eq!(fig.plots[0].curves[0].points[0], (1.0, 50.0), "the rate is drawn in %");
}

#[test]
fn every_figure_names_its_axes_with_units_and_says_what_is_compared() {
    let x_units = ["(m/s)", "(s)", "k_e", "k_f"];
    let rows = |x: &str, keys: &[&str]| -> Vec<Value> {
        (1..=3)
            .map(|i| {
                let mut o = serde_json::Map::new();
                o.insert(x.into(), json!(i as f64));
                for k in keys {
                    o.insert((*k).into(), json!(0.1 * i as f64));
                }
                Value::Object(o)
            })
            .collect()
    };
    let cases = [
        ("r10", rows("v_w_max", &["rmse_baseline_m", "rmse_iwso_m"])),
        (
            "r1",
            rows(
                "k_e",
                &[
                    "max_distance_m",
                    "min_clearance_m",
                    "paper_max_distance_m",
                    "mean_sq_jerk",
                ],
            ),
        ),
        (
            "r2",
            rows(
                "k_f",
                &["max_acc", "paper_max_acc", "max_distance_m", "paper_max_distance_m"],
            ),
        ),
        (
            "r5",
            rows(
                "v_w_x",
                &[
                    "max_vel",
                    "rest_max_vel",
                    "paper_max_vel",
                    "max_acc",
                    "max_ctrl_acc",
                    "paper_max_acc",
                    "energy_j",
                    "rest_energy_j",
                    "paper_energy_j",
                ],
            ),
        ),
    ];
    for (name, rows) in cases {
        let fig = figure(name, &rows, &obs(), 3, None).unwrap();
        assert!(!fig.title.starts_with("experiment"), "{name}: {}", fig.title);
        assert!(
            x_units.iter().any(|u| fig.x_desc.contains(u)),
            "{name}: x {}",
            fig.x_desc
        );
        for p in &fig.plots {
            assert!(p.y_desc.ends_with(')'), "{name}: y {}", p.y_desc);
            assert!(p.curves.iter().all(|c| c.points.len() == 3), "{name}: {}", p.caption);
        }
    }
    assert!(figure("r3", &[], &obs(), 3, None).is_none(), "r3 is drawn as its map");
}

#[test]
fn the_r4_figure_draws_its_two_exact_state_curves_so_that_both_show() {
    let rows = vec![json!({
        "v_w_max": 1.0, "rmse_force_n": 0.05, "rmse_noise_free_n": 0.049, "rmse_force_estimator_n": 0.24,
        "noise_floor_n": 0.03, "paper_rmse_n": 0.05
    })];
    let f = figure("r4", &rows, &obs(), 3, None).expect("r4 is drawn");
    let c = &f.plots[0].curves;
    assert_eq!(c.len(), 5, "{:?}", c.iter().map(|c| &c.label).collect::<Vec<_>>());
    assert!(c[0].width > c[1].width, "the first wide, underneath");
    assert!(c[2].label.contains("gps"));
}
