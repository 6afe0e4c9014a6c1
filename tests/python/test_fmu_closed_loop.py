"""The closed loop in fmpy: the SSP simulated by simulate_ssp, and the two FMUs coupled step by
step from Python (at 20 ms, and at 5 ms with the navigator at its 20 ms control period), all
reach the goal on the paper world without collision; and on a map file's world (a MovingAI .map,
and the same map as a map_server .yaml with its image), as the Rust simulator does."""

import csv
import json
import math
import struct
import subprocess
import zlib

import numpy as np
from fmpy.fmi1 import FMICallException  # where every fmpy release defines it
from fmpy.ssp.simulation import simulate_ssp

import pytest

from fmuhelp import NAV_FMU, PLANT_FMU, ROBOT, ROOT, SSP, ClosedLoop, Slave, scratch_dir


def test_ssp_closed_loop_reaches_the_goal_on_paper(capfd):
    r = simulate_ssp(str(SSP), stop_time=100.0, step_size=0.02)
    # simulate_ssp drives every input connector, an unconnected one with 0 at every step: the
    # navigator's speed_limit is no connector, so it keeps its start value and nothing is said
    # of it.
    said = capfd.readouterr().out
    assert "speed_limit" not in said, said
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


@pytest.mark.parametrize("planner", ["fallback", "paper", "vff"])
def test_python_loop_over_fmu2slave_reaches_like_the_rust_simulator(planner):
    """Each planner the `planner` parameter selects (the default first) drives as `robot sim
    --planner` does."""
    nav, plant = Slave(NAV_FMU, "navigator", logging_on=True), Slave(PLANT_FMU, "plant")
    nav.init(params={} if planner == "fallback" else {"planner": planner})
    plant.init()
    out = ClosedLoop(nav, plant).run(120.0)
    nav.free()
    plant.free()
    assert out["reached"] and not out["collided"] and not out["trapped"]
    reached = [m for _, category, m in nav.messages if category == "logEvents" and "goal reached" in m]
    assert reached == [f"fmi2DoStep: goal reached at {out['steps'] * 0.02:g} s"], nav.messages[-5:]
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json", "--planner", planner],
                                    capture_output=True, text=True, check=True).stdout)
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


ARENA = ROOT / "tests/data/movingai/arena.map"
ARENA_RUN = {"use_world_start": False, "start_x": 1.5, "start_y": 1.5, "start_theta": 0.0,
             "use_world_goal": False, "target_x": 8.0, "target_y": 8.0}


def png_chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def arena_as_map_server_files(image):
    """The arena map as a map_server YAML and a PGM or 8-bit grey PNG `image` of 0.2 m cells:
    blocked cells black."""
    lines = ARENA.read_text().splitlines()
    rows = lines[lines.index("map") + 1:]
    width, height = len(rows[0]), len(rows)
    shade = [bytes(0 if c in "@OTW" else 254 for c in row) for row in rows]
    d = scratch_dir()
    if image == "pgm":
        data = f"P5\n{width} {height}\n255\n".encode() + b"".join(shade)
    else:
        data = (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                + png_chunk(b"IDAT", zlib.compress(b"".join(b"\0" + row for row in shade)))
                + png_chunk(b"IEND", b""))
    (d / f"arena.{image}").write_bytes(data)
    (d / "arena.yaml").write_text(f"image: arena.{image}\nresolution: 0.2\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                  "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return d / "arena.yaml"


@pytest.mark.parametrize("world", ["map", "pgm", "png"])
def test_a_map_file_world_drives_like_the_rust_simulator_on_it(world):
    path = ARENA if world == "map" else arena_as_map_server_files(world)
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init(params={"world": str(path), **ARENA_RUN})
    assert (plant.get("goal_x"), plant.get("goal_y")) == (8.0, 8.0)
    out = ClosedLoop(nav, plant).run(120.0)
    nav.free()
    plant.free()
    assert out["reached"] and not out["collided"] and not out["trapped"]
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json", "--world", str(ARENA),
                                     "--start", "1.5,1.5,0", "--goal", "8,8"],
                                    capture_output=True, text=True, check=True).stdout)
    assert out["steps"] == sim["steps"]
    assert abs(np.hypot(out["x"] - 8.0, out["y"] - 8.0) - sim["final_goal_distance_m"]) < 1e-12


