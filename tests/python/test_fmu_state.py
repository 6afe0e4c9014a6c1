"""FMU state: get/set rewinds, a serialized state continues identically in a new process,
fmi2Reset returns to the start values, and instances in one process are independent."""

import json
import shutil
import subprocess
import sys
import threading
from pathlib import Path

from fmpy.util import read_csv

from fmuhelp import NAV_FMU, NAV_INPUTS, PLANT_FMU, REFERENCE, ClosedLoop, Slave, scratch_dir, unzipped

OUTPUTS = ["wheel_speed_left", "wheel_speed_right", "phi"]


def trace(loop, n):
    """n closed-loop steps; the navigator's outputs and the plant's true pose after each, exact."""
    rows = []
    for _ in range(n):
        loop.step()
        rows.append(tuple(loop.nav.fmu.getReal(loop.nav.vr(*OUTPUTS)))
                    + tuple(loop.plant.fmu.getReal(loop.plant.vr("true_x", "true_y", "true_theta"))))
    return rows


def new_loop():
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init()
    return ClosedLoop(nav, plant)


def test_get_and_set_fmu_state_rewinds_both_fmus():
    loop = new_loop()
    trace(loop, 300)
    saved = (loop.nav.fmu.getFMUstate(), loop.plant.fmu.getFMUstate(), loop.steps, loop.t)
    first = trace(loop, 200)
    loop.nav.fmu.setFMUstate(saved[0])
    loop.plant.fmu.setFMUstate(saved[1])
    loop.steps, loop.t = saved[2], saved[3]
    again = trace(loop, 200)
    assert first == again
    assert len(set(first)) > 100, "the robot moves"
    loop.nav.fmu.freeFMUstate(saved[0])
    loop.plant.fmu.freeFMUstate(saved[1])


CONTINUE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from fmuhelp import NAV_FMU, PLANT_FMU, ClosedLoop, Slave
from test_fmu_state import trace
nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
nav.init(); plant.init()
for s, name in ((nav, "nav"), (plant, "plant")):
    with open(sys.argv[2] + "/" + name + ".bin", "rb") as f:
        state = s.fmu.deSerializeFMUstate(f.read())
    s.fmu.setFMUstate(state)
    s.fmu.freeFMUstate(state)
loop = ClosedLoop(nav, plant)
loop.steps = int(sys.argv[3]); loop.t = loop.steps * loop.dt
print(json.dumps([[v.hex() for v in row] for row in trace(loop, 200)]))
"""


def test_serialized_state_continues_identically_in_a_new_process():
    loop = new_loop()
    trace(loop, 400)
    out = scratch_dir()
    for s, name in ((loop.nav, "nav"), (loop.plant, "plant")):
        state = s.fmu.getFMUstate()
        data = s.fmu.serializeFMUstate(state)
        assert bytes(data[:8]) == b"AGVFMUST"
        (out / f"{name}.bin").write_bytes(bytes(data))
        s.fmu.freeFMUstate(state)
    here = [[v.hex() for v in row] for row in trace(loop, 200)]
    proc = subprocess.run([sys.executable, "-c", CONTINUE, str(Path(__file__).parent), str(out), str(400)],
                          capture_output=True, text=True, check=True)
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == here


def test_reset_returns_to_the_start_values():
    nav = Slave(NAV_FMU, "navigator")
    params = [v for v in nav.md.modelVariables if v.causality == "parameter" and v.type == "Real"]
    nav.init(params={"wheel_base": 0.45, "max_wheel_speed": 0.4})
    rows = read_csv(str(REFERENCE / "agvnav_in.csv"))
    vrs = nav.vr(*NAV_INPUTS)
    for k in range(50):
        nav.fmu.setReal(vrs, [float(rows[n][k]) for n in NAV_INPUTS])
        nav.fmu.doStep(k * 0.02, 0.02)
    assert nav.get("wheel_speed_left") != 0.0
    nav.fmu.reset()
    nav.fmu.setupExperiment(startTime=0.0)
    nav.fmu.enterInitializationMode()
    for v in params + [nav.vars[n] for n in NAV_INPUTS + OUTPUTS]:
        assert nav.get(v.name) == float(v.start), v.name
    assert nav.get("reached") == 0 and nav.get("invalid_readings") == 0
    nav.fmu.exitInitializationMode()
    nav.fmu.setReal(vrs, [float(rows[n][0]) for n in NAV_INPUTS])
    nav.fmu.doStep(0.0, 0.02)
    fresh = Slave(NAV_FMU, "fresh")
    fresh.init()
    fresh.fmu.setReal(vrs, [float(rows[n][0]) for n in NAV_INPUTS])
    fresh.fmu.doStep(0.0, 0.02)
    assert nav.fmu.getReal(nav.vr(*OUTPUTS)) == fresh.fmu.getReal(nav.vr(*OUTPUTS))
    nav.free()
    fresh.free()


def feed(slave, rows, k, shift):
    slave.fmu.setReal(slave.vr(*NAV_INPUTS), [float(rows[n][k]) + (shift if n in ("x", "goal_x") else 0.0)
                                              for n in NAV_INPUTS])
    slave.fmu.doStep(k * 0.02, 0.02)
    return tuple(slave.fmu.getReal(slave.vr(*OUTPUTS)))


def nav_job(rows, shift):
    """The navigator on the recorded inputs shifted by `shift` in x: its FMU and one step."""
    return NAV_FMU, lambda s, k: feed(s, rows, k, shift)


def separate_runs(jobs, n):
    """Each job's outputs over n steps, each in an instance of its own; jobs are (FMU, step)."""
    runs = []
    for i, (path, step) in enumerate(jobs):
        s = Slave(path, f"alone{i}")
        s.init()
        runs.append([step(s, k) for k in range(n)])
        s.free()
    return runs


