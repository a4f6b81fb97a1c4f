//! The estimate a real PX4 streams against its own simulator's ground truth: what sets the
//! bundled simulator's `gps` preset (docs/maths.md §10). Upstream PX4 SITL (SIH) fills
//! HIL_STATE_QUATERNION from SIH's truth; a ground-station link asks for it beside
//! LOCAL_POSITION_NED at 50 Hz while the companion flies the default mission, in calm air twice
//! and in 5 m/s. Printed, airborne, horizontal / vertical: the EKF's velocity error, and the error of the
//! velocity the reported position shows, differentiated sample to sample and low-passed over
//! 0.5 s (as the companion's conditioning takes it).
//!
//! A measurement, not in `cargo test` (three PX4 instances for a minute):
//! `WIND_PX4_SITL=../shared/px4-sitl cargo test --release --test real_px4_estimate -- --ignored --nocapture`.

mod common;

use common::Seen;
use common::px4::{Px4, finish, px4_home};
use mavlink::dialects::ardupilotmega::MavCmd;
use std::path::PathBuf;
use std::time::Instant;

/// RMS errors of one flight, airborne (m/s; horizontal, vertical), and the median sample
/// interval (s).
struct Smoothness {
    ekf_velocity: [f64; 2],
    differentiated: [f64; 2],
    low_passed: [f64; 2],
    interval_s: f64,
    samples: usize,
}

/// The low-pass of the differentiated position (s), as `velocity_from_position_tau_s` was.
const LOW_PASS_S: f64 = 0.5;

fn smoothness(seen: &Seen) -> Smoothness {
    let t0 = seen.positions[0].0;
    let arrival = |i: Instant| i.saturating_duration_since(t0).as_secs_f64();
    // PX4 leaves HIL_STATE_QUATERNION's time at 0: the truth is placed by its arrival, beside
    // the estimates of the same link.
    let ta: Vec<f64> = seen.truth.iter().map(|s| arrival(s.0)).collect();
    let truth_velocity = |a: f64| -> Option<[f64; 3]> {
        let i = ta.partition_point(|&x| x < a);
        if i == 0 || i >= ta.len() || ta[i] - ta[i - 1] > 0.1 {
            return None;
        }
        let w = (a - ta[i - 1]) / (ta[i] - ta[i - 1]);
        let (v0, v1) = (seen.truth[i - 1].2, seen.truth[i].2);
        Some([0, 1, 2].map(|k| f64::from(v0[k]) + f64::from(v1[k] - v0[k]) * w))
    };
    // Per axis group (horizontal: north and east pooled; vertical).
    let (mut ekf, mut diff, mut low) = ([vec![], vec![]], [vec![], vec![]], [vec![], vec![]]);
    let mut lp: Option<[f64; 3]> = None;
    for (w, v) in seen.positions.windows(2).zip(seen.velocities.iter().skip(1)) {
        let ((a0, s0, p0), (a1, s1, p1)) = (w[0], w[1]);
        let dt = s1 - s0;
        // Airborne (0.5 m up), and two samples of PX4's stream in a row.
        if p1[2] > -0.5 || !(0.005..0.1).contains(&dt) {
            lp = None;
            continue;
        }
        let (Some(vt), Some(vm)) = (
            truth_velocity(arrival(a1)),
            truth_velocity(0.5 * (arrival(a0) + arrival(a1))),
        ) else {
            continue;
        };
        let d = [0, 1, 2].map(|k| (f64::from(p1[k]) - f64::from(p0[k])) / dt - vm[k]);
        let l = lp.get_or_insert(d);
        for k in 0..3 {
            let g = k / 2;
            l[k] += (d[k] - l[k]) * dt / (LOW_PASS_S + dt);
            ekf[g].push(f64::from(v.1[k]) - vt[k]);
            diff[g].push(d[k]);
            low[g].push(l[k]);
        }
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let mut dts: Vec<f64> = seen.positions.windows(2).map(|w| w[1].1 - w[0].1).collect();
    dts.sort_by(f64::total_cmp);
    Smoothness {
        ekf_velocity: [rms(&ekf[0]), rms(&ekf[1])],
        differentiated: [rms(&diff[0]), rms(&diff[1])],
        low_passed: [rms(&low[0]), rms(&low[1])],
        interval_s: dts[dts.len() / 2],
        samples: ekf[1].len(),
    }
}

/// The default mission flown by the companion on a fresh PX4 with `wind_e` m/s of SIH wind, a
/// ground-station link recording the estimate and the truth.
async fn estimate_flight(home: PathBuf, instance: u16, wind_e: f32) -> Smoothness {
    let px4 = Px4::start(&home, instance);
    let gcs = px4.gcs().await;
    let target = (px4.system_id(), 1);
    if wind_e != 0.0 {
        gcs.param_set(target, "SIH_WIND_E", wind_e).await;
    }
    // HIL_STATE_QUATERNION (115) and LOCAL_POSITION_NED (32) at 50 Hz on this link.
    for id in [115.0, 32.0] {
        let p = [id, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        gcs.command_to(target, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p).await;
    }
    let (code, s, err) = finish(px4.fly()).await;
    assert_eq!(code, Some(0), "{s}\n{err}");
    let seen = gcs.snapshot();
    assert!(seen.truth.len() > 1000, "{} ground-truth samples", seen.truth.len());
    smoothness(&seen)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "a measurement: three real PX4 instances for a minute"]
async fn real_px4_estimate_against_its_ground_truth() {
    let Some(home) = px4_home() else { return };
    let flights = tokio::join!(
        estimate_flight(home.clone(), 4, 0.0),
        estimate_flight(home.clone(), 5, 0.0),
        estimate_flight(home.clone(), 6, 5.0),
    );
    println!(
        "| flight | EKF velocity error | position differentiated | the same, low-passed 0.5 s | interval | samples |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, f) in [("calm", &flights.0), ("calm", &flights.1), ("5 m/s", &flights.2)] {
        println!(
            "| {name} | {:.3} / {:.3} m/s | {:.3} / {:.3} m/s | {:.3} / {:.3} m/s | {:.0} ms | {} |",
            f.ekf_velocity[0],
            f.ekf_velocity[1],
            f.differentiated[0],
            f.differentiated[1],
            f.low_passed[0],
            f.low_passed[1],
            f.interval_s * 1e3,
            f.samples
        );
        // What the simulator's model is built on: PX4's position is smooth from sample to
        // sample, its derivative more accurate than the EKF's velocity (measured 3x).
        assert!(f.samples > 1000, "{} samples", f.samples);
        assert!(
            f.differentiated[0] < 0.6 * f.ekf_velocity[0],
            "differentiated {:?} against {:?}",
            f.differentiated,
            f.ekf_velocity
        );
    }
}
