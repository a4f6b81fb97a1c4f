//! Stage 2, what the vehicle is doing: the state assembled and validated from telemetry
//! (`state`), and the wind observers WSO / IWSO that estimate the disturbance force (`observer`).
//!
//! Pure: values in, values out; no I/O and no clock (time comes in as numbers). May use `frames`
//! and `link::messages` types only; must not use `planning`, `control`, `flight` or `cmd`.

pub mod observer;
pub mod state;