def shared_library_instances(names):
    """Navigator instances from one unzipped copy of the FMU, so one loaded library, as an
    importer that instantiates a model several times has them (instances unzipped apart would
    each load a library of their own, and share nothing a bug could share)."""
    unzipdir = unzipped(NAV_FMU)
    slaves = [Slave(NAV_FMU, name, unzipdir=unzipdir) for name in names]
    for s in slaves:
        s.init()
    return slaves, unzipdir


def free_shared(slaves, unzipdir):
    for s in slaves:
        s.free(remove=False)
    shutil.rmtree(unzipdir, ignore_errors=True)


def test_two_instances_interleaved_match_two_separate_runs():
    rows = read_csv(str(REFERENCE / "agvnav_in.csv"))
    n = 300
    separate = separate_runs([nav_job(rows, 0.0), nav_job(rows, 0.7)], n)
    (a, b), unzipdir = shared_library_instances(["a", "b"])
    together = ([], [])
    for k in range(n):
        together[0].append(feed(a, rows, k, 0.0))
        together[1].append(feed(b, rows, k, 0.7))
    free_shared([a, b], unzipdir)
    assert together[0] == separate[0]
    assert together[1] == separate[1]
    assert separate[0] != separate[1]


def drive(slave, k, turn):
    """One plant step on wheel speeds that change with k; the true pose after it."""
    slave.fmu.setReal(slave.vr("wheel_speed_left", "wheel_speed_right"), [0.3 - turn * (k % 50) / 50, 0.3])
    slave.fmu.doStep(k * 0.02, 0.02)
    return tuple(slave.fmu.getReal(slave.vr("true_x", "true_y", "true_theta")))


def test_instances_stepped_at_once_on_threads_match_separate_runs():
    """As a master that runs its FMUs in parallel: four navigator and two plant instances, one
    loaded library each model, each instance instantiated, initialized, stepped and freed on a
    thread of its own, the calls of every stage started together (fmpy's calls release Python's
    lock, so they run at the same time on a machine with several cores)."""
    rows = read_csv(str(REFERENCE / "agvnav_in.csv"))
    n = 300
    # No two shifts a whole number of cells (0.2 m) apart: the runs would be the same.
    jobs = ([nav_job(rows, shift) for shift in (0.0, 0.7, 0.35, 1.13)]
            + [(PLANT_FMU, lambda s, k, turn=turn: drive(s, k, turn)) for turn in (0.1, 0.25)])
    separate = separate_runs(jobs, n)
    assert len({tuple(r) for r in separate}) == len(jobs), "the runs differ from each other"
    unpacked = {path: unzipped(path) for path in (NAV_FMU, PLANT_FMU)}
    together = [[] for _ in jobs]
    failures = []
    start = threading.Barrier(len(jobs))

    def run(i):
        path, step = jobs[i]
        try:
            start.wait()
            s = Slave(path, f"thread{i}", unzipdir=unpacked[path])
            start.wait()
            s.init()
            for k in range(n):
                start.wait()
                together[i].append(step(s, k))
            start.wait()
            s.free(remove=False)
        except Exception as e:  # reported below, in the test's own thread
            failures.append(f"thread {i}: {e!r}")
            start.abort()

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for d in unpacked.values():
        shutil.rmtree(d, ignore_errors=True)
    assert not failures, failures
    for i, (path, _) in enumerate(jobs):
        assert together[i] == separate[i], f"instance {i} ({path.name}) differs from its separate run"
