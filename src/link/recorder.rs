//! The flight recorder: every frame the link sends and receives goes to a .tlog (8-byte
//! big-endian UNIX µs + the raw frame, as pymavlink and MAVExplorer read it), written by a thread
//! of its own so the control loop never waits on a disk. A full queue drops the frame and counts
//! it; a write error (a full or vanished disk) is reported once, counted, and the flight goes on.
//! The file is flushed every half second, so a killed process leaves a log readable up to then.
//! Frames are stamped on the monotonic clock, anchored to UNIX time once when the recording
//! starts: a companion computer without a real-time clock has its wall clock stepped by NTP or
//! GPS after boot, and the log's stamps must not jump with it. A step of the wall clock against
//! the anchor is counted and reported instead.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Frames queued between the link and the writer thread (about 4 s at full telemetry rates).
const QUEUE_FRAMES: usize = 2048;
const FLUSH_EVERY: Duration = Duration::from_millis(500);
/// How often the writer takes the queued frames (27 frames at the default rates; the queue holds
/// 2048).
const BATCH: Duration = Duration::from_millis(100);

#[derive(Debug, Default)]
pub struct RecorderStats {
    pub frames: AtomicU64,
    /// Frames lost because the writer fell behind.
    pub dropped: AtomicU64,
    /// Frames lost to write errors.
    pub write_errors: AtomicU64,
}

/// What a finished recording reports.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RecordingReport {
    pub path: String,
    pub frames: u64,
    pub dropped: u64,
    pub write_errors: u64,
    /// The first write error, in words.
    pub error: Option<String>,
    /// Times the wall clock stepped by more than a second against the recording's own clock
    /// (NTP or GPS setting it), and the largest step (s). The stamps did not follow them.
    pub wall_clock_steps: u64,
    pub largest_wall_clock_step_s: f64,
}

/// A wall-clock step smaller than this (s) is drift, not a step.
const WALL_STEP_S: f64 = 1.0;

/// The recording's clock: UNIX time read once, then the monotonic clock.
#[derive(Debug)]
pub struct RecordClock {
    anchor: Instant,
    anchor_unix_us: u64,
    /// The wall clock's offset from this clock at the last step (µs), and the steps seen.
    offset_us: AtomicI64,
    steps: AtomicU64,
    largest_step_us: AtomicU64,
}

impl RecordClock {
    /// Anchored at `mono`, which the wall clock reads as `wall`.
    pub fn new(mono: Instant, wall: SystemTime) -> Self {
        RecordClock {
            anchor: mono,
            anchor_unix_us: unix_us(wall),
            offset_us: AtomicI64::new(0),
            steps: AtomicU64::new(0),
            largest_step_us: AtomicU64::new(0),
        }
    }

    /// The stamp (UNIX µs) of `mono`, when the wall clock reads `wall`; a wall clock that moved
    /// by more than a second since the last look is counted as a step.
    pub fn stamp(&self, mono: Instant, wall: SystemTime) -> u64 {
        let us = self.anchor_unix_us + mono.saturating_duration_since(self.anchor).as_micros() as u64;
        let offset = unix_us(wall) as i64 - us as i64;
        let last = self.offset_us.load(Ordering::Relaxed);
        if (offset - last).unsigned_abs() as f64 > WALL_STEP_S * 1e6 {
            self.offset_us.store(offset, Ordering::Relaxed);
            self.steps.fetch_add(1, Ordering::Relaxed);
            self.largest_step_us
                .fetch_max((offset - last).unsigned_abs(), Ordering::Relaxed);
            tracing::warn!(
                "the wall clock stepped by {:+.3} s during the recording; the tlog's stamps keep the monotonic clock",
                (offset - last) as f64 * 1e-6
            );
        }
        us
    }
}

