//! Tests of `estimator`: the presets, the spreads, the smoothness, the drift.

use super::*;

fn hover() -> RigidState {
    RigidState::at_rest(V3::new(0.0, 0.0, 2.0), 0.0)
}

#[test]
fn every_preset_is_valid_and_parsed_by_its_name() {
    for m in [
        EstimatorModel::px4_sih(),
        EstimatorModel::rtk(),
        EstimatorModel::mocap(),
    ] {
        assert_eq!(m.validate(), Ok(()), "{m:?}");
    }
    let gps = Telemetry::Estimator(EstimatorModel::px4_sih());
    assert_eq!(Telemetry::parse("gps"), Ok(gps));
    assert_eq!(Telemetry::parse("estimator"), Ok(gps), "the older name of gps");
    assert_eq!(Telemetry::parse("rtk"), Ok(Telemetry::Estimator(EstimatorModel::rtk())));
    assert_eq!(
        Telemetry::parse("mocap"),
        Ok(Telemetry::Estimator(EstimatorModel::mocap()))
    );
    assert_eq!(Telemetry::parse("ideal"), Ok(Telemetry::Ideal));
}

#[test]
fn an_unknown_name_is_one_line_naming_the_presets() {
    let e = Telemetry::parse("vicon").unwrap_err();
    assert!(!e.contains('\n'), "{e}");
    for name in ["`vicon`", "gps", "rtk", "mocap", "ideal", "estimator"] {
        assert!(e.contains(name), "{e} does not name {name}");
    }
}

#[test]
fn the_presets_are_ordered_by_accuracy() {
    let [g, r, m] = [
        EstimatorModel::px4_sih(),
        EstimatorModel::rtk(),
        EstimatorModel::mocap(),
    ];
    for i in 0..2 {
        assert!(m.position_error_m[i] < r.position_error_m[i]);
        assert!(r.position_error_m[i] < g.position_error_m[i]);
        assert!(m.velocity_error_m_s[i] < r.velocity_error_m_s[i]);
        assert!(r.velocity_error_m_s[i] < g.velocity_error_m_s[i]);
        assert!(m.attitude_error_deg[i] <= r.attitude_error_deg[i]);
        assert!(r.attitude_error_deg[i] <= g.attitude_error_deg[i]);
    }
    assert_eq!((r.altitude_drift_m, m.altitude_drift_m), (0.0, 0.0));
    assert!((0.010..=0.020).contains(&m.transport_delay_s));
}

#[test]
fn ideal_is_the_truth() {
    let mut e = Estimator::new(Telemetry::Ideal, 1);
    let s = hover();
    e.step(0.001, &s, 0.001);
    assert_eq!(e.on_link(0.001, &s), (0.001, s));
    assert_eq!(e.latest(&s), s);
}

#[test]
fn the_errors_have_the_models_spread_and_the_link_its_delay() {
    let m = EstimatorModel::px4_sih();
    let mut e = Estimator::new(Telemetry::Estimator(m), 7);
    let s = hover();
    let (dt, n) = (0.001, 600_000);
    let (mut sp, mut sv, mut sa) = (0.0, 0.0, 0.0);
    for i in 1..=n {
        let t = i as f64 * dt;
        e.step(t, &s, dt);
        let x = e.latest(&s);
        sp += (x.position.x - s.position.x).powi(2);
        sv += (x.velocity.z - s.velocity.z).powi(2);
        sa += x.attitude.angle_to(&s.attitude).powi(2);
        if i == n {
            let (ts, _) = e.on_link(t, &s);
            assert!((t - ts - m.transport_delay_s).abs() < 1.5e-3, "stamp {ts} at {t}");
        }
    }
    let rms = |x: f64| (x / n as f64).sqrt();
    // 600 s is 150 correlation times of the position error: its spread within 15 %.
    assert!((rms(sp) - 0.10).abs() < 0.015, "position {}", rms(sp));
    assert!((rms(sv) - 0.10).abs() < 0.015, "velocity {}", rms(sv));
    // Three axes: roll and pitch 0.75 deg, yaw 2 deg -> sqrt(2 x 0.75^2 + 2^2) = 2.3 deg.
    assert!(
        (rms(sa).to_degrees() - 2.3).abs() < 0.5,
        "attitude {}",
        rms(sa).to_degrees()
    );
}

#[test]
fn the_position_is_smooth_as_an_ekfs_output() {
    // Sampled at 24 ms, as PX4 streams LOCAL_POSITION_NED: measured on upstream PX4 SIH
    // (`real_px4_estimate_against_its_ground_truth`), the position differentiated sample to
    // sample is off by 0.062-0.072 m/s, the EKF's velocity by 0.19-0.22 m/s.
    let mut e = Estimator::new(Telemetry::Estimator(EstimatorModel::px4_sih()), 5);
    let s = hover();
    // Vertically (the barometer's drift included) 0.091-0.096 m/s against 0.10-0.11.
    let (mut sd, mut sv, mut n, mut last) = ([0.0; 2], [0.0; 2], 0, None::<V3>);
    for i in 1..=300_000 {
        e.step(i as f64 * 1e-3, &s, 1e-3);
        if i % 24 == 0 {
            let x = e.latest(&s);
            if let Some(p) = last {
                let d = (x.position - p) / 0.024;
                sd = [sd[0] + d.x * d.x, sd[1] + d.z * d.z];
                sv = [sv[0] + x.velocity.x.powi(2), sv[1] + x.velocity.z.powi(2)];
                n += 1;
            }
            last = Some(x.position);
        }
    }
    let rms = |x: f64| (x / n as f64).sqrt();
    let (d, v) = (sd.map(rms), sv.map(rms));
    println!("differentiated {d:.3?} m/s, velocity {v:.3?} m/s (horizontal, vertical)");
    assert!((0.05..0.09).contains(&d[0]), "position differentiated {d:?} m/s");
    assert!(
        d[0] < 0.6 * v[0],
        "position differentiated {d:?} against the velocity's {v:?}"
    );
    assert!((0.03..0.12).contains(&d[1]), "vertical: {d:?}");
}

#[test]
fn the_altitude_drifts_from_zero_to_its_spread() {
    let mut m = EstimatorModel::px4_sih();
    m.position_error_m = [0.0, 0.0];
    m.position_white_m = 0.0;
    let mut e = Estimator::new(Telemetry::Estimator(m), 3);
    let s = hover();
    let dt = 0.05;
    e.step(dt, &s, dt);
    let z0 = e.latest(&s).position.z - s.position.z;
    assert!(z0.abs() < 0.05, "the origin is set at boot: {z0}");
    // 20 000 s is about 290 correlation times: the spread within 15 %.
    let (mut sum, n) = (0.0, 400_000);
    for i in 2..=n {
        e.step(i as f64 * dt, &s, dt);
        sum += (e.latest(&s).position.z - s.position.z).powi(2);
    }
    let rms = (sum / n as f64).sqrt();
    assert!((rms - 0.5).abs() < 0.075, "altitude drift {rms}");
}
