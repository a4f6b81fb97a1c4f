//! Telemetry: which messages stream at which rate, and how each is built from the truth state.
//! Everything leaves in the wire convention (local NED, body FRD, w-x-y-z quaternions).

use crate::autopilot::{Autopilot, Personality};
use crate::frames::{
    HOME_ALT_AMSL_M, HOME_LAT_DEG, HOME_LON_DEG, enu_to_ned, euler_ned, flu_to_frd, q_enu_flu_to_ned_frd,
};
use crate::physics::dynamics::RigidState;
use mavlink::MessageData;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use nalgebra::Vector3;

const EARTH_RADIUS_M: f64 = 6_378_137.0;

pub const ID_HEARTBEAT: u32 = 0;
pub const ID_SYS_STATUS: u32 = 1;
pub const ID_GPS_RAW_INT: u32 = 24;
pub const ID_ATTITUDE: u32 = 30;
pub const ID_ATTITUDE_QUATERNION: u32 = 31;
pub const ID_LOCAL_POSITION_NED: u32 = 32;
pub const ID_GLOBAL_POSITION_INT: u32 = 33;
pub const ID_ATTITUDE_TARGET: u32 = 83;
pub const ID_HIGHRES_IMU: u32 = 105;
pub const ID_AUTOPILOT_VERSION: u32 = 148;
pub const ID_BATTERY_STATUS: u32 = 147;
pub const ID_EKF_STATUS_REPORT: u32 = 193;
pub const ID_ESTIMATOR_STATUS: u32 = 230;
pub const ID_HOME_POSITION: u32 = 242;
pub const ID_EXTENDED_SYS_STATE: u32 = 245;
pub const ID_ODOMETRY: u32 = 331;

struct Stream {
    id: u32,
    default_interval_s: f64,
    /// 0 disables.
    interval_s: f64,
    next_t: f64,
}

/// Which stream set a link gets, as PX4 gives each MAVLink instance a mode: its onboard link
/// (a companion's, UDP 14580 on SITL) and its ground-station link (UDP 18570) start with
/// different messages at different rates. ArduPilot has one set for every link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StreamProfile {
    #[default]
    Onboard,
    GroundStation,
}

/// PX4's default rates (Hz) for the messages this simulator builds, as upstream PX4 SITL (SIH)
/// streamed them, counted over 5 s on each link. GPS_RAW_INT is unlimited on the onboard link,
/// so it comes at the GPS's own 8 Hz.
const PX4_ONBOARD: [(u32, f64); 14] = [
    (ID_HEARTBEAT, 1.0),
    (ID_SYS_STATUS, 5.0),
    (ID_BATTERY_STATUS, 0.5),
    (ID_EXTENDED_SYS_STATE, 5.0),
    (ID_ATTITUDE, 100.0),
    (ID_ATTITUDE_QUATERNION, 50.0),
    (ID_LOCAL_POSITION_NED, 30.0),
    (ID_ODOMETRY, 30.0),
    (ID_HIGHRES_IMU, 50.0),
    (ID_GLOBAL_POSITION_INT, 50.0),
    (ID_GPS_RAW_INT, 8.0),
    (ID_ATTITUDE_TARGET, 10.0),
    (ID_HOME_POSITION, 0.5),
    (ID_ESTIMATOR_STATUS, 0.5),
];
/// PX4 SITL's ground-station link: no ODOMETRY and no HIGHRES_IMU.
const PX4_GROUND_STATION: [(u32, f64); 12] = [
    (ID_HEARTBEAT, 1.0),
    (ID_SYS_STATUS, 1.0),
    (ID_BATTERY_STATUS, 0.5),
    (ID_EXTENDED_SYS_STATE, 1.0),
    (ID_ATTITUDE, 50.0),
    (ID_ATTITUDE_QUATERNION, 50.0),
    (ID_LOCAL_POSITION_NED, 50.0),
    (ID_GLOBAL_POSITION_INT, 50.0),
    (ID_GPS_RAW_INT, 5.0),
    (ID_ATTITUDE_TARGET, 50.0),
    (ID_HOME_POSITION, 0.5),
    (ID_ESTIMATOR_STATUS, 0.5),
];
/// ArduCopter, every link. It has no ODOMETRY stream: SET_MESSAGE_INTERVAL for 331 is DENIED
/// ("No ap_message for mavlink id (331)").
const ARDUPILOT: [(u32, f64); 13] = [
    (ID_HEARTBEAT, 1.0),
    (ID_SYS_STATUS, 1.0),
    (ID_BATTERY_STATUS, 1.0),
    (ID_EXTENDED_SYS_STATE, 1.0),
    (ID_ATTITUDE, 100.0),
    (ID_ATTITUDE_QUATERNION, 100.0),
    (ID_LOCAL_POSITION_NED, 50.0),
    (ID_HIGHRES_IMU, 100.0),
    (ID_GLOBAL_POSITION_INT, 5.0),
    (ID_GPS_RAW_INT, 5.0),
    (ID_ATTITUDE_TARGET, 20.0),
    (ID_HOME_POSITION, 0.5),
    (ID_EKF_STATUS_REPORT, 1.0),
];

