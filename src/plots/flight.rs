//! A flight's own figures: `position.png` (north, east, up against the reference, and the
//! position error in a panel of its own) and `track.png` (the horizontal track from above).

use super::figure::{Curve, FOURTH, Figure, Mark, PAPER, Plot, SECOND, THIRD, TRUTH, segments};
use super::{err, register_font};
use crate::flight::LogRow;
use crate::planning::obstacles::Shape;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// The reference (wide, light, drawn first) and the vehicle (narrow, on top): where they overlap
/// both stay visible.
pub const REFERENCE: RGBColor = RGBColor(110, 170, 255);
pub const VEHICLE: RGBColor = RGBColor(215, 30, 30);

/// The position error (vehicle - reference) per axis (north, east, up) and its norm (m), on the
/// vehicle clock.
pub fn position_errors(rows: &[LogRow]) -> [Vec<(f64, f64)>; 4] {
    let e = |r: &LogRow| [r.n - r.ref_n, r.e - r.ref_e, -(r.d - r.ref_d)];
    let mut out: [Vec<(f64, f64)>; 4] = Default::default();
    for r in rows {
        let v = e(r);
        for (k, x) in v.iter().enumerate() {
            out[k].push((r.t, *x));
        }
        out[3].push((r.t, v.iter().map(|x| x * x).sum::<f64>().sqrt()));
    }
    out
}

/// The vehicle times the mission and the landing begin and the thrust is cut (the first row of
/// each phase), in order.
pub fn phase_starts(rows: &[LogRow]) -> Vec<(&'static str, f64)> {
    let mut out = Vec::new();
    for (phase, name) in [("mission", "mission"), ("land", "landing"), ("idle", "touchdown")] {
        if let Some(r) = rows.iter().find(|r| r.phase == phase) {
            out.push((name, r.t));
        }
    }
    out
}

/// Dashed vertical lines over `(lo, hi)` at the phases' starts, one legend entry; None when
/// the flight reached none of them.
fn phase_marks(rows: &[LogRow], (lo, hi): (f64, f64)) -> Option<Curve> {
    let starts = phase_starts(rows);
    if starts.is_empty() || lo > hi {
        return None;
    }
    let mut points = Vec::new();
    for (_, t) in &starts {
        points.extend([(*t, lo), (*t, hi), (f64::NAN, f64::NAN)]);
    }
    let names: Vec<&str> = starts.iter().map(|(n, _)| *n).collect();
    Some(Curve::new(format!("starts: {}", names.join(", ")), points, PAPER, Mark::Dashed).width(1))
}

