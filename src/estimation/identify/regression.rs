//! The least squares behind `identify`: the flight cut into windows, each window's integrated
//! regressors, the fit iterated on the wind, the held-out residual and the jackknife.

use super::{FitOptions, FlightSample, G, V3};
use nalgebra::{DMatrix, DVector};
use std::collections::BTreeMap;

/// A window of samples `i0..=i1` and the wind segment it falls in.
#[derive(Debug, Clone, Copy)]
pub(super) struct Span {
    pub i0: usize,
    pub i1: usize,
    pub segment: usize,
}

/// Per window: the integrated regressors of the model's figures (3 rows × `BASE`) and of the
/// wind's correction (3 rows × north, east), the velocity change less gravity, its duration.
struct Window {
    base: [[f64; BASE]; 3],
    wind: [[f64; 2]; 3],
    y: [f64; 3],
    dt: f64,
    segment: usize,
}

/// The model's columns: g/θ, a_xy, a_z, then the quadratic q_xy, q_z.
pub(super) const BASE: usize = 5;
pub(super) const LINEAR: usize = 3;

/// The regressors of one sample at air velocity `v - wind` (NED rows): the model's, and the
/// wind correction's (R Pxy Rᵀ e_j: an airspeed along north or east through the horizontal drag).
fn regressors(s: &FlightSample, wind: &V3) -> ([V3; BASE], [V3; 2]) {
    let r = s.attitude.to_rotation_matrix();
    let r = r.matrix();
    let vb = r.transpose() * (s.velocity - wind);
    let speed = vb.norm();
    let body = |x: f64, y: f64, z: f64| r * V3::new(x, y, z);
    let wind_col = |e: V3| {
        let b = r.transpose() * e;
        body(b.x, b.y, 0.0)
    };
    (
        [
            -(r * V3::z()) * s.thrust,
            -body(vb.x, vb.y, 0.0),
            -body(0.0, 0.0, vb.z),
            -body(speed * vb.x, speed * vb.y, 0.0),
            -body(0.0, 0.0, speed * vb.z),
        ],
        [wind_col(V3::x()), wind_col(V3::y())],
    )
}

/// Stretches of usable samples without gaps, cut into windows of about `window_s`, each in the
/// wind segment of its start.
pub(super) fn window_spans(samples: &[FlightSample], o: &FitOptions) -> Vec<Span> {
    let mut spans = Vec::new();
    let mut start: Option<usize> = None;
    let t0 = samples.first().map_or(0.0, |s| s.t);
    for i in 0..samples.len() {
        let s = &samples[i];
        let joined = i > 0 && samples[i - 1].usable && s.t - samples[i - 1].t <= o.max_gap_s && s.t > samples[i - 1].t;
        if !s.usable || !joined {
            start = s.usable.then_some(i);
            continue;
        }
        let i0 = *start.get_or_insert(i - 1);
        if s.t - samples[i0].t >= o.window_s - 1e-9 {
            let segment = if o.wind_segment_s > 0.0 {
                ((samples[i0].t - t0) / o.wind_segment_s).floor().max(0.0) as usize
            } else {
                0
            };
            spans.push(Span { i0, i1: i, segment });
            start = Some(i);
        }
    }
    spans
}

fn integrate(samples: &[FlightSample], span: &Span, wind: &V3) -> Window {
    let mut base = [[0.0; BASE]; 3];
    let mut wind_x = [[0.0; 2]; 3];
    let (mut prev, mut prev_w) = regressors(&samples[span.i0], wind);
    for k in span.i0 + 1..=span.i1 {
        let (cur, cur_w) = regressors(&samples[k], wind);
        let h = 0.5 * (samples[k].t - samples[k - 1].t);
        for row in 0..3 {
            for c in 0..BASE {
                base[row][c] += (prev[c][row] + cur[c][row]) * h;
            }
            for c in 0..2 {
                wind_x[row][c] += (prev_w[c][row] + cur_w[c][row]) * h;
            }
        }
        (prev, prev_w) = (cur, cur_w);
    }
    let dt = samples[span.i1].t - samples[span.i0].t;
    let dv = samples[span.i1].velocity - samples[span.i0].velocity - V3::new(0.0, 0.0, G * dt);
    Window {
        base,
        wind: wind_x,
        y: [dv.x, dv.y, dv.z],
        dt,
        segment: span.segment,
    }
}

/// A least-squares fit: the model's `nb` coefficients and their covariance, the wind
/// corrections per segment (the coefficients a_xy δw), the RSS (rows scaled by 1/dt: m/s²).
struct Solution {
    theta: DVector<f64>,
    cov: DMatrix<f64>,
    corrections: BTreeMap<usize, [f64; 2]>,
    rss: f64,
    rows: usize,
}

fn solve(windows: &[Window], nb: usize) -> Option<Solution> {
    let mut col_of = BTreeMap::new();
    for w in windows {
        let next = nb + 2 * col_of.len();
        col_of.entry(w.segment).or_insert(next);
    }
    let cols = nb + 2 * col_of.len();
    let rows = windows.len() * 3;
    if rows <= cols {
        return None;
    }
    let mut a = DMatrix::zeros(rows, cols);
    let mut b = DVector::zeros(rows);
    for (w, win) in windows.iter().enumerate() {
        let wc = col_of[&win.segment];
        for r in 0..3 {
            for c in 0..nb {
                a[(3 * w + r, c)] = win.base[r][c] / win.dt;
            }
            a[(3 * w + r, wc)] = win.wind[r][0] / win.dt;
            a[(3 * w + r, wc + 1)] = win.wind[r][1] / win.dt;
            b[3 * w + r] = win.y[r] / win.dt;
        }
    }
    let inv = (a.transpose() * &a).try_inverse()?;
    let theta = &inv * (a.transpose() * &b);
    if !theta.iter().all(|t| t.is_finite()) {
        return None;
    }
    let rss = (&b - &a * &theta).norm_squared();
    let cov = inv * (rss / (rows - cols) as f64);
    Some(Solution {
        corrections: col_of.iter().map(|(&s, &c)| (s, [theta[c], theta[c + 1]])).collect(),
        theta: theta.rows(0, nb).into_owned(),
        cov: cov.view((0, 0), (nb, nb)).into_owned(),
        rss,
        rows,
    })
}

