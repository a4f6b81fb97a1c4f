//! Stage 1, the wire: the MAVLink connection to the autopilot and the messages the companion
//! builds for it (later also tlog I/O and signing).
//!
//! `messages`, `modes`, `budget`, `sources`, `statustext` (chunk reassembly), `tlog` (the reader)
//! and `url` are pure (plain values in, `MavMessage` out) and any stage may use them.
//! `connection` is runtime (tokio sockets, serial, reconnection): only `flight` and `cmd` use it,
//! never the pure stages. This folder uses nothing else of the crate.

pub mod budget;
pub mod connection;
pub mod messages;
pub mod modes;
pub mod recorder;
pub mod signing;
pub mod sources;
pub mod statustext;
pub mod tlog;
pub mod udpin;
pub mod url;

pub use connection::{Link, LinkEvent, check_url, open};

/// Now, on the async runtime's clock: the wall clock, except on a lockstep flight (`sweep`,
/// `demo --lockstep`), whose paused clock moves only when every task waits. Every time the
/// companion stamps or compares comes from here, so that such a flight is the same every time.
pub fn now() -> std::time::Instant {
    tokio::time::Instant::now().into_std()
}
