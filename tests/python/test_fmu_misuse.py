"""Misuse of the FMUs gives an error status and a logged message, never a crash: unknown value
references, calls in the wrong state, a wrong GUID, bad steps, NaN and inf inputs, NULL
callbacks and NULL pointers."""

import ctypes
import math
import shutil

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException  # where every fmpy release defines it
from fmpy.fmi2 import fmi2CallbackFunctions

from fmuhelp import NAV_FMU, NAV_INPUTS, PLANT_FMU, ROOT, Slave, unzipped

DISCARD, ERROR = 2, 3


@pytest.fixture
def nav():
    s = Slave(NAV_FMU, "navigator")
    yield s
    s.free()


def expect_error(call, *args):
    with pytest.raises(FMICallException) as e:
        call(*args)
    assert e.value.status == ERROR


def test_unknown_value_reference(nav):
    nav.init()
    expect_error(nav.fmu.getReal, [99999])
    assert any("unknown value reference 99999" in m for m in nav.errors())


def test_wrong_type_of_value_reference(nav):
    nav.init()
    expect_error(nav.fmu.getBoolean, nav.vr("x"))
    assert any("not a Boolean" in m for m in nav.errors())


def test_calls_in_the_wrong_state_and_error_is_sticky(nav):
    expect_error(nav.fmu.doStep, 0.0, 0.02)
    assert any("fmi2DoStep: illegal call sequence" in m for m in nav.errors())
    expect_error(nav.fmu.enterInitializationMode)
    nav.fmu.reset()
    nav.init()
    expect_error(nav.fmu.exitInitializationMode)
    nav.fmu.reset()
    nav.init()
    expect_error(nav.fmu.setReal, nav.vr("wheel_base"), [0.5])
    assert any("fixed after initialization" in m for m in nav.errors())
    expect_error(nav.fmu.doStep, 0.0, 0.02)


def test_outputs_cannot_be_set(nav):
    expect_error(nav.fmu.setReal, nav.vr("phi"), [1.0])
    assert any("is an output" in m for m in nav.errors())


def test_wrong_guid_fails_instantiation_with_a_message():
    with pytest.raises(Exception, match="Failed to instantiate"):
        Slave(NAV_FMU, "navigator", guid="{00000000-0000-0000-0000-000000000000}")


@pytest.mark.parametrize("h", [-0.02, 0.0, math.nan])
def test_bad_step_sizes(nav, h):
    nav.init()
    expect_error(nav.fmu.doStep, 0.0, h)
    assert any("step size must be > 0" in m for m in nav.errors())


def test_step_from_the_wrong_time_and_past_the_stop_time():
    a = Slave(NAV_FMU, "a")
    a.init(stop=1.0)
    a.fmu.doStep(0.0, 0.5)
    expect_error(a.fmu.doStep, 0.25, 0.5)
    assert any("expected currentCommunicationPoint = 0.5" in m for m in a.errors())
    a.free()
    b = Slave(NAV_FMU, "b")
    b.init(stop=1.0)
    b.fmu.doStep(0.0, 0.5)
    expect_error(b.fmu.doStep, 0.5, 0.75)
    assert any("the stop time is 1" in m for m in b.errors())
    b.free()