def test_a_barn_arena_s_metadata_sets_the_plant_s_start_and_goal_as_in_the_rust_simulator():
    """A BARN arena with an arena_meta.json of its own beside it: the plant starts and aims where
    the metadata says, as `robot sim` does on the same files. The metadata's success radius is the
    navigator's goal tolerance in `robot sim`; the navigator FMU, which knows no world, is given it."""
    d = scratch_dir()
    barn = ROOT / "tests/data/barn"
    (d / "world_0_arena.txt").write_text((barn / "world_0_arena.txt").read_text())
    meta = json.loads((barn / "arena_meta.json").read_text())
    meta["start_world"] = [-1.95, 3.3, 1.2]
    meta["goal_world"] = [-1.8, 12.4]
    meta["success_radius_m"] = 0.8
    (d / "arena_meta.json").write_text(json.dumps(meta))
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init(params={"goal_tolerance": 0.8})
    plant.init(params={"world": str(d / "world_0_arena.txt")})
    got = [plant.get(n) for n in ("true_x", "true_y", "true_theta", "goal_x", "goal_y")]
    assert got == [-1.95, 3.3, 1.2, -1.8, 12.4]
    out = ClosedLoop(nav, plant).run(120.0)
    nav.free()
    plant.free()
    assert out["reached"] and not out["collided"] and not out["trapped"]
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json", "--world", str(d / "world_0_arena.txt")],
                                    capture_output=True, text=True, check=True).stdout)
    assert out["steps"] == sim["steps"]
    assert abs(np.hypot(out["x"] + 1.8, out["y"] - 12.4) - sim["final_goal_distance_m"]) < 1e-12


def test_a_map_s_yaw_that_is_not_applied_is_logged_as_a_warning():
    path = arena_as_map_server_files("pgm")
    path.write_text(path.read_text().replace("origin: [0.0, 0.0, 0.0]", "origin: [0.0, 0.0, 0.5]"))
    plant = Slave(PLANT_FMU, "plant", logging_on=True)
    plant.init(params={"world": str(path), **ARENA_RUN})
    warned = [m for status, category, m in plant.messages if category == "logStatusWarning"]
    plant.free()
    assert warned == [f"fmi2ExitInitializationMode: map file {path}: origin yaw 0.5 rad is not applied: the map is "
                      "placed unrotated, with its lower-left pixel at (0, 0)"], warned


@pytest.mark.parametrize("unset, names", [("use_world_start", "start_x, start_y, start_theta"),
                                          ("use_world_goal", "target_x, target_y")])
def test_a_map_file_world_needs_the_start_and_the_goal_given(unset, names):
    params = {"world": str(ARENA), **ARENA_RUN, unset: True}
    plant = Slave(PLANT_FMU, "plant")
    with pytest.raises(FMICallException):
        plant.init(params=params)
    assert any(f"set {unset} false and give {names}" in m for m in plant.errors()), plant.errors()
    plant.free()


def test_the_command_the_local_goal_and_the_fallback_are_the_rust_simulators_step_by_step():
    """In the u-trap world the default planner leaves the cul-de-sac by the plan over the whole
    known map: at every step of the loop over FMU2Slave, the navigator's speed, delta_omega,
    local goal and fallback outputs are what `robot sim --direct --log` writes for the same run
    (where the log has no local goal, NaN, the FMU gives the pose it stepped on)."""
    log = scratch_dir() / "u-trap.csv"
    subprocess.run([str(ROBOT), "sim", "--direct", "--world", "u-trap", "--log", str(log)],
                   capture_output=True, check=True)
    with open(log, newline="") as f:
        rows = list(csv.DictReader(f))
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init(params={"world": "u-trap"})
    loop = ClosedLoop(nav, plant)
    names = ["speed", "delta_omega", "local_goal_x", "local_goal_y"]
    out_vr, fallback_vr, pose_vr = nav.vr(*names), nav.vr("fallback"), plant.vr("x", "y")
    got = []
    while len(got) < len(rows):
        # The dead-reckoned pose the navigator steps on.
        pose = list(plant.fmu.getReal(pose_vr))
        reached, trapped = loop.step()
        got.append((list(nav.fmu.getReal(out_vr)), nav.fmu.getBoolean(fallback_vr)[0], pose))
        if reached or trapped:
            break
    nav.free()
    plant.free()
    assert reached and len(got) == len(rows)
    for k, (row, (values, fallback, pose)) in enumerate(zip(rows, got)):
        goal = [float(row["local_goal_x"]), float(row["local_goal_y"])]
        want = [float(row["speed"]), float(row["delta_omega"])] + (pose if math.isnan(goal[0]) else goal)
        assert values == want, f"step {k}: {values} against {want}"
        assert int(fallback) == int(row["fallback"]), f"step {k}"
    assert sum(int(r["fallback"]) for r in rows) > 10, "the run leaves the cul-de-sac by the whole-map plan"


def test_a_trap_says_why_in_trap_reason_and_in_an_event():
    """The paper's window method in the u-trap world: trapped for want of progress, as `robot sim
    --planner paper` is; the reason is the output trap_reason and the text of a logEvents
    message."""
    nav, plant = Slave(NAV_FMU, "navigator", logging_on=True), Slave(PLANT_FMU, "plant")
    nav.init(params={"planner": "paper"})
    plant.init(params={"world": "u-trap"})
    assert nav.get("trap_reason") == 0
    out = ClosedLoop(nav, plant).run(120.0)
    reason = nav.get("trap_reason")
    nav.free()
    plant.free()
    assert out["trapped"] and not out["reached"]
    # Exit status 1: the goal was not reached.
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json", "--world", "u-trap", "--planner",
                                     "paper"], capture_output=True, text=True).stdout)
    assert (sim["trap_reason"], out["steps"]) == ("no_progress", sim["steps"])
    assert reason == 3
    events = [m for status, category, m in nav.messages if category == "logEvents" and "trapped at" in m]
    assert events == [f"fmi2DoStep: trapped at {sim['time_s']:g} s: no progress toward the goal (trap_reason 3); "
                      "the wheels are stopped until the goal changes"], nav.messages[-5:]


