"""The FMUs against the Rust core: simulate_fmu with recorded inputs gives the core's outputs
bit for bit (at finer steps too, with the navigator's control_period set), and the shipped
reference results are what the core computes today."""

import platform
import subprocess

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.util import read_csv

from fmuhelp import NAV_FLAGS, NAV_FMU, NAV_REALS, NAV_REPLAY, PLANT_FMU, REFERENCE, N_SONARS


def run_replay(*args):
    return subprocess.run([str(NAV_REPLAY), *args], check=True, capture_output=True, text=True).stdout


def test_shipped_references_are_what_the_core_computes():
    assert run_replay("record", "paper", "10") == (REFERENCE / "agvnav_in.csv").read_text()
    assert run_replay("replay", str(REFERENCE / "agvnav_in.csv")) == (REFERENCE / "agvnav_ref.csv").read_text()
    assert run_replay("plant", "0.3", "0.25", "5") == (REFERENCE / "agvplant_ref.csv").read_text()


def by_library_path(tmp_path):
    """The README's way for 64-bit ARM hosts, where fmpy 0.3 would load binaries/linux64: an
    instance of the library named by its path, handed to simulate_fmu (here the folder of this
    machine)."""
    folder = "aarch64-linux" if platform.machine().lower() in ("aarch64", "arm64") else "linux64"
    md = read_model_description(str(NAV_FMU))
    unzipdir = extract(str(NAV_FMU), unzipdir=str(tmp_path / "agvnav"))
    nav = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="agvnav",
                    libraryPath=f"{unzipdir}/binaries/{folder}/agvnav.so")
    nav.instantiate()
    return unzipdir, nav


@pytest.mark.parametrize("loaded", ["by fmpy", "by library path"])
def test_navigator_fmu_matches_the_core_bit_for_bit(loaded, tmp_path):
    inputs = read_csv(str(REFERENCE / "agvnav_in.csv"))
    ref = read_csv(str(REFERENCE / "agvnav_ref.csv"))
    fmu, instance = (str(NAV_FMU), None) if loaded == "by fmpy" else by_library_path(tmp_path)
    result = simulate_fmu(fmu, fmu_instance=instance, input=inputs, stop_time=float(inputs["time"][-1]),
                          output_interval=0.02,
                          output=NAV_REALS + NAV_FLAGS)
    if instance is not None:
        instance.freeInstance()
    # Row 0 holds the outputs before the first step; row k + 1 those of the step on input row k.
    assert len(result) == len(ref) + 1
    assert np.array_equal(result["time"][1:], ref["time"])
    for name in NAV_REALS:
        assert np.array_equal(result[name][1:], ref[name]), name
    for name in NAV_FLAGS:
        assert np.array_equal(result[name][1:].astype(int), ref[name].astype(int)), name
    assert np.abs(ref["wheel_speed_left"]).max() > 0.1, "the reference run drives"
    # The controllers' command is what the wheels are where neither wheel is at the top speed
    # (0.5 m/s by default; there the speed gives way), and the local goal moves with the robot.
    free = np.maximum(np.abs(ref["wheel_speed_left"]), np.abs(ref["wheel_speed_right"])) < 0.5
    assert free.sum() > len(ref) / 2
    assert np.array_equal((ref["speed"] - ref["delta_omega"])[free], ref["wheel_speed_left"][free])
    assert np.array_equal((ref["speed"] + ref["delta_omega"])[free], ref["wheel_speed_right"][free])
    assert len(set(zip(ref["local_goal_x"], ref["local_goal_y"]))) > 3


@pytest.mark.parametrize("step", [0.01, 0.005, 0.002])
def test_with_a_control_period_finer_steps_give_the_reference(step):
    """With control_period = 0.02 s the navigator steps every 20 ms of simulated time, as the
    robot does at 50 Hz, whatever the communication step: simulated at a finer one it gives the
    shipped 20 ms reference bit for bit at every sample, and holds it between."""
    inputs = read_csv(str(REFERENCE / "agvnav_in.csv"))
    ref = read_csv(str(REFERENCE / "agvnav_ref.csv"))
    names = ["wheel_speed_left", "wheel_speed_right", "phi"]
    result = simulate_fmu(str(NAV_FMU), input=inputs, stop_time=float(inputs["time"][-1]), step_size=step,
                          output_interval=step, start_values={"control_period": 0.02}, output=names)
    per_sample = round(0.02 / step)
    assert len(result) == per_sample * len(ref) + 1
    for name in names:
        # Row n + 1 holds the outputs after the doStep from time n·step, which holds the
        # samples' outputs until the next sample instant.
        assert np.array_equal(result[name][1:], np.repeat(ref[name], per_sample)), name
    # Without it, every doStep is a control step: the finer run is another run.
    default = simulate_fmu(str(NAV_FMU), input=inputs, stop_time=float(inputs["time"][-1]), step_size=step,
                           output_interval=step, output=names)
    assert not np.array_equal(default["wheel_speed_left"][per_sample::per_sample], ref["wheel_speed_left"])


@pytest.mark.parametrize("start", [3e7, 1.7e9], ids=["1 year", "Unix time"])
def test_with_a_control_period_the_run_is_the_same_whatever_the_start_time(start):
    """The control steps come at start + k·control_period from any start time: an importer that
    runs in Unix time gets the run that starts at 0, its first command after the first doStep."""
    names = ["wheel_speed_left", "wheel_speed_right", "phi"]
    values = {"control_period": 0.02, "x": 1.0, "y": 1.0, "goal_x": 5.0, "goal_y": 7.0}

    def run(t0):
        return simulate_fmu(str(NAV_FMU), start_time=t0, stop_time=t0 + 4.0, output_interval=0.02,
                            start_values=values, output=names)

    at_zero, later = run(0.0), run(start)
    assert np.flatnonzero(at_zero["wheel_speed_left"])[0] == 1
    # fmpy ends a run when its time is close to the stop time relatively: at large times some
    # steps before it.
    n = len(later)
    assert n > 100
    for name in names:
        assert np.array_equal(later[name], at_zero[name][:n]), name


def test_plant_fmu_matches_the_core_bit_for_bit():
    ref = read_csv(str(REFERENCE / "agvplant_ref.csv"))
    names = ["x", "y", "theta", "true_x", "true_y", "true_theta"] + [f"sonar[{i}]" for i in range(1, N_SONARS + 1)]
    result = simulate_fmu(str(PLANT_FMU), stop_time=5.0, output_interval=0.02,
                          start_values={"wheel_speed_left": 0.3, "wheel_speed_right": 0.25}, output=names + ["collided"])
    assert len(result) == len(ref)
    for name in names:
        assert np.array_equal(result[name], ref[name]), name
    assert not result["collided"].any()
    assert ref["true_x"][-1] != ref["true_x"][0]


@pytest.mark.parametrize("start_theta", [4.712, 1e300])
def test_the_plant_s_believed_heading_is_wrapped_from_the_start(start_theta):
    """theta, the dead-reckoned heading, is in (−π, π] from t = 0 on, as true_theta is: no jump
    of 2π at the first step."""
    result = simulate_fmu(str(PLANT_FMU), stop_time=1.0, output_interval=0.02, output=["theta", "true_theta"],
                          start_values={"use_world_start": False, "start_x": 2.5, "start_y": 3.5,
                                        "start_theta": start_theta, "wheel_speed_left": 0.3,
                                        "wheel_speed_right": 0.25})
    assert result["theta"][0] == result["true_theta"][0]
    assert np.all(np.abs(result["theta"]) <= np.pi)
    assert np.max(np.abs(np.diff(result["theta"]))) < 0.1
