//! The autopilot's state estimator as its telemetry shows it: what LOCAL_POSITION_NED, ODOMETRY,
//! ATTITUDE(_QUATERNION) and GLOBAL_POSITION_INT carry, and what the emulated autopilot's own
//! position control flies on. A real EKF's output is not the rigid-body state: it lags it, its
//! errors are partly slow (a GNSS-driven position drift, a velocity bias) and partly fast, and
//! it reaches the link some milliseconds late. `Ideal` keeps the exact state (the paper's
//! idealised setting); `Estimator` models those effects, with the figures of one of the
//! presets `gps` (the default), `rtk` or `mocap`. The autopilot's own position and
//! attitude control fly on the estimate too, as a real one does; its rate loop runs on the truth
//! (a gyro at kHz).
//!
//! The figures of `px4_sih` (`gps`) are measured on upstream PX4 and documented in
//! `docs/maths.md` §10; those of `rtk` and `mocap` are typical published figures.

use crate::physics::dynamics::RigidState;
use crate::physics::wind::ou_step;
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;

type V3 = Vector3<f64>;

/// How the estimate differs from the truth, per axis: a slow error plus a small white part.
/// Horizontal and vertical figures differ, as they do for a GNSS + barometer estimator. The slow
/// position and velocity errors are smooth, as an EKF's output is (it integrates the IMU between
/// fixes): a first-order Gauss-Markov process (standard deviation, correlation time) passed
/// through a first-order low-pass (`*_smoothing_s`), scaled back to the standard deviation. On
/// upstream PX4 the position's sample-to-sample derivative is 3x more accurate than the EKF's
/// velocity; a bare Gauss-Markov position would make it 4x less (docs/maths.md §10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorModel {
    /// Slow position error, horizontal and vertical (m), its correlation time (s), and the
    /// white part of each sample (m).
    pub position_error_m: [f64; 2],
    pub position_error_tau_s: f64,
    pub position_white_m: f64,
    /// The low-pass that smooths the slow position error (s; 0: none, a bare Gauss-Markov).
    pub position_error_smoothing_s: f64,
    /// Slow velocity error, horizontal and vertical (m/s), its correlation time (s), white part (m/s).
    pub velocity_error_m_s: [f64; 2],
    pub velocity_error_tau_s: f64,
    pub velocity_white_m_s: f64,
    /// The low-pass that smooths the slow velocity error (s; 0: none).
    pub velocity_error_smoothing_s: f64,
    /// Slow attitude error, roll/pitch and yaw (deg), its correlation time (s), white part (deg).
    /// The autopilot's attitude loop holds its estimate, so a roll/pitch error tilts the thrust:
    /// it is a real force on the vehicle, not only a wrong number on the link.
    pub attitude_error_deg: [f64; 2],
    pub attitude_error_tau_s: f64,
    pub attitude_white_deg: f64,
    /// White error of the reported body rates (deg/s).
    pub rates_white_deg_s: f64,
    /// A slower vertical error, as a barometer's drift (m; Gauss-Markov, its correlation time
    /// in s). It starts at zero, where the EKF set its origin at boot: over a flight the
    /// estimated altitude of the ground moves, so the ground is not where it was at takeoff.
    pub altitude_drift_m: f64,
    pub altitude_drift_tau_s: f64,
    /// The low-pass that smooths it (s), as the other slow errors: a barometer drifts, it does
    /// not jitter.
    pub altitude_drift_smoothing_s: f64,
    /// A steady part of it (m/s, up; 0 in the measured model): a barometer warming up, and a
    /// drift the tests can make large and certain.
    pub altitude_drift_rate_m_s: f64,
    /// First-order lag of the estimate behind the truth at its stamp (s).
    pub lag_s: f64,
    /// The sample leaves this much later than its stamp (s).
    pub transport_delay_s: f64,
}

/// Which telemetry the simulator sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Telemetry {
    /// The exact rigid-body state, sent in the step it holds (the paper's idealised setting).
    Ideal,
    /// The estimate of `EstimatorModel`.
    Estimator(EstimatorModel),
}

/// The names `Telemetry::parse` takes, as help texts and errors list them. `estimator` is the
/// older name of `gps`.
pub const TELEMETRY_NAMES: &str = "gps, rtk, mocap, ideal or estimator (= gps)";

