//! A small ground station for the end-to-end tests: it listens where the simulator sends its
//! second link, records what the vehicle does (mode, armed, position, texts) and sends commands,
//! as QGC or MAVProxy would. What a test asserts about the vehicle comes from here, not from the
//! companion's own report.
#![allow(dead_code)]

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::sync::watch;
use wind_common::framing::{decode, encode, frames_in};
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr};
use wind_driver::flight::{self, Flight};

pub mod px4;

/// One HEARTBEAT of the vehicle as the ground station saw it.
#[derive(Debug, Clone, Copy)]
pub struct Beat {
    pub at: Instant,
    /// Vehicle clock of the last attitude before it (s).
    pub vehicle_t: f64,
    pub custom_mode: u32,
    pub armed: bool,
}

#[derive(Debug, Default, Clone)]
pub struct Seen {
    pub beats: Vec<Beat>,
    /// (arrival, vehicle s, NED position m) of every LOCAL_POSITION_NED.
    pub positions: Vec<(Instant, f64, [f32; 3])>,
    pub texts: Vec<String>,
    /// COMMAND_ACKs from the vehicle (component 1).
    pub acks: Vec<(MavCmd, apm::MavResult)>,
    /// Frames from the companion (component 191, routed by the vehicle): message names.
    pub companion: Vec<&'static str>,
    /// COMMAND_ACKs from the companion.
    pub companion_acks: Vec<(MavCmd, apm::MavResult)>,
    /// WIND_COV north/east wind (m/s) from the companion.
    pub companion_wind: Vec<[f32; 2]>,
    /// Vehicle clock of the last ATTITUDE_QUATERNION (s).
    pub vehicle_t: f64,
    /// ATTITUDE (Euler) frames from the vehicle.
    pub attitude_euler: u64,
    /// (vehicle s, NED velocity m/s) of every LOCAL_POSITION_NED, beside `positions`.
    pub velocities: Vec<(f64, [f32; 3])>,
    /// HIL_STATE_QUATERNION, which PX4 fills from its simulator's ground truth (PX4 leaves
    /// its time at 0): (arrival, latitude and longitude in degrees, altitude m, NED velocity m/s).
    pub truth: Vec<(Instant, [f64; 3], [f32; 3])>,
}

impl Seen {
    pub fn last_beat(&self) -> Option<Beat> {
        self.beats.last().copied()
    }
    /// The first heartbeat in `mode` after one in `engaged` and armed (the switch away from it).
    pub fn switched(&self, engaged: u32, mode: u32) -> Option<Beat> {
        let i = self.beats.iter().position(|b| b.custom_mode == engaged && b.armed)?;
        self.beats[i..].iter().find(|b| b.custom_mode == mode).copied()
    }
}

/// Who the ground station is on the wire: system 255, component 190 (QGC's).
const GCS_HEADER: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

pub struct Gcs {
    sock: Arc<UdpSocket>,
    pub seen: Arc<Mutex<Seen>>,
    vehicle: Arc<Mutex<Option<SocketAddr>>>,
}

impl Gcs {
    /// A ground station on a free loopback port, where the simulator of `f` sends its second link.
    pub async fn attach(f: &mut SimFlight) -> Gcs {
        let addr = free_loopback_addr().unwrap();
        f.gcs = Some(addr);
        Gcs::bind(addr).await
    }

    pub async fn bind(addr: SocketAddr) -> Gcs {
        let sock = Arc::new(UdpSocket::bind(addr).await.unwrap());
        let seen = Arc::new(Mutex::new(Seen::default()));
        let vehicle = Arc::new(Mutex::new(None));
        let (s, seen2, v) = (sock.clone(), seen.clone(), vehicle.clone());
        tokio::spawn(async move {
            let mut buf = vec![0u8; 65536];
            while let Ok((n, from)) = s.recv_from(&mut buf).await {
                *v.lock().unwrap() = Some(from);
                let mut seen = seen2.lock().unwrap();
                for raw in frames_in(&buf[..n]) {
                    let Some((header, msg)) = decode(&raw) else { continue };
                    if header.component_id == 191 {
                        use mavlink::Message;
                        seen.companion.push(msg.message_name());
                        match &msg {
                            MavMessage::COMMAND_ACK(a) => seen.companion_acks.push((a.command, a.result)),
                            MavMessage::WIND_COV(w) => seen.companion_wind.push([w.wind_x, w.wind_y]),
                            _ => {}
                        }
                        continue;
                    }
                    match msg {
                        MavMessage::HEARTBEAT(h) => {
                            let beat = Beat {
                                at: Instant::now(),
                                vehicle_t: seen.vehicle_t,
                                custom_mode: h.custom_mode,
                                armed: h.base_mode.contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                            };
                            seen.beats.push(beat);
                        }
                        MavMessage::ATTITUDE_QUATERNION(a) => {
                            seen.vehicle_t = f64::from(a.time_boot_ms) * 1e-3;
                        }
                        MavMessage::LOCAL_POSITION_NED(p) => {
                            let t = f64::from(p.time_boot_ms) * 1e-3;
                            seen.positions.push((Instant::now(), t, [p.x, p.y, p.z]));
                            seen.velocities.push((t, [p.vx, p.vy, p.vz]));
                        }
                        MavMessage::HIL_STATE_QUATERNION(h) => {
                            let deg = |x: i32| f64::from(x) * 1e-7;
                            let (lat, lon, alt) = (deg(h.lat), deg(h.lon), f64::from(h.alt) * 1e-3);
                            let v = [h.vx, h.vy, h.vz].map(|c| f32::from(c) * 0.01);
                            seen.truth.push((Instant::now(), [lat, lon, alt], v));
                        }

                        MavMessage::STATUSTEXT(t) => {
                            let text = t.text.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                            seen.texts.push(text);
                        }
                        MavMessage::COMMAND_ACK(a) => seen.acks.push((a.command, a.result)),
                        MavMessage::ATTITUDE(_) => seen.attitude_euler += 1,
                        _ => {}
                    }
                }
            }
        });
        Gcs { sock, seen, vehicle }
    }

