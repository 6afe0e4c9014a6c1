"""The FMUs and the SSP under a second importer: libcosim, the co-simulation library of the Open
Simulation Platform, whose FMI layer is the FMI Library that other tools (PyFMI, OMSimulator)
load FMUs with too. It runs the shipped SSP as it is (its step from the file's annotation), with
a fixed-step master that steps both FMUs at once on each other's previous outputs, on worker
threads; three closed loops in one execution each run as they run alone; fed the recorded
inputs, the navigator gives the core's outputs bit for bit, and the plant its poses to rounding."""

import csv
import platform

import pytest

from fmuhelp import NAV_FLAGS, NAV_FMU, NAV_INPUTS, NAV_REALS, PLANT_FMU, REFERENCE, SSP

if platform.machine() == "x86_64":
    # Pinned in requirements.txt for this machine kind (platform_machine "x86_64", as there):
    # a missing install fails here.
    import libcosimpy  # noqa: F401
else:
    pytest.importorskip("libcosimpy", reason="requirements.txt installs libcosimpy on x86-64 Linux only")

from libcosimpy import CosimConstants  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

# libcosim's own trace of every FMI call otherwise fills the test log.
log_output_level(CosimLogLevel.WARNING)

NS = 1_000_000_000
STEP_NS = 20_000_000


@pytest.fixture(autouse=True)
def own_temporary_folder(tmp_path, monkeypatch):
    """libcosim unpacks each FMU into the system's temporary folder: here, the test's own."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))


def read_rows(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(v) for v in row] for row in rows[1:]]


class Observed:
    """An execution with a last-value observer, and its slaves' value references by name."""

    def __init__(self, execution):
        self.ex = execution
        self.obs = CosimObserver.create_last_value()
        self.ex.add_observer(observer=self.obs)
        self.index = {i.name.decode(): i.index for i in self.ex.slave_infos()}
        self.refs = {name: {v.name.decode(): v.reference for v in self.ex.slave_variables(slave_index=i)}
                     for name, i in self.index.items()}

    def reals(self, slave, *names):
        refs = [self.refs[slave][n] for n in names]
        return self.obs.last_real_values(slave_index=self.index[slave], variable_references=refs)

    def booleans(self, slave, *names):
        refs = [self.refs[slave][n] for n in names]
        return self.obs.last_boolean_values(slave_index=self.index[slave], variable_references=refs)

    def time(self):
        return self.ex.status().current_time


def run_ssp_to_the_goal():
    """The shipped SSP, stepped until the navigator reaches the goal or the file's stop time."""
    run = Observed(CosimExecution.from_ssp_file(ssp_path=str(SSP)))
    assert set(run.index) == {"navigator", "plant"}
    assert run.ex.step()
    # No step size was given: the master takes the 20 ms of the file's annotation.
    assert run.time() == STEP_NS
    while run.time() < 120 * NS:
        reached, trapped = run.booleans("navigator", "reached", "trapped")
        if run.time() > NS and (reached or trapped):
            break
        assert run.ex.step()
    return {"reached": reached, "trapped": trapped, "time": run.time(),
            "collided": run.booleans("plant", "collided")[0],
            "true_pose": run.reals("plant", "true_x", "true_y", "true_theta"),
            "goal": run.reals("plant", "goal_x", "goal_y"),
            "wheels": run.reals("navigator", "wheel_speed_left", "wheel_speed_right")}


def test_libcosim_runs_the_shipped_ssp_to_the_goal_and_again_the_same():
    first = run_ssp_to_the_goal()
    assert first["reached"] and not first["trapped"] and not first["collided"], first
    assert first["goal"] == [5.1, 7.1]
    x, y, _ = first["true_pose"]
    assert ((x - 5.1) ** 2 + (y - 7.1) ** 2) ** 0.5 < 0.3
    assert first["wheels"] == [0.0, 0.0]
    # The worker threads step the two FMUs at once: the run is the same to the bit all the same.
    assert run_ssp_to_the_goal() == first


