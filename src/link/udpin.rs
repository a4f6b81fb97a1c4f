//! `udpin:`: listen on a UDP port and answer the autopilot, and only the autopilot.
//!
//! The `mavlink` crate's own UDP server answers whoever sent the last datagram, so one stray
//! datagram (a ground station on the wrong port, a scan, a spoofer) would turn the command stream
//! towards it. Here the link locks onto the address of the first HEARTBEAT from the target system
//! and component; datagrams from any other address are then counted and dropped. Until the lock,
//! it answers the last sender, as the crate does. If the locked address falls silent for
//! `RELOCK_AFTER` (the autopilot restarted on a new port, a router came back), a HEARTBEAT from
//! the target at a new address moves the lock; by then the companion's failsafe has already let
//! go of the vehicle.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;

/// Silence of the locked address after which another may take the lock (s): the companion's
/// HEARTBEAT timeout (5 s by default) has fired by then.
pub const RELOCK_AFTER: Duration = Duration::from_secs(6);

#[derive(Debug, Default)]
struct Peer {
    addr: Option<SocketAddr>,
    locked: bool,
    last_heard: Option<Instant>,
    /// HEARTBEATs as the target from other addresses, within `SECOND_VEHICLE_WINDOW`.
    others: VecDeque<Instant>,
}

/// HEARTBEATs as the target from other addresses, this many within the window, are a second
/// vehicle on the same system id (one stray or spoofed datagram is not).
const SECOND_VEHICLE_BEATS: usize = 3;
const SECOND_VEHICLE_WINDOW: Duration = Duration::from_secs(5);

/// Counters shared with the link's owner.
#[derive(Debug, Default)]
pub struct UdpInCounts {
    /// Datagrams from addresses other than the locked one, dropped.
    pub foreign_datagrams: AtomicU64,
    /// Times the lock moved to a new address after the old one fell silent.
    pub relocks: AtomicU64,
    /// Set when another address keeps sending HEARTBEATs as the target: a second vehicle.
    pub second_vehicle: std::sync::Mutex<Option<String>>,
}

pub struct UdpIn {
    sock: UdpSocket,
    target: (u8, u8),
    peer: std::sync::Mutex<Peer>,
    /// The frames of the last datagram not yet read, and the receive buffer (kept: zeroing
    /// 64 kB a frame was a tenth of the companion's CPU).
    frames: tokio::sync::Mutex<(VecDeque<MAVLinkMessageRaw>, Vec<u8>)>,
    sequence: AtomicU8,
    pub counts: Arc<UdpInCounts>,
    signing: Option<Arc<super::signing::Signing>>,
}

/// Every CRC-valid frame of a datagram, in a queue (the shared reader's, moved without a copy).
pub fn frames(bytes: &[u8]) -> VecDeque<MAVLinkMessageRaw> {
    wind_common::framing::frames_in(bytes).into()
}

impl UdpIn {
    /// Listen on `addr` (HOST:PORT) for the autopilot `target` (system, component).
    /// With `signing`, frames it refuses are dropped before anything else looks at them: an
    /// unsigned HEARTBEAT cannot take the lock.
    pub async fn bind(
        addr: &str,
        target: (u8, u8),
        counts: Arc<UdpInCounts>,
        signing: Option<Arc<super::signing::Signing>>,
    ) -> std::io::Result<UdpIn> {
        Ok(UdpIn {
            sock: UdpSocket::bind(addr).await?,
            target,
            peer: Default::default(),
            frames: tokio::sync::Mutex::new((VecDeque::new(), vec![0u8; 65536])),
            sequence: AtomicU8::new(0),
            counts,
            signing,
        })
    }

    fn is_target_heartbeat(&self, raw: &MAVLinkMessageRaw) -> bool {
        raw.message_id() == 0 && raw.system_id() == u32::from(self.target.0) && raw.component_id() == self.target.1
    }

    /// Whether a datagram from `src` holding `got` is to be read; moves or takes the lock.
    fn admit(&self, src: SocketAddr, got: &VecDeque<MAVLinkMessageRaw>) -> bool {
        let mut p = self.peer.lock().unwrap_or_else(|e| e.into_inner());
        let heartbeat = got.iter().any(|r| self.is_target_heartbeat(r));
        let now = super::now();
        if p.locked && p.addr != Some(src) {
            let silent = p.last_heard.is_none_or(|t| now - t >= RELOCK_AFTER);
            if !(silent && heartbeat) {
                self.counts.foreign_datagrams.fetch_add(1, Ordering::Relaxed);
                if heartbeat {
                    p.others.push_back(now);
                    while p.others.front().is_some_and(|t| now - *t > SECOND_VEHICLE_WINDOW) {
                        p.others.pop_front();
                    }
                    if p.others.len() >= SECOND_VEHICLE_BEATS
                        && let Ok(mut s) = self.counts.second_vehicle.lock()
                        && s.is_none()
                    {
                        *s = Some(format!(
                            "two vehicles answer as system {} component {}: HEARTBEATs from {} and from {src}; give each vehicle its own MAV_SYS_ID",
                            self.target.0,
                            self.target.1,
                            p.addr.map_or("?".into(), |a| a.to_string())
                        ));
                    }
                }
                return false;
            }
            self.counts.relocks.fetch_add(1, Ordering::Relaxed);
            tracing::warn!("udpin: the autopilot now speaks from {src}; locked onto it");
        }
        if !p.locked && heartbeat {
            tracing::info!("udpin: locked onto the autopilot at {src}");
        }
        p.locked |= heartbeat;
        p.addr = Some(src);
        p.last_heard = Some(now);
        true
    }

    /// The next frame from the autopilot's address (or, before the lock, from anyone).
    pub async fn recv_raw(&self) -> std::io::Result<MAVLinkMessageRaw> {
        let mut guard = self.frames.lock().await;
        let (queue, buf) = &mut *guard;
        loop {
            if let Some(f) = queue.pop_front() {
                return Ok(f);
            }
            // A UDP socket has no connection to lose: an error (an ICMP echo of an earlier send)
            // is retried, as the crate's UDP transport does.
            let (n, src) = match self.sock.recv_from(buf).await {
                Ok(r) => r,
                Err(_) => {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    continue;
                }
            };
            let mut got = frames(&buf[..n]);
            if let Some(s) = &self.signing {
                got.retain(|r| s.admit(r));
                if got.is_empty() {
                    continue;
                }
            }
            if self.admit(src, &got) {
                *queue = got;
            }
        }
    }

    /// Send one MAVLink 2 frame to the autopilot; nothing (Ok(0)) before anyone has spoken.
    pub async fn send(&self, header: &MavHeader, msg: &MavMessage) -> std::io::Result<usize> {
        let Some(to) = self.peer.lock().unwrap_or_else(|e| e.into_inner()).addr else {
            return Ok(0);
        };
        let mut raw = MAVLinkV2MessageRaw::new();
        let h = MavHeader {
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
            ..*header
        };
        raw.serialize_message(h, msg);
        self.sock.send_to(raw.raw_bytes(), to).await
    }

    /// Send an encoded frame (a signed one) as it is; nothing before anyone has spoken.
    pub async fn send_bytes(&self, bytes: &[u8]) -> std::io::Result<usize> {
        let Some(to) = self.peer.lock().unwrap_or_else(|e| e.into_inner()).addr else {
            return Ok(0);
        };
        self.sock.send_to(bytes, to).await
    }
}
