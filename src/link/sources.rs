//! Two vehicles that answer as one system id (two simulators on one port, two vehicles left at
//! MAV_SYS_ID 1 on one radio network) merge into one stream of nonsense: positions jump between
//! them, and every command reaches both. One sender's MAVLink sequence numbers only go forward
//! (by one, or by a few over a lossy link), and a reordering link brings a frame a few places
//! late at most. Two interleaved senders leave evidence a single one cannot:
//! - a frame far behind the newest (more than `REORDER_DEPTH` places: the other sender's
//!   numbers, some way off);
//! - the same sequence number again within `REPEAT_WITHIN` frames with other content (when the
//!   two run close together). A repeat with the same content is a duplicate (a router, a radio).
//!
//! Such frames count only while they go forward among themselves, as a second sender's do.
//! Counting them over a window tells the cases apart: a jittery relay that reorders heavily stays
//! one sender, and so does a spoofer repeating one sequence number. Pure: the runtime feeds
//! frames, their content's fingerprint and time.

use std::collections::VecDeque;

/// Evidence within `WINDOW_S` that means two senders, when it is also at least
/// `EVIDENCE_SHARE` of the frames. Two senders at one rate give it on about every other frame.
const EVIDENCE_FRAMES: usize = 10;
const EVIDENCE_SHARE: f64 = 0.2;
const WINDOW_S: f64 = 5.0;
/// A single sender's frame arrives at most this many places behind the newest: a relay that
/// delays each datagram by 0-50 ms at 300 frames a second reorders by 15.
const REORDER_DEPTH: u8 = 32;
/// One sender's sequence number comes back after 256 frames less its losses; sooner, from
/// another sender.
const REPEAT_WITHIN: u64 = 128;
/// A pause in the frames this long (s) is a burst of loss, not a reordering.
const SILENCE_S: f64 = 0.1;

