//! What a ground station reads about the vehicle's health: long STATUSTEXTs arrive whole
//! (MAVLink 2 chunks), and BATTERY_STATUS reports a battery that drains while flying.

mod common;
use common::*;
use mavlink::dialects::ardupilotmega::{MavMessage, MavResult, MavSeverity};
use wind_sitl::autopilot::{Personality, statustext};
use wind_sitl::vehicle::{SimConfig, SimVehicle};

fn text_of(m: &MavMessage) -> (String, u16, u8) {
    match m {
        MavMessage::STATUSTEXT(t) => (
            t.text.to_str().unwrap_or("").trim_end_matches('\0').to_string(),
            t.id,
            t.chunk_seq,
        ),
        other => panic!("{other:?}"),
    }
}

#[test]
fn long_status_texts_are_chunked_and_short_ones_are_not() {
    let short = statustext(MavSeverity::MAV_SEVERITY_INFO, "Landing detected, disarmed");
    assert_eq!(short.len(), 1);
    assert_eq!(text_of(&short[0]).1, 0, "a single chunk carries id 0");
    let long = "Crash: collided with cylinder 3 of the forest at 4.2 m/s, motors stopped";
    let chunks = statustext(MavSeverity::MAV_SEVERITY_EMERGENCY, long);
    assert_eq!(chunks.len(), 2);
    let parts: Vec<_> = chunks.iter().map(text_of).collect();
    assert_eq!(parts[0].0.len(), 50);
    assert!(parts[0].1 != 0 && parts[0].1 == parts[1].1, "one nonzero id: {parts:?}");
    assert_eq!((parts[0].2, parts[1].2), (0, 1));
    assert_eq!(format!("{}{}", parts[0].0, parts[1].0), long);
    // Exactly 100 bytes: two full chunks and an empty one that ends the text.
    let exact = "x".repeat(100);
    let chunks = statustext(MavSeverity::MAV_SEVERITY_INFO, &exact);
    assert_eq!(
        chunks.iter().map(|c| text_of(c).0.len()).collect::<Vec<_>>(),
        [50, 50, 0]
    );
    // A multi-byte character is never cut in half.
    let accents = "é".repeat(40);
    let chunks = statustext(MavSeverity::MAV_SEVERITY_INFO, &accents);
    assert_eq!(chunks.iter().map(|c| text_of(c).0).collect::<String>(), accents);
}

#[test]
fn battery_drains_in_flight_and_is_reported() {
    let mut v = SimVehicle::new(SimConfig::new(Personality::Px4));
    v.handle(&GCS, &MavMessage::HEARTBEAT(Default::default()));
    run(&mut v, 3.5);
    let on_ground = v.battery.clone();
    assert_eq!(arm(&mut v), Some(MavResult::MAV_RESULT_ACCEPTED));
    let takeoff = [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
    let r = command(
        &mut v,
        mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_NAV_TAKEOFF,
        takeoff,
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    run(&mut v, 60.0);
    let mut status = None;
    for _ in 0..1100 {
        v.step();
        for m in v.outbox.drain(..) {
            if let MavMessage::BATTERY_STATUS(b) = m {
                status = Some(b);
            }
        }
    }
    let b = status.expect("BATTERY_STATUS at 1 Hz");
    let amps = f64::from(b.current_battery) / 100.0;
    let cell_v = f64::from(b.voltages[0]) / 1000.0;
    println!(
        "hover after 60 s: {amps:.1} A, cell {cell_v:.3} V, {} mAh, {} hJ, {} %, {} s left",
        b.current_consumed, b.energy_consumed, b.battery_remaining, b.time_remaining
    );
    assert!(on_ground.current_a < 1.0, "idle {} A", on_ground.current_a);
    assert!((8.0..20.0).contains(&amps), "hover {amps} A");
    assert!((3.5..4.2).contains(&cell_v), "cell {cell_v} V");
    assert!(
        b.voltages[4..].iter().all(|v| *v == u16::MAX),
        "4 cells, the rest unknown"
    );
    // About a minute of hover at that current.
    let expected_mah = amps * 1000.0 / 60.0;
    assert!(
        (f64::from(b.current_consumed) - expected_mah).abs() < 0.25 * expected_mah,
        "{}",
        b.current_consumed
    );
    assert!(b.energy_consumed > 0 && (90..100).contains(&b.battery_remaining));
    assert!(b.time_remaining > 600, "{} s", b.time_remaining);
}
