//! Two vehicles that answer as one system id (two simulators on one port, two vehicles left at
//! MAV_SYS_ID 1 on one radio network) merge into one stream of nonsense: positions jump between
//! them, and every command reaches both. One sender's MAVLink sequence numbers only go forward
//! (by one, or by a few over a lossy link); two interleaved senders go back and forth. Counting
//! the backward steps over a window tells them apart. Pure: the runtime feeds frames and time.

use std::collections::VecDeque;

/// Backward steps within `WINDOW_S` that mean two senders. A single sender over a reordering
/// link may step back now and then; two senders at telemetry rates step back tens of times a
/// second.
const BACKWARD_STEPS: usize = 10;
const WINDOW_S: f64 = 5.0;

#[derive(Debug, Clone, Default)]
pub struct SourceCheck {
    last_seq: Option<u8>,
    backward: VecDeque<f64>,
    /// All backward steps seen.
    pub backward_total: u64,
}

impl SourceCheck {
    /// A frame from the watched system and component with sequence `seq`, at local time `now`
    /// (s). Some(reason) once the frames look like two senders.
    pub fn on_frame(&mut self, seq: u8, now: f64) -> Option<String> {
        let last = self.last_seq.replace(seq)?;
        let step = seq.wrapping_sub(last);
        // A step of 128..=255 forward is a step back. A repeat (0) is not: routers and radios
        // may deliver a frame twice.
        if step >= 128 {
            self.backward_total += 1;
            self.backward.push_back(now);
        }
        while self.backward.front().is_some_and(|&t| now - t > WINDOW_S) {
            self.backward.pop_front();
        }
        (self.backward.len() >= BACKWARD_STEPS).then(|| {
            format!(
                "two senders answer as the same system and component: their sequence numbers interleave ({} steps back in {WINDOW_S:.0} s); give each vehicle its own MAV_SYS_ID",
                self.backward.len()
            )
        })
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
}
