//! MAVLink 2 message signing on the simulated autopilot, with PX4's rules (its `mavlink` module,
//! 2025):
//! - no key: everything is accepted, nothing is signed;
//! - a key (`--signing-key FILE`, or the first SETUP_SIGNING, which is accepted unsigned): every
//!   frame sent is signed; a received frame must carry a valid signature newer than the last one
//!   of its stream (link id, system, component), except HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE and
//!   COLLISION, which may come unsigned;
//! - a new key needs a signed SETUP_SIGNING and is refused while armed; the all-zero key turns
//!   signing off.
//!
//! Refused frames are counted and said in a STATUSTEXT, at most one a second.

use mavlink::dialects::ardupilotmega::{MavMessage, SETUP_SIGNING_DATA};
use mavlink::{MAVLinkMessageRaw, SigningConfig, SigningData};
use std::path::Path;

/// The messages PX4 lets through unsigned on a signed link.
const UNSIGNED_ALLOWED: [u32; 4] = [0, 109, 246, 247];

/// The link id of the simulator's own signatures.
const OWN_LINK_ID: u8 = 0;

/// A key file: 64 hexadecimal characters (32 bytes), white space around them ignored, not
/// readable by other users (a key others can read is no secret).
pub fn read_key_file(path: &Path) -> Result<[u8; 32], String> {
    let at = |e: &dyn std::fmt::Display| format!("--signing-key {}: {e}", path.display());
    let meta = std::fs::metadata(path).map_err(|e| at(&e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(at(&format!(
                "readable by other users (mode {mode:03o}); run `chmod 600` on it"
            )));
        }
    }
    if !meta.is_file() {
        return Err(at(&"not a regular file"));
    }
    let mut text = String::new();
    use std::io::Read;
    std::fs::File::open(path)
        .and_then(|f| f.take(4096).read_to_string(&mut text))
        .map_err(|e| at(&e))?;
    let t = text.trim();
    if t.len() != 64 || !t.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(at(&"expected 64 hexadecimal characters (a 32-byte key)"));
    }
    let mut key = [0u8; 32];
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).map_err(|e| at(&e))?;
    }
    if key == [0; 32] {
        return Err(at(&"the all-zero key means \"signing off\""));
    }
    Ok(key)
}

/// Frames refused, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SigningRejections {
    pub unsigned: u64,
    pub bad_signature: u64,
    pub replayed: u64,
    /// SETUP_SIGNING refused (a change while armed).
    pub setup_refused: u64,
}

/// The vehicle's signing state.
pub struct VehicleSigning {
    key: Option<[u8; 32]>,
    data: Option<SigningData>,
    pub rejected: SigningRejections,
    /// Refusals not yet said in a STATUSTEXT, and when the last one was said (simulated s).
    unreported: u64,
    last_text_s: f64,
}

fn data_for(key: [u8; 32]) -> SigningData {
    SigningData::from_config(SigningConfig::new(key, OWN_LINK_ID, true, false))
}

impl VehicleSigning {
    pub fn new(key: Option<[u8; 32]>) -> VehicleSigning {
        VehicleSigning {
            key,
            data: key.map(data_for),
            rejected: SigningRejections::default(),
            unreported: 0,
            last_text_s: f64::NEG_INFINITY,
        }
    }

    /// What to sign the vehicle's own frames with (None: the link is not signed).
    pub fn outgoing(&self) -> Option<&SigningData> {
        self.data.as_ref()
    }

    /// Whether a received frame may reach the vehicle; a refused one is counted.
    pub fn admit(&mut self, raw: &MAVLinkMessageRaw) -> bool {
        let (Some(data), Some(key)) = (&self.data, &self.key) else {
            return true;
        };
        let signed = match raw {
            MAVLinkMessageRaw::V2(m) if m.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0 => m,
            _ => {
                if UNSIGNED_ALLOWED.contains(&raw.message_id()) {
                    return true;
                }
                self.rejected.unsigned += 1;
                self.unreported += 1;
                return false;
            }
        };
        if data.verify_signature(signed) {
            return true;
        }
        let mut sig = [0u8; mavlink::consts::v2::SIGNATURE_VALUE_SIZE];
        signed.calculate_signature(key, &mut sig);
        if sig == signed.signature_value() {
            self.rejected.replayed += 1;
        } else {
            self.rejected.bad_signature += 1;
        }
        self.unreported += 1;
        false
    }

    /// A SETUP_SIGNING that reached the vehicle (so it passed `admit`: signed if a key is set).
    /// Returns what to say.
    pub fn setup(&mut self, m: &SETUP_SIGNING_DATA, armed: bool) -> String {
        if self.key.is_some() && armed {
            self.rejected.setup_refused += 1;
            return "Signing: key change refused while armed".into();
        }
        if m.secret_key == [0; 32] {
            self.key = None;
            self.data = None;
            return "Signing: disabled".into();
        }
        self.key = Some(m.secret_key);
        self.data = Some(data_for(m.secret_key));
        "Signing: new key set".into()
    }

