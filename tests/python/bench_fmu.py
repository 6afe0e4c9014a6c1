"""Benchmark of the FMUs from Python: the cost of one navigator doStep (set inputs, doStep, get
outputs over FMU2Slave) against the same loop on the agvpass FMU, which has the navigator's
variables and does nothing, as a ratio measured in one run; and the closed loop's simulated
seconds per wall second, stepped from Python and by fmpy's simulate_ssp.

Run: .venv/bin/python tests/python/bench_fmu.py (after cargo run --release -p fmu)."""

import subprocess
import time

from fmpy.ssp.simulation import simulate_ssp
from fmpy.util import read_csv

from fmuhelp import NAV_REPLAY, NAV_FMU, NAV_INPUTS, PASS_FMU, PLANT_FMU, REFERENCE, SSP, ClosedLoop, Slave

OUTPUTS = ["wheel_speed_left", "wheel_speed_right", "phi"]


def per_step(path, rows, repeats):
    """Seconds per (setReal, doStep, getReal, getBoolean) over the recorded inputs, best of repeats."""
    s = Slave(path, "bench")
    vin, vout, vflag = s.vr(*NAV_INPUTS), s.vr(*OUTPUTS), s.vr("reached", "trapped")
    best = float("inf")
    for _ in range(repeats):
        s.fmu.reset()
        s.init()
        t0 = time.perf_counter()
        for k, row in enumerate(rows):
            s.fmu.setReal(vin, row)
            s.fmu.doStep(k * 0.02, 0.02)
            s.fmu.getReal(vout)
            s.fmu.getBoolean(vflag)
        best = min(best, (time.perf_counter() - t0) / len(rows))
    s.free()
    return best


def main():
    table = read_csv(str(REFERENCE / "agvnav_in.csv"))
    rows = [[float(table[n][k]) for n in NAV_INPUTS] for k in range(len(table))]
    nav = per_step(NAV_FMU, rows, 5)
    trivial = per_step(PASS_FMU, rows, 5)
    print(f"navigator doStep loop: {nav * 1e6:.1f} us/step; trivial FMU: {trivial * 1e6:.1f} us/step; "
          f"ratio {nav / trivial:.2f}")
    core = subprocess.run([str(NAV_REPLAY), "time", str(REFERENCE / "agvnav_in.csv"), "5"],
                          capture_output=True, text=True, check=True).stdout.strip()
    print(f"the core alone (Rust, same inputs): {core}")
    n, p = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    n.init()
    p.init()
    loop = ClosedLoop(n, p)
    t0 = time.perf_counter()
    out = loop.run(120.0)
    wall = time.perf_counter() - t0
    print(f"closed loop over FMU2Slave: {loop.t:.2f} s simulated in {wall:.2f} s wall, "
          f"{loop.t / wall:.0f} simulated s per wall s (reached={bool(out['reached'])})")
    t0 = time.perf_counter()
    simulate_ssp(str(SSP), stop_time=80.0, step_size=0.02)
    wall = time.perf_counter() - t0
    print(f"closed loop by simulate_ssp: 80 s simulated in {wall:.2f} s wall, {80.0 / wall:.0f} simulated s per wall s")


if __name__ == "__main__":
    main()
