//! A sweep's summary: per cell (every axis but the seed), how many flights completed and the
//! median, p90 and worst of what they measured; as a table, a CSV and a figure.

use super::flights::{AXES, Row};
use crate::plots::figure::{Curve, Figure, Mark, Plot};
use std::collections::BTreeMap;

/// The figures summarised (the worst of a clearance is its smallest).
const SUMMARISED: [(&str, bool); 6] = [
    ("rmse_truth_m", false),
    ("rmse_m", false),
    ("max_error_m", false),
    ("true_surface_clearance_m", true),
    ("flight_time_s", false),
    ("path_length_m", false),
];

/// One summary row: the cell's axes, then counts and figures, by column name.
pub type SummaryRow = Vec<(String, String)>;

/// The value at fraction `q` of sorted `v` (nearest rank), None if empty.
fn quantile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    Some(v[k])
}

fn fmt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{}", crate::cmd::round_sig(v, 4)))
}

/// The cells in the grid's order (the order their first flight has), each with its rows.
pub fn summarise(cols: &[String], rows: &BTreeMap<usize, Row>) -> Vec<SummaryRow> {
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap_or(0);
    let seed = col("seed");
    let mut cells: Vec<(Vec<String>, Vec<&Row>)> = Vec::new();
    for r in rows.values() {
        let key: Vec<String> = (1..=AXES.len()).filter(|i| *i != seed).map(|i| r[i].clone()).collect();
        match cells.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r),
            None => cells.push((key, vec![r])),
        }
    }
    cells
        .into_iter()
        .map(|(key, rs)| {
            let axes = AXES.iter().filter(|a| **a != "seed").map(|a| a.to_string());
            let mut out: SummaryRow = axes.zip(key).collect();
            let count = |name: &str| rs.iter().filter(|r| r[col(name)] == "true").count();
            out.push(("flights".into(), rs.len().to_string()));
            out.push(("completed".into(), count("completed").to_string()));
            out.push(("crashed".into(), count("crashed").to_string()));
            for (name, smaller_is_worse) in SUMMARISED.into_iter().filter(|(n, _)| cols.iter().any(|c| c == n)) {
                let mut v: Vec<f64> = rs.iter().filter_map(|r| r[col(name)].parse().ok()).collect();
                v.sort_by(f64::total_cmp);
                let base = name.trim_end_matches("_m").trim_end_matches("_s");
                let unit = &name[base.len()..];
                let (p90, worst) = if smaller_is_worse {
                    (quantile(&v, 0.1), v.first().copied())
                } else {
                    (quantile(&v, 0.9), v.last().copied())
                };
                out.push((format!("{base}_median{unit}"), fmt(quantile(&v, 0.5))));
                out.push((format!("{base}_p90{unit}"), fmt(p90)));
                out.push((format!("{base}_worst{unit}"), fmt(worst)));
            }
            out
        })
        .collect()
}

/// The summary as CSV text.
pub fn csv_text(summary: &[SummaryRow]) -> Result<String, String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if let Some(first) = summary.first() {
        w.write_record(first.iter().map(|(k, _)| k))
            .map_err(|e| e.to_string())?;
    }
    for r in summary {
        w.write_record(r.iter().map(|(_, v)| v)).map_err(|e| e.to_string())?;
    }
    String::from_utf8(w.into_inner().map_err(|e| e.to_string())?).map_err(|e| e.to_string())
}

/// The summary as an aligned text table, in the CSV's column order, without the p90 and worst
/// of the figures other than the RMSE on the truth (all of them are in the CSV).
pub fn table(summary: &[SummaryRow]) -> String {
    let keep = |k: &str| {
        !(k.contains("_p90") || k.contains("_worst")) || k.starts_with("rmse_truth") || k.starts_with("true_surface")
    };
    let Some(first) = summary.first() else {
        return String::new();
    };
    let keys: Vec<&str> = first.iter().map(|(k, _)| k.as_str()).filter(|k| keep(k)).collect();
    let cells: Vec<Vec<&str>> = summary
        .iter()
        .map(|r| {
            r.iter()
                .filter(|(k, _)| keep(k))
                .map(|(_, v)| if v.is_empty() { "-" } else { v.as_str() })
                .collect()
        })
        .collect();
    let widths: Vec<usize> = (0..keys.len())
        .map(|i| {
            cells
                .iter()
                .map(|c| c[i].len())
                .chain([keys[i].len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |c: &[&str]| {
        c.iter()
            .zip(&widths)
            .map(|(s, w)| format!("{s:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    std::iter::once(line(&keys))
        .chain(cells.iter().map(|c| line(c)))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The figure: per cell (numbered as in the table), the median, p90 and worst RMSE against the
/// truth, and the worst true clearance.
pub fn figure(summary: &[SummaryRow], title: &str) -> Figure {
    let get = |r: &SummaryRow, k: &str| {
        r.iter()
            .find(|(n, _)| n == k)
            .and_then(|(_, v)| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let series = |k: &str| -> Vec<(f64, f64)> {
        summary
            .iter()
            .enumerate()
            .map(|(i, r)| (i as f64 + 1.0, get(r, k)))
            .collect()
    };
    use crate::plots::figure::{OURS, SECOND, THIRD};
    let mut rmse = Plot::new(
        "RMSE against the simulator's truth, per cell",
        "RMSE (m)",
        vec![
            Curve::new("median", series("rmse_truth_median_m"), OURS, Mark::LineDots),
            Curve::new("p90", series("rmse_truth_p90_m"), SECOND, Mark::LineDots),
            Curve::new("worst", series("rmse_truth_worst_m"), THIRD, Mark::Dashed),
        ],
    );
    rmse.include_zero = true;
    let mut gap = Plot::new(
        "worst true surface clearance (worlds only)",
        "clearance (m)",
        vec![Curve::new(
            "worst",
            series("true_surface_clearance_worst_m"),
            OURS,
            Mark::LineDots,
        )],
    );
    gap.include_zero = true;
    let notes = summary
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let axes: Vec<&str> = r.iter().take(AXES.len() - 1).map(|(_, v)| v.as_str()).collect();
            format!("{}: {}", i + 1, axes.join(", "))
        })
        .take(12)
        .collect();
    let mut f = Figure::new(title, "cell (as numbered in summary.csv)", vec![rmse, gap]);
    f.notes = notes;
    f
}
