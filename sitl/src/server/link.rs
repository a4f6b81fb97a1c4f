//! Link endpoints of the simulator (UDP, TCP, serial, pseudo-terminal) as byte pipes.
//! Each link task turns bytes into raw MAVLink frames for the vehicle loop and writes the frames
//! the loop hands it. A link never blocks the loop: its outgoing queue drops when full.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavlinkReader, MAVLinkMessageRaw};
use std::net::SocketAddr;
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{broadcast, mpsc};

/// Where a link goes, parsed from `--link URL`.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkSpec {
    /// Send to a fixed address; answer whoever talks to us.
    UdpOut(SocketAddr),
    /// Listen; answer the last sender.
    UdpIn(SocketAddr),
    TcpIn(SocketAddr),
    TcpOut(SocketAddr),
    Serial {
        path: String,
        baud: u32,
    },
    /// A new pseudo-terminal pair; the slave's path is printed.
    Pty,
}

/// A link URL that could not be understood.
#[derive(Debug, thiserror::Error)]
#[error("--link `{url}`: {msg}")]
pub struct LinkSpecError {
    pub url: String,
    pub msg: String,
}

impl LinkSpec {
    pub fn parse(url: &str) -> Result<Self, LinkSpecError> {
        let err = |msg: &str| LinkSpecError {
            url: url.to_string(),
            msg: msg.to_string(),
        };
        let (kind, rest) = url
            .split_once(':')
            .ok_or_else(|| err("expected KIND:ADDRESS (udpin, udpout, tcpin, tcpout, serial)"))?;
        let addr = || -> Result<SocketAddr, LinkSpecError> {
            let a = if rest.starts_with(':') {
                format!("0.0.0.0{rest}")
            } else {
                rest.to_string()
            };
            a.parse()
                .map_err(|_| err("expected HOST:PORT with a numeric IPv4/IPv6 host"))
        };
        match kind {
            "udpout" | "udp" => Ok(LinkSpec::UdpOut(addr()?)),
            "udpin" => Ok(LinkSpec::UdpIn(addr()?)),
            "tcpin" => Ok(LinkSpec::TcpIn(addr()?)),
            "tcpout" | "tcp" => Ok(LinkSpec::TcpOut(addr()?)),
            "serial" if rest == "pty" => Ok(LinkSpec::Pty),
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| err("expected serial:PATH:BAUD or serial:pty"))?;
                let baud: u32 = baud.parse().map_err(|_| err("BAUD must be a whole number"))?;
                if path.is_empty() || baud == 0 {
                    return Err(err("expected serial:PATH:BAUD"));
                }
                Ok(LinkSpec::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
            _ => Err(err("unknown kind (udpin, udpout, tcpin, tcpout, serial)")),
        }
    }
}

/// A frame to send, and the links it goes to (bit `i` for link `i`).
pub struct Outgoing {
    pub bytes: Vec<u8>,
    pub to: super::router::LinkMask,
}

impl Outgoing {
    fn for_link(&self, id: usize) -> bool {
        id < 64 && self.to & (1 << id) != 0
    }
}

/// A frame that arrived on a link.
pub struct Incoming {
    pub link: usize,
    pub raw: MAVLinkMessageRaw,
}

/// What a started link reports back.
#[derive(Debug, Clone)]
pub struct LinkInfo {
    pub spec: LinkSpec,
    /// Bound local address (UDP/TCP), or the pty slave path.
    pub local: String,
}

/// Start a link's tasks. Outgoing frames arrive on `out`; incoming ones go to `inc`.
pub async fn start(
    id: usize,
    spec: LinkSpec,
    inc: mpsc::Sender<Incoming>,
    out: broadcast::Receiver<std::sync::Arc<Outgoing>>,
) -> std::io::Result<LinkInfo> {
    match &spec {
        LinkSpec::UdpOut(target) => {
            let bind: SocketAddr = if target.is_ipv4() {
                "0.0.0.0:0".parse().expect("addr")
            } else {
                "[::]:0".parse().expect("addr")
            };
            let sock = UdpSocket::bind(bind).await?;
            let local = sock.local_addr()?.to_string();
            tokio::spawn(udp_link(id, sock, Some(*target), inc, out));
            Ok(LinkInfo { spec, local })
        }
        LinkSpec::UdpIn(addr) => {
            let sock = UdpSocket::bind(addr).await?;
            let local = sock.local_addr()?.to_string();
            tokio::spawn(udp_link(id, sock, None, inc, out));
            Ok(LinkInfo { spec, local })
        }
        LinkSpec::TcpIn(addr) => {
            let listener = TcpListener::bind(addr).await?;
            let local = listener.local_addr()?.to_string();
            tokio::spawn(async move {
                // One client at a time; a new one replaces the old.
                loop {
                    let Ok((stream, _)) = listener.accept().await else {
                        continue;
                    };
                    let _ = stream.set_nodelay(true);
                    let (r, w) = stream.into_split();
                    stream_link(id, r, w, inc.clone(), out.resubscribe()).await;
                }
            });
            Ok(LinkInfo { spec, local })
        }
        LinkSpec::TcpOut(addr) => {
            let addr = *addr;
            tokio::spawn(async move {
                let mut backoff = std::time::Duration::from_millis(100);
                loop {
                    if let Ok(stream) = TcpStream::connect(addr).await {
                        backoff = std::time::Duration::from_millis(100);
                        let _ = stream.set_nodelay(true);
                        let (r, w) = stream.into_split();
                        stream_link(id, r, w, inc.clone(), out.resubscribe()).await;
                    }
                    tokio::time::sleep(backoff).await;
                    backoff = (backoff * 2).min(std::time::Duration::from_secs(2));
                }
            });
            Ok(LinkInfo {
                local: addr.to_string(),
                spec,
            })
        }
        LinkSpec::Serial { path, baud } => {
            let port =
                tokio_serial::SerialStream::open(&tokio_serial::new(path, *baud)).map_err(std::io::Error::other)?;
            let (r, w) = tokio::io::split(port);
            tokio::spawn(stream_link(id, r, w, inc, out));
            Ok(LinkInfo {
                local: path.clone(),
                spec,
            })
        }
        LinkSpec::Pty => {
            use tokio_serial::SerialPort;
            let (master, slave) = tokio_serial::SerialStream::pair().map_err(std::io::Error::other)?;
            let local = slave.name().unwrap_or_default();
            let (r, w) = tokio::io::split(master);
            tokio::spawn(async move {
                let _keep_open = slave;
                stream_link(id, r, w, inc, out).await;
            });
            Ok(LinkInfo { spec, local })
        }
    }
}

