//! Wind-Driver: a MAVLink offboard companion that flies quadrotors precisely in strong wind.
//!
//! Data flows one way: link (MAVLink I/O) -> `state` -> (observer) -> `control` -> `command` -> link.
//! `state`, `control`, `trajectory`, `mission` and `engage` are pure: values in, values out, no
//! I/O and no clock, so `replay`, `experiment` and tests reuse them unchanged. `companion` is the
//! async runtime around them; `demo` flies it against the bundled simulator (`wind_sitl`).
//!
//! Frames: the companion works in the wire's own convention, local NED and body FRD.

pub mod bench;
pub mod command;
pub mod companion;
pub mod config;
pub mod control;
pub mod cycle;
pub mod demo;
pub mod engage;
pub mod experiment;
pub mod link;
pub mod mission;
pub mod observer;
pub mod plots;
pub mod state;
pub mod trajectory;

pub use wind_sitl as sitl;
