//! The simulated vehicle: truth physics + wind + world + emulated autopilot + telemetry.
//! No sockets and no clock: `handle` takes a decoded message, `step` advances one physics
//! step, and whatever the vehicle says waits in `outbox`. Same seed, same inputs -> same output.
//!
//! `telemetry` builds the vehicle's outgoing messages from the truth. May use `physics`,
//! `autopilot`, `frames`; used by `server`, `bench` and library users, never by `autopilot`.

pub mod battery;
mod contact;
pub mod estimator;
pub mod estimator_faults;
pub mod telemetry;
pub mod telemetry_health;

use crate::autopilot::{Autopilot, AutopilotConfig, Personality, statustext};
use crate::frames::flu_to_frd;
use crate::physics::dynamics::{Airframe, RigidState};
use crate::physics::ground::Ground;
use crate::physics::vehicle_params::VehicleParams;
use crate::physics::wind::{Calm, WindField};
use crate::physics::world::World;
use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage, MavParamType, MavResult, MavSeverity};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use telemetry::{StreamProfile, StreamTable, TelemetryInput};

type V3 = Vector3<f64>;

/// Obstacles farther than this (m) are not searched for the clearance: only near passes matter.
const CLEARANCE_WITHIN_M: f64 = 5.0;

/// Ground impacts faster than this (m/s) are crashes.
const CRASH_IMPACT_SPEED: f64 = 3.0;

/// Everything needed to build a vehicle.
pub struct SimConfig {
    pub vehicle: VehicleParams,
    pub autopilot: AutopilotConfig,
    pub wind: Box<dyn WindField>,
    pub world: World,
    /// Physics (and inner-loop) step (s).
    pub physics_dt_s: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Start position (ENU, m) and heading (rad from east; pi/2 faces north).
    pub start_position: V3,
    pub start_yaw: f64,
    /// A force on the centre of mass that is not wind (world ENU, N) as a function of the time
    /// (s): a disturbance given directly as a force, such as the R3 polynomial.
    pub push: Option<fn(f64) -> V3>,
    /// What the telemetry (and the autopilot's own control) sees: the exact state or an
    /// estimator's.
    pub telemetry: estimator::Telemetry,
    /// Estimator faults injected at given times (`--fault`).
    pub faults: estimator_faults::EstimatorFaults,
    /// The ground's slope (deg) and the compass direction it falls toward (deg from north,
    /// clockwise); level when 0. Checked where it is given (`Ground::sloped`).
    pub ground_slope_deg: [f64; 2],
}

impl SimConfig {
    /// The default vehicle, calm air, open world, 1 kHz physics, facing north at the origin.
    pub fn new(personality: Personality) -> Self {
        SimConfig {
            vehicle: VehicleParams::default_1_5kg(),
            autopilot: AutopilotConfig::new(personality),
            wind: Box::new(Calm),
            world: World::empty(),
            physics_dt_s: 1e-3,
            seed: 1,
            start_position: V3::zeros(),
            start_yaw: std::f64::consts::FRAC_PI_2,
            push: None,
            telemetry: estimator::Telemetry::Ideal,
            faults: Default::default(),
            ground_slope_deg: [0.0, 0.0],
        }
    }
}

/// Whether an incoming message was addressed to this vehicle (a foreign one leaves the
/// autopilot's queued messages in its outbox, for the next step or message to send).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Delivery {
    Ours,
    Foreign,
}

/// Counts of incoming traffic that was not acted upon.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct InputCounters {
    pub received: u64,
    /// Addressed to another system or component.
    pub foreign: u64,
    /// Message types this vehicle does not handle.
    pub unhandled: u64,
}

