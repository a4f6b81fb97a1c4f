//! The simulator as a MAVLink vehicle on real links: paces the physics against the wall clock
//! (times `speed`), feeds incoming frames to the vehicle between steps, and fans its frames out
//! to every link and the tlog recorder.
//!
//! Holds the links (`link`: UDP, TCP, serial, pty) and the tlog writer (`tlog`). May use
//! `vehicle`; nothing else in the simulator uses this folder (the vehicle has no I/O).

pub mod link;
pub mod link_streams;
pub mod router;
pub mod signing;
pub mod tlog;

use crate::vehicle::SimVehicle;
use crate::vehicle::telemetry;
pub use crate::vehicle::telemetry::StreamProfile;
use link::{Incoming, LinkInfo, LinkSpec, Outgoing};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, Message};
use router::{MAX_LINKS, Router};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tlog::{TlogWriter, frame_bytes};
use tokio::sync::{broadcast, mpsc, watch};
use tokio::task::JoinHandle;

/// How to serve the vehicle.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    pub links: Vec<LinkSpec>,
    /// The stream set of each link, by index (`links` beyond it are onboard links): PX4 gives
    /// its ground-station link other streams and rates than its onboard link.
    pub link_profiles: Vec<StreamProfile>,
    /// Simulated seconds per wall second.
    pub speed: f64,
    /// Write every frame sent and received here.
    pub record: Option<PathBuf>,
    /// Stop after this much simulated time.
    pub duration_s: Option<f64>,
    /// Send MAVLink 1 instead of 2 (both are always accepted).
    pub send_v1: bool,
    /// Keep the physics' truth (wind, disturbance force) this often (Hz) in
    /// `RunSummary::truth`: an in-process caller (the companion's demo) plots its estimate
    /// against it. `None` keeps nothing.
    pub truth_hz: Option<f64>,
    /// MAVLink 2 signing key (PX4's rules, `signing`); None: unsigned until a SETUP_SIGNING.
    pub signing_key: Option<[u8; 32]>,
}

impl Default for ServerConfig {
    /// PX4-SITL-like: offboard API port 14540 and GCS port 14550 on localhost, real time.
    fn default() -> Self {
        ServerConfig {
            links: vec![
                LinkSpec::UdpOut("127.0.0.1:14540".parse().expect("addr")),
                LinkSpec::UdpOut("127.0.0.1:14550".parse().expect("addr")),
            ],
            link_profiles: vec![StreamProfile::Onboard, StreamProfile::GroundStation],
            speed: 1.0,
            record: None,
            duration_s: None,
            send_v1: false,
            truth_hz: None,
            signing_key: None,
        }
    }
}

/// The physics' truth at one instant, in the local NED frame the vehicle reports in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Simulated time since boot (s): the vehicle clock of its telemetry.
    pub t_s: f64,
    /// Wind (air velocity) at the vehicle, NED (m/s).
    pub wind_ned: [f64; 3],
    /// Every external disturbance force on the vehicle (wind and pushes), NED (N).
    pub force_ned: [f64; 3],
    /// The vehicle's true position, in the local NED frame its telemetry reports in (m).
    pub position_ned: [f64; 3],
}

/// What a finished run reports.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub sim_time_s: f64,
    pub frames_sent: u64,
    pub frames_received: u64,
    /// Frames whose CRC was valid but whose payload did not decode.
    pub undecodable: u64,
    pub crash: Option<String>,
    /// The smallest true gap between the vehicle's surface and an obstacle (m; `None`: never
    /// within 5 m of one).
    pub min_clearance_m: Option<f64>,
    pub foreign: u64,
    pub rejected_setpoints: u64,
    /// Wall time the host could not keep pace with, in simulated seconds: the clock slipped
    /// instead of running them in one burst.
    pub slipped_s: f64,
    /// Frames received on one link and passed on to others (MAVLink routing, `router`).
    pub forwarded: u64,
    /// The physics' truth at `ServerConfig::truth_hz` (empty unless asked for).
    pub truth: Vec<TruthSample>,
    /// Frames refused by signing.
    pub signing_rejected: signing::SigningRejections,
}

