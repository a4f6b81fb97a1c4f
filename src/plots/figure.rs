//! A figure that stands alone: a title, notes under it (what is compared, where the numbers come
//! from), panels stacked vertically on one named x axis, each with its own y axis name and unit,
//! curves with a legend, the paper's values as crosses. Every figure of the crate is drawn here.

use super::{err, register_font};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// This run, the first quantity (blue).
pub const OURS: RGBColor = RGBColor(0, 90, 200);
/// The truth, or the reference to follow.
pub const TRUTH: RGBColor = RGBColor(0, 0, 0);
/// Second, third and fourth quantities: red, green, purple.
pub const SECOND: RGBColor = RGBColor(215, 50, 30);
pub const THIRD: RGBColor = RGBColor(0, 145, 70);
pub const FOURTH: RGBColor = RGBColor(150, 60, 170);
/// The paper's values (grey crosses).
pub const PAPER: RGBColor = RGBColor(110, 110, 110);

/// How a curve is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A solid line (non-finite points break it).
    Line,
    /// A solid line with a dot on each point (few points: experiment rows).
    LineDots,
    /// Crosses joined by a thin dashed line: values read from the paper.
    Paper,
    /// A dashed line: a level to compare against.
    Dashed,
}

/// One named curve.
#[derive(Debug, Clone)]
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub mark: Mark,
    /// Stroke width (px).
    pub width: u32,
}

impl Curve {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, colour: RGBColor, mark: Mark) -> Self {
        Curve {
            label: label.into(),
            points,
            colour,
            mark,
            width: 2,
        }
    }

    pub fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
}

/// Where a panel's legend sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    #[default]
    UpperRight,
    UpperLeft,
    LowerRight,
    LowerLeft,
}

/// One panel: its caption, its y axis (name and unit) and its curves.
#[derive(Debug, Clone, Default)]
pub struct Plot {
    pub caption: String,
    pub y_desc: String,
    pub curves: Vec<Curve>,
    /// Keep y = 0 in view (RMSEs, rates).
    pub include_zero: bool,
    /// The smallest y span shown (so that noise on a flat line is not blown up to full height).
    pub min_span: f64,
    pub legend: Legend,
}

impl Plot {
    pub fn new(caption: impl Into<String>, y_desc: impl Into<String>, curves: Vec<Curve>) -> Self {
        Plot {
            caption: caption.into(),
            y_desc: y_desc.into(),
            curves,
            ..Plot::default()
        }
    }

    /// The finite (x, y) bounds of the curves, if any.
    fn bounds(&self) -> Option<(f64, f64, f64, f64)> {
        let pts = self.curves.iter().flat_map(|c| c.points.iter());
        let b = pts
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .fold((f64::MAX, f64::MIN, f64::MAX, f64::MIN), |(a, b, c, d), p| {
                (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1))
            });
        (b.0 <= b.1).then_some(b)
    }
}

/// A whole figure: a title, note lines under it, panels sharing one x axis.
#[derive(Debug, Clone, Default)]
pub struct Figure {
    pub title: String,
    pub notes: Vec<String>,
    pub x_desc: String,
    pub plots: Vec<Plot>,
    /// Width (px) and height of one panel (px).
    pub width: u32,
    pub panel_height: u32,
}

impl Figure {
    pub fn new(title: impl Into<String>, x_desc: impl Into<String>, plots: Vec<Plot>) -> Self {
        Figure {
            title: title.into(),
            notes: Vec::new(),
            x_desc: x_desc.into(),
            plots,
            width: 1000,
            panel_height: 320,
        }
    }

    /// Add a note under the title (wrapped to the figure's width).
    pub fn note(mut self, text: impl Into<String>) -> Self {
        let chars = (self.width / 8) as usize;
        self.notes.extend(wrap(&text.into(), chars));
        self
    }

    /// The title in lines that fit the width (21 px type, about 11 px a character).
    fn title_lines(&self) -> Vec<String> {
        wrap(&self.title, (self.width / 11) as usize)
    }

    /// Height of the title and notes (px).
    fn head(&self) -> u32 {
        14 + 26 * self.title_lines().len() as u32 + 20 * self.notes.len() as u32
    }

    /// The image size (px).
    pub fn size(&self) -> (u32, u32) {
        let head = self.head();
        let n = self.plots.len().max(1) as u32;
        let panel = if n == 1 {
            self.panel_height.max(480)
        } else {
            self.panel_height
        };
        (self.width, head + n * panel)
    }
}