/// The streamed messages of one link and their intervals (SET_MESSAGE_INTERVAL changes them).
pub struct StreamTable {
    streams: Vec<Stream>,
    accepted_unbuilt: &'static [u32],
}

/// What real PX4's onboard link streams besides the simulated set, and the simulator does not
/// build: VFR_HUD, ALTITUDE, DISTANCE_SENSOR, POSITION_TARGET_LOCAL_NED, SERVO_OUTPUT_RAW and
/// TIMESYNC (10 Hz each on PX4 SITL). Turning them off is accepted, as PX4 does.
const PX4_UNBUILT: [u32; 6] = [
    apm::VFR_HUD_DATA::ID,
    apm::ALTITUDE_DATA::ID,
    apm::DISTANCE_SENSOR_DATA::ID,
    apm::POSITION_TARGET_LOCAL_NED_DATA::ID,
    apm::SERVO_OUTPUT_RAW_DATA::ID,
    apm::TIMESYNC_DATA::ID,
];

impl StreamTable {
    pub fn new(personality: Personality, profile: StreamProfile) -> Self {
        let rates: &[(u32, f64)] = match (personality, profile) {
            (Personality::Px4, StreamProfile::Onboard) => &PX4_ONBOARD,
            (Personality::Px4, StreamProfile::GroundStation) => &PX4_GROUND_STATION,
            (Personality::ArduPilot, _) => &ARDUPILOT,
        };
        StreamTable {
            accepted_unbuilt: match personality {
                Personality::Px4 => &PX4_UNBUILT,
                Personality::ArduPilot => &[],
            },
            streams: rates
                .iter()
                .map(|&(id, hz)| Stream {
                    id,
                    default_interval_s: 1.0 / hz,
                    interval_s: 1.0 / hz,
                    next_t: 0.0,
                })
                .collect(),
        }
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` -1 disables, 0 restores the default.
    /// Returns false for a message this vehicle cannot stream or a meaningless interval.
    pub fn set_interval(&mut self, id: u32, interval_us: f32, t: f64) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else {
            // PX4 accepts any message it can stream; these it streams and the simulator does
            // not build, so only "off" and "default" are honest answers.
            return self.accepted_unbuilt.contains(&id) && interval_us.is_finite() && interval_us < 0.5;
        };
        if !interval_us.is_finite() {
            return false;
        }
        s.interval_s = if interval_us < -0.5 {
            0.0
        } else if interval_us < 0.5 {
            s.default_interval_s
        } else {
            (f64::from(interval_us) * 1e-6).max(1e-3)
        };
        s.next_t = t;
        true
    }

    /// Current rate of a stream (Hz), 0 when off or unknown.
    pub fn rate_hz(&self, id: u32) -> f64 {
        self.streams
            .iter()
            .find(|s| s.id == id)
            .map_or(0.0, |s| if s.interval_s > 0.0 { 1.0 / s.interval_s } else { 0.0 })
    }

    /// Ids due at time `t` (each is rescheduled).
    pub fn due(&mut self, t: f64, out: &mut Vec<u32>) {
        for s in &mut self.streams {
            if s.interval_s > 0.0 && t + 1e-9 >= s.next_t {
                out.push(s.id);
                // Keep the phase; skip missed slots after a pause instead of bursting.
                s.next_t += s.interval_s;
                if s.next_t < t {
                    s.next_t = t + s.interval_s;
                }
            }
        }
    }
}

/// What the builders read.
pub struct TelemetryInput<'a> {
    pub t: f64,
    pub state: &'a RigidState,
    /// The autopilot's estimate as the link carries it now, and the time it holds (s): what
    /// the position, velocity and attitude messages report, with that stamp.
    pub estimate_t: f64,
    pub estimate: RigidState,
    pub autopilot: &'a Autopilot,
    /// Accelerometer reading (FRD, m/s^2) and gyro (FRD, rad/s), noisy.
    pub accel_frd: Vector3<f64>,
    pub gyro_frd: Vector3<f64>,
    pub on_ground: bool,
    pub crashed: bool,
    pub battery: &'a super::battery::Battery,
    /// Injected estimator faults now: resets so far, a GNSS glitch.
    pub faults: super::estimator_faults::FaultState,
}

fn time_boot_ms(t: f64) -> u32 {
    (t * 1000.0).max(0.0) as u32
}

/// Local NED position -> (lat, lon) in degrees (flat earth about home).
pub fn ned_to_geodetic(north: f64, east: f64) -> (f64, f64) {
    let lat = HOME_LAT_DEG + (north / EARTH_RADIUS_M).to_degrees();
    let lon = HOME_LON_DEG + (east / (EARTH_RADIUS_M * HOME_LAT_DEG.to_radians().cos())).to_degrees();
    (lat, lon)
}

fn landed_state(i: &TelemetryInput) -> apm::MavLandedState {
    use crate::autopilot::Mode;
    use apm::MavLandedState::*;
    if i.autopilot.reports_landed() {
        MAV_LANDED_STATE_ON_GROUND
    } else if i.autopilot.mode == Mode::Land {
        MAV_LANDED_STATE_LANDING
    } else if i.autopilot.mode == Mode::Takeoff {
        MAV_LANDED_STATE_TAKEOFF
    } else {
        MAV_LANDED_STATE_IN_AIR
    }
}

/// Build one telemetry message, or None when it is not available now (no estimator origin).
pub fn build(id: u32, i: &TelemetryInput) -> Option<MavMessage> {
    let ready = i.autopilot.estimator_ready(i.t);
    let w = wire_estimate(i);
    Some(match id {
        ID_HEARTBEAT => heartbeat(i),
        ID_SYS_STATUS => sys_status(i, ready),
        ID_EXTENDED_SYS_STATE => MavMessage::EXTENDED_SYS_STATE(apm::EXTENDED_SYS_STATE_DATA {
            vtol_state: apm::MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: landed_state(i),
        }),
        ID_ATTITUDE => attitude(&w),
        ID_ATTITUDE_QUATERNION => attitude_quaternion(&w),
        ID_LOCAL_POSITION_NED if ready => local_position_ned(&w),
        ID_ODOMETRY if ready => odometry(i, &w),
        ID_HIGHRES_IMU => highres_imu(i, &w),
        ID_GLOBAL_POSITION_INT if ready => global_position_int(&w),
        ID_GPS_RAW_INT => gps_raw_int(i, &w, ready),
        ID_ATTITUDE_TARGET => attitude_target(i),
        ID_HOME_POSITION if ready => home_position(),
        ID_EKF_STATUS_REPORT => super::telemetry_health::ekf_status(ready, i.faults.gps_glitch),
        ID_ESTIMATOR_STATUS => super::telemetry_health::estimator_status(i.t, ready, i.faults.gps_glitch),
        ID_AUTOPILOT_VERSION => autopilot_version(i.autopilot),
        ID_BATTERY_STATUS => battery_status(i.battery),
        _ => return None,
    })
}

/// The autopilot's estimate in the wire convention, as the state messages report it.
struct WireEstimate {
    /// The estimate's stamp (ms since boot).
    stamp_ms: u32,
    /// Attitude NED -> FRD, body rates FRD (rad/s), position and velocity NED.
    q_ned: nalgebra::UnitQuaternion<f64>,
    rates: Vector3<f64>,
    p: Vector3<f64>,
    v: Vector3<f64>,
}

/// `i.estimate` turned into NED/FRD.
fn wire_estimate(i: &TelemetryInput) -> WireEstimate {
    let s = &i.estimate;
    WireEstimate {
        stamp_ms: time_boot_ms(i.estimate_t),
        q_ned: q_enu_flu_to_ned_frd(&s.attitude),
        rates: flu_to_frd(&s.body_rates),
        p: enu_to_ned(&s.position),
        v: enu_to_ned(&s.velocity),
    }
}

/// ATTITUDE: Euler angles and body rates of the estimate.
fn attitude(w: &WireEstimate) -> MavMessage {
    let (roll, pitch, yaw) = euler_ned(&w.q_ned);
    MavMessage::ATTITUDE(apm::ATTITUDE_DATA {
        time_boot_ms: w.stamp_ms,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: w.rates.x as f32,
        pitchspeed: w.rates.y as f32,
        yawspeed: w.rates.z as f32,
    })
}

/// ATTITUDE_QUATERNION: the estimate's attitude (w-x-y-z) and body rates.
fn attitude_quaternion(w: &WireEstimate) -> MavMessage {
    let [q1, q2, q3, q4] = crate::frames::wxyz(&w.q_ned);
    MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
        time_boot_ms: w.stamp_ms,
        q1,
        q2,
        q3,
        q4,
        rollspeed: w.rates.x as f32,
        pitchspeed: w.rates.y as f32,
        yawspeed: w.rates.z as f32,
        repr_offset_q: [0.0; 4],
    })
}

/// LOCAL_POSITION_NED: the estimate's position and velocity.
fn local_position_ned(w: &WireEstimate) -> MavMessage {
    let (p, v) = (&w.p, &w.v);
    MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
        time_boot_ms: w.stamp_ms,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}

/// ODOMETRY: pose in local NED, velocity in the body frame (BODY_FRD), as PX4 publishes it.
fn odometry(i: &TelemetryInput, w: &WireEstimate) -> MavMessage {
    let (p, rates) = (&w.p, &w.rates);
    let vb = w.q_ned.inverse() * w.v;
    let mut cov = [0.0f32; 21];
    cov[0] = f32::NAN; // "unknown" per the message definition
    MavMessage::ODOMETRY(apm::ODOMETRY_DATA {
        time_usec: (i.estimate_t * 1e6) as u64,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: crate::frames::wxyz(&w.q_ned),
        vx: vb.x as f32,
        vy: vb.y as f32,
        vz: vb.z as f32,
        rollspeed: rates.x as f32,
        pitchspeed: rates.y as f32,
        yawspeed: rates.z as f32,
        pose_covariance: cov,
        velocity_covariance: cov,
        frame_id: apm::MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: apm::MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: i.faults.resets,
        estimator_type: apm::MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
        quality: 100,
    })
}

/// HIGHRES_IMU: the noisy accelerometer and gyro, a fixed magnetic field, and the pressure at
/// the estimate's altitude.
fn highres_imu(i: &TelemetryInput, w: &WireEstimate) -> MavMessage {
    let p = &w.p;
    MavMessage::HIGHRES_IMU(apm::HIGHRES_IMU_DATA {
        time_usec: (i.t * 1e6) as u64,
        xacc: i.accel_frd.x as f32,
        yacc: i.accel_frd.y as f32,
        zacc: i.accel_frd.z as f32,
        xgyro: i.gyro_frd.x as f32,
        ygyro: i.gyro_frd.y as f32,
        zgyro: i.gyro_frd.z as f32,
        xmag: 0.21,
        ymag: 0.0,
        zmag: 0.42,
        abs_pressure: (1013.25 * (1.0 - 2.25577e-5 * (HOME_ALT_AMSL_M - p.z)).powf(5.25588)) as f32,
        diff_pressure: 0.0,
        pressure_alt: (HOME_ALT_AMSL_M - p.z) as f32,
        temperature: 20.0,
        fields_updated: apm::HighresImuUpdatedFlags::from_bits_truncate(0x1fff),
        id: 0,
    })
}

/// GLOBAL_POSITION_INT: the estimate as latitude, longitude, altitudes, velocity and heading.
fn global_position_int(w: &WireEstimate) -> MavMessage {
    let (p, v) = (&w.p, &w.v);
    let (lat, lon) = ned_to_geodetic(p.x, p.y);
    let (_, _, yaw) = euler_ned(&w.q_ned);
    MavMessage::GLOBAL_POSITION_INT(apm::GLOBAL_POSITION_INT_DATA {
        time_boot_ms: w.stamp_ms,
        lat: (lat * 1e7) as i32,
        lon: (lon * 1e7) as i32,
        alt: ((HOME_ALT_AMSL_M - p.z) * 1000.0) as i32,
        relative_alt: (-p.z * 1000.0) as i32,
        vx: (v.x * 100.0) as i16,
        vy: (v.y * 100.0) as i16,
        vz: (v.z * 100.0) as i16,
        hdg: (yaw.to_degrees().rem_euclid(360.0) * 100.0) as u16,
    })
}

/// GPS_RAW_INT: a 3D fix with 12 satellites once the estimator is ready, no fix before.
fn gps_raw_int(i: &TelemetryInput, w: &WireEstimate, ready: bool) -> MavMessage {
    let (p, v) = (&w.p, &w.v);
    let (lat, lon) = ned_to_geodetic(p.x, p.y);
    MavMessage::GPS_RAW_INT(apm::GPS_RAW_INT_DATA {
        time_usec: (i.t * 1e6) as u64,
        lat: (lat * 1e7) as i32,
        lon: (lon * 1e7) as i32,
        alt: ((HOME_ALT_AMSL_M - p.z) * 1000.0) as i32,
        eph: 80,
        epv: 120,
        vel: ((v.x * v.x + v.y * v.y).sqrt() * 100.0) as u16,
        cog: (v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0) as u16,
        fix_type: if ready {
            apm::GpsFixType::GPS_FIX_TYPE_3D_FIX
        } else {
            apm::GpsFixType::GPS_FIX_TYPE_NO_FIX
        },
        satellites_visible: if ready { 12 } else { 3 },
        alt_ellipsoid: 0,
        h_acc: 500,
        v_acc: 800,
        vel_acc: 200,
        hdg_acc: 0,
        yaw: 0,
    })
}

/// ATTITUDE_TARGET: the attitude and normalised thrust the autopilot applies now.
fn attitude_target(i: &TelemetryInput) -> MavMessage {
    MavMessage::ATTITUDE_TARGET(apm::ATTITUDE_TARGET_DATA {
        time_boot_ms: time_boot_ms(i.t),
        q: i.autopilot.applied_attitude_ned(),
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: i.autopilot.applied_thrust_normalised() as f32,
        type_mask: apm::AttitudeTargetTypemask::from_bits_truncate(7),
    })
}

/// BATTERY_STATUS of the one flight battery: cell voltages, current, charge and energy used
/// (what MAVSDK's battery telemetry and QGC's battery panel read).
fn battery_status(b: &super::battery::Battery) -> MavMessage {
    use super::battery::CELLS;
    let mut voltages = [u16::MAX; 10];
    let cell_mv = (b.voltage_v / CELLS as f64 * 1000.0).round() as u16;
    voltages[..CELLS].fill(cell_mv);
    MavMessage::BATTERY_STATUS(apm::BATTERY_STATUS_DATA {
        current_consumed: b.consumed_mah.round() as i32,
        // hectojoules
        energy_consumed: (b.consumed_j / 100.0).round() as i32,
        temperature: i16::MAX,
        voltages,
        current_battery: (b.current_a * 100.0).round() as i16,
        id: 0,
        battery_function: apm::MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: apm::MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: (b.remaining() * 100.0).round() as i8,
        time_remaining: b.time_remaining_s().round() as i32,
        charge_state: apm::MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: apm::MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: apm::MavBatteryFault::empty(),
    })
}

/// The vehicle's HEARTBEAT.
pub fn heartbeat(i: &TelemetryInput) -> MavMessage {
    let ap = i.autopilot;
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
        custom_mode: ap.custom_mode(),
        mavtype: apm::MavType::MAV_TYPE_QUADROTOR,
        autopilot: match ap.cfg.personality {
            Personality::Px4 => apm::MavAutopilot::MAV_AUTOPILOT_PX4,
            Personality::ArduPilot => apm::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        },
        base_mode: ap.base_mode(i.t),
        system_status: if i.crashed {
            apm::MavState::MAV_STATE_EMERGENCY
        } else if ap.cfg.personality == Personality::ArduPilot && ap.land.landed {
            // ArduCopter reports STANDBY while its land detector says landed, armed or not.
            apm::MavState::MAV_STATE_STANDBY
        } else if ap.armed {
            apm::MavState::MAV_STATE_ACTIVE
        } else {
            apm::MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

fn sys_status(i: &TelemetryInput, ready: bool) -> MavMessage {
    use apm::MavSysStatusSensor as S;
    let present = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    let mut health = present;
    if !ready {
        // Until the estimator has an origin: no GPS fix, EKF not healthy, pre-arm checks failing.
        health.remove(S::MAV_SYS_STATUS_SENSOR_GPS | S::MAV_SYS_STATUS_AHRS | S::MAV_SYS_STATUS_PREARM_CHECK);
    }
    if i.crashed {
        health.remove(S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS);
    }
    MavMessage::SYS_STATUS(apm::SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: health,
        load: 250,
        voltage_battery: (i.battery.voltage_v * 1000.0) as u16,
        current_battery: (i.battery.current_a * 100.0).round() as i16,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: (i.battery.remaining() * 100.0).round() as i8,
        onboard_control_sensors_present_extended: apm::MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: apm::MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: apm::MavSysStatusSensorExtended::empty(),
    })
}

/// HOME_POSITION (home is the local origin).
pub fn home_position() -> MavMessage {
    MavMessage::HOME_POSITION(apm::HOME_POSITION_DATA {
        latitude: (HOME_LAT_DEG * 1e7) as i32,
        longitude: (HOME_LON_DEG * 1e7) as i32,
        altitude: (HOME_ALT_AMSL_M * 1000.0) as i32,
        x: 0.0,
        y: 0.0,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: 0,
    })
}

/// AUTOPILOT_VERSION with the capabilities a GCS looks for.
#[allow(deprecated)] // PARAM_FLOAT: what QGC and MAVSDK check for float params
pub fn autopilot_version(ap: &Autopilot) -> MavMessage {
    use apm::MavProtocolCapability as C;
    let caps = C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT;
    let version = match ap.cfg.personality {
        Personality::Px4 => (1 << 24) | (15 << 16) | (0xff),
        Personality::ArduPilot => (4 << 24) | (7 << 16) | (0xff),
    };
    MavMessage::AUTOPILOT_VERSION(apm::AUTOPILOT_VERSION_DATA {
        capabilities: caps,
        uid: 0x5749_4e44_5349_544c,
        flight_sw_version: version,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}
