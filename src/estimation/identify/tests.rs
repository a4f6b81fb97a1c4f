use super::*;
use nalgebra::{Matrix3, Rotation3};

/// The model's truth for a synthetic flight.
#[derive(Clone, Copy)]
struct Truth {
    hover: f64,
    a_xy: f64,
    a_z: f64,
    q_xy: f64,
    wind: V3,
}

const DEFAULT: Truth = Truth {
    hover: 0.5,
    a_xy: 0.41,
    a_z: 0.82,
    q_xy: 0.0,
    wind: V3::new(0.0, 0.0, 0.0),
};

/// Small deterministic noise in [-1, 1].
fn noise(k: &mut u64) -> f64 {
    *k = k.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*k >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// The model's acceleration at `v`, attitude `r`, thrust `u`.
fn accel(t: &Truth, r: &Matrix3<f64>, v: &V3, u: f64) -> V3 {
    let vb = r.transpose() * (v - t.wind);
    let drag = V3::new(t.a_xy * vb.x, t.a_xy * vb.y, t.a_z * vb.z) + t.q_xy * vb.norm() * V3::new(vb.x, vb.y, 0.0);
    V3::new(0.0, 0.0, G) - (G / t.hover) * u * (r * V3::z()) - r * drag
}

/// Fly a point mass through `targets` (NED, m, each held `leg_s`) with a PD on the model, at
/// 1 kHz, sampled at 50 Hz with `vel_noise` (m/s) on the velocity. Yaw turns slowly, so the
/// body axes are not the world's.
fn flight(t: &Truth, targets: &[V3], leg_s: f64, vel_noise: f64) -> Vec<FlightSample> {
    let (mut p, mut v) = (V3::new(0.0, 0.0, -2.0), V3::zeros());
    let dt = 1e-3;
    let mut out = Vec::new();
    let mut seed = 7u64;
    let steps = (targets.len() as f64 * leg_s / dt) as usize;
    for k in 0..steps {
        let time = k as f64 * dt;
        let target = targets[((time / leg_s) as usize).min(targets.len() - 1)];
        let mut a_d = 1.2 * (target - p) - 1.6 * v;
        let h = a_d.xy().norm();
        if h > 3.0 {
            a_d.x *= 3.0 / h;
            a_d.y *= 3.0 / h;
        }
        let yaw = 0.3 * time.sin();
        // Thrust direction from the demand, level drag first guess (the PD takes the rest).
        let f = V3::new(0.0, 0.0, G) - a_d;
        let z_body = f.normalize();
        let x_c = V3::new(yaw.cos(), yaw.sin(), 0.0);
        let y_body = z_body.cross(&x_c).normalize();
        let x_body = y_body.cross(&z_body);
        let r = Matrix3::from_columns(&[x_body, y_body, z_body]);
        let u = (f.norm() * t.hover / G).clamp(0.0, 1.0);
        if k % 20 == 0 {
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
            let n = V3::new(noise(&mut seed), noise(&mut seed), noise(&mut seed)) * vel_noise;
            out.push(FlightSample {
                t: time,
                velocity: v + n,
                attitude: q,
                thrust: u,
                usable: true,
            });
        }
        v += accel(t, &r, &v, u) * dt;
        p += v * dt;
    }
    out
}

/// An identification-like course: legs north, east, diagonal and up/down in a 6 m box.
fn course() -> Vec<V3> {
    let mut t = vec![V3::new(0.0, 0.0, -2.0)];
    for (n, e, d) in [
        (6.0, 0.0, -2.0),
        (0.0, 0.0, -2.0),
        (0.0, 6.0, -2.0),
        (0.0, 0.0, -2.0),
        (5.0, 5.0, -2.0),
        (0.0, 0.0, -4.0),
        (0.0, 0.0, -2.0),
        (-5.0, 3.0, -3.0),
        (0.0, 0.0, -2.0),
        (6.0, -6.0, -2.0),
        (0.0, 0.0, -2.0),
    ] {
        t.push(V3::new(n, e, d));
    }
    t
}

fn close(got: f64, want: f64, rel: f64) -> bool {
    (got - want).abs() <= rel * want.abs()
}

#[test]
fn recovers_the_model_of_an_exact_flight() {
    let s = flight(&DEFAULT, &course(), 6.0, 0.0);
    let f = fit(&s, &FitOptions::default()).expect("fit");
    assert!(close(f.hover_throttle.value, 0.5, 0.01), "{f:?}");
    assert!(close(f.drag_xy_per_s.value, 0.41, 0.01), "{f:?}");
    assert!(close(f.drag_z_per_s.value, 0.82, 0.02), "{f:?}");
    assert!(f.refusal().is_none(), "{:?}", f.refusal());
    assert!(f.wind_ne_m_s.iter().all(|w| w.value.abs() < 0.02), "{f:?}");
}

#[test]
fn recovers_drag_and_wind_in_steady_wind_through_velocity_noise() {
    let t = Truth {
        wind: V3::new(3.0, -2.0, 0.0),
        ..DEFAULT
    };
    let s = flight(&t, &course(), 6.0, 0.05);
    let f = fit(&s, &FitOptions::default()).expect("fit");
    assert!(close(f.hover_throttle.value, 0.5, 0.02), "{f:?}");
    assert!(close(f.drag_xy_per_s.value, 0.41, 0.05), "{f:?}");
    assert!((f.wind_ne_m_s[0].value - 3.0).abs() < 0.15, "{f:?}");
    assert!((f.wind_ne_m_s[1].value + 2.0).abs() < 0.15, "{f:?}");
    // The confidence covers the error it makes.
    assert!(
        (f.drag_xy_per_s.value - 0.41).abs() <= 3.0 * f.drag_xy_per_s.std_error + 0.005,
        "{f:?}"
    );
}

#[test]
fn keeps_a_quadratic_drag_only_where_there_is_one() {
    let t = Truth { q_xy: 0.08, ..DEFAULT };
    let f = fit(&flight(&t, &course(), 6.0, 0.02), &FitOptions::default()).expect("fit");
    assert!(f.quadratic.kept, "{:?}", f.quadratic);
    assert!(
        f.quadratic.held_out_quadratic_m_s2 < 0.8 * f.quadratic.held_out_linear_m_s2,
        "{:?}",
        f.quadratic
    );
    assert!(close(f.quadratic.xy_per_m.value, 0.08, 0.15), "{:?}", f.quadratic);
    assert!(close(f.drag_xy_per_s.value, 0.41, 0.05), "{f:?}");
    let f = fit(&flight(&DEFAULT, &course(), 6.0, 0.02), &FitOptions::default()).expect("fit");
    assert!(!f.quadratic.kept, "{:?}", f.quadratic);
}

#[test]
fn a_hover_is_refused_naming_the_horizontal_drag() {
    let hover = vec![V3::new(0.0, 0.0, -2.0); 8];
    let f = fit(&flight(&DEFAULT, &hover, 6.0, 0.02), &FitOptions::default()).expect("fit");
    let why = f.refusal().expect("a hover cannot identify the drag");
    assert!(
        why.contains("horizontal drag") && why.contains("horizontal legs"),
        "{why}"
    );
    assert!(!why.contains('\n'), "{why}");
    // The hover throttle itself is pinned by a hover.
    assert!(close(f.hover_throttle.value, 0.5, 0.01), "{f:?}");
}

#[test]
fn too_little_flight_is_an_error() {
    let s = flight(&DEFAULT, &course()[..2], 3.0, 0.0);
    let e = fit(&s, &FitOptions::default()).unwrap_err();
    assert!(e.to_string().contains("usable flight"), "{e}");
    // Unusable samples (on the ground) do not count.
    let mut s = flight(&DEFAULT, &course(), 6.0, 0.0);
    s.iter_mut().for_each(|x| x.usable = false);
    assert!(fit(&s, &FitOptions::default()).is_err());
}

#[test]
fn a_kept_quadratic_drag_is_written_for_the_companion_and_one_not_kept_is_not() {
    use crate::cmd::identify::{vehicle_fit, with_vehicle};
    use crate::config::CompanionConfig;
    let base = CompanionConfig::bundled();
    let written = |t: &Truth| {
        let f = fit(&flight(t, &course(), 6.0, 0.02), &FitOptions::default()).expect("fit");
        let text =
            with_vehicle(CompanionConfig::bundled_text(), &vehicle_fit(&f, &base), &f, "t.tlog").expect("section");
        let c = CompanionConfig::from_toml("fitted.toml", &text).expect("the companion takes it");
        (f, c.vehicle.drag_quadratic_xy_n_s2_per_m2)
    };
    let (f, q) = written(&Truth { q_xy: 0.08, ..DEFAULT });
    assert!(
        (q - f.quadratic.xy_per_m.value * base.vehicle.mass_kg).abs() < 1e-4,
        "{q}"
    );
    assert!(q > 0.1, "{q}");
    let (_, q) = written(&DEFAULT);
    assert_eq!(q, 0.0);
}
