//! MAVLink 2 signing end to end: the companion and the bundled simulator over loopback UDP, both
//! with the key, one without, or with different keys.

use std::time::Duration;
use tokio::sync::watch;
use wind_driver::cmd::demo::{SimFlight, fly_options, free_loopback_addr, start_sim};
use wind_driver::flight;
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::link::signing::SigningKey;

const KEY: &str = "5f0e3c2a9b8d7e6f1a2b3c4d5e6f708192a3b4c5d6e7f8091a2b3c4d5e6f7081";
const OTHER: &str = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

fn flight_with(key: Option<&str>) -> SimFlight {
    let mut f = SimFlight::new(AutopilotKind::Px4, "r15:6");
    f.config.link.signing_key = key.map(|k| SigningKey::parse(k).unwrap());
    f
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_signed_flight_completes_and_nothing_is_refused() {
    let f = flight_with(Some(KEY));
    let (flight, sim) = wind_driver::cmd::demo::fly_simulated(&f).await.unwrap();
    let s = &flight.summary;
    assert!(s.completed, "{:?}", s.reason);
    assert!(s.rmse_m.unwrap() < 0.1, "rmse {:?}", s.rmse_m);
    // The simulator signs everything: the companion refused none of its frames, and it
    // refused none of the companion's.
    let refused = s.signing.clone().expect("a signed link reports its refusals");
    assert_eq!((refused.unsigned, refused.bad_signature, refused.replayed), (0, 0, 0));
    assert!(s.messages_received > 1000, "{}", s.messages_received);
    let r = sim.signing_rejected;
    assert_eq!((r.unsigned, r.bad_signature, r.replayed), (0, 0, 0), "{r:?}");
    assert!(s.commands_sent > 1000);
}

/// Different keys, or an unsigned companion: nothing the companion sends is obeyed, nothing the
/// vehicle sends is believed; the companion says why in one line and flies nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_key_or_no_key_flies_nothing() {
    for companion_key in [Some(OTHER), None] {
        let vehicle = flight_with(Some(KEY));
        let companion = flight_with(companion_key);
        let addr = free_loopback_addr().unwrap();
        let sitl = start_sim(&vehicle, addr).await.unwrap();
        let mut opts = fly_options(&companion, addr);
        opts.heartbeat_wait_s = 3.0;
        let (_stop, stop_rx) = watch::channel(None);
        let flight = tokio::time::timeout(Duration::from_secs(30), flight::fly(opts, stop_rx))
            .await
            .unwrap()
            .unwrap();
        let sim = sitl.stop().await;
        let s = &flight.summary;
        assert!(!s.completed);
        assert_eq!(s.commands_sent, 0, "{companion_key:?}");
        let r = sim.signing_rejected;
        match companion_key {
            Some(_) => {
                // The simulator's frames all fail the companion's check. On udpin the companion
                // answers only an address it has heard, so it never sends a frame.
                let reason = s.reason.clone().unwrap_or_default();
                assert!(
                    reason.contains("failed signing") && reason.contains("signing_key_file"),
                    "{reason}"
                );
                let c = s.signing.clone().unwrap();
                assert!(c.bad_signature > 50 && c.unsigned == 0, "{c:?}");
                assert_eq!(sim.frames_received, 0, "{r:?}");
            }
            None => {
                // Unsigned, the companion reads the vehicle (its frames are signed but a link
                // without a key does not check them) but every request it sends is dropped: the
                // stream requests go unanswered and it never arms the vehicle.
                assert!(r.unsigned > 0 && r.bad_signature == 0, "{r:?}");
                assert!(s.signing.is_none());
            }
        }
        assert!(sim.sim_time_s > 2.0);
        assert_eq!(sim.crash, None);
    }
}

/// The same through the `mavlink` crate's own transport (`udpout:`; serial and TCP share its
/// path): signed both ways. (Replays are refused in `tests/interop/test_sitl_signing.py`.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signing_on_the_crate_transport() {
    use wind_sitl::server::{self, ServerConfig, link::LinkSpec};
    use wind_sitl::vehicle::{SimConfig, SimVehicle};
    let addr = free_loopback_addr().unwrap();
    let key = SigningKey::parse(KEY).unwrap();
    let cfg = ServerConfig {
        links: vec![LinkSpec::UdpIn(addr)],
        speed: 10.0,
        signing_key: Some(*key.bytes()),
        ..Default::default()
    };
    let sitl = server::start(
        SimVehicle::new(SimConfig::new(wind_sitl::autopilot::Personality::Px4)),
        cfg,
    )
    .await
    .unwrap();
    let f = flight_with(Some(KEY));
    let mut opts = fly_options(&f, addr);
    opts.connect = format!("udpout:{addr}");
    let (_stop, stop_rx) = watch::channel(None);
    let flight = flight::fly(opts, stop_rx).await.unwrap();
    let sim = sitl.stop().await;
    let s = &flight.summary;
    assert!(s.completed, "{:?}", s.reason);
    let c = s.signing.clone().unwrap();
    assert_eq!((c.unsigned, c.bad_signature, c.replayed), (0, 0, 0));
    assert_eq!(sim.signing_rejected, Default::default());
}
