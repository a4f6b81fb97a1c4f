//! Claims about the link that need a vehicle which stops sending one message while the rest
//! flows: the relay between the simulator and the companion cuts that message out.
//! - No autopilot HEARTBEAT for `heartbeat_timeout_s` while telemetry still streams: the
//!   companion stops commanding (the stale-state check cannot be what fires), and its own
//!   HEARTBEAT stops with it.
//! - No LOCAL_POSITION_NED ever: ODOMETRY is asked for after 15 s and flown on.

use std::time::{Duration, Instant};
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight::{self, engage::AutopilotKind};
use wind_testkit::relay::{Faults, Relay};

const HEARTBEAT: u32 = 0;
const LOCAL_POSITION_NED: u32 = 32;
const SET_ATTITUDE_TARGET: u32 = 82;
const WIND_COV: u32 = 231;
const ODOMETRY: u32 = 331;
const SET_MESSAGE_INTERVAL: u32 = 511;

struct Relayed {
    relay: Relay,
    sitl: wind_sitl::server::RunningSitl,
    flight: tokio::task::JoinHandle<Result<flight::Flight, String>>,
    _stop: watch::Sender<Option<String>>,
}

async fn fly_through_relay(f: &SimFlight, before_start: impl FnOnce(&Relay)) -> Relayed {
    let listen = free_loopback_addr().unwrap();
    let relay = Relay::start(listen, Faults::default(), 1).await.unwrap();
    before_start(&relay);
    let sitl = start_sim(f, relay.vehicle_side).await.unwrap();
    let (stop, stop_rx) = watch::channel(None);
    let opts = fly_options(f, listen);
    let flight = tokio::spawn(flight::fly(opts, stop_rx));
    Relayed {
        relay,
        sitl,
        flight,
        _stop: stop,
    }
}

/// Frames of `id` the companion has sent so far.
fn sent(relay: &Relay, id: u32) -> u64 {
    relay.to_vehicle().by_id.get(&id).copied().unwrap_or(0)
}