/// The unit a key's suffix names, and the key without it: `sim_time_s` -> ("sim time", "s").
pub fn label_and_unit(key: &str) -> (String, &'static str) {
    const UNITS: [(&str, &str); 7] = [
        ("_m_s", "m/s"),
        ("_ms", "ms"),
        ("_hz", "Hz"),
        ("_s", "s"),
        ("_m", "m"),
        ("_n", "N"),
        ("_j", "J"),
    ];
    let (stem, unit) = UNITS
        .iter()
        .find_map(|(suffix, unit)| key.strip_suffix(suffix).map(|stem| (stem, *unit)))
        .unwrap_or((key, ""));
    // `_ne` / `_ned`: a list by axis.
    let (stem, axes) = match (stem.strip_suffix("_ned"), stem.strip_suffix("_ne")) {
        (Some(s), _) => (s, " (N, E, D)"),
        (None, Some(s)) => (s, " (N, E)"),
        _ => (stem, ""),
    };
    let words: Vec<&str> = stem
        .split('_')
        .map(|w| match w {
            "rmse" => "RMSE",
            w => w,
        })
        .collect();
    (format!("{}{axes}", words.join(" ")), unit)
}

/// `text` in lines of at most `width` characters, broken between words.
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// Draw `fig` into a PNG at `path`.
pub fn write_figure(fig: &Figure, path: &std::path::Path) -> Result<(), String> {
    register_font();
    let root = BitMapBackend::new(path, fig.size()).into_drawing_area();
    draw_figure(&root, fig)?;
    root.present().map_err(err)
}

/// The runs of finite points of a curve (a non-finite point ends a run).
pub fn runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for p in points {
        if p.0.is_finite() && p.1.is_finite() {
            if let Some(r) = out.last_mut() {
                r.push(*p);
            }
        } else if out.last().is_some_and(|r| !r.is_empty()) {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// A polyline as two-point segments, each from left to right. plotters-bitmap 0.3.7 drops a
/// one-pixel-wide horizontal step drawn right to left (`fill_rect_fast` of an empty rectangle),
/// so a dense line flown westward came out dotted; ordered, every step is drawn.
pub fn segments(points: &[(f64, f64)], style: ShapeStyle) -> impl Iterator<Item = PathElement<(f64, f64)>> + '_ {
    points.windows(2).filter_map(move |w| {
        let (a, b) = (w[0], w[1]);
        if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
            return None;
        }
        let (from, to) = if a.0 <= b.0 { (a, b) } else { (b, a) };
        Some(PathElement::new(vec![from, to], style))
    })
}

/// Draw `fig` on `root` (a PNG, or a buffer in the tests).
pub fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(fig.head());
    let w = fig.width as i32;
    let title = fig.title_lines();
    for (i, line) in title.iter().enumerate() {
        top.draw_text(
            line,
            &("sans-serif", 21)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Top)),
            (w / 2, 8 + 26 * i as i32),
        )
        .map_err(err)?;
    }
    let notes_y = 10 + 26 * title.len() as i32;
    for (i, line) in fig.notes.iter().enumerate() {
        top.draw_text(
            line,
            &("sans-serif", 14)
                .into_font()
                .color(&RGBColor(60, 60, 60))
                .pos(Pos::new(HPos::Center, VPos::Top)),
            (w / 2, notes_y + 20 * i as i32),
        )
        .map_err(err)?;
    }
    // One x range for every panel: they share the axis.
    let xs = fig.plots.iter().filter_map(Plot::bounds);
    let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.1)));
    if x0 > x1 {
        return Ok(());
    }
    let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
    for (area, plot) in body.split_evenly((fig.plots.len().max(1), 1)).iter().zip(&fig.plots) {
        draw_plot(area, plot, (x0, x1), &fig.x_desc)?;
    }
    Ok(())
}

