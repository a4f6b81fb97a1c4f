//! `wind-sitl`: a MAVLink-speaking quadrotor simulator with wind.
//!
//! Layers, each reaching only downward:
//! `dynamics` (truth physics) <- `wind`, `world` <- `autopilot` (emulated PX4 / ArduPilot)
//! <- `vehicle` (physics + autopilot + telemetry, no I/O) <- `server` (sockets, pacing, tlog).
//! `headless` drives `vehicle` without sockets for batch runs and benchmarks.

pub mod autopilot;
pub mod bench;
pub mod cli_error;
pub mod config_file;
pub mod dynamics;
pub mod frames;
pub mod link;
pub mod server;
pub mod telemetry;
pub mod tlog;
pub mod vehicle;
pub mod vehicle_params;
pub mod wind;
pub mod world;
