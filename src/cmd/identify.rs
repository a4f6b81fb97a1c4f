//! `wind-driver identify FLIGHT.tlog [MORE.tlog ...]`: the companion's model of the vehicle (hover
//! throttle, drag per unit mass, a quadratic drag where the data show one, the steady wind) fitted
//! to one recorded flight or several of the same vehicle (one model, each flight its own winds),
//! with a confidence per figure and what the flight lacked; `--out` writes a companion
//! configuration whose `[vehicle]` section is the fit, ready for `--config`.
//! A log that cannot identify gets one line saying why, and exit 2.

use super::fail;
use crate::config::CompanionConfig;
use crate::estimation::identify::{self, Figure, Fit, FitOptions};
use crate::replay::identify_log::{self, FlightLog, ThrustSource};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The recorded flight (a `fly` or `demo` recording, or any tlog with attitude, local
    /// position and the thrust: SET_ATTITUDE_TARGET or ATTITUDE_TARGET, at 10 Hz or more), or
    /// several flights of the same vehicle, fitted together: a calm one and a windy one pin the
    /// drag at low and at high airspeed.
    #[arg(required = true, num_args = 1..)]
    files: Vec<PathBuf>,
    /// Write the companion configuration with the fitted `[vehicle]` section here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the fit as one JSON object.
    #[arg(long)]
    json: bool,
    /// The configuration the fit goes into (its mass sets A = (A/m)·mass; its other sections are
    /// copied); default: the bundled one.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Window over which each velocity change is taken (s).
    #[arg(long, default_value_t = 0.5)]
    window_s: f64,
    /// The wind is fitted as constant over segments this long (s); 0: one wind for the whole
    /// flight. Short segments take out a gusty wind and the estimate's slow tilt error.
    #[arg(long, default_value_t = 10.0)]
    wind_segment_s: f64,
}

/// The fitted model as the companion's `[vehicle]` takes it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct VehicleFit {
    pub mass_kg: f64,
    pub hover_throttle: f64,
    pub drag_xy_n_s_per_m: f64,
    pub drag_z_n_s_per_m: f64,
    /// The vertical drag was not pinned: the base configuration's is kept.
    pub drag_z_kept_from_config: bool,
    /// The horizontal quadratic drag (N s²/m²) where the held-out data kept one, else 0.
    pub drag_quadratic_xy_n_s2_per_m2: f64,
}