/// The chart's coordinates: both axes f64.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draw one panel on `area`: its mesh, its curves and its legend, over the shared x range.
fn draw_plot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    plot: &Plot,
    (x0, x1): (f64, f64),
    x_desc: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let Some((lo, hi)) = y_range(plot) else {
        return Ok(());
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&plot.caption, ("sans-serif", 16))
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(&plot.y_desc)
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for c in &plot.curves {
        draw_curve(&mut chart, c)?;
        add_legend_entry(&mut chart, c)?;
    }
    if plot.curves.iter().any(|c| !c.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(match plot.legend {
                Legend::UpperRight => SeriesLabelPosition::UpperRight,
                Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
                Legend::LowerRight => SeriesLabelPosition::LowerRight,
                Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
            })
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(120, 120, 120))
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// The panel's y range `(lo, hi)`: the data's, with zero if asked, at least `min_span` high, and
/// room for the legend; `None` when the panel has no finite point.
fn y_range(plot: &Plot) -> Option<(f64, f64)> {
    let (_, _, mut y0, mut y1) = plot.bounds()?;
    let non_negative = plot.include_zero && y0 >= 0.0;
    if plot.include_zero {
        (y0, y1) = (y0.min(0.0), y1.max(0.0));
    }
    if y1 - y0 < plot.min_span.max(1e-9) {
        let (mid, half) = (0.5 * (y0 + y1), 0.5 * plot.min_span.max(1e-9));
        (y0, y1) = if non_negative {
            (0.0, y0.max(0.0) + 2.0 * half)
        } else {
            (mid - half, mid + half)
        };
    }
    let span = y1 - y0;
    // Room for the legend above (or below) the data: a line of it is about a tenth of the height.
    let room = 0.06 * span + 0.12 * plot.curves.len() as f64 * span;
    let (lo, hi) = match plot.legend {
        Legend::UpperRight | Legend::UpperLeft => (y0 - 0.04 * span, y1 + room),
        Legend::LowerRight | Legend::LowerLeft => (y0 - room, y1 + 0.04 * span),
    };
    let lo = if non_negative { lo.max(0.0) } else { lo };
    Some((lo, hi))
}

/// Draw curve `c` as its mark says: line (a lone point as a dot), dots, dashes or paper crosses.
fn draw_curve<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, c: &Curve) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let colour = c.colour;
    let style = colour.stroke_width(c.width);
    match c.mark {
        Mark::Line | Mark::LineDots => {
            for run in runs(&c.points) {
                chart.draw_series(segments(&run, style)).map_err(err)?;
                if run.len() == 1 {
                    chart
                        .draw_series([Circle::new(run[0], 2, colour.filled())])
                        .map_err(err)?;
                }
            }
            if c.mark == Mark::LineDots {
                chart
                    .draw_series(
                        runs(&c.points)
                            .concat()
                            .into_iter()
                            .map(|p| Circle::new(p, 4, colour.filled())),
                    )
                    .map_err(err)?;
            }
        }
        Mark::Dashed => {
            for run in runs(&c.points) {
                chart
                    .draw_series(DashedLineSeries::new(run, 10, 6, style))
                    .map_err(err)?;
            }
        }
        Mark::Paper => {
            for run in runs(&c.points) {
                chart
                    .draw_series(DashedLineSeries::new(run.clone(), 6, 5, colour.stroke_width(1)))
                    .map_err(err)?;
                chart
                    .draw_series(run.into_iter().map(|p| Cross::new(p, 6, colour.stroke_width(3))))
                    .map_err(err)?;
            }
        }
    }
    Ok(())
}

/// The legend entry of curve `c`: an empty series carries it, drawn as the curve is.
fn add_legend_entry<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>, c: &Curve) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let colour = c.colour;
    let width = c.width as i32;
    let mark = c.mark;
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(err)?
        .label(c.label.as_str())
        .legend(move |(x, y)| {
            // Solid: both halves; dashed: a gap between them; paper: a cross over a thin line;
            // dots: a dot. A part not drawn is fully transparent.
            let hide = |on: bool| if on { colour.to_rgba() } else { colour.mix(0.0) };
            let w = if mark == Mark::Paper { 1 } else { width.max(1) as u32 };
            let gap = if mark == Mark::Dashed || mark == Mark::Paper {
                4
            } else {
                0
            };
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (10 - gap, 0)], hide(true).stroke_width(w))
                + PathElement::new(vec![(10 + gap, 0), (20, 0)], hide(true).stroke_width(w))
                + Cross::new((10, 0), 5, hide(mark == Mark::Paper).stroke_width(3))
                + Circle::new((10, 0), 4, hide(mark == Mark::LineDots).filled())
        });
    Ok(())
}
