//! The companion on a bad link: a 2 s cut mid-flight, spoofed and NaN telemetry, and a flight
//! over a serial pseudo-terminal.

mod common;

use mavlink::MavHeader;
use mavlink::dialects::ardupilotmega::{self as apm, MavMessage};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::sync::watch;
use wind_common::framing::{decode, encode, frames_in};
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight;
use wind_driver::flight::engage::AutopilotKind;

#[derive(Default)]
struct Seen {
    /// (time, message id) of every frame the companion sent.
    from_companion: Vec<(Instant, u32, Option<apm::MavCmd>)>,
    /// (time, custom_mode, armed) of the vehicle's heartbeats.
    heartbeats: Vec<(Instant, u32, bool)>,
}

/// A UDP relay between the simulator and the companion that can cut the link and inject frames.
struct Proxy {
    cut: Arc<AtomicBool>,
    /// The simulator's last sequence number: frames injected as the vehicle continue it, so
    /// they read as the vehicle's own bad data, not as a second sender (which the companion
    /// refuses; see tests/duplicate_vehicle.rs).
    last_seq: Arc<std::sync::atomic::AtomicU8>,
    seen: Arc<Mutex<Seen>>,
    to_companion: Arc<UdpSocket>,
    companion: SocketAddr,
}

impl Proxy {
    async fn start(sim_side: SocketAddr, companion: SocketAddr) -> Proxy {
        let a = Arc::new(UdpSocket::bind(sim_side).await.unwrap());
        let b = Arc::new(UdpSocket::bind("127.0.0.1:0").await.unwrap());
        let cut = Arc::new(AtomicBool::new(false));
        let last_seq = Arc::new(std::sync::atomic::AtomicU8::new(0));
        let seen = Arc::new(Mutex::new(Seen::default()));
        let sim_addr = Arc::new(Mutex::new(None::<SocketAddr>));
        {
            let (a, b, cut, seen, sim_addr) = (a.clone(), b.clone(), cut.clone(), seen.clone(), sim_addr.clone());
            let last_seq = last_seq.clone();
            tokio::spawn(async move {
                let mut buf = vec![0u8; 65536];
                while let Ok((n, from)) = a.recv_from(&mut buf).await {
                    *sim_addr.lock().unwrap() = Some(from);
                    for raw in frames_in(&buf[..n]) {
                        last_seq.store(raw.sequence(), Ordering::SeqCst);
                        if let Some((_, MavMessage::HEARTBEAT(h))) = decode(&raw) {
                            let armed = h.base_mode.contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                            seen.lock()
                                .unwrap()
                                .heartbeats
                                .push((Instant::now(), h.custom_mode, armed));
                        }
                    }
                    if !cut.load(Ordering::SeqCst) {
                        let _ = b.send_to(&buf[..n], companion).await;
                    }
                }
            });
        }
        {
            let (a, b, cut, seen) = (a.clone(), b.clone(), cut.clone(), seen.clone());
            tokio::spawn(async move {
                let mut buf = vec![0u8; 65536];
                while let Ok((n, _)) = b.recv_from(&mut buf).await {
                    for raw in frames_in(&buf[..n]) {
                        let cmd = match decode(&raw) {
                            Some((_, MavMessage::COMMAND_LONG(c))) => Some(c.command),
                            _ => None,
                        };
                        seen.lock()
                            .unwrap()
                            .from_companion
                            .push((Instant::now(), raw.message_id(), cmd));
                    }
                    let to = *sim_addr.lock().unwrap();
                    if let (false, Some(to)) = (cut.load(Ordering::SeqCst), to) {
                        let _ = a.send_to(&buf[..n], to).await;
                    }
                }
            });
        }
        Proxy {
            cut,
            last_seq,
            seen,
            to_companion: b,
            companion,
        }
    }

    async fn inject(&self, mut h: MavHeader, m: &MavMessage) {
        if h.system_id == 1 {
            h.sequence = self.last_seq.load(Ordering::SeqCst).wrapping_add(1);
        }
        let _ = self.to_companion.send_to(&encode(h, m, false), self.companion).await;
    }
}