/// `position.png`: north, east and up against the reference, then the error.
pub fn position_figure(rows: &[LogRow], title: &str) -> Figure {
    type Get = fn(&LogRow) -> (f64, f64);
    let axes: [(&str, Get); 3] = [
        ("north", |r| (r.ref_n, r.n)),
        ("east", |r| (r.ref_e, r.e)),
        ("up", |r| (-r.ref_d, -r.d)),
    ];
    let mut plots: Vec<Plot> = axes
        .iter()
        .map(|(name, get)| {
            let mut p = Plot::new(
                format!("{name}: reference and vehicle"),
                format!("{name} (m)"),
                vec![
                    Curve::new(
                        "reference",
                        rows.iter().map(|r| (r.t, get(r).0)).collect(),
                        REFERENCE,
                        Mark::Line,
                    )
                    .width(5),
                    Curve::new(
                        "vehicle",
                        rows.iter().map(|r| (r.t, get(r).1)).collect(),
                        VEHICLE,
                        Mark::Line,
                    )
                    .width(1),
                ],
            );
            p.min_span = 0.5;
            let span = rows
                .iter()
                .flat_map(|r| [get(r).0, get(r).1])
                .fold((f64::MAX, f64::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
            if let Some(marks) = phase_marks(rows, span) {
                p.curves.push(marks);
            }
            p
        })
        .collect();
    let [n, e, u, norm] = position_errors(rows);
    let mut err = Plot::new(
        "position error, vehicle - reference",
        "error (m)",
        vec![
            Curve::new("north", n, SECOND, Mark::Line).width(1),
            Curve::new("east", e, THIRD, Mark::Line).width(1),
            Curve::new("up", u, FOURTH, Mark::Line).width(1),
            Curve::new("norm", norm, TRUTH, Mark::Line),
        ],
    );
    err.min_span = 0.1;
    plots.push(err);
    let mut fig = Figure::new(format!("{title}: position"), "vehicle time (s)", plots).note(
        "The summary's RMSE is judged from 2 s after the takeoff to the mission's end (the landing is left out).",
    );
    fig.width = 1200;
    fig.panel_height = 260;
    fig
}

/// `position.png` with the simulator's truth: a last panel tells the three errors apart, as
/// norms: the estimate against the reference (what the companion sees and tracks), the truth
/// against the reference (what the vehicle flew), and the estimate against the truth (the
/// autopilot's own error, which no controller flying on it can see or beat).
pub fn position_figure_with_truth(rows: &[LogRow], truth: &[super::WindTruth], title: &str) -> Figure {
    let mut fig = position_figure(rows, title);
    let mut three: [Vec<(f64, f64)>; 3] = Default::default();
    for r in rows {
        let Some(e) = super::tracking_truth::three_errors(r, truth) else {
            continue;
        };
        for (k, x) in e.into_iter().enumerate() {
            three[k].push((r.t, x));
        }
    }
    if three[0].is_empty() {
        return fig;
    }
    let [seen, flown, floor] = three;
    let mut p = Plot::new(
        "error norms: on the estimate, on the truth, and the estimate's own",
        "error (m)",
        vec![
            Curve::new("estimate - reference (tracked)", seen, VEHICLE, Mark::Line).width(1),
            Curve::new("truth - reference (flown)", flown, TRUTH, Mark::Line),
            Curve::new("estimate - truth (the estimator's error)", floor, THIRD, Mark::Line).width(1),
        ],
    );
    p.min_span = 0.1;
    fig.plots.push(p);
    fig
}

/// `track.png`: the horizontal track from above, east to the right and north up, over the
/// obstacles (in the log's frame) when the flight had a world.
pub fn write_track_plot(rows: &[LogRow], obstacles: &[Shape], path: &Path, title: &str) -> Result<(), String> {
    register_font();
    let root = BitMapBackend::new(path, (800, 820)).into_drawing_area();
    draw_track_over(&root, rows, obstacles, title)?;
    root.present().map_err(err)
}

/// The track's coordinates: (east, north) in metres to pixels.
pub type TrackCoords = Cartesian2d<RangedCoordf64, RangedCoordf64>;

/// Draw the track on `root` over `obstacles` (grey, under the paths); returns the chart's
/// coordinates (the tests read pixels with them).
pub fn draw_track_over<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[LogRow],
    obstacles: &[Shape],
    title: &str,
) -> Result<TrackCoords, String>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(err)?;
    let (lo, hi) = rows.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
        (
            lo.min(r.n).min(r.e).min(r.ref_n).min(r.ref_e),
            hi.max(r.n).max(r.e).max(r.ref_n).max(r.ref_e),
        )
    });
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 1.0) };
    // Both axes span the same metres (a square stays square), with a wider margin above and to
    // the right for the legend.
    let (pad, room) = (((hi - lo) * 0.1).max(0.5), ((hi - lo) * 0.25).max(1.0));
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{title}: horizontal track (from above)"), ("sans-serif", 20))
        .margin(10)
        .margin_right(25)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d((lo - pad)..(hi + room), (lo - pad)..(hi + room))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    super::top_view::draw_shapes(&mut chart, obstacles)?;
    let reference: Vec<(f64, f64)> = rows.iter().map(|r| (r.ref_e, r.ref_n)).collect();
    let vehicle: Vec<(f64, f64)> = rows.iter().map(|r| (r.e, r.n)).collect();
    chart
        .draw_series(segments(&reference, REFERENCE.stroke_width(6)))
        .map_err(err)?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], REFERENCE.stroke_width(6)));
    chart
        .draw_series(segments(&vehicle, VEHICLE.stroke_width(2)))
        .map_err(err)?
        .label("vehicle")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], VEHICLE.stroke_width(2)));
    if let Some(first) = vehicle.first() {
        chart
            .draw_series([Circle::new(*first, 5, TRUTH.filled())])
            .map_err(err)?
            .label("takeoff")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, TRUTH.filled()));
    }
    // Where the thrust was cut on the ground, else where the log ends.
    let down = rows.iter().find(|r| r.phase == "idle").or(rows.last());
    if let Some(r) = down {
        chart
            .draw_series([Cross::new((r.e, r.n), 7, TRUTH.stroke_width(3))])
            .map_err(err)?
            .label(if r.phase == "idle" {
                "touchdown"
            } else {
                "end of the log"
            })
            .legend(|(x, y)| Cross::new((x + 10, y), 5, TRUTH.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(120, 120, 120))
        .draw()
        .map_err(err)?;
    Ok(chart.as_coord_spec().clone())
}
