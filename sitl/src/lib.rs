//! `wind-sitl`: a MAVLink-speaking quadrotor simulator with wind.
//!
//! Folders, each reaching only downward (no import circles):
//! `frames` (ENU/FLU inside, NED/FRD on the wire; home) <- `physics` (truth: rigid body, rotors,
//! airframe, wind, world) <- `autopilot` (emulated PX4 / ArduPilot) <- `vehicle` (physics +
//! autopilot + telemetry, no I/O) <- `server` (links, pacing, tlog) <- `main`.
//! `bench` drives `vehicle` without sockets; `config_file` and `cli_error` are shared helpers.

pub mod autopilot;
pub mod bench;
pub mod cli_error;
pub mod config_file;
pub mod frames;
pub mod physics;
pub mod server;
pub mod vehicle;