def test_nan_and_inf_inputs_keep_outputs_finite_and_are_reported_once(nav):
    nav.init()
    vrs = nav.vr(*NAV_INPUTS)
    base = [1.0, 1.0, 0.0, 5.0, 7.0] + [3.0] * 16
    bad = list(base)
    bad[5], bad[6], bad[7] = math.nan, math.inf, -1.0
    for k in range(3):
        nav.fmu.setReal(vrs, bad)
        nav.fmu.doStep(k * 0.02, 0.02)
        for name in ("wheel_speed_left", "wheel_speed_right", "phi"):
            assert math.isfinite(nav.get(name)), name
    assert nav.get("invalid_readings") == 3
    warned = nav.warnings()
    # One message for the three, at the step they came, with their values; not again after.
    named = "sonar[1], sonar[2], sonar[3] gave invalid readings (NaN, inf, -1): ignored"
    assert sum(named in m for m in warned) == 1, warned
    assert sum("sonar[" in m for m in warned) == 1, warned
    pose = list(base)
    pose[0] = math.nan
    pose[2] = -math.inf
    nav.fmu.setReal(vrs, pose)
    nav.fmu.doStep(0.06, 0.02)
    assert nav.get("wheel_speed_left") == 0.0 and nav.get("wheel_speed_right") == 0.0
    assert any("pose" in m and "not finite" in m for m in nav.warnings())
    goal = list(base)
    goal[3] = math.inf
    nav.fmu.setReal(vrs, goal)
    nav.fmu.doStep(0.08, 0.02)
    assert nav.get("wheel_speed_left") == 0.0
    assert any("goal" in m and "not finite" in m for m in nav.warnings())


@pytest.mark.parametrize("goal_x, shown", [(1e9, "1000000000"), (1e308, "1e308"), (-3.0e38, "-3e38")])
def test_a_goal_beyond_the_maps_limit_traps_with_a_warning_instead_of_exhausting_memory(nav, goal_x, shown):
    nav.init()
    vrs = nav.vr(*NAV_INPUTS)
    row = [1.0, 1.0, 0.0, goal_x, 1.0] + [3.0] * 16
    for k in range(30):
        nav.fmu.setReal(vrs, row)
        nav.fmu.doStep(k * 0.02, 0.02)
    assert nav.get("trapped")
    assert nav.get("wheel_speed_left") == 0.0 and nav.get("wheel_speed_right") == 0.0
    warned = [m for m in nav.warnings() if "out of reach" in m]
    assert len(warned) == 1 and "grid.max_side_cells" in warned[0], nav.warnings()
    # The goal reads as it was set (1e308 used to come back as 309 digits).
    assert f"goal ({shown}, 1) is out of reach from (1, 1)" in warned[0], warned
    # A goal within reach is taken up again.
    row[3] = 3.0
    nav.fmu.setReal(vrs, row)
    nav.fmu.doStep(0.6, 0.02)
    assert not nav.get("trapped")
    assert nav.get("wheel_speed_left") > 0.0


def test_plant_with_non_finite_wheel_speeds_stops_and_warns():
    p = Slave(PLANT_FMU, "plant")
    p.init()
    p.fmu.setReal(p.vr("wheel_speed_left", "wheel_speed_right"), [math.nan, 0.3])
    p.fmu.doStep(0.0, 0.02)
    assert all(math.isfinite(p.get(n)) for n in ("x", "y", "theta", "sonar[1]"))
    assert any("wheel speeds" in m for m in p.warnings())
    p.free()


def test_percent_signs_in_messages_are_passed_as_text():
    p = Slave(PLANT_FMU, "plant")
    p.fmu.setupExperiment(startTime=0.0)
    p.set("world", "no%such%n%s%world")
    p.fmu.enterInitializationMode()
    expect_error(p.fmu.exitInitializationMode)
    assert any("no%such%n%s%world" in m for m in p.errors())
    p.free()


def test_parameters_read_back_while_the_set_is_incomplete_and_the_exit_judges_it():
    """An importer sets a map world, reads it back, then gives the start the map lacks: every
    read of a parameter answers, only an output read fails (Discard, the instance goes on), and
    fmi2ExitInitializationMode takes the completed set."""
    p = Slave(PLANT_FMU, "plant")
    world = str(ROOT / "tests" / "data" / "movingai" / "arena.map")
    p.fmu.setupExperiment(startTime=0.0)
    p.fmu.enterInitializationMode()
    p.set("world", world)
    assert p.get("world") == world
    assert p.get("use_world_start") == 1
    with pytest.raises(FMICallException) as e:
        p.get("x")
    assert e.value.status == DISCARD
    assert any('output "x"' in m and "set use_world_start false" in m for _, _, m in p.messages)
    for name, value in [("use_world_start", False), ("use_world_goal", False), ("start_x", 1.5),
                        ("start_y", 1.5), ("target_x", 3.5), ("target_y", 3.5)]:
        p.set(name, value)
    assert p.get("x") == 1.5
    p.fmu.exitInitializationMode()
    p.fmu.doStep(0.0, 0.02)
    p.free()


