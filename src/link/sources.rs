//! Two vehicles that answer as one system id (two simulators on one port, two vehicles left at
//! MAV_SYS_ID 1 on one radio network) merge into one stream of nonsense: positions jump between
//! them, and every command reaches both. One sender's MAVLink sequence numbers only go forward
//! (by one, or by a few over a lossy link); two interleaved senders go back and forth. Counting
//! the backward steps over a window tells them apart. Pure: the runtime feeds frames and time.

use std::collections::VecDeque;

/// Backward steps within `WINDOW_S` that mean two senders, when they are also at least
/// `BACKWARD_SHARE` of the frames. A single sender over a reordering link steps back on a few
/// frames in a hundred; two interleaved senders on every other frame.
const BACKWARD_STEPS: usize = 10;
const BACKWARD_SHARE: f64 = 0.2;
const WINDOW_S: f64 = 5.0;
/// A pause in the frames this long (s) is a burst of loss, not a reordering.
const SILENCE_S: f64 = 0.1;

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

#[derive(Debug, Clone, Default)]
pub struct SourceCheck {
    last_seq: Option<u8>,
    /// The newest sequence number seen (a late frame does not move it back), and when the last
    /// frame came.
    newest: Option<u8>,
    last_at: Option<f64>,
    /// (time, stepped back) of each frame in the window.
    window: VecDeque<(f64, bool)>,
    backward_in_window: usize,
    /// All backward steps seen.
    pub backward_total: u64,
    pub quality: LinkQuality,
}

impl SourceCheck {
    /// A frame from the watched system and component with sequence `seq`, at local time `now`
    /// (s). Some(reason) once the frames look like two senders.
    pub fn on_frame(&mut self, seq: u8, now: f64) -> Option<String> {
        self.count(seq, now);
        let last = self.last_seq.replace(seq)?;
        let step = seq.wrapping_sub(last);
        // A step of 128..=255 forward is a step back. A repeat (0) is not: routers and radios
        // may deliver a frame twice.
        let back = step >= 128;
        self.backward_total += u64::from(back);
        self.backward_in_window += usize::from(back);
        self.window.push_back((now, back));
        while let Some(&(_, b)) = self.window.front().filter(|(t, _)| now - t > WINDOW_S) {
            self.backward_in_window -= usize::from(b);
            self.window.pop_front();
        }
        let n = self.backward_in_window;
        (n >= BACKWARD_STEPS && n as f64 >= BACKWARD_SHARE * self.window.len() as f64).then(|| {
            format!(
                "two senders answer as the same system and component: their sequence numbers interleave ({n} steps back in {} frames, {WINDOW_S:.0} s); give each vehicle its own MAV_SYS_ID",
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

    #[test]
    fn one_lossy_sender_passes_and_two_interleaved_do_not() {
        let mut one = SourceCheck::default();
        let mut seq = 0u8;
        for k in 0..5000 {
            // 10 % loss: gaps forward of one to three.
            seq = seq.wrapping_add(1 + (k % 10 == 0) as u8 * 2);
            assert_eq!(one.on_frame(seq, k as f64 * 0.005), None, "frame {k}");
        }
        let mut two = SourceCheck::default();
        let (mut a, mut b) = (0u8, 117u8);
        let mut said = None;
        for k in 0..200 {
            let s = if k % 2 == 0 {
                a = a.wrapping_add(1);
                a
            } else {
                b = b.wrapping_add(1);
                b
            };
            if let Some(why) = two.on_frame(s, k as f64 * 0.005) {
                said = Some((k, why));
                break;
            }
        }
        let (k, why) = said.expect("two senders found");
        assert!(k < 40, "found after {k} frames");
        assert!(why.contains("MAV_SYS_ID"), "{why}");
    }

    #[test]
    fn a_reordering_link_is_one_sender_and_its_figures_are_counted() {
        let mut one = SourceCheck::default();
        // 300 frames a second for 20 s; every 50th frame swapped with the next (2 % reordered),
        // every 20th lost, every 100th twice.
        let mut order: Vec<u8> = Vec::new();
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
            order.push(seq);
            if k_sent % 100 == 3 {
                order.push(seq);
            }
        }
        for (k, s) in order.iter().enumerate() {
            assert_eq!(one.on_frame(*s, k as f64 / 300.0), None, "frame {k}");
        }
        let q = one.quality;
        assert_eq!(q.frames, order.len() as u64);
        assert_eq!((q.lost, q.duplicated, q.reordered), (300, 60, 120), "{q:?}");
        // 300 ms of silence at 500 frames a second: 150 frames lost, not one step back.
        let mut b = SourceCheck::default();
        for k in 0..2000u32 {
            if !(1000..1150).contains(&k) {
                let _ = b.on_frame((k % 256) as u8, f64::from(k) / 500.0);
            }
        }
        assert_eq!((b.quality.lost, b.quality.reordered), (150, 0), "{:?}", b.quality);
    }
}