impl Telemetry {
    /// A preset by name, as `--telemetry` takes it: `gps` (the PX4 SIH figures, the default),
    /// `rtk`, `mocap`, `ideal`, and `estimator`, which scripts written before the presets use
    /// for `gps`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "ideal" => Ok(Telemetry::Ideal),
            "gps" | "estimator" => Ok(Telemetry::Estimator(EstimatorModel::px4_sih())),
            "rtk" => Ok(Telemetry::Estimator(EstimatorModel::rtk())),
            "mocap" => Ok(Telemetry::Estimator(EstimatorModel::mocap())),
            other => Err(format!("--telemetry `{other}`: expected {TELEMETRY_NAMES}")),
        }
    }
}

impl EstimatorModel {
    /// EKF2 of upstream PX4 SITL (SIH quadrotor, GNSS + barometer + magnetometer), measured
    /// against its own ground truth in three hover-and-step flights of 2 minutes (docs/maths.md
    /// §10): the errors are slow and smooth (how smooth measured again on 2026-12-25 against
    /// PX4's ground truth, `tests/real_px4_estimate.rs`), the white parts under a millimetre;
    /// no lag at the stamp; samples reach the link about 3 ms after their stamp. The altitude drift was measured apart, on
    /// the ground before and after eight flights of 60-110 s over 17 minutes on one instance:
    /// the estimated ground moved by -0.82 to +0.75 m (0.51 m RMS) within a flight, and stood at
    /// -0.83 to +0.60 m (0.47 m RMS) at the takeoffs, 90-140 s apart and not correlated.
    /// `--telemetry gps`.
    pub fn px4_sih() -> Self {
        EstimatorModel {
            position_error_m: [0.10, 0.07],
            position_error_tau_s: 4.0,
            position_white_m: 0.0007,
            position_error_smoothing_s: 0.7,
            velocity_error_m_s: [0.15, 0.10],
            velocity_error_tau_s: 3.0,
            velocity_white_m_s: 0.002,
            velocity_error_smoothing_s: 0.5,
            attitude_error_deg: [0.75, 2.0],
            attitude_error_tau_s: 6.0,
            attitude_white_deg: 0.03,
            rates_white_deg_s: 0.3,
            altitude_drift_m: 0.5,
            altitude_drift_tau_s: 70.0,
            altitude_drift_smoothing_s: 5.0,
            altitude_drift_rate_m_s: 0.0,
            lag_s: 0.0,
            transport_delay_s: 0.003,
        }
    }

    /// An EKF fusing an RTK GNSS fix (`--telemetry rtk`), from published figures, not measured
    /// here. Survey and drone RTK receivers state a fixed solution to about 1 cm + 1 ppm of the
    /// baseline horizontally and 2 cm + 1-2 ppm vertically (RMS): 1.5 and 2.5 cm at a few km.
    /// Its errors are slower than a code fix's (multipath, the base's corrections), so 10 s.
    /// With cm positions the EKF's velocity is good to a few cm/s and its tilt a little better
    /// than on a plain fix; yaw still comes from the magnetometer. The EKF takes its height
    /// from the fix (PX4's EKF2_HGT_REF = GPS, ArduPilot's EK3_SRC1_POSZ = GPS), so there is
    /// no barometer drift. Link delay as `px4_sih`.
    pub fn rtk() -> Self {
        EstimatorModel {
            position_error_m: [0.015, 0.025],
            position_error_tau_s: 10.0,
            position_white_m: 0.0007,
            position_error_smoothing_s: 0.7,
            velocity_error_m_s: [0.03, 0.03],
            velocity_error_tau_s: 3.0,
            velocity_white_m_s: 0.002,
            velocity_error_smoothing_s: 0.5,
            attitude_error_deg: [0.5, 1.5],
            attitude_error_tau_s: 6.0,
            attitude_white_deg: 0.03,
            rates_white_deg_s: 0.3,
            altitude_drift_m: 0.0,
            altitude_drift_tau_s: 70.0,
            altitude_drift_smoothing_s: 5.0,
            altitude_drift_rate_m_s: 0.0,
            lag_s: 0.0,
            transport_delay_s: 0.003,
        }
    }

