//! `wind-driver`: parse the command line and hand it to the subcommand (`cmd/`).

use std::process::ExitCode;
use wind_driver::cmd;
use wind_driver::cmd::cli::{Cli, Command};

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
