//! `ground`: the ground station (sends goals, shows telemetry) — it comes with the MAVLink link.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("ground: the ground station comes with the MAVLink runtime and has no commands yet");
    ExitCode::from(2)
}
