"""The packaged FMUs as files: fmpy validates them, dump shows the contract's variables, the
start values are the default configuration, each ships its reference result, and no output
depends on an input at a communication point (as declared, and on the binary)."""

import random
import tomllib
import zipfile

import pytest
from fmpy import dump, read_model_description
from fmpy.ssp.ssd import read_ssd
from fmpy.validation import validate_fmu

from fmuhelp import NAV_FMU, PASS_FMU, PLANT_FMU, REFERENCE, SSP, N_SONARS, Slave

CONTRACT_NAV = (["x", "y", "theta", "goal_x", "goal_y", "wheel_speed_left", "wheel_speed_right", "phi",
                 "reached", "trapped", "sonar_fov", "sonar_max_range", "wheel_base", "max_wheel_speed",
                 "robot_radius", "cell_size"]
                + [f"{p}[{i}]" for p in ("sonar", "sonar_angle", "sonar_x", "sonar_y") for i in range(1, N_SONARS + 1)])
CONTRACT_PLANT = (["wheel_speed_left", "wheel_speed_right", "x", "y", "theta", "true_x", "true_y", "true_theta",
                   "collided", "world", "start_x", "start_y", "start_theta", "noise", "seed"]
                  + [f"sonar[{i}]" for i in range(1, N_SONARS + 1)])


@pytest.mark.parametrize("path", [NAV_FMU, PLANT_FMU, PASS_FMU], ids=lambda p: p.name)
def test_validate_fmu_reports_no_problems(path):
    assert validate_fmu(str(path)) == []


@pytest.mark.parametrize("path,names", [(NAV_FMU, CONTRACT_NAV), (PLANT_FMU, CONTRACT_PLANT)], ids=["nav", "plant"])
def test_dump_shows_the_contract_variables(path, names, capsys):
    """dump lists inputs and outputs; every contract variable is declared with its causality."""
    dump(str(path))
    text = capsys.readouterr().out
    assert "Co-Simulation" in text
    md = {v.name: v for v in read_model_description(str(path)).modelVariables}
    for name in names:
        assert name in md, name
        if md[name].causality in ("input", "output"):
            assert f"  {name} " in text, name


def test_causalities_and_units_follow_the_contract():
    md = read_model_description(str(NAV_FMU))
    v = {x.name: x for x in md.modelVariables}
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.variableNamingConvention == "structured"
    # A string from fmpy 0.3.32 on, a float before.
    assert float(md.defaultExperiment.stepSize) == 0.02
    with zipfile.ZipFile(NAV_FMU) as z:
        xml = z.read("modelDescription.xml").decode()
    for category in ("logEvents", "logStatusWarning", "logStatusError"):
        assert f'<Category name="{category}"' in xml
    assert '<Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>' in xml
    for name, causality, unit in [("x", "input", "m"), ("theta", "input", "rad"), ("sonar[3]", "input", "m"),
                                  ("wheel_speed_left", "output", "m/s"), ("phi", "output", "rad"),
                                  ("sonar_angle[2]", "parameter", "rad"), ("max_wheel_speed", "parameter", "m/s"),
                                  ("control_period", "parameter", "s")]:
        assert (v[name].causality, v[name].unit) == (causality, unit), name
    assert v["reached"].type == v["trapped"].type == "Boolean"
    plant = {x.name: x for x in read_model_description(str(PLANT_FMU)).modelVariables}
    assert plant["world"].type == "String" and plant["world"].start == "paper"
    assert plant["collided"].causality == "output" and plant["x"].causality == "output"


