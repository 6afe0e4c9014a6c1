"""Soak check of the FMUs' memory from Python: round after round, for the navigator and the plant,
load the library, instantiate, initialize, take 20 steps, save, serialize, restore and free an
FMU state, reset, free the instance and unload the library; print the process's resident memory
at a few rounds. A leak in any of these calls shows as memory that grows with the rounds.

Run: .venv/bin/python tests/python/soak_fmu.py [ROUNDS] (default 1200; after cargo build
--release --bins and cargo run --release -p fmu: the release build, as users run it)."""

import shutil
import sys

from fmpy.util import read_csv

from fmuhelp import NAV_INPUTS, REFERENCE, Slave, unzipped
from paths import RELEASE_FMU_DIR, fmu_files

NAV_FMU, PLANT_FMU, _, _ = fmu_files(RELEASE_FMU_DIR)


def resident_kib():
    """The process's resident set, KiB (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 // 1024


def one_round(path, unzipdir, rows):
    s = Slave(path, "soak", unzipdir=unzipdir)
    s.init()
    vr = s.vr(*NAV_INPUTS) if path == NAV_FMU else None
    for k in range(20):
        if vr:
            s.fmu.setReal(vr, [float(rows[n][k]) for n in NAV_INPUTS])
        s.fmu.doStep(k * 0.02, 0.02)
    state = s.fmu.getFMUstate()
    data = s.fmu.serializeFMUstate(state)
    s.fmu.freeFMUstate(state)
    state = s.fmu.deSerializeFMUstate(data)
    s.fmu.setFMUstate(state)
    s.fmu.freeFMUstate(state)
    s.fmu.reset()
    # fmpy unloads the library with the instance.
    s.free(remove=False)


def main():
    rounds = int(sys.argv[1]) if sys.argv[1:] else 1200
    rows = read_csv(str(REFERENCE / "agvnav_in.csv"))
    unpacked = {path: unzipped(path) for path in (NAV_FMU, PLANT_FMU)}
    marks = {rounds // 12, rounds // 4, rounds // 2, rounds}
    for r in range(1, rounds + 1):
        for path, unzipdir in unpacked.items():
            one_round(path, unzipdir, rows)
        if r in marks:
            print(f"after {r} rounds: {resident_kib()} KiB resident", flush=True)
    for d in unpacked.values():
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    main()
