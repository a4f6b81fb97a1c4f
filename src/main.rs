//! `wind-driver`: parse the command line and hand it to the subcommand (`cmd/`).

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use wind_driver::cmd;

#[derive(Parser)]
#[command(
    name = "wind-driver",
    version,
    about = "Wind-aware MAVLink offboard companion for quadrotors"
)]
struct Cli {
    /// More log: -v debug, -vv trace (RUST_LOG, when set, wins: RUST_LOG=wind_driver=debug).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Less log: -q warnings and errors only, -qq errors only, -qqq none.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    quiet: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly a mission on a real (or simulated) autopilot.
    Fly(cmd::fly::Args),
    /// Measure speed: a control cycle, the telemetry-to-command latency over loopback, the tlog
    /// decoder and the planner (JSON with --json).
    Bench(cmd::bench::Args),
    /// Run one of the paper's experiments headless: observer (r4, r10, r7, delay) or planner
    /// (r3, r6, r1, r2, r5).
    Experiment(cmd::experiment::Args),
    /// Fly the default windy mission against the bundled simulator, in-process, faster than real time.
    Demo(cmd::demo::Args),
    /// Replay a recorded .tlog through the companion's state and observer, or re-emit it to a link.
    Replay(cmd::replay::Args),
    /// Fit the companion's vehicle model (hover throttle, drag) to a recorded flight.
    Identify(cmd::identify::Args),
    /// Fly many seeded lockstep flights from one spec (config/sweeps/), on the local cores or as
    /// one shard of a Slurm array or Kubernetes Indexed Job; `sweep merge` joins the shards.
    Sweep(cmd::sweep::Args),
}

fn main() -> ExitCode {
    let cli = match wind_common::cli::parse::<Cli>() {
        Ok(c) => c,
        Err(wind_common::cli::Stop::Error(usage)) => return cmd::fail(usage, 2),
        Err(wind_common::cli::Stop::Printed(code)) => return ExitCode::from(code),
    };
    // A sweep's flights keep their own lines (phases, replans) to themselves unless -v.
    let quieter = if matches!(cli.command, Command::Sweep(_)) {
        cmd::sweep::QUIETER_LOG
    } else {
        ""
    };
    wind_common::cli::init_log_filtered(cli.verbose, cli.quiet, quieter);
    // `fly` is one link and one control loop: a single-threaded runtime spares the wake-ups
    // between worker threads, which cost it two thirds of its CPU. `demo` and `bench` also run
    // the simulator in the process, on a second worker.
    let mut builder = if matches!(cli.command, Command::Fly(_)) {
        tokio::runtime::Builder::new_current_thread()
    } else {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(2);
        b
    };
    let rt = match builder.enable_all().build() {
        Ok(rt) => rt,
        Err(e) => return cmd::fail(format!("cannot start the async runtime: {e}"), 1),
    };
    match cli.command {
        Command::Fly(a) => cmd::fly::run(a, &rt),
        Command::Bench(a) => cmd::bench::run(a, &rt),
        Command::Experiment(a) => cmd::experiment::run(a),
        Command::Demo(a) => cmd::demo::run(a, &rt),
        Command::Replay(a) => cmd::replay::run(a, &rt),
        Command::Identify(a) => cmd::identify::run(a),
        Command::Sweep(a) => cmd::sweep::run(a),
    }
}