/// A model fitted on some windows, iterated on the wind: its coefficients and covariance, the
/// wind of each segment, and the RSS.
pub(super) struct Solved {
    pub theta: DVector<f64>,
    pub cov: DMatrix<f64>,
    pub winds: BTreeMap<usize, V3>,
    pub rss: f64,
    pub rows: usize,
}

pub(super) fn fit_model(samples: &[FlightSample], spans: &[Span], nb: usize) -> Option<Solved> {
    let mut winds: BTreeMap<usize, V3> = spans.iter().map(|s| (s.segment, V3::zeros())).collect();
    let mut last = None;
    // The wind columns are the horizontal drag's part of the wind only; its vertical drag's part
    // (a tilted vehicle's body z sees some of a horizontal wind) and the quadratic term's come in
    // through the air velocity, so the fit is repeated on the air velocity of its last winds.
    for _ in 0..12 {
        let windows: Vec<Window> = spans
            .iter()
            .map(|s| integrate(samples, s, &winds[&s.segment]))
            .collect();
        let sol = solve(&windows, nb)?;
        let a_xy = if sol.theta[1].abs() > 1e-6 { sol.theta[1] } else { 1.0 };
        let mut largest = 0.0f64;
        for (seg, [n, e]) in &sol.corrections {
            let step = V3::new(n / a_xy, e / a_xy, 0.0);
            largest = largest.max(step.norm());
            if let Some(w) = winds.get_mut(seg) {
                *w += step;
            }
        }
        last = Some(Solved {
            theta: sol.theta,
            cov: sol.cov,
            winds: winds.clone(),
            rss: sol.rss,
            rows: sol.rows,
        });
        if largest < 1e-4 {
            break;
        }
    }
    last
}

/// Held-out residual RMS (m/s²): each segment's windows in `folds` contiguous chunks, each
/// chunk predicted by the fit on the rest (the segment's wind comes from its other chunks).
pub(super) fn cross_validate(samples: &[FlightSample], spans: &[Span], nb: usize, folds: usize) -> Option<f64> {
    let mut count: BTreeMap<usize, usize> = BTreeMap::new();
    let fold_of: Vec<usize> = spans
        .iter()
        .map(|s| {
            let k = count.entry(s.segment).or_insert(0);
            *k += 1;
            *k - 1
        })
        .collect::<Vec<_>>()
        .into_iter()
        .zip(spans)
        .map(|(k, s)| k * folds / count[&s.segment])
        .collect();
    let (mut sse, mut rows) = (0.0, 0usize);
    for f in 0..folds {
        let train: Vec<Span> = spans
            .iter()
            .zip(&fold_of)
            .filter(|(_, k)| **k != f)
            .map(|(s, _)| *s)
            .collect();
        let s = fit_model(samples, &train, nb)?;
        for span in spans.iter().zip(&fold_of).filter(|(_, k)| **k == f).map(|(s, _)| s) {
            let Some(wind) = s.winds.get(&span.segment) else {
                continue;
            };
            let w = integrate(samples, span, wind);
            for r in 0..3 {
                let pred: f64 = (0..nb).map(|c| w.base[r][c] * s.theta[c]).sum();
                sse += ((w.y[r] - pred) / w.dt).powi(2);
                rows += 1;
            }
        }
    }
    (rows > 0).then(|| (sse / rows as f64).sqrt())
}

/// The coefficients refitted with each group of windows left out: the wind segments when there
/// are four or more (their errors are nearly independent), else `folds` contiguous blocks.
pub(super) fn group_fits(samples: &[FlightSample], spans: &[Span], nb: usize, folds: usize) -> Vec<DVector<f64>> {
    let segments: Vec<usize> = spans
        .iter()
        .map(|s| s.segment)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let n = spans.len();
    let groups: Vec<Vec<Span>> = if segments.len() >= 4 {
        segments
            .iter()
            .map(|g| spans.iter().filter(|s| s.segment != *g).copied().collect())
            .collect()
    } else {
        (0..folds)
            .map(|k| {
                let (lo, hi) = (k * n / folds, (k + 1) * n / folds);
                spans[..lo].iter().chain(&spans[hi..]).copied().collect()
            })
            .collect()
    };
    groups
        .iter()
        .filter_map(|g| fit_model(samples, g, nb))
        .map(|s| s.theta)
        .collect()
}

/// Jackknife standard error of a function of the group-out fits.
pub(super) fn jackknife(fits: &[DVector<f64>], f: impl Fn(&DVector<f64>) -> f64) -> f64 {
    let k = fits.len() as f64;
    if k < 2.0 {
        return 0.0;
    }
    let vals: Vec<f64> = fits.iter().map(f).collect();
    let mean = vals.iter().sum::<f64>() / k;
    ((k - 1.0) / k * vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>()).sqrt()
}
