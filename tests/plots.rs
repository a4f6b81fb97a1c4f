//! The flight figures' data and pixels (issue 12, items 5 and 7): the CSV's truth and error
//! columns, the wind figure's series, the errors' RMS, the position error panel, and the track's
//! westward leg drawn solid. Synthetic rows: no flight.

use plotters::prelude::*;
use wind_driver::flight::LogRow;
use wind_driver::plots::{self, WindTruth};

/// A log row at `t` hovering at 2 m with the given estimates; `force_e_est` 0 = observer off.
fn row(t: f64, wind_n: f64, wind_e: f64, force: [f64; 3], d: f64) -> LogRow {
    LogRow {
        t,
        phase: "mission",
        judged: true,
        ref_n: 0.0,
        ref_e: 0.0,
        ref_d: d,
        n: 0.0,
        e: 0.0,
        d,
        vn: 0.0,
        ve: 0.0,
        vd: 0.0,
        thrust_n: 14.7,
        thrust_normalised: 0.5,
        force_n_est: force[0],
        force_e_est: force[1],
        force_d_est: force[2],
        wind_n_est: wind_n,
        wind_e_est: wind_e,
        wind_n_fast: wind_n,
        wind_e_fast: wind_e,
    }
}

/// Truth at 20 Hz from 0 to 10 s: east wind ramping 5 + 0.1 t, force 0.6 times it, down 0.5 N.
fn truth() -> Vec<WindTruth> {
    (0..=200)
        .map(|k| {
            let t = k as f64 * 0.05;
            let w = 5.0 + 0.1 * t;
            WindTruth {
                t,
                wind_ned: [0.0, w, 0.0],
                force_ned: [0.0, 0.6 * w, 0.5],
                position_ned: [0.0, 0.0, -2.0],
            }
        })
        .collect()
}

#[test]
fn the_truth_is_interpolated_between_samples_and_unknown_outside_them() {
    let tr = truth();
    let s = plots::truth_at(&tr, 1.013).unwrap();
    assert!((s.wind_ned[1] - 5.1013).abs() < 1e-12, "{s:?}");
    assert!((s.force_ned[1] - 0.6 * 5.1013).abs() < 1e-12, "{s:?}");
    assert_eq!(plots::truth_at(&tr, -0.5), None);
    assert_eq!(plots::truth_at(&tr, 10.5), None);
    assert_eq!(plots::truth_at(&[], 1.0), None);
}