/// A simulator serving its links in the background.
pub struct RunningSitl {
    pub links: Vec<LinkInfo>,
    shutdown: watch::Sender<bool>,
    pub handle: JoinHandle<RunSummary>,
}

impl RunningSitl {
    /// Ask the loop to stop, and wait for its summary.
    pub async fn stop(self) -> RunSummary {
        let _ = self.shutdown.send(true);
        self.handle.await.unwrap_or_default()
    }
}

/// Open every link and start the vehicle loop.
pub async fn start(vehicle: SimVehicle, cfg: ServerConfig) -> std::io::Result<RunningSitl> {
    if !(cfg.speed.is_finite() && cfg.speed > 0.0) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "--speed must be > 0",
        ));
    }
    let (inc_tx, inc_rx) = mpsc::channel::<Incoming>(8192);
    if cfg.links.len() > MAX_LINKS {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("at most {MAX_LINKS} links"),
        ));
    }
    let (out_tx, _) = broadcast::channel::<Arc<Outgoing>>(8192);
    let mut links = Vec::new();
    for (i, spec) in cfg.links.iter().enumerate() {
        let info = link::start(i, spec.clone(), inc_tx.clone(), out_tx.subscribe())
            .await
            .map_err(|e| std::io::Error::new(e.kind(), format!("link {spec:?}: {e}")))?;
        tracing::info!("link {i}: {:?} on {}", info.spec, info.local);
        links.push(info);
    }
    let recorder = match &cfg.record {
        Some(p) => Some(
            TlogWriter::create(p)
                .map_err(|e| std::io::Error::new(e.kind(), format!("--record {}: {e}", p.display())))?,
        ),
        None => None,
    };
    let (shutdown, shutdown_rx) = watch::channel(false);
    let handle = tokio::spawn(vehicle_loop(vehicle, cfg, inc_rx, out_tx, recorder, shutdown_rx));
    Ok(RunningSitl {
        links,
        shutdown,
        handle,
    })
}

/// The most simulated time run in one burst. A host that stalls (a loaded CI machine, a
/// debugger) slows the simulated clock instead of jumping it: a burst of seconds would look to
/// the vehicle like a link that went silent, and trip its offboard-loss failsafe on a companion
/// that did nothing wrong.
/// Bounded below by 10 ms of wall time so that fast runs (`--speed 50`) still reach their speed.
const MAX_BACKLOG_S: f64 = 0.1;
const MAX_BACKLOG_WALL_S: f64 = 0.01;

struct Sender {
    header: MavHeader,
    v1: bool,
}

impl Sender {
    fn frame(&self, msg: &MavMessage, signing: Option<&mavlink::SigningData>, sequence: u8) -> Vec<u8> {
        let header = MavHeader {
            sequence,
            ..self.header
        };
        match signing {
            // MAVLink 1 has no signature: a signed link speaks 2.
            Some(s) => link::encode_signed(header, msg, s),
            None => link::encode(header, msg, self.v1),
        }
    }
}

fn truth_sample(v: &SimVehicle) -> TruthSample {
    let ned = |e: nalgebra::Vector3<f64>| crate::frames::enu_to_ned(&e).into();
    TruthSample {
        t_s: v.time(),
        wind_ned: ned(v.wind()),
        force_ned: ned(v.disturbance_force()),
        position_ned: ned(v.state.position),
    }
}

