"""The robot for an ARM board: built for aarch64 (the glibc 2.17 baseline), run under qemu, it
gives the same results as on this machine, bit for bit: the simulated run through the MAVLink
runtime and without it, and the core's FMU reference results. An AGV's board then drives as
the simulator and the FMU predict.

The binaries come from `scripts/prepare-python-tests` where `scripts/cross-tools` has installed
the aarch64 target, zig, qemu-user and the arm64 C library. Where they are missing the tests are
skipped with the reason, except under CI (`CI` set), where that is a failure."""

import os
import shutil
import subprocess

import pytest

from fmuhelp import NAV_REPLAY, REFERENCE, ROBOT, ROOT

ARM = ROOT / "target" / "aarch64-unknown-linux-gnu" / "release"
SYSROOT = "/usr/aarch64-linux-gnu"


def arm(binary, *args):
    """`binary` for aarch64 run under qemu with `args`; its standard output."""
    exe = ARM / binary
    if not (exe.is_file() and shutil.which("qemu-aarch64")):
        reason = f"no aarch64 {binary} or no qemu-aarch64; scripts/cross-tools and scripts/prepare-python-tests build them"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    p = subprocess.run(["qemu-aarch64", "-L", SYSROOT, str(exe), *args], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def native(exe, *args):
    return subprocess.run([str(exe), *args], check=True, capture_output=True, text=True, timeout=300).stdout


def test_the_binaries_are_for_aarch64():
    arm("robot", "--version")
    for binary in ("robot", "nav-replay"):
        head = (ARM / binary).read_bytes()[:20]
        # ELF, 64-bit, little-endian; e_machine 183 is AArch64.
        assert head[:4] == b"\x7fELF" and head[4] == 2 and head[5] == 1 and int.from_bytes(head[18:20], "little") == 183


@pytest.mark.parametrize("world,extra", [("paper", []), ("paper", ["--direct"]), ("u-trap", []), ("clutter", ["--direct"])])
def test_robot_sim_gives_the_same_run_on_aarch64(world, extra):
    args = ["sim", "--world", world, "--json", *extra]
    on_arm = arm("robot", *args)
    assert on_arm == native(ROBOT, *args)
    assert '"steps"' in on_arm


def test_the_core_gives_the_fmu_references_on_aarch64():
    inputs = str(REFERENCE / "agvnav_in.csv")
    assert arm("nav-replay", "record", "paper", "10") == (REFERENCE / "agvnav_in.csv").read_text()
    assert arm("nav-replay", "replay", inputs) == (REFERENCE / "agvnav_ref.csv").read_text()
    assert arm("nav-replay", "plant", "0.3", "0.25", "5") == (REFERENCE / "agvplant_ref.csv").read_text()
    assert native(NAV_REPLAY, "replay", inputs) == (REFERENCE / "agvnav_ref.csv").read_text()
