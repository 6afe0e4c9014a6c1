"""Benchmark of the FMUs from Python: the cost of one navigator doStep (set inputs, doStep, get
outputs over FMU2Slave) against the same loop on the agvpass FMU, which has the navigator's
variables and does nothing, as a ratio measured in one run; and the closed loop's simulated
seconds per wall second, stepped from Python (with the share of its wall time spent inside each
FMU's doStep), by fmpy's simulate_ssp and by libcosim's master.

Run: .venv/bin/python tests/python/bench_fmu.py (after cargo build --release --bins and cargo
run --release -p fmu: the release build, as users run it).

`bench_fmu.py --compare-ssp A.ssp B.ssp ...` times fmpy's simulate_ssp on each SSP instead (one
20 ms step, which is mostly unpacking, and the 80 s paper run), best of three alternating runs:
for SSPs packaged with different `--platforms`.

`bench_fmu.py --compare-nav A.fmu B.fmu` times the doStep loop of two builds of the navigator
FMU and of the trivial FMU in 40 rounds, one pass of each a round: for a change to the
navigator, measured against the build before it. Each round's passes run within a second of
each other, so the per-round figures compare them under the same load.

`bench_fmu.py --passes A.fmu [N]` runs N passes (default 10) of the doStep loop of one FMU alone
and prints the best and the median: for a profiler to watch the loop as the ratio times it."""

import contextlib
import os
import statistics
import subprocess
import sys
import time

from fmpy.ssp.simulation import simulate_ssp
from fmpy.util import read_csv

from fmuhelp import NAV_INPUTS, REFERENCE, ClosedLoop, Slave
from paths import RELEASE_BIN_DIR, RELEASE_FMU_DIR, fmu_files

# The release build, as users run it (not the tests' faster-built one).
NAV_FMU, PLANT_FMU, PASS_FMU, SSP = fmu_files(RELEASE_FMU_DIR)
NAV_REPLAY = RELEASE_BIN_DIR / "nav-replay"

OUTPUTS = ["wheel_speed_left", "wheel_speed_right", "phi"]


def one_pass(s, ids, rows):
    """Seconds per (setReal, doStep, getReal, getBoolean) over the recorded inputs, from reset."""
    vin, vout, vflag = ids
    s.fmu.reset()
    s.init()
    t0 = time.perf_counter()
    for k, row in enumerate(rows):
        s.fmu.setReal(vin, row)
        s.fmu.doStep(k * 0.02, 0.02)
        s.fmu.getReal(vout)
        s.fmu.getBoolean(vflag)
    return (time.perf_counter() - t0) / len(rows)


def recorded_rows():
    """The navigator's recorded input rows, in the order of NAV_INPUTS."""
    table = read_csv(str(REFERENCE / "agvnav_in.csv"))
    return [[float(table[n][k]) for n in NAV_INPUTS] for k in range(len(table))]


def side_by_side(paths, rows, rounds):
    """Seconds per step of each FMU of `paths` in every round, one pass of each a round: the
    passes alternate so that all see the same machine load."""
    slaves = [Slave(p, "bench") for p in paths]
    ids = [(s.vr(*NAV_INPUTS), s.vr(*OUTPUTS), s.vr("reached", "trapped")) for s in slaves]
    times = [[] for _ in slaves]
    for _ in range(rounds):
        for i, s in enumerate(slaves):
            times[i].append(one_pass(s, ids[i], rows))
    for s in slaves:
        s.free()
    return times


def main():
    nav, trivial = (min(t) for t in side_by_side([NAV_FMU, PASS_FMU], recorded_rows(), 10))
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
    print(f"  of its wall time, inside the navigator's doStep {loop.nav_seconds / loop.steps * 1e6:.1f} "
          f"us a step, {100 * loop.nav_seconds / wall:.0f} %; inside the plant's "
          f"{loop.plant_seconds / loop.steps * 1e6:.1f} us a step, {100 * loop.plant_seconds / wall:.0f} %")
    t0 = time.perf_counter()
    simulate_ssp(str(SSP), stop_time=80.0, step_size=0.02)
    wall = time.perf_counter() - t0
    print(f"closed loop by simulate_ssp: 80 s simulated in {wall:.2f} s wall, {80.0 / wall:.0f} simulated s per wall s")
    libcosim_closed_loop()