pub fn run(a: Args) -> ExitCode {
    if !(a.window_s.is_finite() && (0.1..=5.0).contains(&a.window_s)) {
        return fail(format!("--window-s {}: must be in [0.1, 5] s", a.window_s), 2);
    }
    let (base_text, base_name) = match &a.config {
        Some(p) => match std::fs::read_to_string(p) {
            Ok(t) => (t, p.display().to_string()),
            Err(e) => return fail(format!("{}: {e}", p.display()), 2),
        },
        None => (
            CompanionConfig::bundled_text().to_string(),
            "config/companion.toml".into(),
        ),
    };
    let base = match CompanionConfig::from_toml(&base_name, &base_text) {
        Ok(c) => c,
        Err(e) => return fail(e, 2),
    };
    let mut logs = Vec::new();
    for path in &a.files {
        let name = path.display().to_string();
        let data = match std::fs::read(path) {
            Ok(d) => d,
            Err(e) => return fail(format!("{name}: {e}"), 2),
        };
        match identify_log::read(&data) {
            Ok(l) => logs.push((name, l)),
            Err(e) => return fail(format!("{name}: cannot identify: {e}"), 2),
        }
    }
    let file = logs.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(" + ");
    if !(a.wind_segment_s.is_finite() && (a.wind_segment_s == 0.0 || (2.0..=600.0).contains(&a.wind_segment_s))) {
        return fail(
            format!("--wind-segment-s {}: must be 0 or in [2, 600] s", a.wind_segment_s),
            2,
        );
    }
    if a.wind_segment_s == 0.0 && logs.len() > 1 {
        return fail(
            "--wind-segment-s 0 fits one wind to all the flights: give several flights wind segments of 2-600 s",
            2,
        );
    }
    let options = FitOptions {
        window_s: a.window_s,
        wind_segment_s: a.wind_segment_s,
        ..FitOptions::default()
    };
    let fit = match identify::fit_with_delay(|d| joined_samples(&logs, d), &options) {
        Ok(f) => f,
        Err(e) => return fail(format!("{file}: cannot identify: {e}"), 2),
    };
    if let Some(why) = fit.refusal() {
        return fail(format!("{file}: {why}"), 2);
    }
    let model = vehicle_fit(&fit, &base);
    if a.json {
        let flights: Vec<_> = logs
            .iter()
            .map(|(name, log)| {
                serde_json::json!({
                    "file": name,
                    "thrust_source": log.thrust_source,
                    "hover_param": log.hover_param,
                    "rates_hz": {"position": log.position_hz, "attitude": log.attitude_hz, "thrust": log.thrust_hz},
                    "rejected": log.rejected,
                })
            })
            .collect();
        // The first flight's fields at the top, as for one flight; every flight's in `flights`.
        let mut j = flights[0].clone();
        j["file"] = file.clone().into();
        j["flights"] = flights.into();
        j["fit"] = serde_json::to_value(&fit).unwrap_or_default();
        j["vehicle"] = serde_json::to_value(model).unwrap_or_default();
        println!("{j}");
    } else {
        print!("{}", report(&logs, &fit, &model));
    }
    if let Some(out) = &a.out {
        let text = match with_vehicle(&base_text, &model, &fit, &file) {
            Ok(t) => t,
            Err(e) => return fail(format!("{base_name}: {e}"), 2),
        };
        if let Err(e) = check_written(out, &text) {
            return fail(e, 1);
        }
        if !a.json {
            println!("wrote {} (fly with --config {0})", out.display());
        }
    }
    ExitCode::SUCCESS
}

/// The time put between one flight's last sample and the next one's first (s): longer than any
/// wind segment (600 s at most), so that no window and no wind segment spans two flights.
const FLIGHT_GAP_S: f64 = 1000.0;

/// The flights' samples in one time line, in the order given, each flight moved to start
/// `FLIGHT_GAP_S` after the one before ended (vehicle clocks count from boot, in any order).
fn joined_samples(logs: &[(String, FlightLog)], delay_s: f64) -> Vec<identify::FlightSample> {
    join_flights(logs.iter().map(|(_, log)| log.samples(delay_s)))
}

fn join_flights(flights: impl IntoIterator<Item = Vec<identify::FlightSample>>) -> Vec<identify::FlightSample> {
    let mut out: Vec<identify::FlightSample> = Vec::new();
    for samples in flights {
        let (Some(first), Some(end)) = (samples.first(), out.last()) else {
            out.extend(samples);
            continue;
        };
        let shift = end.t + FLIGHT_GAP_S - first.t;
        out.extend(samples.into_iter().map(|mut s| {
            s.t += shift;
            s
        }));
    }
    out
}

/// A = (A/m)·mass of the base configuration; its vertical drag when the flight did not pin one.
pub fn vehicle_fit(fit: &Fit, base: &CompanionConfig) -> VehicleFit {
    let m = base.vehicle.mass_kg;
    let z_kept = !fit.drag_z_per_s.identified;
    VehicleFit {
        mass_kg: m,
        hover_throttle: fit.hover_throttle.value,
        drag_xy_n_s_per_m: fit.drag_xy_per_s.value * m,
        drag_z_n_s_per_m: if z_kept {
            base.vehicle.drag_z_n_s_per_m
        } else {
            fit.drag_z_per_s.value * m
        },
        drag_z_kept_from_config: z_kept,
        drag_quadratic_xy_n_s2_per_m2: if fit.quadratic.kept {
            fit.quadratic.xy_per_m.value * m
        } else {
            0.0
        },
    }
}

