//! The companion's vehicle model fitted to a recorded flight: the hover throttle, the drag per
//! unit mass A/m per axis, optionally a quadratic (parasitic) drag, and the steady wind, by least
//! squares on the velocity change over short windows.
//!
//! Model (local NED, body FRD, R body -> NED, u the normalised thrust applied, w the wind):
//!   v' = g e3 - (g/θ) u R e3 - R diag(a_xy, a_xy, a_z) Rᵀ (v - w) [- R diag(q) |v_b| v_b]
//! θ the hover throttle, a = A/m (1/s), v_b = Rᵀ(v - w). Integrating over a window [t0, t1]
//! (trapezoid on the samples) gives three equations linear in (g/θ, a_xy, a_z, a_xy w_N,
//! a_xy w_E): integration, not differentiation, so the velocity's noise is not amplified, and
//! its slow bias cancels in v(t1) - v(t0). The wind enters the vertical and the quadratic drag
//! non-linearly: the fit is repeated on the air velocity of its last wind until the wind settles.
//!
//! Mass cannot be separated from the thrust scale: the data fix only accelerations, so the drag
//! is A/m, and A = (A/m) · mass in whatever mass the companion's model uses. Vertical wind is
//! taken as zero: over a flight it is inseparable from the thrust scale.
//!
//! Confidence: each figure's standard error is the larger of the least-squares one and the
//! jackknife over contiguous folds (windows next to each other share the estimator's slow
//! errors, which the least-squares one ignores). The quadratic term is kept only when it lowers
//! the held-out residual by 5 % or more and is positive beyond two standard errors.
//!
//! Pure: samples in, a fit out.

mod regression;

use nalgebra::{DVector, UnitQuaternion, Vector3};
use regression::{BASE, LINEAR, Solved, Span, cross_validate, fit_model, group_fits, jackknife, window_spans};
use std::collections::BTreeMap;

type V3 = Vector3<f64>;
const G: f64 = crate::frames::GRAVITY;

/// One sample of a flight (vehicle clock), as the autopilot reported it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightSample {
    /// Vehicle time (s).
    pub t: f64,
    /// Velocity (NED, m/s).
    pub velocity: V3,
    /// Attitude (FRD body -> NED).
    pub attitude: UnitQuaternion<f64>,
    /// Normalised thrust applied (0..1).
    pub thrust: f64,
    /// In the air, off the ground's effect, and the thrust not at a limit: usable.
    pub usable: bool,
}

/// How the fit cuts the flight.
#[derive(Debug, Clone, Copy)]
pub struct FitOptions {
    /// Window over which the velocity change is taken (s).
    pub window_s: f64,
    /// A larger gap between samples ends a stretch of data (s).
    pub max_gap_s: f64,
    /// Contiguous folds for the held-out residual and the jackknife.
    pub folds: usize,
    /// The wind is fitted as constant over segments this long (s; 0: one for the flight). It
    /// takes out a slowly changing wind and the estimate's slow tilt error, which reads as one.
    pub wind_segment_s: f64,
    /// The thrust's delay (link, autopilot, motors) is searched up to this (s).
    pub max_thrust_delay_s: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            window_s: 0.5,
            max_gap_s: 0.1,
            folds: 5,
            wind_segment_s: 10.0,
            max_thrust_delay_s: 0.15,
        }
    }
}

/// A fitted figure: value and standard error, and whether the data pinned it (two standard
/// errors within 20 % of the value).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Figure {
    pub value: f64,
    pub std_error: f64,
    pub identified: bool,
}

impl Figure {
    fn new(value: f64, std_error: f64) -> Self {
        let identified = value.is_finite() && value > 0.0 && 2.0 * std_error <= 0.2 * value.abs();
        Figure {
            value,
            std_error,
            identified,
        }
    }

    /// A wind component: pinned when two standard errors are within 0.3 m/s.
    fn wind(value: f64, std_error: f64) -> Self {
        Figure {
            value,
            std_error,
            identified: value.is_finite() && 2.0 * std_error <= 0.3,
        }
    }

    /// Two standard errors as a share of the value (%).
    pub fn confidence_pct(&self) -> f64 {
        200.0 * self.std_error / self.value.abs()
    }
}

/// The held-out residuals that decided the quadratic term.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct QuadraticTrial {
    /// Held-out residual RMS of the linear and of the linear + quadratic fit (m/s²).
    pub held_out_linear_m_s2: f64,
    pub held_out_quadratic_m_s2: f64,
    /// Its coefficients q/m, horizontal and vertical (1/m), as fitted.
    pub xy_per_m: Figure,
    pub z_per_m: Figure,
    pub kept: bool,
}

/// What the data span: the excitation each figure needs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Excitation {
    /// Usable time (s) and windows.
    pub usable_s: f64,
    pub windows: usize,
    /// 90th percentile of the horizontal and the vertical body-frame airspeed (m/s).
    pub horizontal_p90_m_s: f64,
    pub vertical_p90_m_s: f64,
    /// Largest horizontal airspeed (m/s).
    pub horizontal_max_m_s: f64,
}