/// The vehicle.
pub struct SimVehicle {
    pub params: VehicleParams,
    pub battery: battery::Battery,
    pub airframe: Airframe,
    pub state: RigidState,
    pub autopilot: Autopilot,
    wind: Box<dyn WindField>,
    world: World,
    /// The plane the vehicle stands on (`contact`).
    ground: Ground,
    streams: StreamTable,
    t: f64,
    dt: f64,
    on_ground: bool,
    crash: Option<String>,
    /// The smallest gap seen between the vehicle's collision sphere and an obstacle (m, the
    /// truth at every physics step), counted within `CLEARANCE_WITHIN_M`.
    min_clearance_m: Option<f64>,
    wind_now: V3,
    push: Option<fn(f64) -> V3>,
    push_now: V3,
    noise: StdRng,
    estimator: estimator::Estimator,
    /// Messages waiting to be sent, in order.
    pub outbox: Vec<MavMessage>,
    /// Stream telemetry from the vehicle's own table (one link's worth, onboard rates). Off for
    /// batch runs that read the truth directly, and in the server, which keeps a table per link
    /// and asks `telemetry_for` what is due.
    pub telemetry_enabled: bool,
    pub counters: InputCounters,
    due: Vec<u32>,
}

impl SimVehicle {
    pub fn new(cfg: SimConfig) -> Self {
        let airframe = Airframe::new(&cfg.vehicle);
        let autopilot = Autopilot::new(cfg.autopilot.clone(), &airframe);
        let streams = StreamTable::new(cfg.autopilot.personality, StreamProfile::Onboard);
        let mut state = RigidState::at_rest(cfg.start_position, cfg.start_yaw);
        state.position.z = state.position.z.max(0.0);
        let pad = V3::new(state.position.x, state.position.y, 0.0);
        let [slope, downhill] = cfg.ground_slope_deg;
        let ground = Ground::sloped(pad, slope, downhill).unwrap_or_else(|e| {
            tracing::warn!("{e}: the ground is level");
            Ground::level(pad)
        });
        if ground.height(&state.position) <= 0.0 {
            state.position = ground.project(&state.position);
            state.attitude = ground.resting_attitude(cfg.start_yaw);
        }
        SimVehicle {
            ground,
            params: cfg.vehicle,
            airframe,
            on_ground: ground.height(&state.position) <= 0.0,
            state,
            autopilot,
            wind: cfg.wind,
            world: cfg.world,
            streams,
            t: 0.0,
            dt: cfg.physics_dt_s,
            crash: None,
            min_clearance_m: None,
            wind_now: V3::zeros(),
            push: cfg.push,
            push_now: V3::zeros(),
            noise: StdRng::seed_from_u64(cfg.seed),
            estimator: estimator::Estimator::new(cfg.telemetry, cfg.seed).with_faults(cfg.faults.clone()),
            outbox: Vec::new(),
            battery: battery::Battery::default(),
            telemetry_enabled: true,
            counters: InputCounters::default(),
            due: Vec::new(),
        }
    }

    /// Start in the air instead: hovering at the start position with the rotors at hover speed,
    /// armed, in offboard, waiting for setpoints. For headless experiments about the air, not
    /// the takeoff; no autopilot arms in the air, so no MAVLink client can bring a vehicle here.
    /// Call before the first step.
    pub fn start_hovering_in_offboard(&mut self) {
        let hover_speed = self.params.hover_rotor_speed(crate::physics::dynamics::GRAVITY);
        self.state.rotor_speeds = [hover_speed; 4];
        self.autopilot.set_origin_now(self.t);
        self.autopilot.armed = true;
        self.autopilot.mode = crate::autopilot::Mode::Offboard;
    }

    /// Simulated time since boot (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Physics step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The wind at the vehicle during the last step (ENU, m/s).
    pub fn wind(&self) -> V3 {
        self.wind_now
    }

    /// The wind-induced force on the vehicle now (world ENU, N).
    pub fn wind_force(&self) -> V3 {
        self.airframe.wind_force_world(&self.state, &self.wind_now)
    }

    /// Every external disturbance force now, wind plus `push` (world ENU, N): the truth an
    /// observer estimates.
    pub fn disturbance_force(&self) -> V3 {
        self.wind_force() + self.push_now
    }

    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// Why the vehicle crashed, if it did.
    pub fn crash(&self) -> Option<&str> {
        self.crash.as_deref()
    }

    /// The smallest true gap between the vehicle's surface (its collision radius) and an
    /// obstacle so far (m); `None` when it never came within 5 m of one.
    pub fn min_clearance_m(&self) -> Option<f64> {
        self.min_clearance_m
    }