    /// An EKF fusing a motion-capture pose, as labs fly (`--telemetry mocap`), from published
    /// figures, not measured here. Vicon and OptiTrack state sub-millimetre marker positions in
    /// a calibrated volume; the rigid body's pose, fused with the IMU by the autopilot's EKF
    /// (PX4's external vision input, ArduPilot's EK3_SRC1_* = ExternalNav), is good to about
    /// 1 mm, its velocity to 1-2 cm/s, its attitude to 0.1-0.2 degrees, yaw included (the
    /// markers give it, not a magnetometer), with no altitude drift. The pose reaches the
    /// autopilot through a companion 10-20 ms after the cameras saw it; here the whole path
    /// to the estimate on the link is taken as 15 ms (the pessimistic case of an EKF whose
    /// delay compensation is not tuned to it).
    pub fn mocap() -> Self {
        EstimatorModel {
            position_error_m: [0.001, 0.001],
            position_error_tau_s: 2.0,
            position_white_m: 0.0003,
            position_error_smoothing_s: 0.3,
            velocity_error_m_s: [0.012, 0.012],
            velocity_error_tau_s: 1.0,
            velocity_white_m_s: 0.002,
            velocity_error_smoothing_s: 0.2,
            attitude_error_deg: [0.15, 0.15],
            attitude_error_tau_s: 2.0,
            attitude_white_deg: 0.02,
            rates_white_deg_s: 0.3,
            altitude_drift_m: 0.0,
            altitude_drift_tau_s: 70.0,
            altitude_drift_smoothing_s: 5.0,
            altitude_drift_rate_m_s: 0.0,
            lag_s: 0.0,
            transport_delay_s: 0.015,
        }
    }

    /// A one-line error naming the field, or Ok.
    pub fn validate(&self) -> Result<(), String> {
        let [ph, pv] = self.position_error_m;
        let [vh, vv] = self.velocity_error_m_s;
        let [at, ay] = self.attitude_error_deg;
        let sizes = [
            ("position_error_m", ph),
            ("position_error_m", pv),
            ("position_white_m", self.position_white_m),
            ("velocity_error_m_s", vh),
            ("velocity_error_m_s", vv),
            ("velocity_white_m_s", self.velocity_white_m_s),
            ("attitude_error_deg", at),
            ("attitude_error_deg", ay),
            ("attitude_white_deg", self.attitude_white_deg),
            ("rates_white_deg_s", self.rates_white_deg_s),
            ("altitude_drift_m", self.altitude_drift_m),
            ("lag_s", self.lag_s),
            ("transport_delay_s", self.transport_delay_s),
            ("position_error_smoothing_s", self.position_error_smoothing_s),
            ("velocity_error_smoothing_s", self.velocity_error_smoothing_s),
            ("altitude_drift_smoothing_s", self.altitude_drift_smoothing_s),
        ];
        for (name, v) in sizes {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(format!("telemetry.{name} {v}: must be in [0, 10]"));
            }
        }
        let taus = [
            ("position_error_tau_s", self.position_error_tau_s),
            ("velocity_error_tau_s", self.velocity_error_tau_s),
            ("attitude_error_tau_s", self.attitude_error_tau_s),
            ("altitude_drift_tau_s", self.altitude_drift_tau_s),
        ];
        for (name, v) in taus {
            if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                return Err(format!("telemetry.{name} {v}: must be in (0, 3600] s"));
            }
        }
        if !(self.altitude_drift_rate_m_s.is_finite() && self.altitude_drift_rate_m_s.abs() <= 1.0) {
            return Err(format!(
                "telemetry.altitude_drift_rate_m_s {}: must be in [-1, 1] m/s",
                self.altitude_drift_rate_m_s
            ));
        }
        if self.transport_delay_s > 0.5 {
            return Err(format!(
                "telemetry.transport_delay_s {}: must be <= 0.5 s",
                self.transport_delay_s
            ));
        }
        Ok(())
    }
}

/// The running estimate. Stepped with the physics; deterministic for a seed.
pub struct Estimator {
    model: Option<EstimatorModel>,
    rng: StdRng,
    /// The lagged truth (ENU/FLU like the physics).
    lagged: Option<RigidState>,
    /// The slow errors: position (m), velocity (m/s), attitude (rad, about ENU x, y, z).
    slow_p: V3,
    slow_v: V3,
    slow_att: V3,
    /// The Gauss-Markov processes the slow position and velocity errors are smoothed from.
    drive_p: V3,
    drive_v: V3,
    /// The altitude drift (m, up), on numbers of its own so that it leaves the other errors'
    /// draws as they were.
    drift: f64,
    drift_drive: f64,
    drift_rng: StdRng,
    /// Estimates of the last `transport_delay_s`, newest last: (stamp, estimate).
    history: VecDeque<(f64, RigidState)>,
    /// The white parts, drawn once an output sample (position, velocity, rates, attitude) and
    /// the time of the next draw (s).
    white: [V3; 4],
    next_output_t: f64,
    /// Injected faults (`--fault`) and their effect at the last step.
    faults: super::estimator_faults::EstimatorFaults,
    now: super::estimator_faults::FaultState,
}