/// The fit of one flight.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Fit {
    pub hover_throttle: Figure,
    /// A/m per axis (1/s).
    pub drag_xy_per_s: Figure,
    pub drag_z_per_s: Figure,
    pub quadratic: QuadraticTrial,
    /// The wind the fit took out (NED north, east, m/s): its mean over the flight, how far the
    /// segments' winds spread around it (m/s), and how many segments.
    pub wind_ne_m_s: [Figure; 2],
    pub wind_spread_m_s: f64,
    pub wind_segments: usize,
    /// Residual RMS of the kept model, over all windows and held out (m/s²).
    pub residual_m_s2: f64,
    pub held_out_m_s2: f64,
    pub excitation: Excitation,
    /// The delay from the thrust given to the thrust acting that fits best (s): where the
    /// linear model's residual is least, on a 10 ms grid refined by a parabola.
    pub thrust_delay_s: f64,
    /// What the flight lacked, as advice for the next one.
    pub lacked: Vec<String>,
}

impl Fit {
    /// Why this fit cannot be written as a model (`None`: it can). The hover throttle and the
    /// horizontal drag are needed; a vertical drag left unpinned keeps the prior model's.
    pub fn refusal(&self) -> Option<String> {
        let mut why = Vec::new();
        if !self.hover_throttle.identified || !(0.05..=0.95).contains(&self.hover_throttle.value) {
            why.push(format!("the hover throttle ({})", describe(&self.hover_throttle)));
        }
        if !self.drag_xy_per_s.identified {
            why.push(format!("the horizontal drag ({})", describe(&self.drag_xy_per_s)));
        }
        (!why.is_empty()).then(|| {
            let lacked = if self.lacked.is_empty() {
                String::new()
            } else {
                format!("; the flight lacked {}", self.lacked.join(", "))
            };
            format!("cannot identify {}{lacked}", why.join(" or "))
        })
    }
}

fn describe(f: &Figure) -> String {
    if f.value.is_finite() {
        format!("{:.3} ± {:.3}", f.value, 2.0 * f.std_error)
    } else {
        "no estimate".to_string()
    }
}

/// Why no fit could be made at all.
#[derive(Debug, Clone, PartialEq)]
pub enum FitError {
    /// Fewer usable windows than the unknowns need.
    TooLittle { usable_s: f64, windows: usize },
}

impl std::fmt::Display for FitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitError::TooLittle { usable_s, windows } => write!(
                f,
                "only {usable_s:.1} s of usable flight ({windows} windows): identify needs at least 10 s in the air, off the ground and off the thrust limits"
            ),
        }
    }
}

fn percentile(mut xs: Vec<f64>, p: f64) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    xs[((xs.len() - 1) as f64 * p).round() as usize]
}

/// The airspeeds the usable samples span, at the fitted winds.
fn excitation(samples: &[FlightSample], spans: &[Span], winds: &BTreeMap<usize, V3>, dt: f64) -> Excitation {
    let (mut h, mut v) = (Vec::new(), Vec::new());
    for span in spans {
        let wind = winds.get(&span.segment).copied().unwrap_or_else(V3::zeros);
        for s in &samples[span.i0..=span.i1] {
            let vb = s.attitude.inverse() * (s.velocity - wind);
            h.push(vb.x.hypot(vb.y));
            v.push(vb.z.abs());
        }
    }
    Excitation {
        usable_s: dt,
        windows: spans.len(),
        horizontal_max_m_s: h.iter().copied().fold(0.0, f64::max),
        horizontal_p90_m_s: percentile(h, 0.9),
        vertical_p90_m_s: percentile(v, 0.9),
    }
}

/// What the flight lacked for each figure, as advice.
fn lacked(e: &Excitation) -> Vec<String> {
    let mut out = Vec::new();
    if e.usable_s < 30.0 {
        out.push(format!(
            "time in the air ({:.0} s usable; fly 30 s or more)",
            e.usable_s
        ));
    }
    if e.horizontal_p90_m_s < 1.0 {
        out.push(format!(
            "horizontal legs at 1 m/s or more for the horizontal drag (90 % of the time below {:.2} m/s)",
            e.horizontal_p90_m_s
        ));
    }
    if e.vertical_p90_m_s < 0.3 {
        out.push(format!(
            "climbs and descents at 0.5 m/s or more for the vertical drag (90 % of the time below {:.2} m/s)",
            e.vertical_p90_m_s
        ));
    }
    if e.horizontal_max_m_s < 2.5 {
        out.push(format!(
            "legs at 2.5 m/s or more, where a quadratic drag would show (fastest {:.1} m/s)",
            e.horizontal_max_m_s
        ));
    }
    out
}

/// The winds' mean over the windows (north, east) and their spread across segments (m/s).
fn wind_summary(spans: &[Span], winds: &BTreeMap<usize, V3>) -> (V3, f64) {
    let ws: Vec<V3> = spans.iter().filter_map(|s| winds.get(&s.segment).copied()).collect();
    let n = ws.len().max(1) as f64;
    let mean = ws.iter().sum::<V3>() / n;
    let spread = (ws.iter().map(|w| (w - mean).norm_squared()).sum::<f64>() / n).sqrt();
    (mean, spread)
}