    /// The STATUSTEXT due now, if any: refusals since the last one, at most one a second.
    pub fn notice(&mut self, now_s: f64) -> Option<String> {
        if self.unreported == 0 || now_s - self.last_text_s < 1.0 {
            return None;
        }
        let r = self.rejected;
        let text = format!(
            "Signing: dropped {} frames (total: {} unsigned, {} bad signature, {} replayed)",
            self.unreported, r.unsigned, r.bad_signature, r.replayed
        );
        self.unreported = 0;
        self.last_text_s = now_s;
        Some(text)
    }
}

/// The SETUP_SIGNING in `msg`, if it is meant for this vehicle.
pub fn setup_signing_of(msg: &MavMessage, system_id: u8) -> Option<&SETUP_SIGNING_DATA> {
    match msg {
        MavMessage::SETUP_SIGNING(m) if m.target_system == system_id || m.target_system == 0 => Some(m),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::{MAVLinkV2MessageRaw, MavHeader};

    const KEY: [u8; 32] = [7; 32];

    fn header(sys: u32, seq: u8) -> MavHeader {
        MavHeader {
            system_id: sys,
            component_id: 190,
            sequence: seq,
        }
    }

    fn signed(data: &SigningData, seq: u8, msg: &MavMessage) -> MAVLinkMessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header(255, seq), msg);
        data.sign_message(&mut raw);
        MAVLinkMessageRaw::V2(raw)
    }

    fn unsigned(seq: u8, msg: &MavMessage) -> MAVLinkMessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(header(255, seq), msg);
        MAVLinkMessageRaw::V2(raw)
    }

    fn arm() -> MavMessage {
        MavMessage::COMMAND_LONG(mavlink::dialects::ardupilotmega::COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command: mavlink::dialects::ardupilotmega::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            ..Default::default()
        })
    }

    #[test]
    fn px4_rules_for_received_frames() {
        let mut v = VehicleSigning::new(Some(KEY));
        let gcs = data_for(KEY);
        assert!(v.admit(&signed(&gcs, 0, &arm())));
        let replay = signed(&gcs, 1, &arm());
        assert!(v.admit(&replay));
        assert!(!v.admit(&replay), "a replay is refused");
        assert!(!v.admit(&unsigned(2, &arm())), "an unsigned command is refused");
        assert!(v.admit(&unsigned(3, &MavMessage::HEARTBEAT(Default::default()))));
        let other = data_for([8; 32]);
        assert!(!v.admit(&signed(&other, 4, &arm())));
        assert_eq!(
            v.rejected,
            SigningRejections {
                unsigned: 1,
                bad_signature: 1,
                replayed: 1,
                setup_refused: 0
            }
        );
        // One notice for the three, then none until a second has passed and more came.
        let t = v.notice(10.0).unwrap();
        assert!(t.contains("dropped 3 frames"), "{t}");
        assert!(!v.admit(&unsigned(5, &arm())));
        assert_eq!(v.notice(10.5), None);
        assert!(v.notice(11.0).unwrap().contains("dropped 1 frames"));
        assert_eq!(v.notice(12.5), None);
    }

    #[test]
    fn setup_signing_rules() {
        // No key: anything goes, and the first SETUP_SIGNING (unsigned) sets one.
        let mut v = VehicleSigning::new(None);
        assert!(v.admit(&unsigned(0, &arm())));
        assert!(v.outgoing().is_none());
        let setup = |key| SETUP_SIGNING_DATA {
            target_system: 1,
            target_component: 1,
            secret_key: key,
            initial_timestamp: 0,
        };
        let m = MavMessage::SETUP_SIGNING(setup(KEY));
        assert!(v.admit(&unsigned(1, &m)));
        assert_eq!(v.setup(&setup(KEY), false), "Signing: new key set");
        assert!(v.outgoing().is_some());
        // Now an unsigned change is refused at the door; a signed one while armed is refused.
        assert!(!v.admit(&unsigned(2, &MavMessage::SETUP_SIGNING(setup([9; 32])))));
        assert!(v.setup(&setup([9; 32]), true).contains("refused while armed"));
        assert_eq!(v.key, Some(KEY));
        assert_eq!(v.setup(&setup([9; 32]), false), "Signing: new key set");
        assert_eq!(v.setup(&setup([0; 32]), false), "Signing: disabled");
        assert!(v.admit(&unsigned(3, &arm())));
    }

    #[cfg(unix)]
    #[test]
    fn key_files_are_checked() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("sitl-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("k");
        std::fs::write(&p, format!("{}\n", "ab".repeat(32))).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
        assert!(read_key_file(&p).unwrap_err().contains("mode 640"));
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(read_key_file(&p).unwrap(), [0xab; 32]);
        std::fs::write(&p, "abc").unwrap();
        assert!(read_key_file(&p).unwrap_err().contains("64 hexadecimal"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
