//! The MAVLink link to the autopilot: `mavlink` 0.21 async connections, MAVLink 1 and 2 accepted,
//! 2 sent, automatic reconnection with backoff when a serial port or TCP peer goes away.
//! Received messages arrive on a channel stamped with their local arrival time; sends never block
//! the caller (a full queue drops the message and counts it).

use super::recorder::RecordTx;
use super::signing::Signing;
use super::udpin::UdpInCounts;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, MavHeader, MavlinkVersion};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

/// A connection: the `mavlink` crate's, or our own `udpin:` that answers only the autopilot.
enum Conn {
    Crate(mavlink::AsyncConnection<MavMessage>),
    UdpIn(super::udpin::UdpIn),
}

impl Conn {
    /// The next frame; on a signed link only the frames `signing` admits (`udpin` checks them
    /// itself, before it lets a HEARTBEAT take its lock).
    async fn recv_raw(&self, signing: Option<&Signing>) -> Result<MAVLinkMessageRaw, mavlink::error::MessageReadError> {
        match self {
            Conn::Crate(c) => loop {
                let raw = c.recv_raw().await?;
                if signing.is_none_or(|s| s.admit(&raw)) {
                    return Ok(raw);
                }
            },
            Conn::UdpIn(u) => u.recv_raw().await.map_err(mavlink::error::MessageReadError::Io),
        }
    }

    async fn send(&self, header: &MavHeader, m: &MavMessage) -> Result<usize, String> {
        match self {
            Conn::Crate(c) => c.send(header, m).await.map_err(|e| e.to_string()),
            Conn::UdpIn(u) => u.send(header, m).await.map_err(|e| e.to_string()),
        }
    }

    /// A frame already encoded (signed): sent as it is.
    async fn send_raw(&self, raw: &MAVLinkMessageRaw) -> Result<usize, String> {
        match self {
            Conn::Crate(c) => c.send_raw(raw).await.map_err(|e| e.to_string()),
            Conn::UdpIn(u) => u.send_bytes(raw_bytes(raw)).await.map_err(|e| e.to_string()),
        }
    }
}

/// What the link reports.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)] // messages are the common case; boxing each would cost more
pub enum LinkEvent {
    Message(MavHeader, MavMessage, Instant),
    /// The connection was re-opened after an error.
    Reconnected,
    /// The connection failed; the link is retrying.
    Lost(String),
}

/// A link: send with [`Link::send`], receive from `events`.
pub struct Link {
    /// (message, goes on the wire); `false` is for the recording alone.
    out: mpsc::Sender<(MavMessage, bool)>,
    recording: bool,
    pub events: mpsc::Receiver<LinkEvent>,
    pub dropped: Arc<std::sync::atomic::AtomicU64>,
    /// On `udpin:`, the datagrams from strangers dropped and the lock's moves.
    pub udpin: Arc<UdpInCounts>,
    /// On a signed link, its counts of refused frames.
    pub signing: Option<Arc<Signing>>,
}

pub use super::url::ConnectError;

/// Check a URL (any accepted spelling; see `url`).
pub fn check_url(url: &str) -> Result<(), ConnectError> {
    super::url::normalize(url).map(|_| ())
}

async fn connect(
    url: &str,
    target: (u8, u8),
    counts: &Arc<UdpInCounts>,
    signing: &Option<Arc<Signing>>,
) -> std::io::Result<Conn> {
    if let Some(addr) = url.strip_prefix("udpin:") {
        return Ok(Conn::UdpIn(
            super::udpin::UdpIn::bind(addr, target, counts.clone(), signing.clone()).await?,
        ));
    }
    let mut c = mavlink::connect_async::<MavMessage>(url).await?;
    c.set_allow_recv_any_version(true);
    c.set_protocol_version(MavlinkVersion::V2);
    Ok(Conn::Crate(c))
}

/// A received raw frame decoded (None: a payload this dialect cannot decode).
pub use wind_common::framing::decode;

fn raw_bytes(raw: &MAVLinkMessageRaw) -> &[u8] {
    match raw {
        MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
        MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
    }
}

