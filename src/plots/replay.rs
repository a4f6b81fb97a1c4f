//! The figures of `replay --out`: the wind the observer estimates from the log, and the
//! controller re-run against the commands the log holds, with their difference (the two
//! thrust curves lie on each other when the replay is exact).

use super::figure::{Curve, Figure, Mark, Plot, SECOND, THIRD};
use super::flight::{REFERENCE, VEHICLE};
use crate::replay::shadow::{ControllerRow, ShadowRow};

/// `wind.png`: north and east, the slow product (what WIND_COV sends and the planner takes)
/// over the observer's fast estimate, on the vehicle clock.
pub fn replay_wind_figure(rows: &[ShadowRow]) -> Figure {
    type Get = fn(&ShadowRow) -> (f64, f64);
    let axes: [(&str, Get); 2] = [
        ("north", |r| (r.wind_n_est, r.wind_n_fast)),
        ("east", |r| (r.wind_e_est, r.wind_e_fast)),
    ];
    let plots = axes
        .iter()
        .map(|(name, get)| {
            Plot::new(
                format!("{name} wind, estimated from the log"),
                format!("{name} (m/s)"),
                vec![
                    Curve::new(
                        "fast (the observer's)",
                        rows.iter().map(|r| (r.t, get(r).1)).collect(),
                        SECOND,
                        Mark::Line,
                    )
                    .width(1),
                    Curve::new(
                        "filtered (WIND_COV, the planner)",
                        rows.iter().map(|r| (r.t, get(r).0)).collect(),
                        THIRD,
                        Mark::Line,
                    ),
                ],
            )
        })
        .collect();
    let mut fig = Figure::new("replay: the wind estimate", "vehicle time (s)", plots);
    fig.width = 1100;
    fig
}

/// `controller.png`: the normalised thrust recorded (wide) and re-computed (thin, on top), their
/// difference, and the angle between the recorded and re-computed attitudes.
pub fn replay_controller_figure(rows: &[ControllerRow]) -> Figure {
    let series = |f: fn(&ControllerRow) -> f64| rows.iter().map(|r| (r.t, f(r))).collect::<Vec<_>>();
    let thrust = Plot::new(
        "normalised thrust: recorded and replayed",
        "thrust (0..1)",
        vec![
            Curve::new("recorded", series(|r| r.thrust_recorded), REFERENCE, Mark::Line).width(5),
            Curve::new("replayed", series(|r| r.thrust_shadow), VEHICLE, Mark::Line).width(1),
        ],
    );
    // The difference in a unit that its ticks can show: an exact replay differs by f32 rounding
    // (1e-8), a changed configuration by tenths.
    let d = series(|r| r.thrust_shadow - r.thrust_recorded);
    let largest = d
        .iter()
        .map(|p| p.1.abs())
        .filter(|x| x.is_finite())
        .fold(0.0f64, f64::max);
    let exp = if largest > 0.0 {
        largest.log10().floor() as i32
    } else {
        0
    };
    let scale = 10f64.powi(-exp);
    let mut diff = Plot::new(
        "replayed - recorded thrust",
        if exp == 0 {
            "difference (0..1)".to_string()
        } else {
            format!("difference (x 1e{exp})")
        },
        vec![
            Curve::new(
                "thrust",
                d.iter().map(|(t, x)| (*t, x * scale)).collect(),
                VEHICLE,
                Mark::Line,
            )
            .width(1),
        ],
    );
    diff.min_span = 1.0;
    diff.include_zero = true;
    let mut angle = Plot::new(
        "angle between the recorded and the replayed attitude",
        "angle (deg)",
        vec![Curve::new("attitude", series(|r| r.attitude_diff_deg), THIRD, Mark::Line).width(1)],
    );
    angle.min_span = 1e-4;
    angle.include_zero = true;
    let mut fig = Figure::new(
        "replay: the controller re-run",
        "vehicle time (s)",
        vec![thrust, diff, angle],
    );
    fig.width = 1100;
    fig
}

#[cfg(test)]
mod tests {
    use super::*;

    fn controller(diff: f64) -> Vec<ControllerRow> {
        (0..100)
            .map(|k| ControllerRow {
                t: f64::from(k) * 0.01,
                thrust_recorded: 0.5,
                thrust_shadow: 0.5 + if k % 10 == 0 { diff } else { 0.0 },
                attitude_diff_deg: 0.0,
            })
            .collect()
    }

    #[test]
    fn the_recorded_thrust_shows_under_the_replayed_and_their_difference_in_readable_units() {
        let f = replay_controller_figure(&controller(6e-8));
        assert_eq!(f.x_desc, "vehicle time (s)");
        let [recorded, replayed] = [&f.plots[0].curves[0], &f.plots[0].curves[1]];
        assert!(
            recorded.width > replayed.width,
            "the recorded curve is drawn wider, underneath"
        );
        assert_eq!(f.plots[1].y_desc, "difference (x 1e-8)");
        let top = f.plots[1].curves[0].points.iter().map(|p| p.1).fold(0.0f64, f64::max);
        assert!((top - 6.0).abs() < 1e-6, "{top}");
        // A changed configuration differs by tenths: plotted as it is.
        assert_eq!(
            replay_controller_figure(&controller(0.2)).plots[1].y_desc,
            "difference (x 1e-1)"
        );
        assert_eq!(
            replay_controller_figure(&controller(0.0)).plots[1].y_desc,
            "difference (0..1)"
        );
    }
}
