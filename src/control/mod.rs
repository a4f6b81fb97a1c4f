//! Stage 4, how to fly it: the reference trajectories (`trajectory`), the position controller
//! with its thrust map (`position`), one cycle of observer + controller (`cycle`), the control
//! step with all its rules that the companion, the replay and the experiments call (`step`), and
//! the command it produces for the wire (`command`).
//!
//! Pure: may use `frames`, `estimation`, `planning` and `link::messages`; must not use `flight`,
//! `cmd` or `link::connection`.

pub mod command;
mod cycle;
pub mod position;
pub mod step;
pub mod trajectory;

pub use position::{AttitudeThrust, ControlGains, PositionController, Reference, ThrustBound, normalised_thrust};