def test_an_incomplete_set_is_refused_at_the_exit(nav):
    nav.fmu.setupExperiment(startTime=0.0)
    nav.fmu.enterInitializationMode()
    nav.set("sonar_min_range", 5.0)
    assert nav.get("sonar_min_range") == 5.0
    expect_error(nav.fmu.exitInitializationMode)
    assert any("bad parameters" in m and "sonar_min_range" in m for m in nav.errors()), nav.errors()


def test_debug_logging_switched_off_checks_no_names_and_can_silence_warnings_and_errors(nav):
    """As in the Reference FMUs: category names are checked when logging is switched on, and
    logStatusWarning and logStatusError can be switched off (the statuses stay)."""
    nav.fmu.setDebugLogging(False, ["nope"])
    with pytest.raises(FMICallException):
        nav.fmu.setDebugLogging(True, ["nope"])
    assert any('"nope"' in m for m in nav.errors())
    nav.fmu.reset()
    nav.init()
    nav.fmu.setDebugLogging(False, ["logStatusError"])
    before = len(nav.messages)
    expect_error(nav.fmu.doStep, 5.0, 0.02)
    assert len(nav.messages) == before
    nav.fmu.reset()
    nav.fmu.setDebugLogging(True, ["logStatusError"])
    expect_error(nav.fmu.doStep, 0.0, 0.02)
    assert len(nav.messages) == before + 1


def test_an_unknown_planner_is_an_error_that_names_the_choices():
    p = Slave(NAV_FMU, "navigator")
    with pytest.raises(FMICallException):
        p.init(params={"planner": "astar"})
    assert any('planner must be fallback, paper or vff (got "astar")' in m for m in p.errors()), p.errors()
    p.free()


def test_bad_world_and_negative_seed_are_errors():
    for params, text in [({"world": "atlantis"}, "neither a built-in world"), ({"seed": -1}, "seed must not be negative")]:
        p = Slave(PLANT_FMU, "plant")
        with pytest.raises(FMICallException):
            p.init(params=params)
        assert any(text in m for m in p.errors()), p.errors()
        p.free()


@pytest.fixture
def lib():
    unzip = unzipped(NAV_FMU)
    md = read_model_description(str(NAV_FMU))
    dll = ctypes.CDLL(f"{unzip}/binaries/linux64/agvnav.so")
    dll.fmi2Instantiate.restype = ctypes.c_void_p
    dll.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p,
                                    ctypes.c_int, ctypes.c_int]
    for name in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                 "fmi2DoStep", "fmi2GetReal", "fmi2FreeInstance"):
        getattr(dll, name).argtypes = None
    dll.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int,
                                        ctypes.c_double]
    dll.fmi2EnterInitializationMode.argtypes = [ctypes.c_void_p]
    dll.fmi2ExitInitializationMode.argtypes = [ctypes.c_void_p]
    dll.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    dll.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    dll.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    dll.fmi2FreeInstance.restype = None
    yield dll, md.guid.encode(), f"file://{unzip}/resources".encode()
    shutil.rmtree(unzip, ignore_errors=True)


def run_briefly(dll, c):
    assert dll.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
    assert dll.fmi2EnterInitializationMode(c) == 0
    assert dll.fmi2ExitInitializationMode(c) == 0
    assert dll.fmi2DoStep(c, 0.0, 0.02, 0) == 0
    vr = (ctypes.c_uint * 1)(99999)
    out = (ctypes.c_double * 1)()
    assert dll.fmi2GetReal(c, vr, 1, out) == ERROR  # an error with nobody to tell, no crash
    assert dll.fmi2GetReal(c, None, 1, out) == ERROR