def closed_loops(worlds, seconds):
    """One navigator and one plant for each world, coupled as the SSP couples them, all in one
    execution (the same two FMUs' libraries, instances stepped on libcosim's worker threads);
    each loop's true pose and flags every simulated second."""
    ex = CosimExecution.from_step_size(step_size=STEP_NS)
    for k in range(len(worlds)):
        ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(NAV_FMU), instance_name=f"navigator{k}"))
        ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(PLANT_FMU), instance_name=f"plant{k}"))
    run = Observed(ex)
    for k, world in enumerate(worlds):
        nav, plant = f"navigator{k}", f"plant{k}"
        assert ex.string_initial_value(slave_index=run.index[plant], variable_reference=run.refs[plant]["world"],
                                       value=world)
        links = [(plant, nav, n) for n in NAV_INPUTS] + \
                [(nav, plant, n) for n in ("wheel_speed_left", "wheel_speed_right")]
        for a, b, name in links:
            status = ex.connect_real_variables(run.index[a], run.refs[a][name], run.index[b], run.refs[b][name])
            assert status == CosimConstants.success, (a, b, name)
    samples = [[] for _ in worlds]
    for _ in range(seconds):
        assert ex.step(step_count=50)
        for k in range(len(worlds)):
            samples[k].append(run.reals(f"plant{k}", "true_x", "true_y", "true_theta")
                              + run.booleans(f"navigator{k}", "reached", "trapped")
                              + run.booleans(f"plant{k}", "collided"))
    return samples


def test_closed_loops_side_by_side_on_worker_threads_each_run_as_alone():
    """Three closed loops on different worlds in one execution: each gives, to the bit, the run
    it gives alone, and reaches its goal without collision."""
    worlds = ["paper", "corridor", "u-trap"]
    together = closed_loops(worlds, 60)
    assert together[0] != together[1] != together[2]
    for world, run in zip(worlds, together):
        assert closed_loops([world], 60)[0] == run, world
        reached_at = next((t for t, row in enumerate(run) if row[3]), None)
        assert reached_at is not None, f"{world}: the goal is not reached in 60 s"
        assert not any(row[4] or row[5] for row in run), f"{world}: trapped or collided"


def test_navigator_under_libcosim_matches_the_core_bit_for_bit():
    in_names, inputs = read_rows(REFERENCE / "agvnav_in.csv")
    assert in_names[1:] == NAV_INPUTS
    out_names, ref = read_rows(REFERENCE / "agvnav_ref.csv")
    assert sorted(out_names[1:]) == sorted(NAV_REALS + NAV_FLAGS)
    ex = CosimExecution.from_step_size(step_size=STEP_NS)
    ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(NAV_FMU), instance_name="navigator"))
    run = Observed(ex)
    inputs_override = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=inputs_override)
    in_refs = [run.refs["navigator"][n] for n in NAV_INPUTS]
    # Row k of the reference is the outputs of the step on input row k.
    for k, want in enumerate(ref):
        inputs_override.slave_real_values(slave_index=run.index["navigator"], variable_references=in_refs,
                                          values=inputs[k][1:])
        assert ex.step()
        # libcosim counts whole nanoseconds; the reference adds up 20 ms steps in doubles.
        assert abs(run.time() / NS - want[0]) < 1e-9
        got = dict(zip(NAV_REALS, run.reals("navigator", *NAV_REALS)))
        got.update((n, float(b)) for n, b in zip(NAV_FLAGS, run.booleans("navigator", *NAV_FLAGS)))
        assert [got[n] for n in out_names[1:]] == want[1:], f"row {k}"
    assert max(abs(row[1]) for row in ref) > 0.1, "the reference run drives"


def test_plant_under_libcosim_matches_the_core_to_rounding():
    """libcosim keeps time in whole nanoseconds and hands each doStep the difference of two
    rounded instants as its step (0.02 s to within an ulp, not always 0.02 itself); the plant
    integrates over the step it is given, so its pose differs from the reference's by rounding,
    7e-15 m at most over the 5 s."""
    names, ref = read_rows(REFERENCE / "agvplant_ref.csv")
    ex = CosimExecution.from_step_size(step_size=STEP_NS)
    plant = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(PLANT_FMU), instance_name="plant"))
    run = Observed(ex)
    for name, value in [("wheel_speed_left", 0.3), ("wheel_speed_right", 0.25)]:
        assert ex.real_initial_value(slave_index=plant, variable_reference=run.refs["plant"][name], value=value)
    # Row 0 of the reference is the state at the start, row k + 1 that after step k.
    for want in ref[1:]:
        assert ex.step()
        got = run.reals("plant", *names[1:-1])
        assert max(abs(a - b) for a, b in zip(got, want[1:-1])) < 1e-12, f"at {want[0]} s"
        assert float(run.booleans("plant", "collided")[0]) == want[-1]
    assert ref[-1][4] != ref[0][4], "the reference run drives"
