//! Wind-Driver: a MAVLink offboard companion that flies quadrotors precisely in strong wind.
//!
//! The folders are the stages of the data flow, in order, each using only earlier ones:
//! `link` (MAVLink I/O and message building) -> `estimation` (vehicle state, wind observers) ->
//! `planning` (the wind-aware planner) -> `control` (references, position controller, the control
//! cycle, the command for the wire) -> `flight` (engagement, missions, the async runtime) ->
//! `cmd` (the subcommands). `frames` (NED/FRD, gravity) sits under all of them; `config` (the
//! companion's TOML file) gathers the stages' settings for `flight` and `cmd`; `plots` draws logs.
//! Only `cmd` (demo, experiments, bench) uses the simulator (`wind_sitl`) and the test equipment
//! (`wind_testkit`); what the companion shares with the simulator is the crate `wind_common`.
//! `estimation`, `planning` and `control` are pure: values in, values out, no I/O and no clock,
//! so replay, the experiments and the tests reuse them unchanged. `tests/layout.rs` checks the
//! order of imports.
//!
//! Frames: the companion works in the wire's own convention, local NED and body FRD.

pub mod cmd;
pub mod config;
pub mod control;
pub mod estimation;
pub mod flight;
pub mod frames;
pub mod link;
pub mod planning;
pub mod plots;
pub mod replay;