def test_the_noisy_plant_drives_as_the_rust_simulator_with_noise():
    """noise on, at its default levels (the noise parameters' start values): the loop of
    `robot sim --noise` with the same seed, step for step."""
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init(params={"noise": True, "seed": 3})
    out = ClosedLoop(nav, plant).run(120.0)
    nav.free()
    plant.free()
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json", "--noise", "--seed", "3"],
                                    capture_output=True, text=True).stdout)
    assert out["reached"] and sim["reached"]
    assert out["steps"] == sim["steps"]
    assert abs(np.hypot(out["x"] - 5.1, out["y"] - 7.1) - sim["final_goal_distance_m"]) < 1e-12


def test_noise_levels_are_parameters_checked_by_name():
    plant = Slave(PLANT_FMU, "plant")
    plant.init(params={"noise": True, "sonar_dropout_probability": 1.0})
    plant.fmu.doStep(0.0, 0.02)
    assert all(np.isnan(plant.get(f"sonar[{i}]")) for i in range(1, 17))
    plant.free()
    # Without noise the levels do nothing.
    plant = Slave(PLANT_FMU, "plant")
    plant.init(params={"sonar_dropout_probability": 1.0})
    plant.fmu.doStep(0.0, 0.02)
    assert not any(np.isnan(plant.get(f"sonar[{i}]")) for i in range(1, 17))
    plant.free()
    plant = Slave(PLANT_FMU, "plant")
    with pytest.raises(FMICallException):
        plant.init(params={"noise": True, "sonar_range_std": -0.1})
    assert any("sonar_range_std" in m for m in plant.errors()), plant.errors()
    plant.free()


def test_the_plant_s_clearance_is_the_rust_simulator_s_measure():
    """The plant's clearance output, step by step over the closed loop: its smallest value is
    the min_clearance_m of `robot sim --direct`, bit for bit (both measure from the true pose to
    the nearest blocked cell's square, less the radius)."""
    nav, plant = Slave(NAV_FMU, "navigator"), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init()
    loop = ClosedLoop(nav, plant)
    seen = [plant.get("clearance")]
    reached = False
    while not reached and loop.t < 120.0:
        reached, _ = loop.step()
        seen.append(plant.get("clearance"))
    nav.free()
    plant.free()
    sim = json.loads(subprocess.run([str(ROBOT), "sim", "--direct", "--json"], capture_output=True, text=True,
                                    check=True).stdout)
    assert reached
    assert min(seen) == sim["min_clearance_m"]
    # Never above the output's reach, a metre.
    assert max(seen) <= 1.0


def capped_loop(limit, logging_on=False):
    """The paper world's closed loop with the navigator's speed_limit input set to `limit` (None:
    left at its start value): the outcome, the fastest average wheel speed commanded, and the
    navigator's messages."""
    nav, plant = Slave(NAV_FMU, "navigator", logging_on=logging_on), Slave(PLANT_FMU, "plant")
    nav.init()
    plant.init()
    if limit is not None:
        nav.set("speed_limit", limit)
    loop = ClosedLoop(nav, plant)
    fastest, out = 0.0, None
    while loop.t < 120.0:
        reached, trapped = loop.step()
        left, right = nav.fmu.getReal(loop.wheels_out)
        fastest = max(fastest, 0.5 * (left + right))
        if reached or trapped or plant.get("collided"):
            break
    out = {"reached": reached, "collided": plant.get("collided"), "steps": loop.steps}
    messages = nav.messages if logging_on else []
    nav.free()
    plant.free()
    return out, fastest, messages


def test_the_speed_limit_input_caps_the_wheels_as_a_change_of_speed_caps_the_robot():
    """speed_limit stands for a ground station's DO_CHANGE_SPEED: at 0.15 m/s the average wheel
    speed stays within it and the goal takes longer; its start value (the top speed) and +inf cap
    nothing, step for step; NaN is no cap either, and says so once."""
    free, free_fastest, _ = capped_loop(None)
    assert free["reached"] and not free["collided"] and free_fastest > 0.2
    capped, fastest, _ = capped_loop(0.15)
    assert capped["reached"] and not capped["collided"]
    assert fastest <= 0.15 + 1e-12 and capped["steps"] > free["steps"]
    assert capped_loop(float("inf"))[:2] == (free, free_fastest)
    nan, nan_fastest, messages = capped_loop(float("nan"), logging_on=True)
    assert (nan, nan_fastest) == (free, free_fastest)
    said = [m for _, category, m in messages if "speed_limit" in m]
    assert said == ["fmi2DoStep: speed_limit NaN m/s is not a limit (finite and positive, or +inf): no cap"], said
