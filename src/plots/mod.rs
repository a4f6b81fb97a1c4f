//! Flight plots (PNG, plotters with a bundled DejaVu Sans so no system font is needed): every
//! figure is a `figure::Figure` (title, notes, panels on one named x axis, units, the paper's
//! values); `flight` draws a flight's position and track, `wind` the wind estimate against the
//! simulator's truth, `top_view` the planner's map.

pub mod figure;
mod flight;
mod replay;
mod top_view;
mod tracking_truth;
pub mod wind;

pub use figure::{Curve, Figure, Legend, Mark, Plot, write_figure};
pub use flight::{
    REFERENCE as REFERENCE_COLOUR, VEHICLE as VEHICLE_COLOUR, draw_track_over, phase_starts, position_errors,
    position_figure, position_figure_with_truth,
};
pub use replay::{replay_controller_figure, replay_wind_figure};
pub use top_view::{TopView, shifted, write_top_view};
pub use tracking_truth::TrackingTruth;
pub use wind::{TruthColumns, WindErrors, WindTruth, truth_at, wind_figure, wind_series, write_csv_with_truth};

use crate::flight::LogRow;
use crate::planning::obstacles::Shape;
use plotters::prelude::*;
use std::path::Path;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

pub(crate) fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// `position.png`, `track.png` and `wind.png` of a flight whose truth is not known (a real
/// vehicle): the wind figure shows the estimate alone.
pub fn write_flight_plots(
    rows: &[LogRow],
    obstacles: &[Shape],
    dir: &Path,
    title: &str,
) -> Result<Vec<String>, String> {
    write_flight_plots_with_truth(rows, &[], obstacles, dir, title)
}

/// The obstacles of a flight's route in its log's frame (none without a world).
pub fn flight_obstacles(flight: &crate::flight::Flight) -> Vec<Shape> {
    flight
        .route
        .as_ref()
        .map_or(Vec::new(), |r| top_view::shifted(r.map.shapes(), flight.origin))
}

/// As `write_flight_plots`, with the simulator's truth (empty: unknown) in `wind.png`.
pub fn write_flight_plots_with_truth(
    rows: &[LogRow],
    truth: &[WindTruth],
    obstacles: &[Shape],
    dir: &Path,
    title: &str,
) -> Result<Vec<String>, String> {
    if rows.is_empty() {
        return Ok(Vec::new());
    }
    let mut written = Vec::new();
    let path = dir.join("position.png");
    write_figure(&flight::position_figure_with_truth(rows, truth, title), &path)?;
    written.push(path.display().to_string());
    let path = dir.join("track.png");
    flight::write_track_plot(rows, obstacles, &path, title)?;
    written.push(path.display().to_string());
    let path = dir.join("wind.png");
    wind::write_wind_plot(rows, truth, &path, title)?;
    written.push(path.display().to_string());
    Ok(written)
}

/// The log as CSV, one row per control step.
pub fn write_csv(rows: &[LogRow], path: &Path) -> Result<(), String> {
    let mut w = csv::Writer::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    for r in rows {
        w.serialize(r).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    w.flush().map_err(|e| format!("{}: {e}", path.display()))
}

/// Experiment rows (flat JSON objects) as CSV with the first row's keys as header.
pub fn write_rows_csv(rows: &[serde_json::Value], path: &Path) -> Result<(), String> {
    let mut w = csv::Writer::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let keys: Vec<String> = rows
        .first()
        .and_then(|r| r.as_object())
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default();
    w.write_record(&keys).map_err(|e| e.to_string())?;
    for r in rows {
        let rec: Vec<String> = keys
            .iter()
            .map(|k| match &r[k] {
                serde_json::Value::String(s) => s.clone(),
                v => v.to_string(),
            })
            .collect();
        w.write_record(&rec).map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| e.to_string())
}

/// The colours of successive curves in a generic plot.
const PALETTE: [plotters::style::RGBColor; 5] = [
    figure::OURS,
    figure::SECOND,
    figure::THIRD,
    figure::FOURTH,
    figure::TRUTH,
];

/// Named curves (x, y) drawn in one panel: the panel's caption and its curves.
pub type Panel = (String, Vec<(String, Vec<(f64, f64)>)>);

/// Time series in panels stacked vertically, y from the data (negative values allowed).
pub fn write_series_panels(
    panels: &[Panel],
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String> {
    let colours = PALETTE;
    let plots = panels
        .iter()
        .map(|(name, curves)| {
            let curves = curves
                .iter()
                .enumerate()
                .map(|(i, (label, c))| Curve::new(label.clone(), c.clone(), colours[i % colours.len()], Mark::Line))
                .collect();
            Plot::new(name.clone(), y_desc, curves)
        })
        .collect();
    write_figure(&Figure::new(title, x_desc, plots), path)
}