fn figure(name: &str, f: &Figure, unit: &str, digits: usize) -> String {
    let state = if f.identified { "" } else { "  (not pinned)" };
    format!(
        "  {name:<22} {:.digits$} ± {:.digits$} {unit} (±{:.1} %, 2σ){state}\n",
        f.value,
        2.0 * f.std_error,
        f.confidence_pct()
    )
}

/// The text report.
pub fn report(logs: &[(String, FlightLog)], fit: &Fit, m: &VehicleFit) -> String {
    let e = &fit.excitation;
    let file = logs.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(" + ");
    let mut s = format!(
        "identify {file}: {:.1} s of free flight, {} windows\n",
        e.usable_s, e.windows
    );
    for (name, log) in logs {
        let source = match log.thrust_source {
            ThrustSource::Commands => "the companion's SET_ATTITUDE_TARGET",
            ThrustSource::AutopilotTargets => "the autopilot's ATTITUDE_TARGET",
        };
        s += &format!(
            "  {name}: position {:.0} Hz, attitude {:.0} Hz, thrust {:.0} Hz from {source}\n",
            log.position_hz, log.attitude_hz, log.thrust_hz
        );
    }
    s += &format!(
        "  airspeed (body): horizontal p90 {:.2} m/s, fastest {:.2} m/s; vertical p90 {:.2} m/s\n",
        e.horizontal_p90_m_s, e.horizontal_max_m_s, e.vertical_p90_m_s
    );
    s += &figure("hover throttle", &fit.hover_throttle, "", 3);
    if let Some(p) = logs.iter().find_map(|(_, l)| l.hover_param) {
        s += &format!("  {:<22} {p:.3} (the autopilot's parameter, in the log)\n", "");
    }
    s += &figure("drag/mass horizontal", &fit.drag_xy_per_s, "1/s", 3);
    s += &figure("drag/mass vertical", &fit.drag_z_per_s, "1/s", 3);
    let q = &fit.quadratic;
    s += &format!(
        "  quadratic drag/mass    {:.4} ± {:.4} 1/m horizontal: {} (held-out residual {:.4} against {:.4} m/s² linear)\n",
        q.xy_per_m.value,
        2.0 * q.xy_per_m.std_error,
        if q.kept { "kept" } else { "not kept" },
        q.held_out_quadratic_m_s2,
        q.held_out_linear_m_s2
    );
    let [wn, we] = &fit.wind_ne_m_s;
    s += &format!(
        "  steady wind            N {:.2} ± {:.2}, E {:.2} ± {:.2} m/s ({})\n",
        wn.value,
        2.0 * wn.std_error,
        we.value,
        2.0 * we.std_error,
        if logs.len() > 1 {
            "the mean over every flight's segments; each segment's own was taken out of the fit"
        } else {
            "taken out of the fit"
        }
    );
    s += &format!(
        "  residual               {:.3} m/s² (held out {:.3}); the thrust acts {:.0} ms after it is given\n",
        fit.residual_m_s2,
        fit.held_out_m_s2,
        fit.thrust_delay_s * 1e3
    );
    s += &format!(
        "  model: mass_kg {} (from the configuration: the data fix only accelerations, so mass and thrust scale cannot be told apart), hover_throttle {:.3}, drag_xy_n_s_per_m {:.3}, drag_z_n_s_per_m {:.3}{}\n",
        m.mass_kg,
        m.hover_throttle,
        m.drag_xy_n_s_per_m,
        m.drag_z_n_s_per_m,
        if m.drag_z_kept_from_config {
            " (kept from the configuration: not pinned)"
        } else {
            ""
        }
    );
    if q.kept {
        s += &format!(
            "  quadratic drag         drag_quadratic_xy_n_s2_per_m2 {:.4} (written with the linear drag, which was fitted with it)\n",
            m.drag_quadratic_xy_n_s2_per_m2
        );
    }
    s += &format!(
        "  cannot be told apart: a steady wind from a constant tilt error of the attitude estimate (1 degree reads as {:.2} m/s of wind); a vertical wind from the thrust scale\n",
        crate::frames::GRAVITY * 1f64.to_radians() / fit.drag_xy_per_s.value
    );
    for l in &fit.lacked {
        s += &format!("  lacked: {l}\n");
    }
    s
}

