//! Stage 4, how to fly it: the reference trajectories (`trajectory`), the position controller
//! with its thrust map (`position`), one control cycle of observer + controller shared by the
//! companion and the experiments (`cycle`), and the command it produces for the wire (`command`).
//!
//! Pure: may use `frames`, `estimation`, `planning` and `link::messages`; must not use `flight`,
//! `cmd` or `link::connection`.

pub mod command;
pub mod cycle;
pub mod position;
pub mod trajectory;

pub use position::{AttitudeThrust, ControlGains, PositionController, Reference, normalised_thrust};