def libcosim_closed_loop():
    """The SSP under libcosim's fixed-step master (worker threads; where libcosimpy is installed:
    the venv on x86-64) until the goal is reached, checked every simulated second. Its coupling
    (both FMUs on each other's previous outputs) drives another path than the loop over
    FMU2Slave, so it is timed to its own goal, loading included."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        print("closed loop by libcosim: libcosimpy is not installed here")
        return
    log_output_level(CosimLogLevel.WARNING)
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(ssp_path=str(SSP))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    nav = ex.slave_index_from_instance_name("navigator")
    reached = [v.reference for v in ex.slave_variables(slave_index=nav) if v.name == b"reached"]
    while ex.status().current_time < 120_000_000_000:
        ex.step(step_count=50)
        if ex.status().current_time > 1_000_000_000 and \
                obs.last_boolean_values(slave_index=nav, variable_references=reached)[0]:
            break
    wall = time.perf_counter() - t0
    t = ex.status().current_time / 1e9
    print(f"closed loop by libcosim: goal reached by {t:.0f} s simulated, in {wall:.2f} s wall "
          f"(loading included), {t / wall:.0f} simulated s per wall s")


def best_and_median(path, times):
    """One line of an FMU's best and median seconds per step, in us."""
    return f"{path}: best {min(times) * 1e6:.1f} us/step, median {statistics.median(times) * 1e6:.1f} us/step"


def compare_nav(a, b, rounds=40):
    """Per-round doStep loops of navigator builds `a` and `b` and of the trivial FMU: each one's
    best and median, and the medians of the per-round ratios."""
    paths = [a, b, PASS_FMU]
    times = side_by_side(paths, recorded_rows(), rounds)
    for path, t in zip(paths, times):
        print(best_and_median(path, t))
    ta, tb, tt = times
    added = statistics.median([(y - z) / (x - z) for x, y, z in zip(ta, tb, tt)])
    print(f"per round, median: ratio A {statistics.median([x / z for x, z in zip(ta, tt)]):.3f}, "
          f"ratio B {statistics.median([y / z for y, z in zip(tb, tt)]):.3f}; "
          f"B's time over the trivial loop's, against A's: {added:.3f}")


def passes(path, n=10):
    """`n` passes of the doStep loop of the FMU at `path`, alone: the best and the median."""
    times = side_by_side([path], recorded_rows(), n)[0]
    print(f"{best_and_median(path, times)} over {n} passes")


def compare_ssp(paths, repeats=3):
    best = {}
    for _ in range(repeats):
        for path in paths:
            for stop in (0.02, 80.0):
                # The navigator's warnings about the zero ranges of simulate_ssp's first step.
                with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
                    t0 = time.perf_counter()
                    simulate_ssp(path, stop_time=stop, step_size=0.02)
                    wall = time.perf_counter() - t0
                best[path, stop] = min(best.get((path, stop), float("inf")), wall)
    for path in paths:
        size = os.path.getsize(path) / 1e6
        one, run = best[path, 0.02], best[path, 80.0]
        print(f"{path} ({size:.1f} MB): one step {one * 1e3:.0f} ms; 80 s in {run:.3f} s, {80.0 / run:.0f} x real time")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--compare-ssp"] and sys.argv[2:]:
        compare_ssp(sys.argv[2:])
    elif sys.argv[1:2] == ["--compare-nav"] and len(sys.argv) == 4:
        compare_nav(*sys.argv[2:])
    elif sys.argv[1:2] == ["--passes"] and len(sys.argv) in (3, 4) \
            and all(n.isdigit() and int(n) > 0 for n in sys.argv[3:]):
        passes(sys.argv[2], *(int(n) for n in sys.argv[3:]))
    elif len(sys.argv) == 1:
        main()
    else:
        sys.exit("usage: bench_fmu.py [--compare-ssp A.ssp ... | --compare-nav A.fmu B.fmu | --passes A.fmu [N]]")