fn unix_us(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// Where the link hands its frames (cheap to clone into each task).
#[derive(Clone)]
pub struct RecordTx {
    tx: SyncSender<Option<Vec<u8>>>,
    /// Wait for room instead of dropping (a lockstep flight, whose clock waits too).
    lossless: bool,
    stats: Arc<RecorderStats>,
    clock: Arc<RecordClock>,
}

impl RecordTx {
    /// Queue one raw frame, stamped now; never waits.
    pub fn record(&self, frame: &[u8]) {
        let us = self.clock.stamp(Instant::now(), SystemTime::now());
        let mut rec = Vec::with_capacity(8 + frame.len());
        // The low two bits carry the link number for pymavlink; ours is link 0.
        rec.extend_from_slice(&(us & !3).to_be_bytes());
        rec.extend_from_slice(frame);
        let sent = if self.lossless {
            self.tx.send(Some(rec)).is_ok()
        } else {
            self.tx.try_send(Some(rec)).is_ok()
        };
        if !sent {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

pub struct Recorder {
    path: PathBuf,
    tx: RecordTx,
    thread: std::thread::JoinHandle<Option<String>>,
}

impl Recorder {
    /// Create the file (an error here is the user's: a bad `--out`) and start the writer.
    pub fn create(path: &Path) -> std::io::Result<Recorder> {
        Recorder::create_with(path, false)
    }

    /// `create`; `lossless`: a full queue makes the sender wait instead of dropping the frame.
    /// Only for a lockstep flight: on a real link the control loop must never wait for a disk,
    /// but a lockstep flight's clock stops while it waits, and 200x real time outruns the writer.
    pub fn create_with(path: &Path, lossless: bool) -> std::io::Result<Recorder> {
        let file = File::create(path)?;
        let (tx, rx) = sync_channel(QUEUE_FRAMES);
        let stats = Arc::new(RecorderStats::default());
        let (s, p) = (stats.clone(), path.to_path_buf());
        let thread = std::thread::Builder::new()
            .name("tlog-recorder".into())
            .spawn(move || write_loop(BufWriter::new(file), rx, &s, &p))?;
        Ok(Recorder {
            path: path.to_path_buf(),
            tx: RecordTx {
                tx,
                lossless,
                stats,
                clock: Arc::new(RecordClock::new(Instant::now(), SystemTime::now())),
            },
            thread,
        })
    }

    pub fn sender(&self) -> RecordTx {
        self.tx.clone()
    }

    /// Flush what is queued, stop the writer and report.
    pub fn finish(self) -> RecordingReport {
        let _ = self.tx.tx.send(None);
        let error = self
            .thread
            .join()
            .unwrap_or_else(|_| Some("the recorder thread panicked".into()));
        let s = &self.tx.stats;
        RecordingReport {
            path: self.path.display().to_string(),
            frames: s.frames.load(Ordering::Relaxed),
            dropped: s.dropped.load(Ordering::Relaxed),
            write_errors: s.write_errors.load(Ordering::Relaxed),
            error,
            wall_clock_steps: self.tx.clock.steps.load(Ordering::Relaxed),
            largest_wall_clock_step_s: self.tx.clock.largest_step_us.load(Ordering::Relaxed) as f64 * 1e-6,
        }
    }
}

fn write_loop(
    mut out: BufWriter<File>,
    rx: Receiver<Option<Vec<u8>>>,
    stats: &RecorderStats,
    path: &Path,
) -> Option<String> {
    let mut first_error: Option<String> = None;
    let fail = |e: std::io::Error, lost: u64, first: &mut Option<String>| {
        stats.write_errors.fetch_add(lost, Ordering::Relaxed);
        if first.is_none() {
            let why = format!(
                "recording to {}: {e}; the flight goes on, lost frames are counted",
                path.display()
            );
            tracing::error!("{why}");
            *first = Some(why);
        }
    };
    let mut last_flush = Instant::now();
    // The writer wakes every `BATCH` and takes what queued meanwhile, rather than being woken
    // for each frame: at 500 frames a second the per-frame wake-ups cost more CPU than the
    // companion's whole control loop.
    'run: loop {
        std::thread::sleep(BATCH);
        loop {
            match rx.try_recv() {
                Ok(Some(rec)) => match out.write_all(&rec) {
                    Ok(()) => {
                        stats.frames.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => fail(e, 1, &mut first_error),
                },
                Ok(None) | Err(TryRecvError::Disconnected) => break 'run,
                Err(TryRecvError::Empty) => break,
            }
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            last_flush = Instant::now();
            if let Err(e) = out.flush() {
                fail(e, 0, &mut first_error);
            }
        }
    }
    if let Err(e) = out.flush() {
        fail(e, 0, &mut first_error);
    }
    first_error
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_reach_the_file_readable_and_a_vanished_disk_is_counted() {
        let dir = std::env::temp_dir().join(format!("wd-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.tlog");
        let r = Recorder::create(&path).unwrap();
        let tx = r.sender();
        let hb = crate::link::tlog::encode(
            mavlink::MavHeader::default(),
            &crate::link::messages::heartbeat(),
            mavlink::MavlinkVersion::V2,
        );
        for _ in 0..100 {
            tx.record(&hb);
        }
        let rep = r.finish();
        assert_eq!((rep.frames, rep.dropped, rep.write_errors), (100, 0, 0), "{rep:?}");
        let c = crate::link::tlog::read(&std::fs::read(&path).unwrap(), |_| {});
        assert_eq!(c.messages, 100);
        // /dev/full: every write fails; reported once, counted, nothing panics.
        if let Ok(r) = Recorder::create(Path::new("/dev/full")) {
            let tx = r.sender();
            for _ in 0..5000 {
                tx.record(&hb);
            }
            let rep = r.finish();
            assert!(rep.error.as_deref().is_some_and(|e| e.contains("/dev/full")), "{rep:?}");
            assert!(rep.write_errors + rep.dropped > 0 && rep.frames < 5000, "{rep:?}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn stamps_keep_the_monotonic_clock_when_the_wall_clock_steps() {
        let t0 = Instant::now();
        let w0 = UNIX_EPOCH + Duration::from_secs(1_000_000);
        let c = RecordClock::new(t0, w0);
        let at = |s: u64| t0 + Duration::from_secs(s);
        assert_eq!(c.stamp(at(1), w0 + Duration::from_secs(1)), 1_000_001_000_000);
        // NTP sets the clock an hour ahead: the stamps go on from the anchor, the step is counted.
        let stepped = w0 + Duration::from_secs(3602);
        assert_eq!(c.stamp(at(2), stepped), 1_000_002_000_000);
        assert_eq!(c.stamp(at(3), stepped + Duration::from_secs(1)), 1_000_003_000_000);
        assert_eq!(c.steps.load(Ordering::Relaxed), 1, "one step, counted once");
        assert_eq!(c.largest_step_us.load(Ordering::Relaxed), 3_600_000_000);
        // Drift of a few milliseconds is no step.
        let _ = c.stamp(at(4), stepped + Duration::from_millis(2_004));
        assert_eq!(c.steps.load(Ordering::Relaxed), 1);
    }
}