pub use wind_common::framing::{decode, encode, encode_signed, frames_in};

async fn udp_link(
    id: usize,
    sock: UdpSocket,
    mut peer: Option<SocketAddr>,
    inc: mpsc::Sender<Incoming>,
    mut out: broadcast::Receiver<std::sync::Arc<Outgoing>>,
) {
    let mut buf = vec![0u8; 65_536];
    loop {
        tokio::select! {
            // Ready branches in a fixed order: the same inputs take the same path (lockstep flights).
            biased;
            r = sock.recv_from(&mut buf) => {
                let Ok((n, from)) = r else { continue };
                peer = Some(from);
                for raw in frames_in(&buf[..n]) {
                    if inc.try_send(Incoming { link: id, raw }).is_err() {
                        break;
                    }
                }
            }
            f = out.recv() => match f {
                Ok(frame) => if let (Some(p), true) = (peer, frame.for_link(id)) {
                    let _ = sock.send_to(&frame.bytes, p).await;
                },
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            },
        }
    }
}

async fn stream_link<R, W>(
    id: usize,
    r: R,
    mut w: W,
    inc: mpsc::Sender<Incoming>,
    mut out: broadcast::Receiver<std::sync::Arc<Outgoing>>,
) where
    R: AsyncRead + Unpin + Send + 'static,
    W: AsyncWrite + Unpin + Send,
{
    let reader = tokio::spawn(async move {
        let mut reader = AsyncMavlinkReader::new(r);
        loop {
            match reader.read_any_raw_message::<MavMessage>().await {
                Ok(raw) => {
                    let _ = inc.try_send(Incoming { link: id, raw });
                }
                Err(mavlink::error::MessageReadError::Io(e)) => {
                    use std::io::ErrorKind::*;
                    // A serial or pty read that would block, was interrupted or timed out is not
                    // the peer going away: read on (after a breath) rather than silence the link.
                    if !matches!(e.kind(), InvalidData | WouldBlock | Interrupted | TimedOut) {
                        return;
                    }
                    tokio::time::sleep(std::time::Duration::from_millis(1)).await;
                }
                Err(_) => {}
            }
        }
    });
    loop {
        tokio::select! {
            // Ready branches in a fixed order: the same inputs take the same path (lockstep flights).
            biased;
            f = out.recv() => match f {
                // A failed write loses that frame only (as a serial line would): a pty can refuse
                // writes for a moment while its other end is opened or reconfigured. The link ends
                // when its reader does (the peer went away).
                Ok(frame) => if frame.for_link(id) && w.write_all(&frame.bytes).await.is_err() {
                    tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                },
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => break,
            },
            _ = tokio::time::sleep(std::time::Duration::from_millis(200)) => {
                if reader.is_finished() { break }
            }
        }
    }
    reader.abort();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_link_urls() {
        assert_eq!(
            LinkSpec::parse("udpout:127.0.0.1:14540").unwrap(),
            LinkSpec::UdpOut("127.0.0.1:14540".parse().unwrap())
        );
        assert_eq!(
            LinkSpec::parse("udpin::14550").unwrap(),
            LinkSpec::UdpIn("0.0.0.0:14550".parse().unwrap())
        );
        assert_eq!(
            LinkSpec::parse("serial:/dev/ttyUSB0:921600").unwrap(),
            LinkSpec::Serial {
                path: "/dev/ttyUSB0".into(),
                baud: 921600
            }
        );
        assert_eq!(LinkSpec::parse("serial:pty").unwrap(), LinkSpec::Pty);
        for bad in [
            "udpout:localhost",
            "carrier:1.2.3.4:5",
            "serial:/dev/x:fast",
            "tcpin:1.2.3.4",
        ] {
            let e = LinkSpec::parse(bad).unwrap_err().to_string();
            assert!(e.starts_with("--link"), "{e}");
        }
    }
}