async fn wait_until(timeout: Duration, what: &str, mut pred: impl FnMut() -> bool) -> Instant {
    let deadline = Instant::now() + timeout;
    while !pred() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    Instant::now()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeats_stop_telemetry_flows_the_companion_lets_go_at_the_timeout() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    f.speed = 4.0;
    // Shorter than the default (10 s), so the cut comes well before the mission ends at 4x.
    f.config.link.heartbeat_timeout_s = 5.0;
    let r = fly_through_relay(&f, |_| {}).await;
    // Flying with the observer on (its first WIND_COV), then 1 s more.
    wait_until(Duration::from_secs(60), "WIND_COV", || sent(&r.relay, WIND_COV) > 0).await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let cut_at = Instant::now();
    r.relay.block(HEARTBEAT);
    // Commanding stops when the last HEARTBEAT is `heartbeat_timeout_s` old.
    let timeout = f.config.link.heartbeat_timeout_s;
    let mut last = (sent(&r.relay, SET_ATTITUDE_TARGET), Instant::now());
    while last.1.elapsed() < Duration::from_secs(1) {
        assert!(
            cut_at.elapsed() < Duration::from_secs(8),
            "still commanding 8 s after the cut"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
        let n = sent(&r.relay, SET_ATTITUDE_TARGET);
        if n != last.0 {
            last = (n, Instant::now());
        }
    }
    let stopped_after = (last.1 - cut_at).as_secs_f64();
    let telemetry = r.relay.to_companion().by_id.get(&31).copied().unwrap_or(0);
    println!(
        "stopped commanding {stopped_after:.3} s after the HEARTBEATs were cut; {telemetry} attitude frames relayed"
    );
    // The last HEARTBEAT came up to 1 s (its period) before the cut.
    assert!(
        (timeout - 1.1..=timeout + 0.3).contains(&stopped_after),
        "{stopped_after}"
    );
    // Telemetry kept flowing all along: it is the HEARTBEAT's absence that fired.
    let attitude_before = r.relay.to_companion().by_id[&31];
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert!(r.relay.to_companion().by_id[&31] > attitude_before + 100);
    // The companion's own HEARTBEAT stops too, while it lingers to see whether the link returns.
    let beats = sent(&r.relay, HEARTBEAT);
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert_eq!(
        sent(&r.relay, HEARTBEAT),
        beats,
        "the companion still sends HEARTBEAT when faulted"
    );
    assert_eq!(sent(&r.relay, SET_ATTITUDE_TARGET), last.0, "commanded again");
    let flight = tokio::time::timeout(Duration::from_secs(20), r.flight)
        .await
        .expect("the companion returns after lingering")
        .unwrap()
        .unwrap();
    let why = flight.summary.reason.clone().unwrap_or_default();
    println!("summary: {why}");
    assert!(why.starts_with("link lost"), "{why}");
    assert!(!flight.summary.completed && !flight.summary.link_restored);
    assert!(r.sitl.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_local_position_the_companion_asks_for_odometry_and_flies_on_it() {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    // Not faster: with the other flights of this file beside it, a faster clock turns the
    // host's stalls into delays the vehicle feels (measured 0.010 m alone at speed 10).
    f.speed = 5.0;
    // An autopilot that has no LOCAL_POSITION_NED and sends ODOMETRY only when asked.
    let r = fly_through_relay(&f, |relay| {
        relay.block(LOCAL_POSITION_NED);
        relay.block(ODOMETRY);
    })
    .await;
    // Asked for at a rate (the companion also turns ODOMETRY off at first: -1).
    let asked =
        |id: u32| move |c: &(Instant, u32, f32, f32)| c.1 == SET_MESSAGE_INTERVAL && c.2 as u32 == id && c.3 > 0.0;
    let first = wait_until(Duration::from_secs(30), "the stream requests", || {
        r.relay.commands().iter().any(asked(LOCAL_POSITION_NED))
    })
    .await;
    let odometry_at = wait_until(Duration::from_secs(30), "the ODOMETRY request", || {
        r.relay.commands().iter().any(asked(ODOMETRY))
    })
    .await;
    let after = (odometry_at - first).as_secs_f64();
    println!("ODOMETRY asked for {after:.2} s after the first stream request");
    assert!((14.5..=16.5).contains(&after), "{after}");
    r.relay.unblock(ODOMETRY);
    let flight = tokio::time::timeout(Duration::from_secs(60), r.flight)
        .await
        .expect("the flight ends")
        .unwrap()
        .unwrap();
    let s = &flight.summary;
    println!("{}", serde_json::to_string(s).unwrap());
    assert!(s.completed, "{s:?}");
    assert_eq!(r.relay.to_companion().by_id.get(&LOCAL_POSITION_NED), None);
    assert!(r.relay.blocked_frames() > 100);
    // On ODOMETRY alone it tracks as on LOCAL_POSITION_NED (measured 0.009 m in 3 m/s).
    assert!(s.rmse_m.unwrap() < 0.03, "{s:?}");
    assert!(
        s.telemetry_hz.get("ODOMETRY").is_some_and(|hz| *hz > 20.0),
        "{:?}",
        s.telemetry_hz
    );
    assert!(r.sitl.stop().await.crash.is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stray_datagram_does_not_turn_the_command_stream_towards_its_sender() {
    use wind_common::framing::encode;
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    f.speed = 4.0;
    let listen = free_loopback_addr().unwrap();
    let sitl = start_sim(&f, listen).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let flight = tokio::spawn(flight::fly(fly_options(&f, listen), stop_rx));
    tokio::time::sleep(Duration::from_secs(6)).await;
    // A stranger on the same host sends datagrams to the companion's port twice a second for
    // 3 s (a mis-set ground station, a spoofer): a HEARTBEAT with the autopilot's own system id
    // and mode 0, then position samples far away. (Three such HEARTBEATs within 5 s would be a
    // second vehicle on the system id: `duplicate_vehicle.rs`.)
    let stranger = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let hb = mavlink::dialects::ardupilotmega::MavMessage::HEARTBEAT(Default::default());
    let h = mavlink::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut got = 0usize;
    let mut buf = vec![0u8; 2048];
    let far = mavlink::dialects::ardupilotmega::MavMessage::LOCAL_POSITION_NED(
        mavlink::dialects::ardupilotmega::LOCAL_POSITION_NED_DATA {
            time_boot_ms: 4_000_000_000,
            x: 50.0,
            ..Default::default()
        },
    );
    for k in 0..6 {
        let m = if k == 0 { &hb } else { &far };
        stranger.send_to(&encode(h, m, false), listen).await.unwrap();
        let until = Instant::now() + Duration::from_millis(500);
        while let Ok(Ok((n, _))) = tokio::time::timeout(
            until.saturating_duration_since(Instant::now()),
            stranger.recv_from(&mut buf),
        )
        .await
        {
            got += usize::from(n > 0);
        }
    }
    let flight = tokio::time::timeout(Duration::from_secs(60), flight)
        .await
        .expect("the flight ends")
        .unwrap()
        .unwrap();
    let s = &flight.summary;
    println!(
        "the stranger got {got} datagrams; {} of its datagrams dropped; {}",
        s.foreign_datagrams,
        serde_json::to_string(s).unwrap()
    );
    assert_eq!(got, 0, "the companion answered the stranger");
    assert_eq!(s.foreign_datagrams, 6);
    assert!(s.completed, "{s:?}");
    assert!(sitl.stop().await.crash.is_none());
}
