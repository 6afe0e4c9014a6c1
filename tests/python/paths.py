"""Where the Python tests, the benchmark and the plot find what the Rust build made.

The tests run what `scripts/prepare-python-tests` builds: the host's binaries of `cargo build`
(target/debug) and the FMUs it packages from libraries of the `fast-release` profile
(target/fmu-tests). Every profile computes the same bits, and these build in less time (a
library from scratch: 51 s against 82 s; and no host release build at all). To test the release
build instead, set AGVNAV_BIN_DIR=target/release and AGVNAV_FMU_DIR=target/fmu (after `cargo
build --release --bins` and `cargo run --release -p fmu`). The benchmark and the plot always
take the release build, as users run it. All of them lie in cargo's target folder:
CARGO_TARGET_DIR when it is set, as for cargo and the scripts, else target/."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# Relative to the working folder, as cargo takes it.
TARGET = Path(os.environ.get("CARGO_TARGET_DIR") or ROOT / "target").resolve()


def _dir(variable, default):
    value = os.environ.get(variable)
    return (ROOT / value if value else TARGET / default).resolve()


# What the tests run.
BIN_DIR = _dir("AGVNAV_BIN_DIR", "debug")
FMU_DIR = _dir("AGVNAV_FMU_DIR", "fmu-tests")
ROBOT = BIN_DIR / "robot"
NAV_REPLAY = BIN_DIR / "nav-replay"

# What `cargo build --release --bins` and `cargo run --release -p fmu` make.
RELEASE_BIN_DIR = TARGET / "release"
RELEASE_FMU_DIR = TARGET / "fmu"


def fmu_files(folder):
    """The navigator, plant and trivial FMUs and the SSP that the packager writes to `folder`."""
    return (folder / "agvnav.fmu", folder / "agvplant.fmu", folder / "agvpass.fmu",
            folder / "agv_closed_loop.ssp")

# How to make what is missing.
PREPARE = "scripts/prepare-python-tests builds it"
