//! MAVLink 2 message signing on the companion's link (mavlink.io "Message signing").
//!
//! With a key, every frame the companion sends is signed, and every frame it receives must carry a
//! valid signature whose timestamp is newer than the last one on its stream (link id, system,
//! component); anything else is dropped and counted before it is decoded. The one exception is
//! RADIO_STATUS: a telemetry radio writes it itself and cannot sign. An unsigned HEARTBEAT is not
//! let through (PX4 lets one through to the vehicle): here it could claim the vehicle is in the
//! mode the companion waits for, and start the command stream.
//!
//! The key file holds 64 hexadecimal characters (32 bytes), the format `wind-sitl --signing-key`
//! reads; it must not be readable by other users. The key is never printed: `SigningKey`'s Debug
//! shows only that it is there.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, SigningConfig, SigningData};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// RADIO_STATUS: written by the radio itself, which holds no key.
const RADIO_STATUS_ID: u32 = 109;

/// A 32-byte signing key.
#[derive(Clone, PartialEq)]
pub struct SigningKey([u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

impl SigningKey {
    /// The key from its text: 64 hexadecimal characters, white space around them ignored.
    pub fn parse(text: &str) -> Result<SigningKey, String> {
        let t = text.trim();
        if t.len() != 64 {
            return Err(format!(
                "expected 64 hexadecimal characters (32 bytes), found {} characters",
                t.chars().count()
            ));
        }
        let mut key = [0u8; 32];
        for (i, pair) in t.as_bytes().chunks(2).enumerate() {
            let s = std::str::from_utf8(pair).map_err(|_| "not hexadecimal".to_string())?;
            key[i] = u8::from_str_radix(s, 16).map_err(|_| format!("not hexadecimal at character {}", 2 * i + 1))?;
        }
        if key == [0u8; 32] {
            return Err("the all-zero key means \"signing off\" in MAVLink; choose another".into());
        }
        Ok(SigningKey(key))
    }

    /// Read a key file; refused if other users may read it (a key others can read is no secret).
    pub fn load(path: &Path) -> Result<SigningKey, String> {
        let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(format!(
                    "{}: readable by other users (mode {mode:03o}); run `chmod 600` on it",
                    path.display()
                ));
            }
        }
        if !meta.is_file() {
            return Err(format!("{}: not a regular file", path.display()));
        }
        // A key file is 64 characters and a newline: read no more than a little over that.
        let mut text = String::new();
        use std::io::Read;
        std::fs::File::open(path)
            .and_then(|f| f.take(4096).read_to_string(&mut text))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        SigningKey::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }
}

/// Frames a signed link dropped, by reason.
#[derive(Debug, Default)]
pub struct SigningCounts {
    /// Unsigned (or MAVLink 1) frames.
    pub unsigned: AtomicU64,
    /// Signed with another key, or altered on the way.
    pub bad_signature: AtomicU64,
    /// Correctly signed but not newer than the last frame of its stream: a replay.
    pub replayed: AtomicU64,
}

impl SigningCounts {
    pub fn total(&self) -> u64 {
        self.unsigned.load(Ordering::Relaxed)
            + self.bad_signature.load(Ordering::Relaxed)
            + self.replayed.load(Ordering::Relaxed)
    }
}

/// A signed link's two halves: signing what goes out, checking what comes in.
pub struct Signing {
    data: SigningData,
    key: SigningKey,
    pub counts: SigningCounts,
}

impl Signing {
    pub fn new(key: SigningKey, link_id: u8) -> Signing {
        Signing {
            data: SigningData::from_config(SigningConfig::new(*key.bytes(), link_id, true, false)),
            key,
            counts: SigningCounts::default(),
        }
    }

    /// `msg` as a signed MAVLink 2 frame (timestamp: now, in the units of the standard, always
    /// increasing).
    pub fn sign(&self, header: MavHeader, msg: &MavMessage) -> MAVLinkMessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        self.data.sign_message(&mut raw);
        MAVLinkMessageRaw::V2(raw)
    }

    /// Whether a received frame may be read; a refused one is counted.
    pub fn admit(&self, raw: &MAVLinkMessageRaw) -> bool {
        let v2 = match raw {
            MAVLinkMessageRaw::V2(m) if m.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0 => m,
            _ => {
                if raw.message_id() == RADIO_STATUS_ID {
                    return true;
                }
                self.counts.unsigned.fetch_add(1, Ordering::Relaxed);
                return false;
            }
        };
        if self.data.verify_signature(v2) {
            return true;
        }
        let mut sig = [0u8; mavlink::consts::v2::SIGNATURE_VALUE_SIZE];
        v2.calculate_signature(self.key.bytes(), &mut sig);
        if sig == v2.signature_value() {
            self.counts.replayed.fetch_add(1, Ordering::Relaxed);
        } else {
            self.counts.bad_signature.fetch_add(1, Ordering::Relaxed);
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KEY: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

    fn header(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        }
    }

    #[test]
    fn key_text_is_checked() {
        assert!(SigningKey::parse(&format!("  {KEY}\n")).is_ok());
        assert!(SigningKey::parse(&KEY[..62]).unwrap_err().contains("found 62"));
        let bad = format!("{}zz", &KEY[..62]);
        assert!(SigningKey::parse(&bad).unwrap_err().contains("character 63"));
        assert!(SigningKey::parse(&"0".repeat(64)).unwrap_err().contains("all-zero"));
        // Never printed.
        let k = SigningKey::parse(KEY).unwrap();
        assert_eq!(format!("{k:?}"), "SigningKey(<redacted>)");
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_others_can_read_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("wd-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("k.key");
        std::fs::write(&p, KEY).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = SigningKey::load(&p).unwrap_err();
        assert!(e.contains("mode 644") && e.contains("chmod 600"), "{e}");
        assert!(!e.contains(KEY));
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(SigningKey::load(&p).unwrap(), SigningKey::parse(KEY).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn signed_frames_pass_and_everything_else_is_counted() {
        let key = SigningKey::parse(KEY).unwrap();
        let tx = Signing::new(key.clone(), 3);
        let rx = Signing::new(key, 0);
        let hb = crate::link::messages::heartbeat();
        let a = tx.sign(header(0), &hb);
        let b = tx.sign(header(1), &hb);
        assert!(rx.admit(&a) && rx.admit(&b));
        // The same frame again: its timestamp is not newer.
        assert!(!rx.admit(&a));
        assert_eq!(rx.counts.replayed.load(Ordering::Relaxed), 1);
        // Another key.
        let other = Signing::new(SigningKey::parse(&KEY.replace('0', "9")).unwrap(), 3);
        assert!(!rx.admit(&other.sign(header(2), &hb)));
        assert_eq!(rx.counts.bad_signature.load(Ordering::Relaxed), 1);
        // Unsigned, MAVLink 2 and 1.
        let mut v2 = MAVLinkV2MessageRaw::new();
        v2.serialize_message(header(3), &hb);
        assert!(!rx.admit(&MAVLinkMessageRaw::V2(v2)));
        let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
        v1.serialize_message(header(4), &hb);
        assert!(!rx.admit(&MAVLinkMessageRaw::V1(v1)));
        assert_eq!(rx.counts.unsigned.load(Ordering::Relaxed), 2);
        // A radio's RADIO_STATUS comes unsigned and passes.
        let rs = MavMessage::RADIO_STATUS(Default::default());
        let mut r = MAVLinkV2MessageRaw::new();
        r.serialize_message(header(5), &rs);
        assert!(rx.admit(&MAVLinkMessageRaw::V2(r)));
        assert_eq!(rx.counts.total(), 4);
    }
}