/// Fit the model to `samples` (time-ordered).
pub fn fit(samples: &[FlightSample], o: &FitOptions) -> Result<Fit, FitError> {
    let spans = window_spans(samples, o);
    let usable_s: f64 = spans.iter().map(|s| samples[s.i1].t - samples[s.i0].t).sum();
    let too_little = FitError::TooLittle {
        usable_s,
        windows: spans.len(),
    };
    let folds = o.folds.max(2);
    if usable_s < 10.0 || spans.len() < 4 * folds {
        return Err(too_little);
    }
    let lin = fit_model(samples, &spans, LINEAR).ok_or(too_little.clone())?;
    let quad = fit_model(samples, &spans, BASE).ok_or(too_little.clone())?;
    let cv_lin = cross_validate(samples, &spans, LINEAR, folds).ok_or(too_little.clone())?;
    let cv_quad = cross_validate(samples, &spans, BASE, folds).ok_or(too_little)?;
    let fits_quad = group_fits(samples, &spans, BASE, folds);
    let se = |s: &Solved, fits: &[DVector<f64>], c: usize| s.cov[(c, c)].max(0.0).sqrt().max(jackknife(fits, |t| t[c]));
    let q_xy = Figure::new(quad.theta[3], se(&quad, &fits_quad, 3));
    let q_z = Figure::new(quad.theta[4], se(&quad, &fits_quad, 4));
    // v and |v|v over speeds from rest are nearly collinear: a quadratic term that buys less than
    // 5 % of held-out residual only trades with the linear one (on real PX4 SIH, whose drag is
    // linear, it bought 2.3 % and took the linear term from 0.98 to 0.79 /s).
    let kept = cv_quad < 0.95 * cv_lin && q_xy.value > 2.0 * q_xy.std_error;
    let (s, fits, held_out) = if kept {
        (&quad, fits_quad, cv_quad)
    } else {
        (&lin, group_fits(samples, &spans, LINEAR, folds), cv_lin)
    };
    let k_t = s.theta[0];
    // θ = g / k_T; its error through the derivative, or the jackknife of θ itself.
    let hover_se = (G * s.cov[(0, 0)].max(0.0).sqrt() / (k_t * k_t)).max(jackknife(&fits, |t| G / t[0]));
    let (wind, spread) = wind_summary(&spans, &s.winds);
    let segments = s.winds.len();
    let wind_se = spread / (segments as f64).sqrt();
    let excitation = excitation(samples, &spans, &s.winds, usable_s);
    Ok(Fit {
        hover_throttle: Figure::new(G / k_t, hover_se),
        drag_xy_per_s: Figure::new(s.theta[1], se(s, &fits, 1)),
        drag_z_per_s: Figure::new(s.theta[2], se(s, &fits, 2)),
        quadratic: QuadraticTrial {
            held_out_linear_m_s2: cv_lin,
            held_out_quadratic_m_s2: cv_quad,
            xy_per_m: q_xy,
            z_per_m: q_z,
            kept,
        },
        wind_ne_m_s: [Figure::wind(wind.x, wind_se), Figure::wind(wind.y, wind_se)],
        wind_spread_m_s: spread,
        wind_segments: segments,
        residual_m_s2: (s.rss / s.rows as f64).sqrt(),
        held_out_m_s2: held_out,
        lacked: lacked(&excitation),
        excitation,
        thrust_delay_s: 0.0,
    })
}

/// The linear model's residual RMS (m/s²) on `samples`; infinite when it cannot be fitted.
fn residual(samples: &[FlightSample], o: &FitOptions) -> f64 {
    let spans = window_spans(samples, o);
    fit_model(samples, &spans, LINEAR).map_or(f64::INFINITY, |s| (s.rss / s.rows as f64).sqrt())
}

/// Fit the model with the thrust delay fitted too: `samples_at(d)` gives the samples with the
/// thrust taken `d` seconds after it was given. The vertical drag leans on it most: a 20 ms
/// error moves it by about 6 %.
pub fn fit_with_delay(samples_at: impl Fn(f64) -> Vec<FlightSample>, o: &FitOptions) -> Result<Fit, FitError> {
    let step = 0.01;
    let n = (o.max_thrust_delay_s.max(0.0) / step).round() as usize;
    let res: Vec<f64> = (0..=n).map(|k| residual(&samples_at(k as f64 * step), o)).collect();
    let best = (0..res.len()).min_by(|&a, &b| res[a].total_cmp(&res[b])).unwrap_or(0);
    let mut delay = best as f64 * step;
    if best > 0 && best < n && res[best].is_finite() {
        // The parabola through the least residual and its neighbours.
        let (a, b, c) = (res[best - 1], res[best], res[best + 1]);
        let curvature = a - 2.0 * b + c;
        if curvature > 0.0 {
            delay += step * 0.5 * (a - c) / curvature;
        }
    }
    let mut f = fit(&samples_at(delay), o)?;
    f.thrust_delay_s = delay;
    Ok(f)
}

#[cfg(test)]
mod tests;