/// `base` (a companion configuration's text) with its `[vehicle]` section replaced by the fit.
pub fn with_vehicle(base: &str, m: &VehicleFit, fit: &Fit, source: &str) -> Result<String, String> {
    let lines: Vec<&str> = base.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.trim() == "[vehicle]")
        .ok_or("no [vehicle] section to replace")?;
    let end = lines[start + 1..]
        .iter()
        .position(|l| l.trim_start().starts_with('['))
        .map_or(lines.len(), |k| start + 1 + k);
    let pct = |f: &Figure| f.confidence_pct();
    let z_note = if m.drag_z_kept_from_config {
        "kept from the base configuration: the flight did not pin it".to_string()
    } else {
        format!("±{:.1} %", pct(&fit.drag_z_per_s))
    };
    let quadratic = if fit.quadratic.kept {
        format!(
            "drag_quadratic_xy_n_s2_per_m2 = {:.5} # quadratic drag/mass {:.4} 1/m, ±{:.1} %; the linear drag above is fitted with it\n",
            m.drag_quadratic_xy_n_s2_per_m2,
            fit.quadratic.xy_per_m.value,
            pct(&fit.quadratic.xy_per_m)
        )
    } else {
        String::new()
    };
    let section = format!(
        "[vehicle]\n\
         # Fitted by `wind-driver identify {source}` ({:.0} s of free flight; 2σ confidence).\n\
         # The data fix accelerations only: the drag is (A/m) x mass_kg, whatever mass is written.\n\
         mass_kg = {}\n\
         hover_throttle = {:.4}          # ±{:.1} %\n\
         drag_xy_n_s_per_m = {:.4}       # A/m = {:.4} /s, ±{:.1} %\n\
         drag_z_n_s_per_m = {:.4}        # {z_note}\n\
         {quadratic}",
        fit.excitation.usable_s,
        m.mass_kg,
        m.hover_throttle,
        pct(&fit.hover_throttle),
        m.drag_xy_n_s_per_m,
        fit.drag_xy_per_s.value,
        pct(&fit.drag_xy_per_s),
        m.drag_z_n_s_per_m,
    );
    let mut out: Vec<String> = lines[..start].iter().map(|l| l.to_string()).collect();
    out.push(section);
    out.extend(lines[end..].iter().map(|l| l.to_string()));
    Ok(out.join("\n") + "\n")
}

/// Write `text` to `out` after checking that the companion takes it.
fn check_written(out: &Path, text: &str) -> Result<(), String> {
    CompanionConfig::from_toml(&out.display().to_string(), text)
        .map_err(|e| format!("the written configuration would not load: {e}"))?;
    std::fs::write(out, text).map_err(|e| format!("{}: {e}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn flight(t0: f64, n: usize) -> Vec<identify::FlightSample> {
        (0..n)
            .map(|k| identify::FlightSample {
                t: t0 + 0.02 * k as f64,
                velocity: Vector3::zeros(),
                attitude: UnitQuaternion::identity(),
                thrust: 0.5,
                usable: true,
            })
            .collect()
    }

    /// A vehicle booted days ago, then one booted a minute ago: the joined time line still runs
    /// forward, with the gap between them, each flight's own spacing kept.
    #[test]
    fn flights_join_in_order_whatever_their_clocks() {
        let joined = join_flights([flight(2.0e6, 100), flight(60.0, 50), Vec::new(), flight(5.0, 10)]);
        assert_eq!(joined.len(), 160);
        assert!(joined.windows(2).all(|w| w[1].t > w[0].t));
        let gap = joined[100].t - joined[99].t;
        assert!((gap - FLIGHT_GAP_S).abs() < 1e-6, "{gap}");
        assert!((joined[149].t - joined[100].t - 0.98).abs() < 1e-6);
        assert!((joined[150].t - joined[149].t - FLIGHT_GAP_S).abs() < 1e-6);
    }
}
