//! A bad link between the companion and the simulator, in real time: each fault of
//! `experiment lossy` on a short mission in R15 wind at 6 m/s (IWSO feed-forward). Every flight
//! must complete within 2x the clean link's RMSE (4x where every datagram has its own delay), and the companion's own count of the
//! autopilot's lost, duplicated and reordered frames must match what the relay did.
//! The seven flights run at once (real time leaves the cores mostly idle).

use wind_driver::cmd::demo::{SimFlight, fly_simulated_through};
use wind_driver::cmd::experiment::lossy_cases;
use wind_driver::flight::engage::AutopilotKind;
use wind_driver::flight::mission::Mission;

/// Take off to 2 m, hover 4 s, 3 m north, land: about 22 s.
const SHORT: &str = "takeoff_altitude_m = 2.0\nhover_s = 4.0\nspeed_m_s = 1.0\naccel_m_s2 = 1.0\n\
land_speed_m_s = 0.5\nland = true\n[[waypoint]]\nnorth_m = 3.0\neast_m = 0.0\nalt_m = 2.0\nhold_s = 1.0\n";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_fault_completes_within_twice_the_clean_rmse_and_is_counted() {
    let mission = Mission::from_toml("short", SHORT).unwrap();
    let flights: Vec<_> = lossy_cases()
        .into_iter()
        .map(|(name, faults)| {
            let mut f = SimFlight::new(AutopilotKind::Px4, "r15:6");
            f.speed = 1.0;
            f.mission = mission.clone();
            tokio::spawn(async move { (name, faults, fly_simulated_through(&f, faults, 7).await.unwrap()) })
        })
        .collect();
    let mut results = Vec::new();
    for h in flights {
        results.push(h.await.unwrap());
    }
    let clean = results[0].2.flight.summary.rmse_m.unwrap();
    for (name, faults, r) in &results {
        let s = &r.flight.summary;
        let (q, up) = (&s.link_quality, &r.to_companion);
        println!(
            "{name}: completed {}, RMSE {:.4} m ({:.2}x); relay to companion: {} dropped, {} duplicated, {} reordered, {} corrupted; companion saw {q:?}",
            s.completed,
            s.rmse_m.unwrap_or(f64::NAN),
            s.rmse_m.unwrap_or(f64::NAN) / clean,
            up.dropped + up.burst_dropped,
            up.duplicated,
            up.reordered,
            up.corrupted
        );
        assert!(s.completed && r.sim.crash.is_none(), "{name}: {s:?}");
        // Datagrams that overtake each other reach the autopilot out of order too, and it flies
        // whichever command came last (PX4 and ArduPilot check no order): measured 1.5x and 3.0x
        // the clean RMSE in two runs. What the companion owes that link is to fly it, not refuse
        // it as two senders.
        let bound = if faults.jitter_each { 4.0 } else { 2.0 };
        assert!(
            s.rmse_m.unwrap() <= bound * clean,
            "{name}: {:?} against {clean}",
            s.rmse_m
        );
        // The autopilot's frames as the relay spoiled them, seen from their sequence numbers
        // (one frame a datagram; a corrupted frame fails its CRC and shows as lost). Margins:
        // the flight's first and last frames, and late or duplicated frames counted once.
        let lost = up.dropped + up.burst_dropped + up.corrupted;
        let near = |seen: u64, did: u64| seen.abs_diff(did) as f64 <= 0.05 * did as f64 + 3.0;
        // Heavy reordering can bring a frame so late that it reads as lost, then never as
        // found (measured 4 of 5300).
        let lost_ok = if faults.jitter_each {
            q.lost <= lost + 10
        } else {
            near(q.lost, lost)
        };
        assert!(lost_ok, "{name}: lost {} against {lost}", q.lost);
        assert!(near(q.duplicated, up.duplicated), "{name}: {q:?} against {up:?}");
        // Datagrams that overtake each other on their own timers are not counted by the relay.
        if !faults.jitter_each {
            assert!(near(q.reordered, up.reordered), "{name}: {q:?} against {up:?}");
        } else {
            assert!(q.reordered > 100, "{name}: {q:?}");
        }
        if *faults == Default::default() {
            assert_eq!((q.lost, q.duplicated, q.reordered), (0, 0, 0), "{q:?}");
        }
    }
}
