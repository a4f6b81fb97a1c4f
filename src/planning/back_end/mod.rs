//! The back end (docs/maths.md §6–§7): trajectory optimisation.
//!
//! The front end (W-A*) hands over a pruned waypoint polyline; this module turns it into a smooth,
//! collision-free, wind-aware uniform cubic B-spline by solving a sequence of convex SOCPs with
//! Clarabel, and evaluates the propulsion energy of the result.
//!
//! * [`common`] — [`PlanError`], the [`Clearance`] map trait, [`Wind`], [`BoxObstacles`].
//! * [`bspline`] — uniform cubic B-spline maths (evaluation, sampling, polyline resampling, end states).
//! * `socp` (private) — one convex sub-problem (docs/maths.md §6.2) for a fixed knot span.
//! * [`config`] — [`BackendConfig`], the tuning knobs with the paper's defaults (docs/maths.md §8).
//! * [`optimise`] — re-linearisation, post-checks, [`Plan`].
//! * `time_allocation` (private) — the minimum-time knot span in a few solves.
//! * [`receding`] — receding-horizon chaining (free terminal velocity) and the bench scenario.
//! * [`energy`] — momentum-theory propulsion energy (docs/maths.md §7).
//!
//! Frames: vectors are in the companion's local NED frame (z down). Only the thrust limits care
//! about the frame (gravity is `+g` along z); everything else is frame-agnostic.

pub mod bspline;
pub mod common;
pub mod config;
pub mod energy;
pub mod optimise;
pub mod receding;
mod socp;
mod time_allocation;

#[cfg(test)]
mod tests;

pub use bspline::{EndState, Sample, UniformBSpline};
pub use common::{BoxObstacles, Clearance, PlanError, Wind};
pub(crate) use common::{finite3, invalid};
pub use config::BackendConfig;
pub use energy::{EnergyConfig, EnergyReport, propulsion_energy};
pub use optimise::{Plan, PlanRequest, SolveStats, TerminalCondition, TimeAllocation, plan};
pub use receding::{RecedingConfig, plan_receding, rest_to_rest_min_time, stopping_speed, timed_path_min_time};