    /// Advance one physics step.
    pub fn step(&mut self) {
        let dt = self.dt;
        if self.crash.is_none() {
            self.wind_now = self.wind.velocity(self.t, &self.state.position);
            let est = self.estimator.latest(&self.state);
            let cmd = self.autopilot.control(self.t, &self.state, &est, self.on_ground, dt);
            let before = (self.state.position, self.state.velocity);
            self.push_now = self.push.map_or(V3::zeros(), |f| f(self.t));
            self.airframe
                .step_rk4_pushed(&mut self.state, &self.wind_now, &self.push_now, &cmd, dt);
            self.contact(before);
            self.battery.drain(dt, &self.state.rotor_speeds, self.airframe.k_m);
            self.estimator.step(self.t + dt, &self.state, dt);
            let est = self.estimator.latest(&self.state);
            self.autopilot.tick(self.t + dt, &est, self.on_ground);
        }
        self.t += dt;
        self.outbox.append(&mut self.autopilot.outbox);
        if self.telemetry_enabled {
            self.emit_telemetry();
        }
    }

    pub(crate) fn crashed(&mut self, why: String) {
        tracing::warn!("vehicle crashed at t={:.3}s: {why}", self.t);
        self.outbox.extend(statustext(
            MavSeverity::MAV_SEVERITY_EMERGENCY,
            &format!("Crash: {why}"),
        ));
        self.crash = Some(why);
        self.autopilot.disarm();
        self.state.velocity = V3::zeros();
        self.state.body_rates = V3::zeros();
        self.state.rotor_speeds = [0.0; 4];
        self.autopilot.heartbeat_now = true;
    }

