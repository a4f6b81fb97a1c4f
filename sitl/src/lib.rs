//! `wind-sitl`: a MAVLink-speaking quadrotor simulator with wind.
//!
//! Folders, each reaching only downward (no import circles):
//! `frames` (ENU/FLU inside, NED/FRD on the wire; home) <- `physics` (truth: rigid body, rotors,
//! airframe, wind, world) <- `autopilot` (emulated PX4 / ArduPilot) <- `vehicle` (physics +
//! autopilot + telemetry, no I/O) <- `server` (links, pacing, tlog) <- `main`.
//! `bench` drives `vehicle` without sockets; `cli` is the command line `main` parses.
//! `frames`, `config_file` and `physics::world` are the crate `wind_common`, shared with the
//! companion.

// Shared with the companion (crate `wind_common`), kept under their old names here.
pub use wind_common::{config_file, frames};

pub mod autopilot;
pub mod bench;
pub mod cli;
pub mod physics;
pub mod server;
pub mod vehicle;
