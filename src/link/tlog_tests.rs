//! The tlog reader against the shipped real logs (pymavlink 2.4.50's counts), and against
//! damaged and random input.

use super::*;
use mavlink::dialects::ardupilotmega as apm;
use proptest::prelude::*;

fn fixture(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tlogs")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn count_by_type(data: &[u8]) -> (TlogCounts, std::collections::BTreeMap<&'static str, u64>) {
    let mut by = std::collections::BTreeMap::new();
    let c = read(data, |e| *by.entry(e.msg.message_name()).or_insert(0) += 1);
    (c, by)
}

#[test]
fn the_shipped_logs_decode_to_pymavlinks_counts() {
    let (c, by) = count_by_type(&fixture("ardusub-v2.tlog"));
    assert_eq!((c.messages, c.mavlink2, c.mavlink1), (1426, 1426, 0), "{c:?}");
    assert_eq!(by["ATTITUDE"], 36);
    assert!(!by.contains_key("LOCAL_POSITION_NED"));
    let (c, by) = count_by_type(&fixture("apm-copter-2013-v1.tlog"));
    assert_eq!((c.messages, c.mavlink1), (16187, 16187), "{c:?}");
    assert_eq!(by["ATTITUDE"], 2743);
}

#[test]
fn timestamps_are_kept_and_ordered() {
    let mut ts = Vec::new();
    read(&fixture("ardusub-v2.tlog"), |e| ts.push(e.unix_us));
    let span = (ts[ts.len() - 1] - ts[0]) as f64 * 1e-6;
    assert!((11.0..12.5).contains(&span), "{span} s");
    assert!(ts.windows(2).all(|w| w[1] >= w[0]));
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default())
}

fn record(unix_us: u64, frame: &[u8]) -> Vec<u8> {
    let mut r = unix_us.to_be_bytes().to_vec();
    r.extend_from_slice(frame);
    r
}

fn header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    }
}

#[test]
fn v1_v2_signed_garbage_and_a_cut_tail() {
    let mut data = record(1, &encode(header(0), &heartbeat(), MavlinkVersion::V1));
    data.extend(record(2, &encode(header(1), &heartbeat(), MavlinkVersion::V2)));
    // A signed MAVLink 2 frame: incompat flag 1, CRC over the header with it, 13 signature bytes.
    let mut signed = encode(header(2), &heartbeat(), MavlinkVersion::V2);
    signed[2] |= 1;
    let n = signed.len();
    let c = crc(&signed[1..n - 2], MavMessage::extra_crc(0)).to_le_bytes();
    signed[n - 2..].copy_from_slice(&c);
    signed.extend_from_slice(&[7u8; 13]);
    data.extend(record(3, &signed));
    data.extend_from_slice(b"garbage \xfe\x09 between records");
    // (one loss of sync)
    data.extend(record(4, &encode(header(3), &heartbeat(), MavlinkVersion::V2)));
    let cut = record(5, &encode(header(4), &heartbeat(), MavlinkVersion::V2));
    data.extend_from_slice(&cut[..cut.len() - 3]);
    let mut seqs = Vec::new();
    let c = read(&data, |e| seqs.push((e.unix_us, e.header.sequence)));
    assert_eq!(seqs, vec![(1, 0), (2, 1), (3, 2), (4, 3)], "{c:?}");
    assert_eq!((c.mavlink1, c.mavlink2, c.signed), (1, 3, 1));
    assert!(c.truncated_tail && c.garbage_bytes > 0, "{c:?}");
}

#[test]
fn a_flipped_bit_loses_one_frame_and_an_unknown_id_is_skipped_whole() {
    let frames: Vec<Vec<u8>> = (0..10)
        .map(|k| record(k, &encode(header(k as u8), &heartbeat(), MavlinkVersion::V2)))
        .collect();
    let mut data = frames.concat();
    // Flip a payload bit of the fourth frame: its CRC fails, the rest still decode.
    let at = frames[0].len() * 3 + 8 + 12;
    data[at] ^= 0x10;
    let c = read(&data, |_| {});
    assert_eq!((c.messages, c.bad_frames), (9, 1), "{c:?}");
    // An id no dialect message has (a valid frame otherwise).
    let mut unknown = encode(header(0), &heartbeat(), MavlinkVersion::V2);
    unknown[7..10].copy_from_slice(&[0x77, 0x77, 0x00]);
    let mut data = record(0, &unknown);
    data.extend(frames.concat());
    let c = read(&data, |_| {});
    assert_eq!((c.messages, c.unknown_ids), (10, 1), "{c:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn random_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let c = read(&data, |_| {});
        prop_assert!(c.messages as usize * 16 <= data.len());
    }

    #[test]
    fn a_real_log_cut_and_damaged_anywhere_never_panics(cut in 0usize..64088, flips in proptest::collection::vec((0usize..64088, 0u8..8), 0..20)) {
        let mut data = fixture("ardusub-v2.tlog");
        data.truncate(cut);
        for (at, bit) in flips {
            if at < data.len() {
                data[at] ^= 1 << bit;
            }
        }
        let c = read(&data, |_| {});
        // Each flipped bit costs at most a frame or two; a cut loses only what follows it.
        prop_assert!(c.messages <= 1426);
    }
}