    fn input(&mut self, imu: bool) -> TelemetryInput<'_> {
        let (accel_frd, gyro_frd) = if imu {
            let a = flu_to_frd(&self.airframe.specific_force_body(&self.state, &self.wind_now));
            let g = flu_to_frd(&self.state.body_rates);
            let na = Normal::new(0.0, 0.05).expect("valid");
            let ng = Normal::new(0.0, 0.003).expect("valid");
            let r = &mut self.noise;
            (
                a + V3::new(na.sample(r), na.sample(r), na.sample(r)),
                g + V3::new(ng.sample(r), ng.sample(r), ng.sample(r)),
            )
        } else {
            (V3::zeros(), V3::zeros())
        };
        let (estimate_t, estimate) = self.estimator.on_link(self.t, &self.state);
        TelemetryInput {
            t: self.t,
            state: &self.state,
            estimate_t,
            estimate,
            autopilot: &self.autopilot,
            accel_frd,
            gyro_frd,
            on_ground: self.on_ground,
            crashed: self.crash.is_some(),
            battery: &self.battery,
            faults: self.estimator.fault_state(),
        }
    }

    fn emit_telemetry(&mut self) {
        let mut due = std::mem::take(&mut self.due);
        due.clear();
        self.streams.due(self.t, &mut due);
        if self.take_heartbeat_now() && !due.contains(&telemetry::ID_HEARTBEAT) {
            due.push(telemetry::ID_HEARTBEAT);
        }
        let msgs = self.telemetry_for(&due);
        self.outbox.extend(msgs);
        self.due = due;
    }

    /// The streamed messages `ids` as of now, in that order (ids it cannot build are skipped).
    pub fn telemetry_for(&mut self, ids: &[u32]) -> Vec<MavMessage> {
        if ids.is_empty() {
            return Vec::new();
        }
        let imu = ids.contains(&telemetry::ID_HIGHRES_IMU);
        let input = self.input(imu);
        ids.iter().filter_map(|id| telemetry::build(*id, &input)).collect()
    }

    /// Whether a HEARTBEAT is owed now, out of its 1 Hz turn (a mode or arming change, a crash).
    /// Only ArduCopter's personality sends one: upstream PX4 SITL reported every mode and
    /// arming change only in its next regular 1 Hz HEARTBEAT (measured 212-840 ms after the
    /// accepted DO_SET_MODE), so a companion on PX4 learns of a pilot's mode switch that late.
    pub fn take_heartbeat_now(&mut self) -> bool {
        let owed = std::mem::take(&mut self.autopilot.heartbeat_now);
        owed && self.autopilot.cfg.personality != Personality::Px4
    }

    fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        let c = &self.autopilot.cfg;
        (target_system == c.system_id || target_system == 0)
            && (target_component == c.component_id || target_component == 0)
    }

    /// Take one decoded incoming message.
    pub fn handle(&mut self, hdr: &MavHeader, msg: &MavMessage) {
        self.counters.received += 1;
        let c = &self.autopilot.cfg;
        if hdr.system_id == u32::from(c.system_id) && hdr.component_id == c.component_id {
            return; // our own frame echoed back
        }
        let sender = ((hdr.system_id & 0xff) as u8, hdr.component_id);
        if self.dispatch(msg, sender) == Delivery::Foreign {
            return;
        }
        self.outbox.append(&mut self.autopilot.outbox);
    }

    /// Hands one message to the handler of its kind; unknown kinds are counted as unhandled.
    // SET_MODE and PING are deprecated in the XML but still sent by ground stations.
    #[allow(deprecated)]
    fn dispatch(&mut self, msg: &MavMessage, sender: (u8, u8)) -> Delivery {
        match msg {
            MavMessage::HEARTBEAT(_) => Delivery::Ours,
            MavMessage::COMMAND_LONG(d) => self.if_for_us(d.target_system, d.target_component, |v| {
                let p = [d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7];
                v.command(d.command, p, sender);
            }),
            MavMessage::COMMAND_INT(d) => self.if_for_us(d.target_system, d.target_component, |v| {
                let p = [d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z];
                v.command(d.command, p, sender);
            }),
            MavMessage::SET_MODE(d) => self.set_mode_message(d),
            MavMessage::SET_ATTITUDE_TARGET(d) => self.if_for_us(d.target_system, d.target_component, |v| {
                v.autopilot.attitude_target(v.t, d)
            }),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => self.if_for_us(d.target_system, d.target_component, |v| {
                v.autopilot.position_target(v.t, d)
            }),
            MavMessage::PARAM_REQUEST_LIST(d) => {
                self.if_for_us(d.target_system, d.target_component, Self::param_request_list)
            }
            MavMessage::PARAM_REQUEST_READ(d) => {
                self.if_for_us(d.target_system, d.target_component, |v| v.param_request_read(d))
            }
            MavMessage::PARAM_SET(d) => self.if_for_us(d.target_system, d.target_component, |v| v.param_set(d)),
            MavMessage::TIMESYNC(d) if d.tc1 == 0 => self.answer_timesync(d, sender),
            MavMessage::PING(d) if d.target_system == 0 => self.answer_ping(d, sender),
            MavMessage::AUTOPILOT_VERSION_REQUEST(_) => {
                self.outbox.push(telemetry::autopilot_version(&self.autopilot));
                Delivery::Ours
            }
            _ => {
                self.counters.unhandled += 1;
                Delivery::Ours
            }
        }
    }

    /// Runs `act` if the message targets this vehicle (0 is a broadcast); otherwise counts it foreign.
    fn if_for_us(&mut self, target_system: u8, target_component: u8, act: impl FnOnce(&mut Self)) -> Delivery {
        if !self.for_us(target_system, target_component) {
            self.counters.foreign += 1;
            return Delivery::Foreign;
        }
        act(self);
        Delivery::Ours
    }

    /// SET_MODE: addressed by system alone (no broadcast), handed to the autopilot.
    #[allow(deprecated)] // SET_MODE: deprecated in the XML, still sent by ground stations
    fn set_mode_message(&mut self, d: &apm::SET_MODE_DATA) -> Delivery {
        if d.target_system != self.autopilot.cfg.system_id {
            self.counters.foreign += 1;
            return Delivery::Foreign;
        }
        let (t, s) = (self.t, self.estimator.latest(&self.state));
        self.autopilot
            .set_mode_message(t, d.base_mode.bits(), d.custom_mode, &s);
        Delivery::Ours
    }

    /// PARAM_REQUEST_LIST: a PARAM_VALUE for every parameter, in index order.
    fn param_request_list(&mut self) {
        for i in 0..self.autopilot.params.len() {
            self.param_value(i);
        }
    }

    /// PARAM_REQUEST_READ: the PARAM_VALUE of one parameter, by index or (index < 0) by name.
    fn param_request_read(&mut self, d: &apm::PARAM_REQUEST_READ_DATA) {
        let idx = if d.param_index >= 0 {
            Some(d.param_index as usize)
        } else {
            d.param_id
                .to_str()
                .ok()
                .and_then(|n| self.autopilot.params.index_of(n.trim_end_matches('\0')))
        };
        if let Some(i) = idx {
            self.param_value(i);
        }
    }

    /// PARAM_SET: set it and answer its PARAM_VALUE; a refusal is a warning plus the unchanged value.
    fn param_set(&mut self, d: &apm::PARAM_SET_DATA) {
        let name = d.param_id.to_str().unwrap_or("").trim_end_matches('\0').to_string();
        match self.autopilot.params.set(&name, f64::from(d.param_value)) {
            Ok(i) => self.param_value(i),
            Err(e) => {
                let t = self.t;
                self.autopilot.text(
                    t,
                    "param",
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Param rejected: {e}"),
                );
                if let Some(i) = self.autopilot.params.index_of(&name) {
                    self.param_value(i);
                }
            }
        }
    }

    /// TIMESYNC request (tc1 = 0): answered to `sender` with our clock in ns.
    fn answer_timesync(&mut self, d: &apm::TIMESYNC_DATA, sender: (u8, u8)) -> Delivery {
        self.outbox.push(MavMessage::TIMESYNC(apm::TIMESYNC_DATA {
            tc1: (self.t * 1e9) as i64,
            ts1: d.ts1,
            target_system: sender.0,
            target_component: sender.1,
        }));
        Delivery::Ours
    }

    /// PING request (target 0): echoed back to `sender`.
    #[allow(deprecated)] // PING: deprecated in the XML, still sent by ground stations
    fn answer_ping(&mut self, d: &apm::PING_DATA, sender: (u8, u8)) -> Delivery {
        self.outbox.push(MavMessage::PING(apm::PING_DATA {
            time_usec: d.time_usec,
            seq: d.seq,
            target_system: sender.0,
            target_component: sender.1,
        }));
        Delivery::Ours
    }

    fn param_value(&mut self, i: usize) {
        let count = self.autopilot.params.len() as u16;
        if let Some(p) = self.autopilot.params.by_index(i) {
            self.outbox.push(MavMessage::PARAM_VALUE(apm::PARAM_VALUE_DATA {
                param_value: p.value as f32,
                param_count: count,
                param_index: i as u16,
                param_id: p.name.into(),
                param_type: if p.integer {
                    MavParamType::MAV_PARAM_TYPE_INT32
                } else {
                    MavParamType::MAV_PARAM_TYPE_REAL32
                },
            }));
        }
    }

    /// COMMAND_ACK `result` for `command` to `sender`.
    pub fn ack(&mut self, command: MavCmd, result: MavResult, sender: (u8, u8)) {
        self.outbox.push(MavMessage::COMMAND_ACK(apm::COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: sender.0,
            target_component: sender.1,
        }));
    }

    #[allow(deprecated)] // REQUEST_AUTOPILOT_CAPABILITIES: older GCSs still use it
    fn command(&mut self, cmd: MavCmd, p: [f32; 7], sender: (u8, u8)) {
        match cmd {
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let ok = p[0].is_finite() && p[0] >= 0.0 && self.streams.set_interval(p[0] as u32, p[1], self.t);
                self.ack(
                    cmd,
                    if ok {
                        MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        MavResult::MAV_RESULT_DENIED
                    },
                    sender,
                );
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let id = if p[0].is_finite() && p[0] >= 0.0 {
                    p[0] as u32
                } else {
                    u32::MAX
                };
                let input = self.input(false);
                let msg = telemetry::build(id, &input);
                match msg {
                    Some(m) => {
                        self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, sender);
                        self.outbox.push(m);
                    }
                    None => self.ack(cmd, MavResult::MAV_RESULT_DENIED, sender),
                }
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.ack(cmd, MavResult::MAV_RESULT_ACCEPTED, sender);
                self.outbox.push(telemetry::autopilot_version(&self.autopilot));
            }
            _ => {
                let (t, s, g) = (self.t, self.estimator.latest(&self.state), self.on_ground);
                if self.crash.is_some() {
                    self.ack(cmd, MavResult::MAV_RESULT_DENIED, sender);
                } else if !self.autopilot.command(t, cmd, p, sender, &s, g) {
                    self.ack(cmd, MavResult::MAV_RESULT_UNSUPPORTED, sender);
                }
            }
        }
    }
}
