//! `wind-sitl`: a MAVLink-speaking quadrotor simulator with wind.
//!
//! Layers, each reaching only downward:
//! `dynamics` (truth physics) <- `wind`, `world` <- `autopilot` (emulated PX4 / ArduPilot)
//! <- `vehicle` (physics + autopilot + telemetry, no I/O) <- `server` (sockets, pacing, tlog).
//! `headless` drives `vehicle` without sockets for batch runs and benchmarks.

pub mod config_file;
pub mod dynamics;
pub mod frames;
pub mod vehicle_params;
pub mod wind;
pub mod world;
pub mod autopilot;
pub mod telemetry;
pub mod vehicle;
pub mod link;
pub mod server;
pub mod tlog;
pub mod bench;