/// Open the link (the first connection must succeed) and start its tasks. With `record`, every
/// frame received and sent is handed to the recorder as the wire carries it. With `signing`,
/// every frame sent is signed and only validly signed frames are received.
pub async fn open(
    url: &str,
    header: MavHeader,
    target: (u8, u8),
    record: Option<RecordTx>,
    signing: Option<Arc<Signing>>,
) -> Result<Link, ConnectError> {
    let url = &super::url::normalize(url)?;
    let udpin = Arc::new(UdpInCounts::default());
    let first = connect(url, target, &udpin, &signing).await.map_err(|e| ConnectError {
        url: url.to_string(),
        msg: e.to_string(),
    })?;
    let (out_tx, out_rx) = mpsc::channel::<(MavMessage, bool)>(512);
    let recording = record.is_some();
    let (ev_tx, ev_rx) = mpsc::channel::<LinkEvent>(4096);
    let dropped = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let link_signing = signing.clone();
    let task = LinkTask {
        url: url.to_string(),
        header,
        target,
        record,
        signing,
        udpin: udpin.clone(),
        out_rx,
        ev_tx,
    };
    tokio::spawn(task.run(first));
    Ok(Link {
        out: out_tx,
        recording,
        events: ev_rx,
        dropped,
        udpin,
        signing: link_signing,
    })
}

/// The link's task: what it keeps from one connection to the next.
struct LinkTask {
    url: String,
    header: MavHeader,
    target: (u8, u8),
    record: Option<RecordTx>,
    signing: Option<Arc<Signing>>,
    udpin: Arc<UdpInCounts>,
    out_rx: mpsc::Receiver<(MavMessage, bool)>,
    ev_tx: mpsc::Sender<LinkEvent>,
}

impl LinkTask {
    /// Serve `first`, then each reconnection in turn, until the `Link` or its `events` go away.
    async fn run(mut self, first: Conn) {
        let mut conn = Arc::new(first);
        loop {
            let mut reader = tokio::spawn(read_frames(
                conn.clone(),
                self.ev_tx.clone(),
                self.record.clone(),
                self.signing.clone(),
            ));
            let Some(why) = self.write_until_lost(&conn, &mut reader).await else {
                return;
            };
            if self.ev_tx.send(LinkEvent::Lost(why)).await.is_err() {
                return;
            }
            // The old connection is dropped only once the new one is up.
            conn = self.reconnect().await;
            let _ = self.ev_tx.send(LinkEvent::Reconnected).await;
        }
    }

    /// Send what is queued on `conn` until its reader ends (why) or the `Link` is dropped (None).
    async fn write_until_lost(&mut self, conn: &Conn, reader: &mut JoinHandle<String>) -> Option<String> {
        // The connection numbers its frames from 0; the recorder's copy follows it. Frames
        // for the recording alone number their own sequence, so the wire's has no gaps.
        let (mut seq, mut log_seq): (u8, u8) = (0, 0);
        loop {
            tokio::select! {
                // Ready branches in a fixed order: the same inputs take the same path (lockstep flights).
                biased;
                m = self.out_rx.recv() => match m {
                    Some((m, true)) => {
                        self.send_on_wire(conn, seq, &m).await;
                        seq = seq.wrapping_add(1);
                    }
                    Some((m, false)) => {
                        self.record_alone(log_seq, &m);
                        log_seq = log_seq.wrapping_add(1);
                    }
                    None => { reader.abort(); return None; }
                },
                r = &mut *reader => return Some(r.unwrap_or_else(|e| e.to_string())),
            }
        }
    }

    /// Send `m` as frame `seq` (signed on a signed link) and, if it went out, record it.
    async fn send_on_wire(&self, conn: &Conn, seq: u8, m: &MavMessage) {
        let header = self.header;
        let h = MavHeader {
            sequence: seq,
            ..header
        };
        let signed = self.signing.as_ref().map(|s| s.sign(h, m));
        let sent = match &signed {
            Some(raw) => conn.send_raw(raw).await,
            None => conn.send(&header, m).await,
        }
        .is_ok();
        if let Some(r) = self.record.as_ref().filter(|_| sent) {
            match &signed {
                Some(raw) => r.record(raw_bytes(raw)),
                None => r.record(&super::tlog::encode(h, m, MavlinkVersion::V2)),
            }
        }
    }

