//! Telling an autopilot's reboot from a late copy. A rebooted autopilot's clock starts again
//! near zero, so its samples land seconds behind the latest taken; so do the samples of a second,
//! lagging path to the same autopilot (a radio beside a WiFi bridge, a MAVLink router with a
//! buffer), whenever the live path stalls for a few samples. The lagging path's samples are
//! copies of samples already taken, bit for bit with their stamps; a rebooted autopilot's are
//! new. So a run of far-behind samples is a restart only if none is a copy.

use std::collections::VecDeque;
use std::hash::{Hash, Hasher};

/// A sample this far (s) behind the latest accepted one is no reordered datagram but a clock
/// that started again (an autopilot reboot); `RESTART_CONFIRM` of them in a row, in order among
/// themselves and none a copy, confirm it: the state then starts again from them.
pub const CLOCK_RESTART_BACK_S: f64 = 2.0;
const RESTART_CONFIRM: u32 = 5;
/// How long (vehicle s) the samples taken are remembered, to know a copy: a path lagging more
/// than this behind the live one is not told from a reboot.
pub const COPIES_WINDOW_S: f64 = 10.0;

/// What a sample is to the clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Not far behind: judged against its stream's last sample as usual.
    OnClock,
    /// Far behind, not (yet) a confirmed restart: refused as out of order.
    Behind,
    /// A copy of a sample already taken: refused as a repeat, never a restart.
    Copy,
    /// The fifth far-behind sample in a row: the clock started again.
    Restart,
}

/// A sample's identity: its stream, stamp and values as sent, hashed.
pub fn fingerprint(stream: usize, time_boot_ms: u32, values: &[f32]) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    (stream, time_boot_ms).hash(&mut h);
    values.iter().for_each(|v| v.to_bits().hash(&mut h));
    h.finish()
}

#[derive(Debug, Clone, Default)]
pub struct ClockWatch {
    /// Far-behind samples in a row: the latest of each stream on that clock (s), and how many.
    candidate: Option<([Option<f64>; 2], u32)>,
    /// The samples taken over the last `COPIES_WINDOW_S`: (vehicle s, fingerprint), oldest first.
    taken: VecDeque<(f64, u64)>,
}

impl ClockWatch {
    /// Judge a sample at `t` (s) of `stream` (0 attitude, 1 position), `latest` the newest taken
    /// on any stream.
    pub fn judge(&mut self, t: f64, latest: Option<f64>, stream: usize, fp: u64) -> Verdict {
        if !latest.is_some_and(|l| t < l - CLOCK_RESTART_BACK_S) {
            return Verdict::OnClock;
        }
        if self.taken.iter().any(|&(_, f)| f == fp) {
            return Verdict::Copy;
        }
        let (mut lasts, k) = self.candidate.unwrap_or(([None, None], 0));
        if lasts[stream].is_some_and(|c| t <= c) {
            return Verdict::Behind;
        }
        lasts[stream] = Some(t);
        if k + 1 < RESTART_CONFIRM {
            self.candidate = Some((lasts, k + 1));
            return Verdict::Behind;
        }
        *self = ClockWatch::default();
        Verdict::Restart
    }

    /// A sample at `t` was taken: whatever lagged far behind before it was stray, not a restart.
    pub fn taken(&mut self, t: f64, fp: u64) {
        self.candidate = None;
        self.taken.push_back((t, fp));
        while self.taken.front().is_some_and(|&(old, _)| old < t - COPIES_WINDOW_S) {
            self.taken.pop_front();
        }
    }

    pub fn reset(&mut self) {
        *self = ClockWatch::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 60 s of samples at 100 Hz taken, then the live path stalls and only the lagging path
    /// speaks for `n` samples, 3 s behind: copies, never a restart. Then a rebooted autopilot's
    /// new samples at 0.8 s: a restart on the fifth.
    #[test]
    fn a_lagging_copy_is_never_a_restart_and_new_samples_far_behind_are() {
        let mut w = ClockWatch::default();
        let values = |ms: u32| [ms as f32 * 1e-3, 0.5, -0.25];
        for k in 0..6000u32 {
            let ms = 10 * k;
            w.taken(f64::from(ms) * 1e-3, fingerprint(0, ms, &values(ms)));
        }
        let latest = Some(59.99);
        for k in 0..150u32 {
            let ms = 56_000 + 10 * k;
            let v = w.judge(f64::from(ms) * 1e-3, latest, 0, fingerprint(0, ms, &values(ms)));
            assert_eq!(v, Verdict::Copy, "{ms}");
        }
        // A copy older than the window is not known: it counts toward a restart like a new one.
        let ms = 45_000;
        assert_eq!(
            w.judge(45.0, latest, 0, fingerprint(0, ms, &values(ms))),
            Verdict::Behind
        );
        let mut w2 = w.clone();
        w2.taken(60.0, 1);
        let rebooted: Vec<Verdict> = (0..5u32)
            .map(|k| {
                let ms = 800 + 10 * k;
                w2.judge(f64::from(ms) * 1e-3, latest, 0, fingerprint(0, ms, &[0.1, 0.2, 0.3]))
            })
            .collect();
        assert_eq!(rebooted[..4], [Verdict::Behind; 4]);
        assert_eq!(rebooted[4], Verdict::Restart);
        // The same stamp as a sample taken, other values: new, not a copy.
        let mut w3 = ClockWatch::default();
        w3.taken(57.0, fingerprint(0, 57_000, &values(57_000)));
        assert_eq!(
            w3.judge(57.0, Some(60.0), 0, fingerprint(0, 57_000, &[9.0, 9.0, 9.0])),
            Verdict::Behind
        );
    }

    /// Through the state assembler, as the link feeds it: a second path 3 s behind delivers
    /// copies while the live one stalls for half a second; no reboot, the state runs on the live
    /// clock, the copies are counted as repeats. Then a real reboot is still seen.
    #[test]
    fn the_assembler_takes_a_lagging_path_for_copies_and_a_reboot_for_a_reboot() {
        use crate::estimation::state::StateAssembler;
        let mut s = StateAssembler::new(0.3);
        let q = |ms: u32| [1.0, 0.0, 0.0, (ms as f32 * 1e-5).min(0.01)];
        let p = |ms: u32| [ms as f32 * 1e-3, 0.0, -2.0];
        let feed = |s: &mut StateAssembler, ms: u32| {
            let a = s.on_attitude_quaternion(ms, q(ms), [0.0; 3], 0.0);
            let b = s.on_local_position(ms, p(ms), [1.0, 0.0, 0.0], 0.0);
            (a, b)
        };
        for k in 0..6000u32 {
            let (a, b) = feed(&mut s, 10 * k);
            assert!(a.is_ok() && b.is_ok());
        }
        for k in 0..50u32 {
            let (a, b) = feed(&mut s, 56_990 + 10 * k);
            assert!(a.is_err() && b.is_err(), "a copy was taken at {k}");
        }
        assert!(s.take_clock_restart().is_none(), "a lagging path is no reboot");
        assert!(
            s.rejected.repeated >= 100 && s.rejected.clock_restart == 0,
            "{:?}",
            s.rejected
        );
        assert!(feed(&mut s, 60_000).0.is_ok(), "the live clock runs on");
        for k in 0..5u32 {
            let ms = 800 + 10 * k;
            let _ = s.on_attitude_quaternion(ms, [0.0, 0.0, 0.0, 1.0], [0.0; 3], 0.0);
            let _ = s.on_local_position(ms, [0.0; 3], [0.0; 3], 0.0);
        }
        assert!(s.take_clock_restart().is_some(), "{:?}", s.rejected);
    }
}