#[test]
fn the_csv_has_truth_and_error_columns_and_the_error_is_estimate_minus_truth() {
    let rows = vec![
        // Observer off: truth, no error.
        row(0.5, 0.0, 0.0, [0.0; 3], -2.0),
        row(1.013, 0.02, 5.4, [0.01, 3.3, 0.45], -2.0),
        row(7.77, -0.1, 5.0, [-0.05, 3.0, 0.6], -2.0),
        // After the truth's end: nothing known.
        row(12.0, 0.0, 5.0, [0.0, 3.0, 0.5], -2.0),
    ];
    let dir = std::env::temp_dir().join(format!("wd-plots-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("flight.csv");
    plots::write_csv_with_truth(&rows, &truth(), &path).unwrap();
    let mut r = csv::Reader::from_path(&path).unwrap();
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let recs: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    std::fs::remove_dir_all(&dir).ok();
    let at = |name: &str| {
        head.iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no {name} in {head:?}"))
    };
    let num = |rec: &csv::StringRecord, name: &str| rec[at(name)].parse::<f64>().ok();
    // The log's own columns first, unchanged, then the truth's.
    assert_eq!(head[0], "t");
    assert_eq!(head[18], "wind_e_est");
    assert_eq!(head[20], "wind_e_fast");
    assert_eq!(head.len(), 21 + 11, "{head:?}");
    assert_eq!(recs.len(), 4);
    // Row 0: truth known, observer off.
    assert!((num(&recs[0], "wind_e_true").unwrap() - 5.05).abs() < 1e-12);
    assert_eq!(num(&recs[0], "wind_e_err"), None);
    assert_eq!(num(&recs[0], "force_d_err"), None);
    // Rows 1, 2: every error column is estimate - truth.
    for (rec, r) in recs[1..3].iter().zip(&rows[1..3]) {
        let pairs = [
            ("wind_n", r.wind_n_est),
            ("wind_e", r.wind_e_est),
            ("force_n", r.force_n_est),
            ("force_e", r.force_e_est),
            ("force_d", r.force_d_est),
        ];
        for (name, est) in pairs {
            let tru = num(rec, &format!("{name}_true")).unwrap();
            let err = num(rec, &format!("{name}_err")).unwrap();
            assert!((err - (est - tru)).abs() < 1e-12, "{name}: {err} vs {est} - {tru}");
        }
    }
    assert!((num(&recs[1], "wind_e_err").unwrap() - (5.4 - 5.1013)).abs() < 1e-12);
    assert!((num(&recs[2], "force_d_err").unwrap() - 0.1).abs() < 1e-12);
    // Row 3: no truth, so neither truth nor error.
    assert_eq!(num(&recs[3], "wind_e_true"), None);
    assert_eq!(num(&recs[3], "wind_e_err"), None);
}

#[test]
fn the_csv_without_truth_keeps_only_the_logs_columns() {
    let dir = std::env::temp_dir().join(format!("wd-plots-csv0-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("flight.csv");
    plots::write_csv(&[row(1.0, 0.0, 5.0, [0.0, 3.0, 0.5], -2.0)], &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let head = text.lines().next().unwrap();
    assert_eq!(head.split(',').count(), 21, "{head}");
    assert!(!head.contains("_true"), "{head}");
}

/// 40 rows at 100 Hz from 1 s: on the ground (observer off), airborne with a 0.3 m/s bias in east,
/// and a last row on the ground with a large error that must not count.
fn flight_rows() -> Vec<LogRow> {
    let mut rows = vec![row(1.0, 0.0, 0.0, [0.0; 3], 0.0)];
    for k in 1..39 {
        let t = 1.0 + k as f64 * 0.01;
        let w = 5.0 + 0.1 * t;
        rows.push(row(t, 0.0, w + 0.3, [0.0, 0.6 * w + 0.1, 0.5], -2.0));
    }
    rows.push(row(1.39, 0.0, 1.0, [0.0, 0.5, -3.0], 0.0));
    rows
}

#[test]
fn the_wind_series_have_one_point_a_row_per_axis_and_judge_only_airborne_estimates() {
    let rows = flight_rows();
    let [n, e, d] = plots::wind_series(&rows, &truth());
    assert_eq!((n.unit, e.unit, d.unit), ("m/s", "m/s", "N"));
    for a in [&n, &e, &d] {
        assert_eq!(a.estimate.len(), rows.len(), "{}", a.axis);
        assert_eq!(a.truth.len(), rows.len(), "{}", a.axis);
        assert_eq!(a.error.len(), rows.len(), "{}", a.axis);
        // On the ground (first and last rows) there is no estimate to judge.
        assert!(a.estimate[0].1.is_nan() && a.estimate[39].1.is_nan(), "{}", a.axis);
        assert!(a.truth[0].1.is_finite(), "{}", a.axis);
    }
    for (k, r) in rows.iter().enumerate().take(39).skip(1) {
        assert!((e.error[k].1 - 0.3).abs() < 1e-9, "{k}: {:?}", e.error[k]);
        assert!((d.error[k].1).abs() < 1e-12, "{k}: {:?}", d.error[k]);
        assert_eq!(e.estimate[k], (r.t, r.wind_e_est));
    }
    let s = plots::WindErrors::of(&rows, &truth()).unwrap();
    assert_eq!(s.samples, 38);
    assert!((s.wind_rmse_m_s[1] - 0.3).abs() < 1e-9, "{s:?}");
    assert!((s.wind_mean_error_m_s[1] - 0.3).abs() < 1e-9, "{s:?}");
    assert!((s.force_rmse_n[1] - 0.1).abs() < 1e-9, "{s:?}");
    assert!(s.force_rmse_n[2] < 1e-12, "{s:?}");
    assert_eq!(plots::WindErrors::of(&rows, &[]), None);
}

#[test]
fn the_wind_figure_shows_the_truth_and_errors_or_says_there_is_none() {
    let rows = flight_rows();
    let with = plots::wind_figure(&rows, &truth(), "t");
    assert_eq!(with.plots.len(), 4);
    assert!(with.plots[1].curves.iter().any(|c| c.label.contains("truth")));
    assert!(with.plots[2].caption.contains("error"));
    let notes = with.notes.join(" ");
    assert!(
        notes.contains("east 0.30 m/s") && notes.contains("Where the wind error comes from"),
        "{notes}"
    );
    let without = plots::wind_figure(&rows, &[], "t");
    assert_eq!(without.plots.len(), 3);
    assert!(
        without
            .plots
            .iter()
            .all(|p| p.curves.len() == 1 && p.curves[0].label == "estimate")
    );
    assert!(
        without.notes.join(" ").contains("No truth is known"),
        "{:?}",
        without.notes
    );
    // Every panel names its unit.
    for p in with.plots.iter().chain(&without.plots) {
        assert!(p.y_desc.ends_with("(m/s)") || p.y_desc.ends_with("(N)"), "{}", p.y_desc);
    }
}

#[test]
fn the_position_figure_has_an_error_panel_vehicle_minus_reference() {
    let mut rows = flight_rows();
    rows[5].n = 0.3;
    rows[5].e = -0.4;
    rows[5].d = rows[5].ref_d - 1.2;
    let [n, e, up, norm] = plots::position_errors(&rows);
    assert_eq!(norm.len(), rows.len());
    assert_eq!((n[5].1, e[5].1), (0.3, -0.4));
    assert!((up[5].1 - 1.2).abs() < 1e-12, "up is -d");
    assert!((norm[5].1 - 1.3).abs() < 1e-12);
    assert_eq!(norm[6].1, 0.0);
    let fig = plots::position_figure(&rows, "t");
    assert_eq!(fig.plots.len(), 4);
    assert_eq!(fig.plots[3].y_desc, "error (m)");
    assert_eq!(fig.plots[3].curves.len(), 4);
    assert_eq!(fig.x_desc, "vehicle time (s)");
}

#[test]
fn the_tracks_westward_leg_is_drawn_solid() {
    // A 4 m square flown as the demo flies it: north, east, south, then west back home.
    let corners = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0), (0.0, 0.0)];
    let mut rows = Vec::new();
    for w in corners.windows(2) {
        for k in 0..700 {
            let f = k as f64 / 700.0;
            let (n, e) = (w[0].0 + f * (w[1].0 - w[0].0), w[0].1 + f * (w[1].1 - w[0].1));
            let mut r = row(rows.len() as f64 * 0.01, 0.0, 0.0, [0.0; 3], -2.0);
            (r.n, r.e, r.ref_n, r.ref_e) = (n, e, n, e);
            rows.push(r);
        }
    }
    let (w, h) = (800u32, 820u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let coords = {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let c = plots::draw_track_over(&root, &rows, &[], "t").unwrap();
        root.present().unwrap();
        c
    };
    let red = plots::VEHICLE_COLOUR;
    let is_vehicle = |x: i32, y: i32| {
        let i = ((y as u32 * w + x as u32) * 3) as usize;
        (buf[i], buf[i + 1], buf[i + 2]) == (red.0, red.1, red.2)
    };
    // Along each leg's line, the share of pixels with the vehicle's colour (within 1 px across).
    let coverage = |from: (f64, f64), to: (f64, f64)| {
        let (a, b) = (coords.translate(&from), coords.translate(&to));
        let n = (a.0 - b.0).abs().max((a.1 - b.1).abs());
        let hits = (0..=n)
            .filter(|k| {
                let f = *k as f64 / n as f64;
                let (x, y) = (
                    (a.0 as f64 + f * (b.0 - a.0) as f64).round() as i32,
                    (a.1 as f64 + f * (b.1 - a.1) as f64).round() as i32,
                );
                (-1..=1).any(|d| is_vehicle(x + d, y) || is_vehicle(x, y + d))
            })
            .count();
        hits as f64 / (n + 1) as f64
    };
    // (east, north) inside each leg, clear of the corners and the takeoff marker.
    let west = coverage((3.8, 0.0), (0.3, 0.0));
    let east = coverage((0.3, 4.0), (3.8, 4.0));
    assert!(east > 0.98, "eastward leg {east}");
    assert!(
        west > 0.98,
        "westward leg {west} (plotters drops 1 px steps drawn right to left)"
    );
}

#[test]
fn a_one_pixel_line_drawn_westward_is_whole() {
    // 300 points from x = 290 to x = 10 at y = 50, one pixel wide, on a 300 x 100 canvas whose
    // coordinates are pixels: every pixel of the row between them must be set.
    let pts: Vec<(f64, f64)> = (0..300).map(|k| (290.0 - k as f64 * 280.0 / 299.0, 50.0)).collect();
    let (w, h) = (300u32, 100u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let mut chart = ChartBuilder::on(&root)
            .build_cartesian_2d(0.0..300.0, 100.0..0.0)
            .unwrap();
        chart
            .draw_series(plots::figure::segments(&pts, BLACK.stroke_width(1)))
            .unwrap();
        root.present().unwrap();
    }
    let row: Vec<bool> = (0..w)
        .map(|x| {
            let i = ((50 * w + x) * 3) as usize;
            buf[i] == 0
        })
        .collect();
    let set = (12..289).filter(|x| row[*x as usize]).count();
    assert_eq!(set, 289 - 12, "pixels set on the row");
}

#[test]
fn the_wind_error_is_split_between_the_drag_model_and_the_observer_from_the_flights_own_numbers() {
    // The default demo's averages: the force right (3.40 N), the wind read 0.30 m/s high in 5 m/s.
    let e = plots::WindErrors {
        samples: 5000,
        wind_mean_error_m_s: [0.0, 0.30],
        force_mean_true_n: [0.0, 3.40, 0.5],
        force_mean_estimate_n: [0.0, 3.40, 0.5],
        wind_mean_true_m_s: [0.0, 5.0],
        ..Default::default()
    };
    let why = plots::wind::why_the_error(&e).expect("5 m/s is not calm");
    println!("{why}");
    assert!(why.contains("3.40 N against a true 3.40 N"), "{why}");
    assert!(why.contains("as 5.30 m/s against the true 5.00 m/s"), "{why}");
    assert!(why.contains("+0.00 m/s"), "the observer adds nothing: {why}");
    // A force estimate 10 % high: the observer's share shows.
    let high = plots::WindErrors {
        force_mean_estimate_n: [0.0, 3.74, 0.5],
        wind_mean_error_m_s: [0.0, 0.83],
        ..e
    };
    let why = plots::wind::why_the_error(&high).unwrap();
    assert!(why.contains("+0.53 m/s"), "{why}");
    // Calm air: nothing to explain.
    let calm = plots::WindErrors {
        force_mean_estimate_n: [0.0, 0.05, 0.0],
        wind_mean_true_m_s: [0.0, 0.0],
        ..e
    };
    assert!(plots::wind::why_the_error(&calm).is_none());
}

#[test]
fn with_the_truth_the_position_figure_tells_the_three_errors_apart() {
    // Hovering at 2 m on the reference; the truth sits at 2 m too (`truth()`), the estimate 0.1 m
    // high: on the estimate 0.1 m off, on the truth 0, the estimator 0.1 m.
    let rows: Vec<LogRow> = (0..50)
        .map(|k| LogRow {
            d: -2.1,
            ..row(f64::from(k) * 0.1, 0.0, 5.0, [0.0, 3.0, 0.5], -2.0)
        })
        .collect();
    let plain = plots::position_figure(&rows, "t");
    let fig = plots::position_figure_with_truth(&rows, &truth(), "t");
    assert_eq!((plain.plots.len(), fig.plots.len()), (4, 5));
    let last = fig.plots.last().unwrap();
    let at = |k: usize| last.curves[k].points[10].1;
    assert!((at(0) - 0.1).abs() < 1e-9 && at(1).abs() < 1e-9 && (at(2) - 0.1).abs() < 1e-9);
    // Without the truth's span the figure is the plain one.
    assert_eq!(plots::position_figure_with_truth(&rows, &[], "t").plots.len(), 4);
}

#[test]
fn the_track_is_drawn_over_the_worlds_obstacles_in_the_logs_frame() {
    use wind_driver::planning::obstacles::Shape;
    // A flight from (0, 0) north to (4, 0), a tree at 2 m north, 1.5 m east of a route whose
    // takeoff was at (10, 20) of the log's frame.
    let mut rows = Vec::new();
    for k in 0..400 {
        let n = 10.0 + 4.0 * k as f64 / 400.0;
        let mut r = row(k as f64 * 0.01, 0.0, 0.0, [0.0; 3], -2.0);
        (r.n, r.e, r.ref_n, r.ref_e) = (n, 20.0, n, 20.0);
        rows.push(r);
    }
    let tree = Shape::Cylinder {
        center_xy: [2.0, 1.5],
        radius: 0.3,
        z_min: -5.0,
        z_max: 0.0,
    };
    let shapes = plots::shifted(&[tree], nalgebra::Vector3::new(10.0, 20.0, 0.0));
    let (w, h) = (800u32, 820u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    let coords = {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let c = plots::draw_track_over(&root, &rows, &shapes, "t").unwrap();
        root.present().unwrap();
        c
    };
    let at = |east: f64, north: f64| {
        let (x, y) = coords.translate(&(east, north));
        let i = ((y as u32 * w + x as u32) * 3) as usize;
        (buf[i], buf[i + 1], buf[i + 2])
    };
    assert_eq!(at(21.5, 12.0), (90, 90, 90), "the tree's centre is grey");
    assert_ne!(at(22.5, 12.0), (90, 90, 90), "1 m east of it is not");
}