/// A fingerprint of a frame's content (message id and payload), FNV-1a: two senders' frames
/// with one sequence number differ in it, a duplicated frame does not.
pub fn fingerprint(m: &mavlink::dialects::ardupilotmega::MavMessage) -> u64 {
    use mavlink::Message;
    let mut buf = [0u8; 255];
    let n = m.ser(mavlink::MavlinkVersion::V2, &mut buf).min(buf.len());
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ u64::from(m.message_id());
    for b in &buf[..n] {
        h = (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// What the watched sender's sequence numbers say about the link: frames that never came (a
/// gap; a frame that fails its CRC shows here too, since the parser drops it), came twice, or
/// came after a later one.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LinkQuality {
    pub frames: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub reordered: u64,
}

#[derive(Debug, Clone)]
pub struct SourceCheck {
    /// The newest sequence number seen (a late frame does not move it back), and when the last
    /// frame came.
    newest: Option<u8>,
    last_at: Option<f64>,
    /// Per sequence number: the fingerprint and the index of the last frame that had it.
    seen: Vec<Option<(u64, u64)>>,
    /// The sequence number of the last frame out of the watched sender's order.
    other: Option<u8>,
    /// (time, evidence of a second sender) of each frame in the window.
    window: VecDeque<(f64, bool)>,
    evidence_in_window: usize,
    /// All evidence seen.
    pub evidence_total: u64,
    pub quality: LinkQuality,
}

impl Default for SourceCheck {
    fn default() -> Self {
        SourceCheck {
            newest: None,
            last_at: None,
            seen: vec![None; 256],
            other: None,
            window: VecDeque::new(),
            evidence_in_window: 0,
            evidence_total: 0,
            quality: LinkQuality::default(),
        }
    }
}

impl SourceCheck {
    /// A frame from the watched system and component with sequence `seq` and content
    /// `fingerprint`, at local time `now` (s). Some(reason) once the frames look like two senders.
    pub fn on_frame(&mut self, seq: u8, fingerprint: u64, now: f64) -> Option<String> {
        let index = self.quality.frames;
        let behind = self.newest.map_or(0, |n| n.wrapping_sub(seq));
        let silent = self.last_at.is_some_and(|t| now - t > SILENCE_S);
        self.count(seq, now);
        // Behind by 1..=128 is late (128 is as far as an 8-bit number can tell); after a
        // silence nothing is (a burst of loss).
        let deep = !silent && behind > REORDER_DEPTH && behind <= 128;
        let repeat =
            self.seen[usize::from(seq)].is_some_and(|(fp, at)| fp != fingerprint && index - at < REPEAT_WITHIN);
        self.seen[usize::from(seq)] = Some((fingerprint, index));
        // Only a second stream that goes forward is a second sender: frames injected again and
        // again under one sequence number are not one (the telemetry checks reject them).
        let candidate = deep || repeat;
        let continues = candidate && self.other.is_some_and(|o| (1..=3).contains(&seq.wrapping_sub(o)));
        if candidate {
            self.other = Some(seq);
        }
        let evidence = continues;
        self.evidence_total += u64::from(evidence);
        self.evidence_in_window += usize::from(evidence);
        self.window.push_back((now, evidence));
        while let Some(&(_, e)) = self.window.front().filter(|(t, _)| now - t > WINDOW_S) {
            self.evidence_in_window -= usize::from(e);
            self.window.pop_front();
        }
        let n = self.evidence_in_window;
        (n >= EVIDENCE_FRAMES && n as f64 >= EVIDENCE_SHARE * self.window.len() as f64).then(|| {
            format!(
                "two senders answer as the same system and component: their sequence numbers interleave ({n} frames out of one sender's order in {}, {WINDOW_S:.0} s); give each vehicle its own MAV_SYS_ID",
                self.window.len()
            )
        })
    }

    /// The link's figures: a gap counts its frames as lost until they arrive late. After a
    /// silence (`SILENCE_S`) any step is forward: a burst of loss can pass 128 frames, which an
    /// 8-bit sequence number alone would read as a step back (and more than 256 are not seen).
    fn count(&mut self, seq: u8, now: f64) {
        let q = &mut self.quality;
        q.frames += 1;
        let silent = self.last_at.replace(now).is_some_and(|t| now - t > SILENCE_S);
        let Some(newest) = self.newest else {
            self.newest = Some(seq);
            return;
        };
        let step = seq.wrapping_sub(newest);
        if silent && step != 0 {
            q.lost += u64::from(step - 1);
            self.newest = Some(seq);
            return;
        }
        match step {
            0 => q.duplicated += 1,
            step @ 1..=127 => {
                q.lost += u64::from(step - 1);
                self.newest = Some(seq);
            }
            _ => {
                q.reordered += 1;
                q.lost = q.lost.saturating_sub(1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two senders at one rate, interleaved, the second `offset` sequence numbers ahead: the
    /// frame at which they are found.
    fn found_after(offset: u8) -> Option<(usize, String)> {
        let mut two = SourceCheck::default();
        let (mut a, mut b) = (0u8, offset);
        for k in 0..400usize {
            let (s, fp) = if k % 2 == 0 {
                a = a.wrapping_add(1);
                (a, k as u64)
            } else {
                b = b.wrapping_add(1);
                (b, 1_000_000 + k as u64)
            };
            if let Some(why) = two.on_frame(s, fp, k as f64 * 0.005) {
                return Some((k, why));
            }
        }
        None
    }

    #[test]
    fn one_lossy_sender_passes_and_two_interleaved_do_not_whatever_their_offset() {
        let mut one = SourceCheck::default();
        let mut seq = 0u8;
        for k in 0..5000u64 {
            // 10 % loss: gaps forward of one to three.
            seq = seq.wrapping_add(1 + u8::from(k % 10 == 0) * 2);
            assert_eq!(one.on_frame(seq, k, k as f64 * 0.005), None, "frame {k}");
        }
        for offset in [1u8, 3, 20, 64, 117, 128, 200, 250] {
            let (k, why) = found_after(offset).unwrap_or_else(|| panic!("offset {offset}: not found"));
            // Close together, the repeats show once the second sender has passed the first's
            // numbers: 2 x 20 frames, then ten of them.
            assert!(k < 80, "offset {offset}: found after {k} frames");
            assert!(why.contains("MAV_SYS_ID"), "{why}");
        }
    }

    /// A minimal deterministic generator for the jitter.
    fn lcg(x: &mut u64) -> f64 {
        *x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*x >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn a_relay_that_delays_every_datagram_independently_is_one_sender() {
        // 300 frames a second for 20 s, each delayed 0-50 ms on its own: frames arrive up to 15
        // places out of order, on most frames.
        let mut x = 7u64;
        let mut arrivals: Vec<(f64, u64)> = (0..6000u64)
            .map(|k| (k as f64 / 300.0 + 0.05 * lcg(&mut x), k))
            .collect();
        arrivals.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut one = SourceCheck::default();
        for (t, k) in &arrivals {
            assert_eq!(one.on_frame((k % 256) as u8, *k, *t), None, "frame {k} at {t:.3} s");
        }
        assert!(one.quality.reordered > 3000, "{:?}", one.quality);
    }

    #[test]
    fn a_reordering_link_is_one_sender_and_its_figures_are_counted() {
        let mut one = SourceCheck::default();
        // 300 frames a second for 20 s; every 50th frame swapped with the next (2 % reordered),
        // every 20th lost, every 100th twice.
        let mut order: Vec<(u8, u64)> = Vec::new();
        for k in 0..6000u32 {
            // Frames 25 and 26 of every 50 arrive swapped.
            let k_sent = match k % 50 {
                25 => k + 1,
                26 => k - 1,
                _ => k,
            };
            let seq = (k_sent % 256) as u8;
            if k_sent % 20 == 7 {
                continue;
            }
            order.push((seq, u64::from(k_sent)));
            if k_sent % 100 == 3 {
                order.push((seq, u64::from(k_sent)));
            }
        }
        for (k, (s, fp)) in order.iter().enumerate() {
            assert_eq!(one.on_frame(*s, *fp, k as f64 / 300.0), None, "frame {k}");
        }
        let q = one.quality;
        assert_eq!(q.frames, order.len() as u64);
        assert_eq!((q.lost, q.duplicated, q.reordered), (300, 60, 120), "{q:?}");
        // 300 ms of silence at 500 frames a second: 150 frames lost, not one step back.
        let mut b = SourceCheck::default();
        for k in 0..2000u32 {
            if !(1000..1150).contains(&k) {
                let _ = b.on_frame((k % 256) as u8, u64::from(k), f64::from(k) / 500.0);
            }
        }
        assert_eq!((b.quality.lost, b.quality.reordered), (150, 0), "{:?}", b.quality);
    }
}
