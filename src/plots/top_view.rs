//! The planner's top view: obstacles, the wind's risk cells, the planned path(s) and the flown
//! track, seen from above with east to the right and north up (inputs are local NED).

use super::figure::segments;
use super::{err, register_font};
use crate::planning::obstacles::Shape;
use nalgebra::Vector3;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// What to draw. Points are local NED (m); only north and east are used.
#[derive(Debug, Clone, Default)]
pub struct TopView {
    pub shapes: Vec<Shape>,
    /// The map's bounds (NED, m).
    pub bounds: (Vector3<f64>, Vector3<f64>),
    /// Centres of cells with a wind risk (NED, m) and the cell size (m).
    pub risk_cells: Vec<Vector3<f64>>,
    pub cell_m: f64,
    /// Named planned paths, drawn in order (the last one on top).
    pub plans: Vec<(String, Vec<Vector3<f64>>)>,
    /// The measured positions.
    pub track: Vec<Vector3<f64>>,
    /// The route's start and its goals in order (NED, m): marked and numbered.
    pub waypoints: Vec<Vector3<f64>>,
}

const PLAN_COLOURS: [RGBColor; 4] = [BLUE, GREEN, MAGENTA, CYAN];

/// Draw `view` into a PNG at `path`.
pub fn write_top_view(view: &TopView, path: &Path, title: &str) -> Result<(), String> {
    register_font();
    let (lo, hi) = view.bounds;
    if !(lo.iter().chain(hi.iter()).all(|v| v.is_finite()) && hi.x > lo.x && hi.y > lo.y) {
        return Err(format!("top view: bounds {lo:?} .. {hi:?} are empty"));
    }
    // Keep metres square: the longer side gets 1000 px. A strip on the right (east) holds the
    // legend, so that it hides no path.
    let strip = 0.45 * (hi.y - lo.y).max(4.0);
    let (w, h) = (hi.y - lo.y + strip, hi.x - lo.x);
    let scale = 1000.0 / w.max(h);
    let size = (((w * scale) as u32).max(300) + 80, ((h * scale) as u32).max(300) + 80);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(lo.y..hi.y + strip, lo.x..hi.x)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .draw()
        .map_err(err)?;
    let half = view.cell_m / 2.0;
    let risk = RGBColor(255, 170, 60).mix(0.45).filled();
    let cells = chart
        .draw_series(
            view.risk_cells
                .iter()
                .map(|c| Rectangle::new([(c.y - half, c.x - half), (c.y + half, c.x + half)], risk)),
        )
        .map_err(err)?;
    if !view.risk_cells.is_empty() {
        cells
            .label("wind risk cells")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], risk));
    }
    draw_shapes(&mut chart, &view.shapes)?;
    for (i, (name, pts)) in view.plans.iter().enumerate() {
        let colour = PLAN_COLOURS[i % PLAN_COLOURS.len()];
        chart
            .draw_series(segments(
                &pts.iter().map(|p| (p.y, p.x)).collect::<Vec<_>>(),
                colour.stroke_width(2),
            ))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    if !view.track.is_empty() {
        chart
            .draw_series(segments(
                &view.track.iter().map(|p| (p.y, p.x)).collect::<Vec<_>>(),
                RED.stroke_width(1),
            ))
            .map_err(err)?
            .label("flown")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    }
    for (k, p) in view.waypoints.iter().enumerate() {
        let (label, style) = if k == 0 {
            ("start".to_string(), BLACK.filled())
        } else {
            (format!("goal {k}"), BLACK.stroke_width(2))
        };
        chart
            .draw_series([EmptyElement::at((p.y, p.x))
                + Circle::new((0, 0), 6, style)
                + Text::new(label, (8, -16), ("sans-serif", 15).into_font())])
            .map_err(err)?;
    }
    if !view.plans.is_empty() || !view.track.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// The obstacles from above (x east, y north), filled grey.
pub(super) fn draw_shapes<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    shapes: &[Shape],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let grey = RGBColor(90, 90, 90).filled();
    for s in shapes {
        match s {
            Shape::Box { center, half } => {
                chart
                    .draw_series([Rectangle::new(
                        [
                            (center.y - half.y, center.x - half.x),
                            (center.y + half.y, center.x + half.x),
                        ],
                        grey,
                    )])
                    .map_err(err)?;
            }
            Shape::Cylinder { center_xy, radius, .. } => {
                let ring: Vec<(f64, f64)> = (0..=48)
                    .map(|k| {
                        let a = std::f64::consts::TAU * f64::from(k) / 48.0;
                        (center_xy[1] + radius * a.sin(), center_xy[0] + radius * a.cos())
                    })
                    .collect();
                chart.draw_series([Polygon::new(ring, grey)]).map_err(err)?;
            }
        }
    }
    Ok(())
}

/// `shapes` moved by `by` (NED, m): a route's obstacles, takeoff-relative, in the log's frame.
pub fn shifted(shapes: &[Shape], by: Vector3<f64>) -> Vec<Shape> {
    shapes
        .iter()
        .map(|s| match s {
            Shape::Box { center, half } => Shape::Box {
                center: center + by,
                half: *half,
            },
            Shape::Cylinder {
                center_xy,
                radius,
                z_min,
                z_max,
            } => Shape::Cylinder {
                center_xy: [center_xy[0] + by.x, center_xy[1] + by.y],
                radius: *radius,
                z_min: z_min + by.z,
                z_max: z_max + by.z,
            },
        })
        .collect()
}
