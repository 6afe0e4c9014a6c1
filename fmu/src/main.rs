//! `fmu` packaging: will build the navigator and plant FMUs; the FMI layer is not written yet.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("fmu: the FMI 2.0 co-simulation FMUs are not built yet");
    ExitCode::from(2)
}