/// EKF2's output samples come on an 8 ms grid (measured); the white parts change only there.
const OUTPUT_PERIOD_S: f64 = 0.008;

fn normal(rng: &mut StdRng) -> f64 {
    StandardNormal.sample(rng)
}

/// One Gauss-Markov step of each axis (the wind's exact OU step), σ horizontal for x, y and
/// vertical for z.
fn gauss_markov(x: &mut V3, sigma: [f64; 2], tau: f64, dt: f64, rng: &mut StdRng) {
    ou_step(x, &V3::new(sigma[0], sigma[0], sigma[1]), (-dt / tau).exp(), rng);
}

fn stationary(sigma: [f64; 2], rng: &mut StdRng) -> V3 {
    V3::new(sigma[0] * normal(rng), sigma[0] * normal(rng), sigma[1] * normal(rng))
}

/// A Gauss-Markov process of correlation time `tau` low-passed over `smoothing` (s): the share
/// r = tau / (tau + smoothing) of the process's variance passes, so the process is drawn with
/// sigma / sqrt(r) to leave `sigma` at the output.
struct Smoothed {
    sigma: [f64; 2],
    tau: f64,
    smoothing: f64,
}

impl Smoothed {
    fn share(&self) -> f64 {
        self.tau / (self.tau + self.smoothing)
    }

    fn drive_sigma(&self) -> [f64; 2] {
        self.sigma.map(|s| s / self.share().sqrt())
    }

    /// The process and the output, drawn together from their stationary spread.
    fn stationary(&self, rng: &mut StdRng) -> (V3, V3) {
        let drive = stationary(self.drive_sigma(), rng);
        let r = self.share();
        let spread = stationary(self.drive_sigma().map(|s| s * (r - r * r).sqrt()), rng);
        (drive, drive * r + spread)
    }

    fn step(&self, drive: &mut V3, out: &mut V3, dt: f64, rng: &mut StdRng) {
        gauss_markov(drive, self.drive_sigma(), self.tau, dt, rng);
        low_pass(out, *drive, dt, self.smoothing);
    }
}

/// First-order low-pass of `input` over `smoothing` (s) into `out`; 0 passes it through.
fn low_pass<T>(out: &mut T, input: T, dt: f64, smoothing: f64)
where
    T: Copy + std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T> + std::ops::AddAssign,
{
    if smoothing > 0.0 {
        *out += (input - *out) * (1.0 - (-dt / smoothing).exp());
    } else {
        *out = input;
    }
}

impl EstimatorModel {
    fn slow_position(&self) -> Smoothed {
        Smoothed {
            sigma: self.position_error_m,
            tau: self.position_error_tau_s,
            smoothing: self.position_error_smoothing_s,
        }
    }

    fn slow_velocity(&self) -> Smoothed {
        Smoothed {
            sigma: self.velocity_error_m_s,
            tau: self.velocity_error_tau_s,
            smoothing: self.velocity_error_smoothing_s,
        }
    }
}

impl Estimator {
    pub fn new(telemetry: Telemetry, seed: u64) -> Self {
        let model = match telemetry {
            Telemetry::Ideal => None,
            Telemetry::Estimator(m) => Some(m),
        };
        // Its own stream of numbers: switching the estimator on leaves the sensor and wind
        // noise as they were.
        let mut rng = StdRng::seed_from_u64(seed ^ 0x0e57_1a70_0e57_1a70);
        // The EKF has run since boot: the slow errors start in their stationary spread.
        let ((drive_p, slow_p), (drive_v, slow_v), slow_att) = match &model {
            Some(m) => (
                m.slow_position().stationary(&mut rng),
                m.slow_velocity().stationary(&mut rng),
                stationary(m.attitude_error_deg, &mut rng).map(f64::to_radians),
            ),
            None => ((V3::zeros(), V3::zeros()), (V3::zeros(), V3::zeros()), V3::zeros()),
        };
        Estimator {
            model,
            rng,
            lagged: None,
            slow_p,
            slow_v,
            slow_att,
            drive_p,
            drive_v,
            drift: 0.0,
            drift_drive: 0.0,
            drift_rng: StdRng::seed_from_u64(seed ^ 0x0a17_d21f_0a17_d21f),
            history: VecDeque::new(),
            white: [V3::zeros(); 4],
            next_output_t: 0.0,
            faults: Default::default(),
            now: Default::default(),
        }
    }

