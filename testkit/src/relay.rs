//! A loopback UDP relay between a vehicle and the companion, for tests and benchmarks: it can
//! time each telemetry sample to the command that answers it, and it can make the link as bad as
//! a real radio's (seeded loss, burst loss, delay with jitter, reordering, duplication, byte
//! corruption), in both directions.
//!
//! The vehicle sends to `vehicle_side`; the relay forwards to the companion from its
//! `companion_side` socket, and forwards what the companion sends back to the vehicle's last
//! address. Faults act on datagrams (one or more MAVLink frames each, as on the wire).

use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardUniform};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;
use wind_common::framing::{decode, frames_in};

/// What the relay does to each datagram, per direction. All probabilities are per datagram.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Faults {
    /// Dropped at random (0..1).
    pub loss: f64,
    /// Every this many seconds (0: never) the link goes dead for `burst_s`.
    pub burst_every_s: f64,
    pub burst_s: f64,
    /// Fixed delay plus a jitter in [0, jitter_s] (s), drawn anew every 100 ms (a radio's queue
    /// grows and drains; it does not change from one packet to the next); the order is kept, as a
    /// radio keeps it.
    pub delay_s: f64,
    pub jitter_s: f64,
    /// Draw the jitter for every datagram on its own instead: datagrams then overtake each
    /// other, as on a mesh, a cellular path or a relay with parallel queues.
    pub jitter_each: bool,
    /// Held back and sent after the next datagram (0..1).
    pub reorder: f64,
    /// Sent twice (0..1).
    pub duplicate: f64,
    /// Each byte flipped in one random bit with this probability (0..1).
    pub corrupt_byte: f64,
}

/// What the relay did in one direction.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct DirectionCounts {
    pub received: u64,
    pub forwarded: u64,
    pub dropped: u64,
    pub burst_dropped: u64,
    pub duplicated: u64,
    pub reordered: u64,
    pub corrupted: u64,
    /// Frames forwarded, by MAVLink message id (frames that still parse).
    #[serde(skip)]
    pub by_id: std::collections::BTreeMap<u32, u64>,
}

/// Telemetry-to-command timing: each ATTITUDE_QUATERNION forwarded to the companion is stamped by
/// its time_boot_ms; a SET_ATTITUDE_TARGET carrying that time answers it. (The companion's state
/// takes its time from the attitude: a position sample's command carries the last attitude's.)
#[derive(Debug, Default)]
struct Timing {
    /// Between `start` and `stop` (wall), samples are counted.
    window: Option<(Instant, Instant)>,
    pending: HashMap<u32, Instant>,
    seen: std::collections::HashSet<u32>,
    latencies_us: Vec<f64>,
    samples: u64,
}

#[derive(Debug, Default)]
struct Shared {
    to_companion: DirectionCounts,
    to_vehicle: DirectionCounts,
    timing: Timing,
    vehicle: Option<SocketAddr>,
    /// Message ids the vehicle sends that the companion does not get (frames cut out).
    blocked: std::collections::BTreeSet<u32>,
    /// Frames of blocked ids cut out.
    blocked_frames: u64,
    /// COMMAND_LONGs the companion sent: (when, command id, param1, param2).
    commands: Vec<(Instant, u32, f32, f32)>,
}

/// A running relay; dropping it stops it.
pub struct Relay {
    /// Where the vehicle must send.
    pub vehicle_side: SocketAddr,
    shared: Arc<Mutex<Shared>>,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// The figures of the timing window: answered samples' latency and the unanswered ones.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TimingReport {
    /// Distinct telemetry stamps forwarded in the window.
    pub samples: u64,
    pub answered: usize,
    pub unanswered: u64,
    pub latencies_us: Vec<f64>,
}

impl Relay {
    /// Start relaying between a vehicle and the companion listening at `companion`.
    pub async fn start(companion: SocketAddr, faults: Faults, seed: u64) -> std::io::Result<Relay> {
        let vehicle_sock = Arc::new(UdpSocket::bind("127.0.0.1:0").await?);
        let companion_sock = Arc::new(UdpSocket::bind("127.0.0.1:0").await?);
        let vehicle_side = vehicle_sock.local_addr()?;
        let shared = Arc::new(Mutex::new(Shared::default()));
        let t0 = Instant::now();
        let up = tokio::spawn(pump(
            vehicle_sock.clone(),
            companion_sock.clone(),
            Target::Companion(companion),
            Lossy::new(faults, seed, t0),
            shared.clone(),
        ));
        let down = tokio::spawn(pump(
            companion_sock,
            vehicle_sock,
            Target::Vehicle,
            Lossy::new(faults, seed.wrapping_add(0x9e37_79b9), t0),
            shared.clone(),
        ));
        Ok(Relay {
            vehicle_side,
            shared,
            tasks: vec![up, down],
        })
    }

    pub fn to_companion(&self) -> DirectionCounts {
        self.lock().to_companion.clone()
    }

    pub fn to_vehicle(&self) -> DirectionCounts {
        self.lock().to_vehicle.clone()
    }

