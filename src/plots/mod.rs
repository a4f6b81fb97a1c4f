//! Flight plots (PNG, plotters with a bundled DejaVu Sans so no system font is needed), and the
//! planner's top view (`top_view`).

mod top_view;

pub use top_view::{TopView, write_top_view};

use crate::flight::LogRow;
use plotters::prelude::*;
use std::path::Path;

/// Picks (reference, actual) of one axis from a log row.
type RefAndActual = fn(&LogRow) -> (f64, f64);
/// Picks one value from a log row.
type Pick = fn(&LogRow) -> f64;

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

/// Position against the reference over time (N, E, up), and the horizontal track.
pub fn write_flight_plots(rows: &[LogRow], dir: &Path, title: &str) -> Result<Vec<String>, String> {
    register_font();
    if rows.is_empty() {
        return Ok(Vec::new());
    }
    let mut written = Vec::new();
    let time_path = dir.join("position.png");
    {
        let root = BitMapBackend::new(&time_path, (1200, 900)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let parts = root.split_evenly((3, 1));
        let t0 = rows[0].t;
        let t1 = rows[rows.len() - 1].t;
        let axes: [(&str, RefAndActual); 3] = [
            ("north (m)", |r| (r.ref_n, r.n)),
            ("east (m)", |r| (r.ref_e, r.e)),
            ("up (m)", |r| (-r.ref_d, -r.d)),
        ];
        for (area, (label, get)) in parts.iter().zip(axes) {
            let (lo, hi) = rows.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
                let (a, b) = get(r);
                (lo.min(a).min(b), hi.max(a).max(b))
            });
            let pad = ((hi - lo) * 0.1).max(0.2);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{title}: {label}"), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..(t1 - t0).max(1e-3), (lo - pad)..(hi + pad))
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("time (s)")
                .y_desc(label)
                .draw()
                .map_err(err)?;
            chart
                .draw_series(LineSeries::new(rows.iter().map(|r| (r.t - t0, get(r).0)), &BLUE))
                .map_err(err)?
                .label("reference")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
            chart
                .draw_series(LineSeries::new(rows.iter().map(|r| (r.t - t0, get(r).1)), &RED))
                .map_err(err)?
                .label("vehicle")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    written.push(time_path.display().to_string());
    let track_path = dir.join("track.png");
    {
        let root = BitMapBackend::new(&track_path, (800, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (lo, hi) = rows.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
            (
                lo.min(r.n).min(r.e).min(r.ref_n).min(r.ref_e),
                hi.max(r.n).max(r.e).max(r.ref_n).max(r.ref_e),
            )
        });
        let pad = ((hi - lo) * 0.1).max(0.5);
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{title}: horizontal track"), ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d((lo - pad)..(hi + pad), (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("east (m)")
            .y_desc("north (m)")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(rows.iter().map(|r| (r.ref_e, r.ref_n)), &BLUE))
            .map_err(err)?
            .label("reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .draw_series(LineSeries::new(rows.iter().map(|r| (r.e, r.n)), &RED))
            .map_err(err)?
            .label("vehicle")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    written.push(track_path.display().to_string());
    let wind_path = dir.join("wind.png");
    write_wind_plot(rows, &wind_path, title)?;
    written.push(wind_path.display().to_string());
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

/// The observer's wind estimate (north, east) over time.
fn write_wind_plot(rows: &[LogRow], path: &Path, title: &str) -> Result<(), String> {
    let t0 = rows.first().map_or(0.0, |r| r.t);
    let series: [(&str, Pick); 2] = [("north", |r| r.wind_n_est), ("east", |r| r.wind_e_est)];
    let curves = series
        .iter()
        .map(|(label, get)| (label.to_string(), rows.iter().map(|r| (r.t - t0, get(r))).collect()))
        .collect();
    write_series_panels(
        &[(String::new(), curves)],
        path,
        &format!("{title}: estimated wind"),
        "time (s)",
        "air velocity (m/s)",
    )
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

/// Experiment rows as a line chart: `x_key` against every other numeric column.
pub fn write_rows_plot(rows: &[serde_json::Value], x_key: &str, path: &Path, title: &str) -> Result<(), String> {
    let Some(first) = rows.first().and_then(|r| r.as_object()) else {
        return Ok(());
    };
    let curves = first
        .keys()
        .filter(|k| k.as_str() != x_key && first[*k].is_f64())
        .map(|k| {
            let pts = rows
                .iter()
                .filter_map(|r| Some((r[x_key].as_f64()?, r[k.as_str()].as_f64()?)))
                .collect();
            (k.clone(), pts)
        })
        .collect();
    write_series_panels(&[(String::new(), curves)], path, title, x_key, "")
}

/// Named curves (x, y) drawn in one panel.
pub type Panel = (String, Vec<(String, Vec<(f64, f64)>)>);

/// Time series in panels stacked vertically, y from the data (negative values allowed).
pub fn write_series_panels(
    panels: &[Panel],
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String> {
    register_font();
    let height = if panels.len() <= 1 {
        600
    } else {
        300 * panels.len() as u32
    };
    let root = BitMapBackend::new(path, (900, height)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(err)?;
    for (area, (name, curves)) in root.split_evenly((panels.len().max(1), 1)).iter().zip(panels) {
        let pts = curves.iter().flat_map(|(_, c)| c.iter());
        let (x0, x1, y0, y1) = pts.fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |(a, b, c, d), p| {
            (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1))
        });
        if x0 > x1 {
            continue;
        }
        // Non-negative data (RMSEs) keeps zero in view.
        let y0 = if y0 >= 0.0 { 0.0 } else { y0 };
        let pad = 0.05 * (y1 - y0) + 1e-9;
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(
                x0..x1.max(x0 + 1e-9),
                (if y0 == 0.0 { 0.0 } else { y0 - pad })..(y1 + pad),
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()
            .map_err(err)?;
        for (i, (label, c)) in curves.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(c.iter().copied(), color.stroke_width(2)))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}
