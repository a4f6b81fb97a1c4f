//! Stage 2, what the vehicle is doing: the state assembled and validated from telemetry
//! (`state`), its velocity corrected by its position (`conditioning`), the wind observers WSO /
//! IWSO that estimate the disturbance force (`observer`), and the slow wind product for the
//! planner and the ground station (`wind_filter`).
//!
//! Pure: values in, values out; no I/O and no clock (time comes in as numbers). May use `frames`
//! and `link::messages` types only; must not use `planning`, `control`, `flight` or `cmd`.

pub mod clock_restart;
pub mod conditioning;
pub mod identify;
pub mod observer;
pub mod state;
pub mod wind_filter;