/// Run the vehicle against the wall clock (times `cfg.speed`) until shut down or
/// `cfg.duration_s` has passed, serving its frames to the links and the recorder.
async fn vehicle_loop(
    mut v: SimVehicle,
    cfg: ServerConfig,
    mut inc: mpsc::Receiver<Incoming>,
    out: broadcast::Sender<Arc<Outgoing>>,
    recorder: Option<TlogWriter>,
    mut shutdown: watch::Receiver<bool>,
) -> RunSummary {
    let start = tokio::time::Instant::now();
    let mut s = Served::new(&mut v, &cfg, out, recorder);
    let t0 = s.t0;
    let dt = v.dt();
    let mut last_flush = Instant::now();
    // Simulated seconds dropped because the host fell behind (see MAX_BACKLOG_S).
    let mut slipped = 0.0;
    loop {
        if *shutdown.borrow() {
            break;
        }
        if cfg.duration_s.is_some_and(|d| v.time() - t0 >= d) {
            break;
        }
        let mut target = t0 + start.elapsed().as_secs_f64() * cfg.speed - slipped;
        let backlog = MAX_BACKLOG_S.max(MAX_BACKLOG_WALL_S * cfg.speed);
        if target - v.time() > backlog {
            slipped += target - v.time() - backlog;
            target = v.time() + backlog;
        }
        let mut steps = 0;
        while v.time() + 0.5 * dt < target {
            while let Ok(m) = inc.try_recv() {
                s.receive(&mut v, &m);
            }
            v.step();
            steps += 1;
            s.keep_truth(&v, cfg.truth_hz, dt);
            if let Some(text) = s.signing.notice(v.time()) {
                let sev = mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_WARNING;
                v.outbox.extend(crate::autopilot::statustext(sev, &text));
            }
            s.send_due(&mut v);
        }
        // Flush the tlog twice a second so a killed process loses little of it.
        if last_flush.elapsed() > Duration::from_millis(500) {
            if let Some(r) = s.recorder.as_mut() {
                let _ = r.flush();
            }
            last_flush = Instant::now();
        }
        if steps == 0 {
            tokio::select! {
                // Ready branches in a fixed order: the same inputs take the same path (lockstep flights).
                biased;
                _ = tokio::time::sleep(Duration::from_millis(1)) => {}
                _ = shutdown.changed() => {}
            }
        } else {
            tokio::task::yield_now().await;
        }
    }
    s.finish(&v, slipped)
}

/// What the vehicle loop keeps from step to step: routing, per-link streams and signing, the
/// recorder, and the summary so far.
struct Served {
    sender: Sender,
    out: broadcast::Sender<Arc<Outgoing>>,
    recorder: Option<TlogWriter>,
    summary: RunSummary,
    router: Router,
    signing: signing::VehicleSigning,
    streams: link_streams::LinkStreams,
    /// The vehicle's (system, component).
    own: (u8, u8),
    n_links: usize,
    /// Wall-clock Unix time (µs) at simulated time `t0`: the tlog's stamps.
    unix0: u64,
    t0: f64,
    /// Scratch: the messages due this step and the links each goes to, and their ids.
    due: Vec<(u32, router::LinkMask)>,
    ids: Vec<u32>,
}

impl Served {
    /// The loop's state for `v` served as `cfg` says; turns off the vehicle's single-link table.
    fn new(
        v: &mut SimVehicle,
        cfg: &ServerConfig,
        out: broadcast::Sender<Arc<Outgoing>>,
        recorder: Option<TlogWriter>,
    ) -> Served {
        let unix0 = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        let t0 = v.time();
        let c = &v.autopilot.cfg;
        let sender = Sender {
            header: MavHeader {
                system_id: u32::from(c.system_id),
                component_id: c.component_id,
                sequence: 0,
            },
            v1: cfg.send_v1,
        };
        let summary = RunSummary::default();
        let router = Router::new(c.system_id, c.component_id, cfg.links.len());
        let signing = signing::VehicleSigning::new(cfg.signing_key);
        let own = (c.system_id, c.component_id);
        let n_links = cfg.links.len().min(MAX_LINKS);
        let streams = link_streams::LinkStreams::new(v.autopilot.cfg.personality, &cfg.link_profiles, n_links);
        // The vehicle's own table is for a single link; here each link has one (`link_streams`).
        v.telemetry_enabled = false;
        Served {
            sender,
            out,
            recorder,
            summary,
            router,
            signing,
            streams,
            own,
            n_links,
            unix0,
            t0,
            due: Vec::new(),
            ids: Vec::new(),
        }
    }

    /// The tlog stamp (Unix µs) of simulated time `t`.
    fn stamp(&self, t: f64) -> u64 {
        self.unix0 + ((t - self.t0) * 1e6) as u64
    }