    pub fn snapshot(&self) -> Seen {
        self.seen.lock().unwrap().clone()
    }

    /// Wait (wall time) until `pred` holds; false on timeout.
    pub async fn wait_for(&self, timeout: Duration, pred: impl Fn(&Seen) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if pred(&self.seen.lock().unwrap()) {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        false
    }

    /// Wait (wall time, up to 60 s) until the vehicle is armed in `engaged` and above 1.5 m.
    pub async fn wait_airborne(&self, engaged: u32) -> bool {
        self.wait_for(Duration::from_secs(60), |s| {
            s.last_beat().is_some_and(|b| b.custom_mode == engaged && b.armed)
                && s.positions.last().is_some_and(|p| p.2[2] < -1.5)
        })
        .await
    }

    /// As a pilot with a ground station: arm `target` (retried until the autopilot accepts, its
    /// estimator may not be ready), then MAV_CMD_NAV_TAKEOFF to its default altitude, and wait
    /// until it is 1.5 m up. False if any of it did not happen within a minute.
    #[allow(dead_code)] // not every test binary takes off
    pub async fn take_off(&self, target: (u8, u8)) -> bool {
        let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        while !self.snapshot().last_beat().is_some_and(|b| b.armed) {
            if std::time::Instant::now() > deadline {
                return false;
            }
            self.command_to(target, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm).await;
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let takeoff = [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
        self.command_to(target, MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff).await;
        self.wait_for(Duration::from_secs(60), |s| {
            s.positions.last().is_some_and(|p| p.2[2] < -1.5)
        })
        .await
    }

    /// A COMMAND_LONG from system 255 (a ground station) to the vehicle.
    pub async fn command(&self, command: MavCmd, p: [f32; 7]) {
        self.command_to((1, 1), command, p).await
    }

    /// A COMMAND_LONG from system 255 to `target` (system, component), sent to the vehicle's link.
    pub async fn command_to(&self, target: (u8, u8), command: MavCmd, p: [f32; 7]) {
        let to = self.vehicle.lock().unwrap().expect("the vehicle has not been heard");
        let msg = wind_driver::link::messages::command_long(target, command, p);
        let h = GCS_HEADER;
        let _ = self.sock.send_to(&encode(h, &msg, false), to).await;
    }
}

impl Gcs {
    /// PARAM_SET from system 255 to `target`, sent three times (UDP may lose one).
    pub async fn param_set(&self, target: (u8, u8), name: &str, value: f32) {
        let to = self.vehicle.lock().unwrap().expect("the vehicle has not been heard");
        let msg = MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
            param_value: value,
            target_system: target.0,
            target_component: target.1,
            param_id: name.into(),
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let h = GCS_HEADER;
        for _ in 0..3 {
            let _ = self.sock.send_to(&encode(h, &msg, false), to).await;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Talk first, as QGC does to a vehicle's listening port: HEARTBEATs at 1 Hz to `to` (a
    /// real PX4 answers whoever talks to its ground-station port).
    pub fn hello(&self, to: SocketAddr) {
        *self.vehicle.lock().unwrap() = Some(to);
        let sock = self.sock.clone();
        tokio::spawn(async move {
            let hb = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                mavtype: apm::MavType::MAV_TYPE_GCS,
                autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
                ..Default::default()
            });
            let h = GCS_HEADER;
            loop {
                if sock.send_to(&encode(h, &hb, false), to).await.is_err() {
                    return;
                }
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        });
    }

    /// Wait (wall time) until the vehicle has sent a HEARTBEAT; false on timeout.
    pub async fn wait_beat(&self, timeout: Duration) -> bool {
        self.wait_for(timeout, |s| !s.beats.is_empty()).await
    }
}

pub const PX4_OFFBOARD: u32 = 6 << 16;
pub const PX4_HOLD: u32 = (4 << 16) | (3 << 24);
pub const PX4_RTL: u32 = (4 << 16) | (5 << 24);
pub const APM_GUIDED_NOGPS: u32 = 20;
pub const APM_LAND: u32 = 9;

impl Seen {
    /// Texts the vehicle sent that contain `needle`.
    pub fn texts_with(&self, needle: &str) -> Vec<String> {
        self.texts.iter().filter(|t| t.contains(needle)).cloned().collect()
    }
}

/// The companion flown against the simulator of `f` (listening at `companion`) until it returns;
/// the test fails if that takes over `secs` wall seconds or the flight cannot start.
pub async fn fly_to_the_end(f: &SimFlight, companion: SocketAddr, secs: u64) -> Flight {
    let (_stop, stop_rx) = watch::channel(None);
    tokio::time::timeout(
        Duration::from_secs(secs),
        flight::fly(fly_options(f, companion), stop_rx),
    )
    .await
    .unwrap_or_else(|_| panic!("the companion did not return within {secs} s"))
    .unwrap()
}