const OFFBOARD: u32 = 6 << 16;
/// AUTO.RTL: PX4's offboard-loss action without RC (its default, Position, needs sticks).
const RTL: u32 = (4 << 16) | (5 << 24);

/// A flight through the proxy that has flown 4 s in offboard (takeoff done): the proxy, the
/// simulator, the companion's task and its stop sender.
async fn engaged_through_proxy() -> (
    Proxy,
    wind_sitl::server::RunningSitl,
    tokio::task::JoinHandle<Result<flight::Flight, String>>,
    watch::Sender<Option<String>>,
) {
    let mut f = SimFlight::new(AutopilotKind::Px4, "const:0,3,0");
    f.speed = 4.0;
    let (sim_side, companion_side) = (free_loopback_addr().unwrap(), free_loopback_addr().unwrap());
    let proxy = Proxy::start(sim_side, companion_side).await;
    let sitl = start_sim(&f, sim_side).await.unwrap();
    let (stop, stop_rx) = watch::channel(None);
    let flight = tokio::spawn(flight::fly(fly_options(&f, companion_side), stop_rx));
    let deadline = Instant::now() + Duration::from_secs(60);
    let engaged_at = loop {
        assert!(Instant::now() < deadline, "never engaged");
        let hb = proxy
            .seen
            .lock()
            .unwrap()
            .heartbeats
            .iter()
            .find(|h| h.1 == OFFBOARD && h.2)
            .map(|h| h.0);
        if let Some(t) = hb {
            break t;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    tokio::time::sleep((engaged_at + Duration::from_secs(4)).saturating_duration_since(Instant::now())).await;
    (proxy, sitl, flight, stop)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn link_cut_mid_flight_stops_commanding_and_the_autopilot_takes_over() {
    let (proxy, sitl, flight, _stop) = engaged_through_proxy().await;
    let cut_at = Instant::now();
    proxy.cut.store(true, Ordering::SeqCst);
    tokio::time::sleep(Duration::from_secs(2)).await;
    let restored_at = Instant::now();
    proxy.cut.store(false, Ordering::SeqCst);
    let flight = tokio::time::timeout(Duration::from_secs(30), flight)
        .await
        .expect("companion returns")
        .unwrap()
        .unwrap();
    println!(
        "companion returned {:.3} s after the restore",
        restored_at.elapsed().as_secs_f64()
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    let sim = sitl.stop().await;
    let seen = proxy.seen.lock().unwrap();
    let last_setpoint = seen
        .from_companion
        .iter()
        .filter(|(t, id, _)| *id == 82 && *t >= cut_at)
        .map(|(t, _, _)| *t)
        .max();
    let stopped_after = last_setpoint.map_or(Duration::ZERO, |t| t - cut_at);
    println!(
        "companion stopped commanding {:.3} s after the cut; summary {:?}",
        stopped_after.as_secs_f64(),
        flight.summary
    );
    assert!(
        stopped_after <= Duration::from_millis(500),
        "commanded {stopped_after:?} into the cut"
    );
    assert!(
        !seen
            .from_companion
            .iter()
            .any(|(t, id, _)| *id == 82 && *t >= restored_at),
        "re-engaged by itself"
    );
    let rerequested = seen
        .from_companion
        .iter()
        .any(|(t, _, c)| *t >= restored_at && *c == Some(apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL));
    assert!(rerequested, "streams not requested again after the link came back");
    assert!(
        flight.summary.link_restored && !flight.summary.completed,
        "{:?}",
        flight.summary
    );
    let last_hb = seen.heartbeats.last().unwrap();
    assert_eq!(last_hb.1, RTL, "the autopilot's failsafe returns it");
    assert!(sim.crash.is_none(), "{sim:?}");
}

/// A Ctrl-C while the companion waits, silent, for a lost link to come back keeps the reason
/// of the failsafe: the stop is added to it, never put in its place.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stop_during_the_failsafe_wait_keeps_the_failsafe_as_the_reason() {
    let (proxy, sitl, flight, stop) = engaged_through_proxy().await;
    proxy.cut.store(true, Ordering::SeqCst);
    tokio::time::sleep(Duration::from_secs(3)).await;
    stop.send(Some("SIGINT".into())).unwrap();
    let flight = tokio::time::timeout(Duration::from_secs(10), flight)
        .await
        .expect("the stop ends the wait")
        .unwrap()
        .unwrap();
    let _ = sitl.stop().await;
    let why = flight.summary.reason.clone().unwrap_or_default();
    println!("{why}");
    assert!(why.starts_with("state stale") || why.starts_with("link lost"), "{why}");
    assert!(
        why.contains("then stopped by SIGINT while waiting for the link"),
        "{why}"
    );
    assert!(!why.contains("had not taken control"), "{why}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spoofed_and_nan_telemetry_change_nothing() {
    let _ = tracing_subscriber::fmt().with_test_writer().try_init();
    let f = SimFlight::new(AutopilotKind::Px4, "calm");
    let (sim_side, companion_side) = (free_loopback_addr().unwrap(), free_loopback_addr().unwrap());
    let proxy = Arc::new(Proxy::start(sim_side, companion_side).await);
    let sitl = start_sim(&f, sim_side).await.unwrap();
    let (_stop, stop_rx) = watch::channel(None);
    let flight = tokio::spawn(flight::fly(fly_options(&f, companion_side), stop_rx));
    // Inject once the companion flies on real telemetry (a forged first sample would be believed).
    let deadline = Instant::now() + Duration::from_secs(60);
    while !proxy
        .seen
        .lock()
        .unwrap()
        .heartbeats
        .iter()
        .any(|h| h.1 == OFFBOARD && h.2)
    {
        assert!(Instant::now() < deadline, "never engaged");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let spoofer = {
        let proxy = proxy.clone();
        tokio::spawn(async move {
            let vehicle = MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            };
            let intruder = MavHeader {
                system_id: 42,
                component_id: 1,
                sequence: 0,
            };
            let far = MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
                time_boot_ms: u32::MAX,
                x: 50.0,
                y: -50.0,
                z: -30.0,
                vx: 9.0,
                vy: 0.0,
                vz: 0.0,
            });
            let nan_pos = MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
                time_boot_ms: u32::MAX,
                x: f32::NAN,
                y: 0.0,
                z: 0.0,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
            });
            let nan_att = MavMessage::ATTITUDE_QUATERNION(apm::ATTITUDE_QUATERNION_DATA {
                time_boot_ms: u32::MAX,
                q1: f32::NAN,
                q2: 0.0,
                q3: 0.0,
                q4: 0.0,
                rollspeed: 0.0,
                pitchspeed: 0.0,
                yawspeed: 0.0,
                repr_offset_q: [0.0; 4],
            });
            let stale = MavMessage::LOCAL_POSITION_NED(apm::LOCAL_POSITION_NED_DATA {
                time_boot_ms: 1,
                x: 5.0,
                y: 5.0,
                z: -5.0,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
            });
            for _ in 0..3000 {
                proxy.inject(intruder, &far).await;
                proxy.inject(vehicle, &nan_pos).await;
                proxy.inject(vehicle, &nan_att).await;
                proxy.inject(vehicle, &stale).await;
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
    };
    let flight = tokio::time::timeout(Duration::from_secs(60), flight)
        .await
        .expect("companion returns")
        .unwrap()
        .unwrap();
    spoofer.abort();
    let sim = sitl.stop().await;
    let s = flight.summary;
    println!("{s:?}");
    assert!(s.completed && sim.crash.is_none(), "{s:?}");
    assert!(s.rmse_m.unwrap() <= 0.05, "rmse {}", s.rmse_m.unwrap());
    assert!(
        s.foreign_messages > 100 && s.rejected.non_finite > 100 && s.rejected.out_of_order > 100,
        "{s:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flies_over_a_serial_pseudo_terminal() {
    use wind_sitl::server::link::LinkSpec;
    use wind_sitl::server::{self, ServerConfig};
    use wind_sitl::vehicle::{SimConfig, SimVehicle};
    let vehicle = SimVehicle::new(SimConfig::new(wind_sitl::autopilot::Personality::Px4));
    let cfg = ServerConfig {
        links: vec![LinkSpec::Pty],
        speed: 10.0,
        record: None,
        duration_s: None,
        ..Default::default()
    };
    let sitl = server::start(vehicle, cfg).await.unwrap();
    let path = sitl.links[0].local.clone();
    let mut opts = fly_options(
        &SimFlight::new(AutopilotKind::Px4, "calm"),
        "127.0.0.1:9".parse().unwrap(),
    );
    opts.connect = format!("serial:{path}:921600");
    let (stop, stop_rx) = watch::channel(None);
    let mut fly = tokio::spawn(flight::fly(opts, stop_rx));
    let Ok(flight) = tokio::time::timeout(Duration::from_secs(60), &mut fly).await else {
        // Say where it stood: the companion's phase and counts, and the simulator's frames.
        let _ = stop.send(Some("the test timed out".into()));
        let f = fly.await.unwrap().unwrap();
        let sim = sitl.stop().await;
        panic!(
            "no end after 60 s over {path}: companion {:?}; simulator {sim:?}",
            f.summary
        );
    };
    let flight = flight.unwrap().unwrap();
    let sim = sitl.stop().await;
    println!("{:?}", flight.summary);
    assert!(flight.summary.completed && sim.crash.is_none(), "{:?}", flight.summary);
    assert!(
        flight.summary.rmse_m.unwrap() <= 0.05,
        "rmse {}",
        flight.summary.rmse_m.unwrap()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_streams_are_asked_for_once_and_odometry_never() {
    let mut f = SimFlight::new(AutopilotKind::ArduPilot, "calm");
    f.speed = 10.0;
    f.mission.hover_s = 1.0;
    let (sim_side, companion_side) = (free_loopback_addr().unwrap(), free_loopback_addr().unwrap());
    let proxy = Proxy::start(sim_side, companion_side).await;
    let sitl = start_sim(&f, sim_side).await.unwrap();
    let flight = common::fly_to_the_end(&f, companion_side, 60).await;
    let _ = sitl.stop().await;
    let s = &flight.summary;
    assert!(s.completed, "{s:?}");
    let asked = proxy
        .seen
        .lock()
        .unwrap()
        .from_companion
        .iter()
        .filter(|c| c.2 == Some(apm::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL))
        .count();
    println!("SET_MESSAGE_INTERVAL sent {asked} times; received {:?}", s.telemetry_hz);
    assert_eq!(
        asked, 8,
        "ATTITUDE_QUATERNION, LOCAL_POSITION_NED, EXTENDED_SYS_STATE and EKF_STATUS_REPORT on, \
         ATTITUDE, GLOBAL_POSITION_INT, HIGHRES_IMU and ATTITUDE_TARGET off, once each; nothing \
         about ODOMETRY, which ArduCopter does not have"
    );
    assert!(!s.telemetry_hz.contains_key("ODOMETRY"));
    assert!(s.telemetry_hz["ATTITUDE_QUATERNION"] > 95.0 && s.telemetry_hz["LOCAL_POSITION_NED"] > 45.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_autopilot_under_another_system_id_is_named_in_the_reason() {
    use wind_sitl::server::link::LinkSpec;
    use wind_sitl::server::{self, ServerConfig};
    use wind_sitl::vehicle::{SimConfig, SimVehicle};
    // A PX4 SITL instance 3 is system 4; the companion's config says 1.
    let mut sim_cfg = SimConfig::new(wind_sitl::autopilot::Personality::Px4);
    sim_cfg.autopilot.system_id = 4;
    let addr = free_loopback_addr().unwrap();
    let cfg = ServerConfig {
        links: vec![LinkSpec::UdpOut(addr)],
        speed: 5.0,
        ..Default::default()
    };
    let sitl = server::start(SimVehicle::new(sim_cfg), cfg).await.unwrap();
    let mut opts = fly_options(&SimFlight::new(AutopilotKind::Px4, "calm"), addr);
    opts.heartbeat_wait_s = 2.0;
    let (_stop, stop_rx) = watch::channel(None);
    let flight = flight::fly(opts, stop_rx).await.unwrap();
    sitl.stop().await;
    let why = flight.summary.reason.unwrap_or_default();
    println!("{why}");
    assert!(!flight.summary.completed && flight.summary.commands_sent == 0);
    assert!(
        why.contains("an autopilot answers as system 4 (component 1)") && why.contains("fly --target-system 4"),
        "{why}"
    );
}
