"""The robot for ARM boards: built for aarch64 and for 32-bit armv7 (the glibc 2.17 baseline), run
under qemu, it gives the same results as on this machine, bit for bit: the simulated run through
the MAVLink runtime and without it, and the core's FMU reference results. An AGV's board then
drives as the simulator and the FMU predict.

The binaries come from `scripts/prepare-python-tests` where `scripts/cross-tools` has installed
the ARM targets, zig, qemu-user and the ARM C libraries, in the `fast-release` profile: the
release profile without its whole-program optimisation (the same code and the same outputs,
built in less time; the armv7 ones are those that `scripts/test` built for the core's tests on
that board). This machine's are those the other tests run (tests/python/paths.py): the same
bits from a build with other optimisations. Where they are missing the tests are skipped with
the reason, except under CI (`CI` set), where that is a failure."""

import os
import shutil
import subprocess

import pytest

from fmuhelp import NAV_REPLAY, REFERENCE, ROBOT, TARGET, elf_header

# The cargo profile of the ARM binaries (see the module docs).
PROFILE = "fast-release"

# Each board: the Rust target, qemu, the C library's root, and the ELF class and machine of its
# binaries (2 and 183: 64-bit AArch64; 1 and 40: 32-bit ARM).
BOARDS = {
    "aarch64": ("aarch64-unknown-linux-gnu", "qemu-aarch64", "/usr/aarch64-linux-gnu", 2, 183),
    "armv7": ("armv7-unknown-linux-gnueabihf", "qemu-arm", "/usr/arm-linux-gnueabihf", 1, 40),
}


def built(board, binary):
    """The path of `binary` built for `board`."""
    return TARGET / BOARDS[board][0] / PROFILE / binary


def arm(board, binary, *args):
    """`binary` for `board` run under qemu with `args`; its standard output."""
    _, qemu, sysroot, _, _ = BOARDS[board]
    exe = built(board, binary)
    if not (exe.is_file() and shutil.which(qemu)):
        reason = f"no {board} {binary} or no {qemu}; scripts/cross-tools and scripts/prepare-python-tests build them"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    p = subprocess.run([qemu, "-L", sysroot, str(exe), *args], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def native(exe, *args):
    return subprocess.run([str(exe), *args], check=True, capture_output=True, text=True, timeout=300).stdout


@pytest.mark.parametrize("board", BOARDS)
def test_the_binaries_are_for_the_board(board):
    _, _, _, elf_class, machine = BOARDS[board]
    arm(board, "robot", "--version")
    for binary in ("robot", "nav-replay"):
        head = built(board, binary).read_bytes()[:20]
        assert elf_header(head) == (elf_class, machine)


@pytest.mark.parametrize("board", BOARDS)
@pytest.mark.parametrize("world,extra", [("paper", []), ("paper", ["--direct"]), ("u-trap", []), ("clutter", ["--direct"])])
def test_robot_sim_gives_the_same_run_on_the_board(board, world, extra):
    args = ["sim", "--world", world, "--json", *extra]
    on_arm = arm(board, "robot", *args)
    assert on_arm == native(ROBOT, *args)
    assert '"steps"' in on_arm


@pytest.mark.parametrize("board", BOARDS)
def test_the_core_gives_the_fmu_references_on_the_board(board):
    inputs = str(REFERENCE / "agvnav_in.csv")
    assert arm(board, "nav-replay", "record", "paper", "10") == (REFERENCE / "agvnav_in.csv").read_text()
    assert arm(board, "nav-replay", "replay", inputs) == (REFERENCE / "agvnav_ref.csv").read_text()
    assert arm(board, "nav-replay", "plant", "0.3", "0.25", "5") == (REFERENCE / "agvplant_ref.csv").read_text()
    assert native(NAV_REPLAY, "replay", inputs) == (REFERENCE / "agvnav_ref.csv").read_text()