def test_parameter_start_values_are_the_shipped_configuration():
    md = read_model_description(str(NAV_FMU))
    v = {x.name: x for x in md.modelVariables}
    with zipfile.ZipFile(NAV_FMU) as z:
        cfg = tomllib.loads(z.read("resources/config.toml").decode())
    mounts = cfg["sonar"]["mounts"]
    assert len(mounts) == N_SONARS
    for i, m in enumerate(mounts, start=1):
        assert float(v[f"sonar_angle[{i}]"].start) == m["angle"]
        assert float(v[f"sonar_x[{i}]"].start) == m["x"]
        assert float(v[f"sonar_y[{i}]"].start) == m["y"]
    assert float(v["sonar_fov"].start) == cfg["sonar"]["fov"]
    assert float(v["sonar_max_range"].start) == cfg["sonar"]["max_range"]
    assert float(v["wheel_base"].start) == cfg["robot"]["wheel_base"]
    assert float(v["robot_radius"].start) == cfg["robot"]["radius"]
    assert float(v["max_wheel_speed"].start) == cfg["robot"]["max_wheel_speed"]
    assert float(v["cell_size"].start) == cfg["grid"]["cell_size"]
    assert int(v["window_width"].start) == cfg["window"]["width"]


@pytest.mark.parametrize("path,files", [(NAV_FMU, ["agvnav_ref.csv", "agvnav_in.csv"]), (PLANT_FMU, ["agvplant_ref.csv"])],
                         ids=["nav", "plant"])
def test_reference_results_ship_in_the_documentation(path, files):
    with zipfile.ZipFile(path) as z:
        for name in files:
            assert z.read(f"documentation/{name}") == (REFERENCE / name).read_bytes()


def test_the_ssp_connects_every_navigator_input_and_plant_input():
    """Every navigator input the plant drives is connected; speed_limit, an operator's setting
    with no plant output behind it, keeps its start value (the top speed: no cap)."""
    ssd = read_ssd(str(SSP))
    ends = {(c.endElement, c.endConnector) for c in ssd.system.connections}
    md = read_model_description(str(NAV_FMU))
    for v in md.modelVariables:
        if v.causality == "input":
            assert (("navigator", v.name) in ends) == (v.name != "speed_limit"), v.name
    assert ("plant", "wheel_speed_left") in ends and ("plant", "wheel_speed_right") in ends
    # An importer drives every input connector it is given (simulate_ssp with 0 when nothing is
    # connected to it): only the connected ones are declared.
    declared = {(e.name, c.name) for e in ssd.system.elements for c in e.connectors if c.kind == "input"}
    assert declared == ends


@pytest.mark.parametrize("path", [NAV_FMU, PLANT_FMU, PASS_FMU], ids=lambda p: p.name)
def test_no_output_depends_on_an_input_at_a_communication_point(path):
    """The model structure declares no feedthrough, so that an importer sees no algebraic loop in the
    closed loop of navigator and plant; the plant's outputs calculated at initialization depend on
    parameters only. The binary keeps to it: setting every input leaves every output as it was until
    the next doStep."""
    md = read_model_description(str(path))
    assert md.outputs and all(u.dependencies == [] for u in md.outputs)
    for u in md.initialUnknowns:
        assert u.dependencies and all(d.causality == "parameter" for d in u.dependencies), u.variable.name
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    assert all(v.type == "Real" for v in md.modelVariables if v.causality == "input")
    outputs = {t: [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == t]
               for t in ("Real", "Integer", "Boolean")}
    s = Slave(path, "deps")
    read = lambda: (list(s.fmu.getReal(outputs["Real"])), list(s.fmu.getInteger(outputs["Integer"])),
                    list(s.fmu.getBoolean(outputs["Boolean"])))
    rng = random.Random(7)
    s.init()
    changes, last = 0, read()
    for k in range(100):
        s.fmu.setReal(inputs, [rng.uniform(-1.0, 3.0) for _ in inputs])
        assert read() == last, f"step {k}: setting the inputs changed an output"
        s.fmu.doStep(k * 0.02, 0.02)
        now = read()
        changes += now != last
        last = now
    s.free()
    assert changes > 50, f"the outputs changed at {changes} of 100 doSteps"