def test_null_callbacks_and_null_memory_functions_are_accepted(lib):
    dll, guid, uri = lib
    c = dll.fmi2Instantiate(b"nocallbacks", 1, guid, uri, None, 0, 0)
    assert c
    run_briefly(dll, c)
    dll.fmi2FreeInstance(c)
    empty = fmi2CallbackFunctions()  # logger, allocateMemory and freeMemory all NULL
    c = dll.fmi2Instantiate(b"nullfields", 1, guid, None, ctypes.byref(empty), 0, 1)
    assert c
    run_briefly(dll, c)
    dll.fmi2FreeInstance(c)


def test_null_pointers_are_refused(lib):
    dll, guid, uri = lib
    assert not dll.fmi2Instantiate(None, 1, guid, uri, None, 0, 0)
    assert not dll.fmi2Instantiate(b"x", 1, None, uri, None, 0, 0)
    assert not dll.fmi2Instantiate(b"x", 0, guid, uri, None, 0, 0)  # model exchange
    assert not dll.fmi2Instantiate(b"x", 1, b"{wrong}", uri, None, 0, 0)
    assert dll.fmi2DoStep(None, 0.0, 0.02, 0) == ERROR
    dll.fmi2FreeInstance(None)


def test_resource_uri_forms_and_the_configuration_they_point_to(tmp_path):
    """The configuration in resources/ is read (here one with another wheel base, in a directory
    whose name needs percent escapes), for file:/, file:/// and file://localhost/ URIs."""
    unzip = unzipped(NAV_FMU)
    res = tmp_path / "my resources é"
    shutil.copytree(f"{unzip}/resources", res)
    cfg = (res / "config.toml").read_text()
    assert "wheel_base = 0.4\n" in cfg
    (res / "config.toml").write_text(cfg.replace("wheel_base = 0.4\n", "wheel_base = 0.45\n"))
    quoted = "".join(c if c.isascii() and c not in " %" else "".join(f"%{b:02X}" for b in c.encode()) for c in str(res))
    for form in ("file:" + quoted, "file://" + quoted, "file://localhost" + quoted):
        s = Slave(NAV_FMU, "uri", unzipdir=unzip)
        s.fmu.fmi2FreeInstance(s.fmu.component)
        s.fmu.component = s.fmu.fmi2Instantiate(b"uri", 1, s.md.guid.encode(), form.encode(), ctypes.byref(s.callbacks), 0, 0)
        assert s.fmu.component, form
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        assert s.get("wheel_base") == 0.45, form
        s.fmu.fmi2FreeInstance(s.fmu.component)
    shutil.rmtree(unzip, ignore_errors=True)


def test_each_slave_hears_only_its_own_fmu_and_a_collected_one_leaves_no_logger_behind(capfd):
    """The test harness's loggers, which importers would copy: fmpy's logger proxy keeps one
    Python logger for the whole process, so a logger per FMU would hear the other FMUs, and once
    collected would leave the proxy calling freed memory when any later FMU logs (it crashed the
    SSP simulation that followed these tests)."""
    import gc

    from fmpy.fmi2 import FMU2Slave

    a, b = Slave(NAV_FMU, "a"), Slave(NAV_FMU, "b")
    expect_error(a.fmu.doStep, 0.0, 0.02)
    assert any("illegal call sequence" in m for m in a.errors())
    assert b.errors() == []
    a.free()
    del a
    gc.collect()
    expect_error(b.fmu.doStep, 0.0, 0.02)
    assert any("illegal call sequence" in m for m in b.errors())
    # An FMU on fmpy's own default callbacks logs through the same proxy: to fmpy's printer.
    md = read_model_description(str(NAV_FMU))
    unzipdir = unzipped(NAV_FMU)
    try:
        c = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
        c.instantiate()
        expect_error(c.doStep, 0.0, 0.02)
        c.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    b.free()
    assert "illegal call sequence" in capfd.readouterr().out
