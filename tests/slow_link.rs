//! A flight over a telemetry radio's bandwidth: a loopback relay between the simulator and the
//! companion that carries 5760 B/s each way (57600 baud, 8N1) with a 4 kB buffer, and drops
//! what does not fit, as a SiK radio does. The companion is told the link's capacity in its
//! config (a radio behind a UDP bridge) and must pick rates that fit, then fly the mission.
//! Real time (the simulator at speed 1): the radio's bandwidth is per wall second.

mod common;

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use wind_driver::cmd::demo::{SimFlight, free_loopback_addr, start_sim};
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::mission::{Mission, Waypoint};

const BYTES_PER_S: f64 = 5760.0;
const BUFFER_BYTES: usize = 4096;

#[derive(Default)]
struct Counts {
    sent: AtomicU64,
    dropped: AtomicU64,
}

/// One direction of the radio: datagrams from `from` are queued (up to the buffer) and leave
/// through `out` toward `to()` at the radio's byte rate.
fn radio(
    from: Arc<UdpSocket>,
    out: Arc<UdpSocket>,
    to: Arc<Mutex<Option<SocketAddr>>>,
    peer: Arc<Mutex<Option<SocketAddr>>>,
    counts: Arc<Counts>,
) {
    let queue: Arc<Mutex<(VecDeque<Vec<u8>>, usize)>> = Default::default();
    let q = queue.clone();
    let c = counts.clone();
    tokio::spawn(async move {
        let mut buf = vec![0u8; 65536];
        while let Ok((n, src)) = from.recv_from(&mut buf).await {
            *peer.lock().unwrap() = Some(src);
            let mut q = q.lock().unwrap();
            if q.1 + n > BUFFER_BYTES {
                c.dropped.fetch_add(n as u64, Ordering::Relaxed);
                continue;
            }
            q.1 += n;
            q.0.push_back(buf[..n].to_vec());
        }
    });
    tokio::spawn(async move {
        let mut next = Instant::now();
        loop {
            let item = {
                let mut q = queue.lock().unwrap();
                let d = q.0.pop_front();
                if let Some(d) = &d {
                    q.1 -= d.len();
                }
                d
            };
            let Some(d) = item else {
                tokio::time::sleep(Duration::from_millis(1)).await;
                next = next.max(Instant::now());
                continue;
            };
            next += Duration::from_secs_f64(d.len() as f64 / BYTES_PER_S);
            tokio::time::sleep_until(next.into()).await;
            let dest = *to.lock().unwrap();
            if let Some(dest) = dest {
                let _ = out.send_to(&d, dest).await;
                counts.sent.fetch_add(d.len() as u64, Ordering::Relaxed);
            }
        }
    });
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flies_over_a_57600_baud_radio() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    f.speed = 1.0;
    f.mission = Mission {
        hover_s: 3.0,
        waypoints: vec![Waypoint {
            north_m: 3.0,
            east_m: 0.0,
            alt_m: 2.0,
            hold_s: 1.0,
        }],
        ..Mission::default_mission()
    };
    f.config.link.link_bytes_per_s = Some(BYTES_PER_S);
    let (sim_side, companion) = (free_loopback_addr().unwrap(), free_loopback_addr().unwrap());
    // sim -> a (down) -> b -> companion; companion -> b (up) -> a -> sim
    let a = Arc::new(UdpSocket::bind(sim_side).await.unwrap());
    let b = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let (sim_addr, comp_addr) = (Arc::new(Mutex::new(None)), Arc::new(Mutex::new(Some(companion))));
    let (down, up) = (Arc::new(Counts::default()), Arc::new(Counts::default()));
    radio(a.clone(), b.clone(), comp_addr.clone(), sim_addr.clone(), down.clone());
    radio(b, a, sim_addr, Arc::new(Mutex::new(None)), up.clone());
    let sitl = start_sim(&f, sim_side).await.unwrap();
    let t0 = Instant::now();
    let flight = common::fly_to_the_end(&f, companion, 120).await;
    let wall = t0.elapsed().as_secs_f64();
    let sim = sitl.stop().await;
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    let (down_b, up_b) = (
        down.sent.load(Ordering::Relaxed) as f64,
        up.sent.load(Ordering::Relaxed) as f64,
    );
    println!(
        "radio: down {:.0} B/s ({:.0} B dropped), up {:.0} B/s ({:.0} B dropped) over {wall:.1} s",
        down_b / wall,
        down.dropped.load(Ordering::Relaxed),
        up_b / wall,
        up.dropped.load(Ordering::Relaxed)
    );
    assert!(sim.crash.is_none(), "{sim:?}");
    assert!(s.completed, "{s:?}");
    assert!(
        (35.0..=45.0).contains(&s.attitude_rate_requested_hz),
        "{}",
        s.attitude_rate_requested_hz
    );
    let att = s.telemetry_hz.get("ATTITUDE_QUATERNION").copied().unwrap_or(0.0);
    assert!(
        att >= 0.9 * s.attitude_rate_requested_hz,
        "attitude arrived at {att} Hz"
    );
    assert!(!s.telemetry_hz.contains_key("ODOMETRY"), "ODOMETRY was turned off");
    assert_eq!(s.rejected.stale, 0, "{:?}", s.rejected);
    assert!(s.rmse_m.unwrap() <= 0.05, "rmse {:?}", s.rmse_m);
}
