//! Cross-check of the truth model against RotorPy 3.0.0 (fixture made by
//! `fixtures/gen_rotorpy_wrench.py`), and RotorPy's SE3 hover-in-wind offset.

use nalgebra::{Matrix3, Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};
use serde_json::Value;
use wind_sitl::physics::dynamics::{Airframe, GRAVITY, RigidState};
use wind_sitl::physics::vehicle_params::VehicleParams;

fn v3(v: &Value) -> Vector3<f64> {
    Vector3::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap())
}

fn fixture() -> Value {
    let text = include_str!("fixtures/rotorpy_wrench_hummingbird.json");
    serde_json::from_str(text).unwrap()
}

#[test]
fn bundled_hummingbird_matches_rotorpy_parameters() {
    let f = fixture();
    let p = &f["params"];
    let h = VehicleParams::hummingbird();
    let close = |a: f64, b: &Value| (a - b.as_f64().unwrap()).abs() <= 1e-12 * a.abs().max(1e-9);
    assert!(close(h.mass_kg, &p["mass"]));
    assert!(close(h.thrust_coeff_n_s2, &p["k_eta"]));
    assert!(close(h.yaw_moment_coeff_nm_s2, &p["k_m"]));
    assert!(close(h.rotor_drag_xy_kg_per_rad, &p["k_d"]));
    assert!(close(h.rotor_drag_z_kg_per_rad, &p["k_z"]));
    assert!(close(h.translational_lift_n_s2_per_m2, &p["k_h"]));
    assert!(close(h.motor_time_constant_s, &p["tau_m"]));
    assert!(close(h.inertia_kg_m2[2], &p["Izz"]));
    for (i, key) in ["r1", "r2", "r3", "r4"].iter().enumerate() {
        assert!((Vector3::from(h.rotor_positions_m[i]) - v3(&p["rotor_pos"][key])).norm() < 1e-15);
    }
}

#[test]
fn body_wrench_agrees_with_rotorpy_to_1e_6() {
    let f = fixture();
    let a = Airframe::new(&VehicleParams::hummingbird());
    let cases = f["cases"].as_array().unwrap();
    assert!(cases.len() >= 50);
    let mut worst: f64 = 0.0;
    for c in cases {
        let q = &c["q_xyzw"];
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            q[3].as_f64().unwrap(),
            q[0].as_f64().unwrap(),
            q[1].as_f64().unwrap(),
            q[2].as_f64().unwrap(),
        ));
        let w = v3(&c["omega_body"]);
        let rs = &c["rotor_speeds"];
        let rotors = [0, 1, 2, 3].map(|i| rs[i].as_f64().unwrap());
        let v_air = q.inverse() * (v3(&c["v_world"]) - v3(&c["wind_world"]));
        let got = a.body_wrench(&w, &rotors, &v_air);
        for (g, key) in [(got.force, "force_body"), (got.moment, "moment_body")] {
            let want = v3(&c[key]);
            let rel = (g - want).norm() / want.norm().max(1e-9);
            worst = worst.max(rel);
            // Measured worst 9.1e-16 (the README's "1e-15"): the same formulas to the last bit,
            // with a factor 10 for a different libm.
            assert!(rel < 1e-14, "{key}: {g} vs {want} (rel {rel:e})");
        }
    }
    println!("worst relative wrench error vs RotorPy: {worst:e}");
}

/// RotorPy's SE3 controller (Lee et al.) with the Hummingbird gains, hovering at the origin.
struct Se3 {
    mass: f64,
    inertia: Matrix3<f64>,
    tm_to_f: Matrix4<f64>,
    k_eta: f64,
}

impl Se3 {
    fn new(p: &VehicleParams) -> Self {
        // RotorPy's allocation is the same matrix as ours.
        let f_to_tm = Airframe::new(p).thrusts_to_wrench_matrix();
        Se3 {
            mass: p.mass_kg,
            inertia: p.inertia(),
            tm_to_f: f_to_tm.try_inverse().unwrap(),
            k_eta: p.thrust_coeff_n_s2,
        }
    }

    fn motor_speeds(&self, s: &RigidState) -> [f64; 4] {
        let kp = Vector3::new(6.5, 6.5, 15.0);
        let kd = Vector3::new(4.0, 4.0, 9.0);
        let (kp_att, kd_att) = (544.0, 46.64);
        let f_des = self.mass
            * (-kp.component_mul(&s.position) - kd.component_mul(&s.velocity) + Vector3::new(0.0, 0.0, GRAVITY));
        let r = s.attitude.to_rotation_matrix().into_inner();
        let u1 = f_des.dot(&(r * Vector3::z()));
        let b3 = f_des.normalize();
        let b2 = b3.cross(&Vector3::x()).normalize();
        let b1 = b2.cross(&b3);
        let r_des = Matrix3::from_columns(&[b1, b2, b3]);
        let sm = 0.5 * (r_des.transpose() * r - r.transpose() * r_des);
        let e_r = Vector3::new(-sm[(1, 2)], sm[(0, 2)], -sm[(0, 1)]);
        let w = s.body_rates;
        let u2 = self.inertia * (-kp_att * e_r - kd_att * w) + w.cross(&(self.inertia * w));
        let f = self.tm_to_f * Vector4::new(u1, u2.x, u2.y, u2.z);
        [0, 1, 2, 3].map(|i| (f[i] / self.k_eta).signum() * (f[i] / self.k_eta).abs().sqrt())
    }
}

#[test]
fn se3_hover_in_5_m_s_wind_settles_0_3854_m_downwind() {
    let p = VehicleParams::hummingbird();
    let a = Airframe::new(&p);
    let ctrl = Se3::new(&p);
    let mut s = RigidState::at_rest(Vector3::zeros(), 0.0);
    s.rotor_speeds = [p.hover_rotor_speed(GRAVITY); 4];
    let wind = Vector3::new(5.0, 0.0, 0.0);
    // Control at 100 Hz held over ten 1 ms physics steps, as RotorPy's simulate loop holds it.
    for _ in 0..3000 {
        let cmd = ctrl.motor_speeds(&s);
        for _ in 0..10 {
            a.step_rk4(&mut s, &wind, &cmd, 1e-3);
        }
    }
    println!("settled offset {:.6} m, z {:.6} m", s.position.x, s.position.z);
    assert!((s.position.x - 0.3854).abs() < 1e-3, "offset {}", s.position.x);
    assert!((s.position.x - 0.385_350_2).abs() < 1e-5, "offset {}", s.position.x);
    assert!(s.position.y.abs() < 1e-9 && s.velocity.norm() < 1e-6);
}
