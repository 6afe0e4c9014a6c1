"""The closed loop in fmpy: the SSP simulated by simulate_ssp, and the two FMUs coupled step by
step from Python (at 20 ms, and at 5 ms with the navigator at its 20 ms control period), all
reach the goal on the paper world without collision."""

import json
import subprocess

import numpy as np
from fmpy.ssp.simulation import simulate_ssp

from fmuhelp import NAV_FMU, PLANT_FMU, ROBOT, SSP, ClosedLoop, Slave


def test_ssp_closed_loop_reaches_the_goal_on_paper():
    r = simulate_ssp(str(SSP), stop_time=100.0, step_size=0.02)
    # fmpy starts every connector at 0, so the first step sees the goal at the pose (0, 0).
    later = r["time"] > 1.0
    reached = later & r["navigator.reached"]
    assert reached.any(), "the goal is never reached"
    i = int(np.argmax(reached))
    gx, gy = r["plant.goal_x"][i], r["plant.goal_y"][i]
    assert (gx, gy) == (5.1, 7.1)
    assert np.hypot(r["plant.true_x"][i] - gx, r["plant.true_y"][i] - gy) < 0.3
    assert not r["plant.collided"].any()
    assert not r["navigator.trapped"][later].any()


def test_python_loop_over_fmu2slave_reaches_like_the_rust_simulator():
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init()
    out = ClosedLoop(nav, plant).run(120.0)
    nav.free()
    plant.free()
    assert out["reached"] and not out["collided"] and not out["trapped"]
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json"], capture_output=True, text=True,
                                    check=True).stdout)
    # The loop couples navigator, plant and dead reckoning exactly as the Rust core loop does.
    assert out["steps"] == sim["steps"]
    assert abs(np.hypot(out["x"] - 5.1, out["y"] - 7.1) - sim["final_goal_distance_m"]) < 1e-12


def test_a_navigator_at_its_control_period_drives_a_finer_plant_to_the_goal():
    """The plant stepped at 5 ms, the navigator at its 20 ms control period (it steps at every
    fourth communication point and holds its wheel speeds in between)."""
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init(params={"control_period": 0.02})
    plant.init()
    loop = ClosedLoop(nav, plant, dt=0.005)
    speeds = []
    for _ in range(400):
        loop.step()
        speeds.append(tuple(nav.fmu.getReal(loop.wheels_out)))
    # Two seconds in: the wheels change only at the samples, every fourth step.
    assert len(set(speeds)) > 50
    assert all(speeds[k] == speeds[k - k % 4] for k in range(len(speeds)))
    out = loop.run(120.0)
    nav.free()
    plant.free()
    assert out["reached"] and not out["collided"] and not out["trapped"]


def test_plant_parameters_choose_the_world_and_start():
    plant = Slave(PLANT_FMU, "plant")
    plant.init(params={"world": "corridor", "use_world_start": False, "start_x": 1.0, "start_y": 1.0,
                       "start_theta": 0.5})
    assert (plant.get("true_x"), plant.get("true_y"), plant.get("true_theta")) == (1.0, 1.0, 0.5)
    assert (plant.get("x"), plant.get("y")) == (1.0, 1.0)
    plant.free()
