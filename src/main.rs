//! `wind-driver`: the MAVLink offboard companion. The companion itself (link, controller,
//! observer, planner) is not built yet; until it is, this binary points at the simulator.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!(
        "wind-driver: the companion is not built yet. Run the simulator with \
         `cargo run --release -p wind-driver-sitl -- --help`."
    );
    ExitCode::from(2)
}
