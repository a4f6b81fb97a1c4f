//! Telemetry logs (.tlog): each record is an 8-byte big-endian UNIX time in microseconds followed
//! by one raw MAVLink frame, the layout pymavlink, MAVProxy and QGC read and write.

use mavlink::MAVLinkMessageRaw;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Raw bytes of a frame as it travels on the wire.
pub fn frame_bytes(raw: &MAVLinkMessageRaw) -> &[u8] {
    match raw {
        MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
        MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
    }
}

/// Appends frames to a .tlog file.
pub struct TlogWriter {
    out: BufWriter<File>,
    pub frames: u64,
}

impl TlogWriter {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(TlogWriter {
            out: BufWriter::new(File::create(path)?),
            frames: 0,
        })
    }

    /// Write one frame stamped `unix_us`. The low two bits are cleared: pymavlink keeps the link
    /// number there.
    pub fn write(&mut self, unix_us: u64, frame: &[u8]) -> std::io::Result<()> {
        self.out.write_all(&(unix_us & !3).to_be_bytes())?;
        self.out.write_all(frame)?;
        self.frames += 1;
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// One record read back from a tlog.
pub struct TlogRecord {
    pub unix_us: u64,
    pub raw: MAVLinkMessageRaw,
}

/// Read every decodable record of a tlog held in memory. A record whose frame does not parse
/// (bad CRC, unknown message, truncated tail) is skipped by resynchronising one byte further.
pub fn read_tlog(data: &[u8]) -> Vec<TlogRecord> {
    use mavlink::dialects::ardupilotmega::MavMessage;
    let mut out = Vec::new();
    let mut i = 0usize;
    while i + 8 < data.len() {
        let ts = u64::from_be_bytes(data[i..i + 8].try_into().expect("8 bytes"));
        let s = i + 8;
        let len = match data[s] {
            0xFE if s + 1 < data.len() => 6 + data[s + 1] as usize + 2,
            0xFD if s + 2 < data.len() => 10 + data[s + 1] as usize + 2 + if data[s + 2] & 1 != 0 { 13 } else { 0 },
            _ => {
                i += 1;
                continue;
            }
        };
        if s + len > data.len() {
            i += 1;
            continue;
        }
        let mut r = mavlink::MavlinkReader::new(&data[s..s + len]);
        match r.read_any_raw_message::<MavMessage>() {
            Ok(raw) => {
                out.push(TlogRecord { unix_us: ts, raw });
                i = s + len;
            }
            Err(_) => i += 1,
        }
    }
    out
}
