//! The truth: the vehicle's rigid-body and rotor physics, its airframe parameters, the wind and
//! the obstacle world. Inside this folder the frames are ENU world and FLU body.
//!
//! May use: `frames`, `config_file`. Must not use: `autopilot`, `vehicle`, `server` (the physics
//! knows nothing of MAVLink or of who commands it).

pub mod dynamics;
pub mod ground;
pub mod vehicle_params;
pub mod wind;
/// The obstacle world's file format and geometry, shared with the companion.
pub use wind_common::world;
