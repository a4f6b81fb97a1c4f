//! Stage 5, the flight: the engagement state machine from "nothing heard" to "landed and
//! disarmed" (`engage`, pure), missions (`mission`, pure), and the async runtime that ties the
//! link to the stages (`runtime`: per-message handling and the control step; `fly`: the loop,
//! the heartbeat and the failsafe policy). `summary` holds what a flight is given and returns.
//! Over a known world, `route` plans the mission's legs before takeoff and runs the replanner
//! thread; `replan` is the in-flight policy of when to replan and what to keep. `own_commands`
//! answers what a ground station asks the companion itself. `observed` is what the runtime
//! knows of the autopilot at an instant, which the engagement decides on.
//!
//! May use every earlier stage (`link`, `estimation`, `planning`, `control`) and `config`;
//! only `cmd` and `plots` use it.

mod airborne;
pub mod autopilot;
pub mod engage;
pub mod estimator_health;
pub mod fence;
pub mod flight_log;
mod fly;
pub mod mission;
pub mod observed;
mod own_commands;
mod replan;
pub mod route;
mod runtime;
mod runtime_health;
pub(crate) mod streams;
pub mod summary;
mod touchdown;
mod tube;

pub use fly::{fly, preflight};
pub use summary::{Flight, FlightSummary, FlyOptions, LogRow, explain_ack};