    /// Write `m` into the recording alone, as frame `log_seq` of the recording's own numbering.
    fn record_alone(&self, log_seq: u8, m: &MavMessage) {
        if let Some(r) = self.record.as_ref() {
            let h = MavHeader {
                sequence: log_seq,
                ..self.header
            };
            r.record(&super::tlog::encode(h, m, MavlinkVersion::V2));
        }
    }

    /// Connect again, the wait doubling from 0.1 s to at most 2 s, dropping what is queued meanwhile.
    async fn reconnect(&mut self) -> Arc<Conn> {
        let mut backoff = Duration::from_millis(100);
        loop {
            tokio::time::sleep(backoff).await;
            // Drop what was queued while down: stale commands must not reach the vehicle later.
            while self.out_rx.try_recv().is_ok() {}
            if let Ok(c) = connect(&self.url, self.target, &self.udpin, &self.signing).await {
                break Arc::new(c);
            }
            backoff = (backoff * 2).min(Duration::from_secs(2));
        }
    }
}

/// Read frames off `conn` into `ev`, each recorded as it came, until the link fails or nobody listens; says why.
async fn read_frames(
    conn: Arc<Conn>,
    ev: mpsc::Sender<LinkEvent>,
    record: Option<RecordTx>,
    signing: Option<Arc<Signing>>,
) -> String {
    loop {
        match conn.recv_raw(signing.as_deref()).await {
            Ok(raw) => {
                let at = super::now();
                if let Some(r) = &record {
                    r.record(raw_bytes(&raw));
                }
                let Some((h, m)) = decode(&raw) else { continue };
                if ev.send(LinkEvent::Message(h, m, at)).await.is_err() {
                    return String::from("closed");
                }
            }
            Err(mavlink::error::MessageReadError::Io(e)) => return e.to_string(),
            Err(_) => {} // undecodable frame: skip
        }
    }
}

impl Link {
    /// Queue a message; never waits. A full queue drops it (counted).
    pub fn send(&self, msg: MavMessage) {
        if self.out.try_send((msg, true)).is_err() {
            self.dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }

    /// Write a message into the flight's recording only, never on the wire (the controller's
    /// reference at each step: what a replay needs to re-run the controller, and too much for a
    /// telemetry radio). Kept in order with what is sent. Nothing happens without a recording.
    pub fn record_only(&self, msg: MavMessage) {
        if self.recording && self.out.try_send((msg, false)).is_err() {
            self.dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn tcp_peer_drop_reconnects() {
        use tokio::io::AsyncWriteExt;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let me = MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: 0,
        };
        let mut link = open(&format!("tcpout:{addr}"), me, (1, 1), None, None).await.unwrap();
        let hb = wind_common::framing::encode(
            MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            },
            &crate::link::messages::heartbeat(),
            false,
        );
        // First peer: one heartbeat, then it goes away.
        let (mut s, _) = listener.accept().await.unwrap();
        s.write_all(&hb).await.unwrap();
        drop(s);
        // The link reports the loss, reconnects, and receives from the second peer.
        let (mut s2, _) = tokio::time::timeout(Duration::from_secs(10), listener.accept())
            .await
            .unwrap()
            .unwrap();
        s2.write_all(&hb).await.unwrap();
        let mut seen = Vec::new();
        while seen.iter().filter(|e: &&&str| **e == "message").count() < 2 {
            let ev = tokio::time::timeout(Duration::from_secs(10), link.events.recv())
                .await
                .unwrap()
                .unwrap();
            seen.push(match ev {
                LinkEvent::Message(..) => "message",
                LinkEvent::Lost(_) => "lost",
                LinkEvent::Reconnected => "reconnected",
            });
        }
        assert_eq!(seen, ["message", "lost", "reconnected", "message"]);
    }
}
