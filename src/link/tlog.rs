//! Reading .tlog files: each record is an 8-byte big-endian UNIX time in microseconds followed by
//! one raw MAVLink frame, as pymavlink, MAVProxy, QGC and our own recorder write them. The `mavlink`
//! crate's `file:` connection drops the timestamps (and can lose the last frame), so the project
//! reads them itself: MAVLink 1 and 2, signed frames, resynchronising after garbage, tolerating a
//! truncated tail, counting what it skips. The framing and the CRC are checked here on the
//! buffer in place; the only allocation is the decoded message. Pure: bytes in, messages out.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const SIGNATURE_LEN: usize = 13;

/// What a read found (`messages` counts decoded messages only).
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize)]
pub struct TlogCounts {
    pub messages: u64,
    pub mavlink1: u64,
    pub mavlink2: u64,
    /// MAVLink 2 frames carrying a signature (decoded; the signature is not checked).
    pub signed: u64,
    /// Places where decoding lost the frame sync (a bad CRC, an undecodable payload, bytes that
    /// are no record): each run of skipped bytes counts once.
    pub bad_frames: u64,
    /// Frames with a valid length of a message id this dialect does not know (skipped whole).
    pub unknown_ids: u64,
    /// Bytes skipped while resynchronising.
    pub garbage_bytes: u64,
    /// The file ends inside a record.
    pub truncated_tail: bool,
}

/// One decoded record.
#[derive(Debug, Clone)]
pub struct TlogEntry {
    pub unix_us: u64,
    /// Where the raw frame sits in the data read (start, length): to re-emit it as recorded.
    pub frame: (usize, usize),
    pub header: MavHeader,
    pub version: MavlinkVersion,
    pub msg: MavMessage,
}

/// The X.25 CRC MAVLink uses (MCRF4XX), over `bytes` then the message's extra byte.
fn crc(bytes: &[u8], extra: u8) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes.iter().chain(std::iter::once(&extra)) {
        let mut t = b ^ (crc & 0xFF) as u8;
        t ^= t << 4;
        let t = u16::from(t);
        crc = (crc >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4);
    }
    crc
}

// Returned by value and consumed at once: boxing the message would add an allocation a frame.
#[allow(clippy::large_enum_variant)]
enum Frame {
    /// A frame of `len` bytes decoded.
    Message(usize, MavHeader, MavlinkVersion, MavMessage, bool),
    /// A well-formed frame of `len` bytes of an unknown id.
    Unknown(usize),
    /// Not a frame here (bad magic, bad CRC, undecodable): resynchronise.
    Bad,
    /// The buffer ends inside the frame.
    Short,
}

/// The frame starting at `d[0]`.
fn frame(d: &[u8]) -> Frame {
    let (v2, head) = match d.first() {
        Some(&STX_V1) => (false, 6),
        Some(&STX_V2) => (true, 10),
        _ => return Frame::Bad,
    };
    if d.len() < head {
        return Frame::Short;
    }
    let len = d[1] as usize;
    let signed = v2 && d[2] & 1 != 0;
    let total = head + len + 2 + if signed { SIGNATURE_LEN } else { 0 };
    if d.len() < total {
        return Frame::Short;
    }
    let (seq, sys, comp, id) = if v2 {
        (d[4], d[5], d[6], u32::from_le_bytes([d[7], d[8], d[9], 0]))
    } else {
        (d[2], d[3], d[4], u32::from(d[5]))
    };
    let extra = MavMessage::extra_crc(id);
    if extra == 0 && MavMessage::default_message_from_id(id).is_none() {
        return Frame::Unknown(total);
    }
    let want = u16::from_le_bytes([d[head + len], d[head + len + 1]]);
    if crc(&d[1..head + len], extra) != want {
        return Frame::Bad;
    }
    let version = if v2 { MavlinkVersion::V2 } else { MavlinkVersion::V1 };
    match MavMessage::parse(version, id, &d[head..head + len]) {
        Ok(msg) => {
            let header = MavHeader {
                system_id: u32::from(sys),
                component_id: comp,
                sequence: seq,
            };
            Frame::Message(total, header, version, msg, signed)
        }
        Err(_) => Frame::Bad,
    }
}

/// Read every record of a tlog held in memory, calling `each` for each decoded message in order.
/// Never panics on any input.
pub fn read(data: &[u8], mut each: impl FnMut(TlogEntry)) -> TlogCounts {
    let mut c = TlogCounts::default();
    let mut i = 0usize;
    let mut in_sync = true;
    while i < data.len() {
        if data.len() - i <= 8 {
            c.truncated_tail = true;
            break;
        }
        let unix_us = u64::from_be_bytes(data[i..i + 8].try_into().unwrap_or([0; 8]));
        match frame(&data[i + 8..]) {
            Frame::Message(len, header, version, msg, signed) => {
                c.messages += 1;
                match version {
                    MavlinkVersion::V1 => c.mavlink1 += 1,
                    MavlinkVersion::V2 => c.mavlink2 += 1,
                }
                c.signed += u64::from(signed);
                each(TlogEntry {
                    unix_us,
                    frame: (i + 8, len),
                    header,
                    version,
                    msg,
                });
                i += 8 + len;
                in_sync = true;
            }
            Frame::Unknown(len) => {
                c.unknown_ids += 1;
                i += 8 + len;
                in_sync = true;
            }
            Frame::Short if !has_frame_after(data, i + 1) => {
                // A record cut off by the end of the file (a killed recorder).
                c.truncated_tail = true;
                break;
            }
            _ => {
                c.bad_frames += u64::from(in_sync);
                in_sync = false;
                c.garbage_bytes += 1;
                i += 1;
            }
        }
    }
    c
}

/// Whether a whole, valid frame starts anywhere after `from` (so a short "frame" there was a
/// false magic byte, not the file's cut-off end).
fn has_frame_after(data: &[u8], from: usize) -> bool {
    (from..data.len().saturating_sub(8)).any(|j| matches!(frame(&data[j + 8..]), Frame::Message(..)))
}

/// The raw bytes of one frame as the wire carries it, for a recorder: `msg` framed with `header`.
pub fn encode(header: MavHeader, msg: &MavMessage, version: MavlinkVersion) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    let _ = mavlink::write_versioned_msg(&mut out, version, header, msg);
    out
}

#[cfg(test)]
#[path = "tlog_tests.rs"]
mod tests;