    /// Stop passing the vehicle's messages of this id to the companion (an autopilot that stops
    /// sending them, or never sends them unasked).
    pub fn block(&self, id: u32) {
        self.lock().blocked.insert(id);
    }

    pub fn unblock(&self, id: u32) {
        self.lock().blocked.remove(&id);
    }

    /// Frames of blocked ids cut out so far.
    pub fn blocked_frames(&self) -> u64 {
        self.lock().blocked_frames
    }

    /// The COMMAND_LONGs the companion sent so far: (when, MAV_CMD id, param1, param2).
    pub fn commands(&self) -> Vec<(Instant, u32, f32, f32)> {
        self.lock().commands.clone()
    }

    /// Count and time telemetry samples forwarded from now for `duration`.
    pub fn time_samples(&self, duration: Duration) {
        let now = Instant::now();
        self.lock().timing.window = Some((now, now + duration));
    }

    /// The timing window's figures; a sample counts as unanswered once it is 0.5 s old.
    pub fn timing(&self) -> TimingReport {
        let s = self.lock();
        let stale = s
            .timing
            .pending
            .values()
            .filter(|t| t.elapsed() > Duration::from_millis(500))
            .count() as u64;
        TimingReport {
            samples: s.timing.samples,
            answered: s.timing.latencies_us.len(),
            unanswered: stale,
            latencies_us: s.timing.latencies_us.clone(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Shared> {
        lock(&self.shared)
    }
}

#[derive(Clone, Copy)]
enum Target {
    Companion(SocketAddr),
    Vehicle,
}

/// The fault decisions of one direction.
struct Lossy {
    f: Faults,
    rng: StdRng,
    t0: Instant,
    held: Option<Vec<u8>>,
    jitter: f64,
    jitter_until: Option<Instant>,
}

impl Lossy {
    fn new(f: Faults, seed: u64, t0: Instant) -> Self {
        Lossy {
            f,
            rng: StdRng::seed_from_u64(seed),
            t0,
            held: None,
            jitter: 0.0,
            jitter_until: None,
        }
    }

    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && Distribution::<f64>::sample(&StandardUniform, &mut self.rng) < p.min(1.0)
    }

    fn in_burst(&self, now: Instant) -> bool {
        let f = &self.f;
        f.burst_every_s > 0.0 && (now - self.t0).as_secs_f64() % f.burst_every_s >= f.burst_every_s - f.burst_s
    }

    fn corrupt(&mut self, d: &mut [u8]) -> bool {
        let mut hit = false;
        for b in d.iter_mut() {
            if self.chance(self.f.corrupt_byte) {
                let bit: f64 = StandardUniform.sample(&mut self.rng);
                *b ^= 1 << ((bit * 8.0) as u32).min(7);
                hit = true;
            }
        }
        hit
    }

    fn delay(&mut self, now: Instant) -> Duration {
        if self.jitter_until.is_none_or(|t| now >= t) {
            let j: f64 = StandardUniform.sample(&mut self.rng);
            self.jitter = j * self.f.jitter_s;
            self.jitter_until = Some(now + Duration::from_millis(100));
        }
        Duration::from_secs_f64((self.f.delay_s + self.jitter).max(0.0))
    }
}

async fn pump(from: Arc<UdpSocket>, to: Arc<UdpSocket>, target: Target, mut lossy: Lossy, shared: Arc<Mutex<Shared>>) {
    let mut buf = vec![0u8; 65536];
    let (queue, rx) = tokio::sync::mpsc::channel(8192);
    let sender = tokio::spawn(send_in_order(to.clone(), rx, target, shared.clone()));
    // The sender stops with the pump (the relay aborts the pump when dropped).
    struct AbortOnDrop(JoinHandle<()>);
    impl Drop for AbortOnDrop {
        fn drop(&mut self) {
            self.0.abort();
        }
    }
    let _sender = AbortOnDrop(sender);
    let mut last_due = Instant::now();
    loop {
        let Ok((n, src)) = from.recv_from(&mut buf).await else {
            return;
        };
        let now = Instant::now();
        let mut d = buf[..n].to_vec();
        let dest = {
            let mut s = lock(&shared);
            if matches!(target, Target::Companion(_)) {
                s.vehicle = Some(src);
                if !s.blocked.is_empty() {
                    let (kept, cut) = cut_out(&d, &s.blocked);
                    s.blocked_frames += cut;
                    if cut > 0 && kept.is_empty() {
                        continue;
                    }
                    d = kept;
                }
            }
            counts(&mut s, target).received += 1;
            match target {
                Target::Companion(a) => a,
                Target::Vehicle => match s.vehicle {
                    Some(v) => v,
                    None => continue,
                },
            }
        };
        let burst = lossy.in_burst(now);
        let lost = !burst && lossy.chance(lossy.f.loss);
        let corrupted = !burst && !lost && lossy.corrupt(&mut d);
        let dup = !burst && !lost && lossy.chance(lossy.f.duplicate);
        let reorder = !burst && !lost && lossy.held.is_none() && lossy.chance(lossy.f.reorder);
        {
            let mut s = lock(&shared);
            let c = counts(&mut s, target);
            c.burst_dropped += u64::from(burst);
            c.dropped += u64::from(lost);
            c.corrupted += u64::from(corrupted);
            c.duplicated += u64::from(dup);
            c.reordered += u64::from(reorder);
        }
        if burst || lost {
            continue;
        }
        let mut out = Vec::with_capacity(3);
        if reorder {
            lossy.held = Some(d);
        } else {
            out.push(d.clone());
            if dup {
                out.push(d);
            }
            out.extend(lossy.held.take());
        }
        for d in out {
            if lossy.f.jitter_each {
                // Each on its own timer: a later datagram can leave first.
                let j: f64 = StandardUniform.sample(&mut lossy.rng);
                let due = now + Duration::from_secs_f64((lossy.f.delay_s + j * lossy.f.jitter_s).max(0.0));
                let (to, shared) = (to.clone(), shared.clone());
                tokio::spawn(async move {
                    tokio::time::sleep_until(due.into()).await;
                    send_one(&to, d, dest, target, &shared).await;
                });
                continue;
            }
            // A radio delays but keeps the order: a datagram leaves no earlier than the one before.
            let due = (now + lossy.delay(now)).max(last_due);
            last_due = due;
            if queue.try_send((due, d, dest)).is_err() {
                counts(&mut lock(&shared), target).dropped += 1;
            }
        }
    }
}

/// Send each queued datagram at its time, in order.
async fn send_in_order(
    to: Arc<UdpSocket>,
    mut queue: tokio::sync::mpsc::Receiver<(Instant, Vec<u8>, SocketAddr)>,
    target: Target,
    shared: Arc<Mutex<Shared>>,
) {
    while let Some((due, d, dest)) = queue.recv().await {
        // The timer wheel has a 1 ms grain: a datagram already due goes at once.
        if due > Instant::now() {
            tokio::time::sleep_until(due.into()).await;
        }
        send_one(&to, d, dest, target, &shared).await;
    }
}

/// Count, time and send one datagram.
async fn send_one(to: &UdpSocket, d: Vec<u8>, dest: SocketAddr, target: Target, shared: &Mutex<Shared>) {
    // Stamped before it leaves: the answer can come back before `send_to` returns.
    {
        let mut s = lock(shared);
        let s = &mut *s;
        let c = match target {
            Target::Companion(_) => &mut s.to_companion,
            Target::Vehicle => &mut s.to_vehicle,
        };
        c.forwarded += 1;
        observe(&mut s.timing, c, &mut s.commands, &d, target);
    }
    let _ = to.send_to(&d, dest).await;
}

fn lock(s: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    s.lock().unwrap_or_else(|p| p.into_inner())
}

fn counts(s: &mut Shared, target: Target) -> &mut DirectionCounts {
    match target {
        Target::Companion(_) => &mut s.to_companion,
        Target::Vehicle => &mut s.to_vehicle,
    }
}

/// Count the frames by id; stamp telemetry going to the companion; time the commands coming back.
fn observe(
    t: &mut Timing,
    c: &mut DirectionCounts,
    commands: &mut Vec<(Instant, u32, f32, f32)>,
    datagram: &[u8],
    target: Target,
) {
    let now = Instant::now();
    for raw in frames_in(datagram) {
        let msg = decode(&raw);
        if let Some((_, m)) = &msg {
            *c.by_id.entry(mavlink::Message::message_id(m)).or_default() += 1;
        }
        if let (Target::Vehicle, Some((_, MavMessage::COMMAND_LONG(c)))) = (target, &msg) {
            commands.push((now, c.command as u32, c.param1, c.param2));
        }
        let (start, stop) = t.window.unwrap_or((now, now));
        match (target, msg) {
            (
                Target::Companion(_),
                Some((_, MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA { time_boot_ms, .. }))),
                // A stamp counts once: duplicates and answered samples coming again are not new.
            ) if now >= start && now < stop && t.seen.insert(time_boot_ms) => {
                t.pending.insert(time_boot_ms, now);
                t.samples += 1;
            }
            (Target::Vehicle, Some((_, MavMessage::SET_ATTITUDE_TARGET(c)))) if t.window.is_some() => {
                if let Some(sent) = t.pending.remove(&c.time_boot_ms) {
                    t.latencies_us.push((now - sent).as_secs_f64() * 1e6);
                }
            }
            _ => {}
        }
    }
}

/// The datagram without the frames whose id is in `blocked`, and how many were cut. Bytes that
/// are not a valid frame are kept as they are only when nothing is cut.
fn cut_out(d: &[u8], blocked: &std::collections::BTreeSet<u32>) -> (Vec<u8>, u64) {
    let frames = frames_in(d);
    let cut = frames.iter().filter(|r| blocked.contains(&r.message_id())).count() as u64;
    if cut == 0 {
        return (d.to_vec(), 0);
    }
    let mut out = Vec::with_capacity(d.len());
    for r in frames.iter().filter(|r| !blocked.contains(&r.message_id())) {
        out.extend_from_slice(match r {
            mavlink::MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
            mavlink::MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
        });
    }
    (out, cut)
}
