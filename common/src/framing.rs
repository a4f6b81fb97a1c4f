//! MAVLink framing: bytes to CRC-checked frames, frames to messages, messages to wire bytes.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavlinkReader};

/// Every CRC-valid MAVLink 1 or 2 frame in a datagram; garbage between frames is skipped.
pub fn frames_in(bytes: &[u8]) -> Vec<MAVLinkMessageRaw> {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
        out.push(raw);
    }
    out
}

/// Encode a message as one wire frame (MAVLink 2, or 1 when `v1`).
pub fn encode(header: mavlink::MavHeader, msg: &MavMessage, v1: bool) -> Vec<u8> {
    if v1 {
        let mut raw = mavlink::MAVLinkV1MessageRaw::new();
        raw.serialize_message(header, msg);
        raw.raw_bytes().to_vec()
    } else {
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        raw.raw_bytes().to_vec()
    }
}

/// Encode a message as one signed MAVLink 2 frame.
pub fn encode_signed(header: mavlink::MavHeader, msg: &MavMessage, signing: &mavlink::SigningData) -> Vec<u8> {
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message_for_signing(header, msg);
    signing.sign_message(&mut raw);
    raw.raw_bytes().to_vec()
}

/// Decode a raw frame into its header and message; None when the payload does not parse.
pub fn decode(raw: &MAVLinkMessageRaw) -> Option<(mavlink::MavHeader, MavMessage)> {
    use mavlink::Message;
    let header = mavlink::MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    };
    MavMessage::parse(raw.version(), raw.message_id(), raw.payload())
        .ok()
        .map(|m| (header, m))
}
