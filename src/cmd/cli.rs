//! The `wind-driver` command line: the global flags and the subcommands, each with its `Args`
//! (in its own module). Here, not in `main.rs`, so that tests can parse the documented commands.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "wind-driver",
    version,
    about = "Wind-aware MAVLink offboard companion for quadrotors"
)]
pub struct Cli {
    /// More log: -v debug, -vv trace (RUST_LOG, when set, wins: RUST_LOG=wind_driver=debug).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Less log: -q warnings and errors only, -qq errors only, -qqq none.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub quiet: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Fly a mission on a real (or simulated) autopilot.
    Fly(crate::cmd::fly::Args),
    /// Measure speed: a control cycle, the telemetry-to-command latency over loopback, the tlog
    /// decoder and the planner (JSON with --json).
    Bench(crate::cmd::bench::Args),
    /// Run one of the paper's experiments headless: observer (r4, r10, r7, delay) or planner
    /// (r3, r6, r1, r2, r5).
    Experiment(crate::cmd::experiment::Args),
    /// Fly the default windy mission against the bundled simulator, in-process, faster than real time.
    Demo(crate::cmd::demo::Args),
    /// Replay a recorded .tlog through the companion's state and observer, or re-emit it to a link.
    Replay(crate::cmd::replay::Args),
    /// Fit the companion's vehicle model (hover throttle, drag) to a recorded flight.
    Identify(crate::cmd::identify::Args),
    /// Fly many seeded lockstep flights from one spec (config/sweeps/), on the local cores or as
    /// one shard of a Slurm array or Kubernetes Indexed Job; `sweep merge` joins the shards.
    Sweep(crate::cmd::sweep::Args),
}
