"""FMUs packaged for another robot (`cargo run --release -p fmu -- --config FILE`): a robot's
configuration file with eight sonars gives FMUs with eight sonars and that configuration's start
values, which fmpy validates and whose SSP closed loop still reaches the goal on the paper world;
a bad configuration is refused naming the file, the key and its line."""

import math
import re
import subprocess
import tomllib
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.simulation import simulate_ssp
from fmpy.validation import validate_fmu

from fmuhelp import ROBOT, Slave, fmu_files, scratch_dir
from paths import BIN_DIR, FMU_DIR

PACKAGER = BIN_DIR / "fmu"
# The libraries the tests' FMUs were packaged from (scripts/prepare-python-tests), or the release
# ones when the tests are pointed at the release build.
PROFILE = "fast-release" if FMU_DIR.name == "fmu-tests" else "release"
ANGLES = [k * math.pi / 4 for k in range(5)] + [-k * math.pi / 4 for k in (3, 2, 1)]


def eight_sonar_config():
    """The robot's default configuration file (as `robot config` prints it, with its [runtime]
    table) with a ring of eight sonars 0.2 m out, 45° apart, and a 0.5 m goal tolerance."""
    text = subprocess.run([str(ROBOT), "config"], capture_output=True, text=True, check=True).stdout
    first, rest = text.index("[[sonar.mounts]]"), text.index("[grid]")
    mounts = "".join(f"[[sonar.mounts]]\nangle = {a!r}\nx = {0.2 * math.cos(a)!r}\ny = {0.2 * math.sin(a)!r}\n\n"
                     for a in ANGLES)
    text = text[:first] + mounts + text[rest:]
    return re.sub(r"(\[goal\]\ntolerance = )[0-9.]+", r"\g<1>0.5", text)


def package(config_text):
    d = scratch_dir()
    (d / "robot.toml").write_text(config_text)
    out = d / "fmu"
    r = subprocess.run([str(PACKAGER), "--no-build", "--profile", PROFILE, "--platforms", "linux64",
                        "--config", str(d / "robot.toml"), "--out", str(out)], capture_output=True, text=True)
    return r, out


@pytest.fixture(scope="module")
def eight():
    r, out = package(eight_sonar_config())
    assert r.returncode == 0, r.stderr
    assert "[runtime] table is the robot binary's" in r.stdout
    return fmu_files(out)


def test_eight_sonars_give_valid_fmus_with_eight_sonars_and_the_configuration_s_start_values(eight):
    nav_fmu, plant_fmu, _, _ = eight
    for path in (nav_fmu, plant_fmu):
        assert validate_fmu(str(path)) == []
        names = {v.name for v in read_model_description(str(path)).modelVariables}
        assert {f"sonar[{i}]" for i in range(1, 9)} <= names and "sonar[9]" not in names
    nav = {v.name: v for v in read_model_description(str(nav_fmu)).modelVariables}
    assert [float(nav[f"sonar_angle[{i}]"].start) for i in range(1, 9)] == ANGLES
    assert float(nav["goal_tolerance"].start) == 0.5
    with zipfile.ZipFile(nav_fmu) as z:
        shipped = tomllib.loads(z.read("resources/config.toml").decode())
        # The default configuration's reference results would not match these FMUs.
        assert not [n for n in z.namelist() if n.endswith("_ref.csv")]
    assert len(shipped["sonar"]["mounts"]) == 8 and shipped["goal"]["tolerance"] == 0.5
    assert "runtime" not in shipped
    s = Slave(nav_fmu, "navigator")
    s.init()
    assert s.get("goal_tolerance") == 0.5 and s.get("sonar_angle[6]") == ANGLES[5]
    s.free()


def test_the_closed_loop_of_eight_sonars_reaches_the_goal(eight):
    r = simulate_ssp(str(eight[3]), stop_time=100.0, step_size=0.02)
    later = r["time"] > 1.0
    reached = later & r["navigator.reached"]
    assert reached.any(), "the goal is never reached"
    i = int(np.argmax(reached))
    assert np.hypot(r["plant.true_x"][i] - 5.1, r["plant.true_y"][i] - 7.1) < 0.6
    assert not r["plant.collided"].any()


@pytest.mark.parametrize("change, named", [
    (lambda t: t.replace("[grid]", "[grid]\nbogus = 1", 1), "bogus"),
    (lambda t: re.sub(r"(\[robot\]\nwheel_base = )[0-9.]+", r"\g<1>-1.0", t), "robot.wheel_base"),
])
def test_a_bad_configuration_is_refused_naming_the_file_and_the_key(change, named):
    text = change(eight_sonar_config())
    r, out = package(text)
    assert r.returncode != 0
    assert "robot.toml" in r.stderr and named in r.stderr, r.stderr
    assert not out.exists()
    if named == "bogus":
        # The line of the file itself, [runtime] table and all.
        line = text.splitlines().index("bogus = 1") + 1
        assert f"TOML parse error at line {line}, column 1" in r.stderr, r.stderr