    /// Inject these faults (their times are the simulator's clock).
    pub fn with_faults(mut self, faults: super::estimator_faults::EstimatorFaults) -> Self {
        self.faults = faults;
        self
    }

    /// The injected faults' effect now: resets so far, a GNSS glitch.
    pub fn fault_state(&self) -> super::estimator_faults::FaultState {
        self.now
    }

    /// Advance to time `t` (s) with the true state after a physics step of `dt` (s).
    pub fn step(&mut self, t: f64, truth: &RigidState, dt: f64) {
        self.now = self.faults.at(t);
        let Some(m) = self.model else { return };
        let lagged = self.lagged.get_or_insert(*truth);
        let k = if m.lag_s > 0.0 {
            1.0 - (-dt / m.lag_s).exp()
        } else {
            1.0
        };
        lagged.position += (truth.position - lagged.position) * k;
        lagged.velocity += (truth.velocity - lagged.velocity) * k;
        lagged.body_rates += (truth.body_rates - lagged.body_rates) * k;
        lagged.attitude = lagged.attitude.slerp(&truth.attitude, k);
        lagged.rotor_speeds = truth.rotor_speeds;
        let mut e = *lagged;
        let rng = &mut self.rng;
        m.slow_position().step(&mut self.drive_p, &mut self.slow_p, dt, rng);
        m.slow_velocity().step(&mut self.drive_v, &mut self.slow_v, dt, rng);
        let att = m.attitude_error_deg.map(f64::to_radians);
        gauss_markov(&mut self.slow_att, att, m.attitude_error_tau_s, dt, rng);
        let a = (-dt / m.altitude_drift_tau_s).exp();
        let (tau, smoothing) = (m.altitude_drift_tau_s, m.altitude_drift_smoothing_s);
        let sigma = m.altitude_drift_m * ((tau + smoothing) / tau).sqrt();
        self.drift_drive = a * self.drift_drive + sigma * (1.0 - a * a).sqrt() * normal(&mut self.drift_rng);
        low_pass(&mut self.drift, self.drift_drive, dt, smoothing);
        if t >= self.next_output_t {
            self.next_output_t = t + OUTPUT_PERIOD_S;
            let mut white = |s: f64| V3::new(normal(rng), normal(rng), normal(rng)) * s;
            self.white = [
                white(m.position_white_m),
                white(m.velocity_white_m_s),
                white(m.rates_white_deg_s.to_radians()),
                white(m.attitude_white_deg.to_radians()),
            ];
        }
        let [wp, wv, wr, wa] = self.white;
        let drift = self.drift + m.altitude_drift_rate_m_s * t;
        e.position += self.slow_p + wp + V3::new(0.0, 0.0, drift);
        e.velocity += self.slow_v + wv;
        e.body_rates += wr;
        let tilt = self.slow_att + wa;
        e.attitude = UnitQuaternion::from_scaled_axis(tilt) * e.attitude;
        self.history.push_back((t, e));
        // Keep the newest sample at least `transport_delay_s` old, and everything newer.
        while self
            .history
            .get(1)
            .is_some_and(|(ts, _)| *ts <= t - m.transport_delay_s + 1e-9)
        {
            self.history.pop_front();
        }
    }

    /// The autopilot's own estimate now (it has no link between it and its controllers).
    pub fn latest(&self, truth: &RigidState) -> RigidState {
        let mut s = self.history.back().map_or(*truth, |(_, s)| *s);
        s.position += self.now.offset_enu;
        s
    }

    /// What the link carries now: the estimate `transport_delay_s` old, and its stamp (s).
    pub fn on_link(&self, t: f64, truth: &RigidState) -> (f64, RigidState) {
        let (ts, mut s) = self.history.front().map_or((t, *truth), |(ts, s)| (*ts, *s));
        s.position += self.faults.at(ts).offset_enu;
        (ts, s)
    }
}

#[cfg(test)]
#[path = "estimator_tests.rs"]
mod tests;