    /// One incoming frame: record it, check its signature, answer SETUP_SIGNING, route it on to
    /// other links, and hand it to the stream table or the vehicle.
    fn receive(&mut self, v: &mut SimVehicle, m: &Incoming) {
        self.summary.frames_received += 1;
        let stamp = self.stamp(v.time());
        if let Some(r) = self.recorder.as_mut() {
            let _ = r.write(stamp, frame_bytes(&m.raw));
        }
        if !self.signing.admit(&m.raw) {
            return;
        }
        match link::decode(&m.raw) {
            Some((header, msg)) => {
                if let Some(setup) = signing::setup_signing_of(&msg, self.own.0) {
                    let said = self.signing.setup(setup, v.autopilot.armed);
                    tracing::info!("{said}");
                    let sev = mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_NOTICE;
                    v.outbox.extend(crate::autopilot::statustext(sev, &said));
                }
                let sender = (header.system_id as u8, header.component_id);
                let to = self.router.route(m.link, sender, &msg);
                if to != 0 {
                    let bytes = frame_bytes(&m.raw).to_vec();
                    let _ = self.out.send(Arc::new(Outgoing { bytes, to }));
                }
                match self.streams.on_message(m.link, self.own, &msg, v.time()) {
                    link_streams::Handled::Vehicle => v.handle(&header, &msg),
                    link_streams::Handled::Interval(result) => v.ack(
                        mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                        result,
                        sender,
                    ),
                }
            }
            None => self.summary.undecodable += 1,
        }
    }

    /// Keep a truth sample each 1/`truth_hz` s of simulated time (none when not asked for).
    fn keep_truth(&mut self, v: &SimVehicle, truth_hz: Option<f64>, dt: f64) {
        if let Some(hz) = truth_hz.filter(|h| *h > 0.0) {
            let last = self.summary.truth.last().map_or(f64::MIN, |s| s.t_s);
            if v.time() - last >= 1.0 / hz - 0.5 * dt {
                self.summary.truth.push(truth_sample(v));
            }
        }
    }

    /// Send what the vehicle said and the streams due now, each to its links (encoded per link
    /// with that link's sequence number) and once to the recorder.
    fn send_due(&mut self, v: &mut SimVehicle) {
        let now_us = self.stamp(v.time());
        self.streams.due(v.time(), &mut self.due);
        if v.take_heartbeat_now() {
            match self.due.iter_mut().find(|(id, _)| *id == telemetry::ID_HEARTBEAT) {
                Some((_, mask)) => *mask = router::ALL_LINKS,
                None => self.due.push((telemetry::ID_HEARTBEAT, router::ALL_LINKS)),
            }
        }
        self.ids.clear();
        self.ids.extend(self.due.iter().map(|(id, _)| *id));
        let streamed = v.telemetry_for(&self.ids);
        let due = &self.due;
        let streamed = streamed.into_iter().map(|msg| {
            let mask = due.iter().find(|(id, _)| *id == msg.message_id()).map_or(0, |d| d.1);
            (msg, mask)
        });
        let said: Vec<_> = v.outbox.drain(..).map(|msg| (msg, router::ALL_LINKS)).collect();
        for (msg, mask) in said.into_iter().chain(streamed) {
            let to = self.router.route_own(&msg) & mask;
            self.summary.frames_sent += 1;
            // Encoded for each link with that link's sequence number.
            let mut recorded = false;
            for i in (0..self.n_links).filter(|i| to & (1 << i) != 0) {
                let bytes = self
                    .sender
                    .frame(&msg, self.signing.outgoing(), self.streams.sequence(i));
                if let Some(r) = self.recorder.as_mut().filter(|_| !recorded) {
                    let _ = r.write(now_us, &bytes);
                    recorded = true;
                }
                let _ = self.out.send(Arc::new(Outgoing { bytes, to: 1 << i }));
            }
        }
    }

    /// Flush the recorder and complete the summary from the vehicle's counters.
    fn finish(mut self, v: &SimVehicle, slipped: f64) -> RunSummary {
        if let Some(r) = self.recorder.as_mut() {
            let _ = r.flush();
        }
        let mut summary = self.summary;
        summary.sim_time_s = v.time() - self.t0;
        summary.slipped_s = slipped;
        summary.forwarded = self.router.forwarded;
        summary.crash = v.crash().map(str::to_string);
        summary.min_clearance_m = v.min_clearance_m();
        summary.foreign = v.counters.foreign;
        summary.rejected_setpoints = v.autopilot.rejected_setpoints;
        summary.signing_rejected = self.signing.rejected;
        summary
    }
}
