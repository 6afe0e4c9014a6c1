"""Helpers of the FMU tests and benchmark: the FMUs' paths, an FMU2Slave that records its log,
and the closed loop of the navigator and plant FMUs stepped from Python."""

import atexit
import ctypes
import itertools
import shutil
import tempfile
import time
import weakref
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import printLogMessage
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

# The tests take these paths from here.
from paths import FMU_DIR, NAV_REPLAY, ROBOT, ROOT, TARGET, fmu_files  # noqa: F401

NAV_FMU, PLANT_FMU, PASS_FMU, SSP = fmu_files(FMU_DIR)
REFERENCE = ROOT / "fmu" / "reference"

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


# fmpy's logger proxy (which formats the FMU's printf-style message before Python sees it) keeps
# ONE Python logger for the whole process: the last one registered, which every FMU instantiated
# with the proxy calls, fmpy's own default callbacks included. So the logger registered here lives
# as long as the process, and passes each message to the Slave whose componentEnvironment it
# carries (to fmpy's printer for any other FMU). A logger per Slave would be called by the other
# Slaves' FMUs, and after its Slave was collected by a freed closure: a crash in whatever ran next.
_slaves = weakref.WeakValueDictionary()
_environments = itertools.count(1)


def _dispatch(env, instance, status, category, message):
    slave = _slaves.get(env)
    if slave is None:
        printLogMessage(env, instance, status, category, message)
    else:
        slave._log(env, instance, status, category, message)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)


class Slave:
    """An instantiated FMU with its variables by name and the log messages it sent."""

    def __init__(self, fmu_path, name="instance", logging_on=False, guid=None, unzipdir=None):
        self.md = read_model_description(str(fmu_path))
        self.unzipdir = unzipdir or unzipped(fmu_path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        self._keep = []
        env = next(_environments)
        _slaves[env] = self
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.componentEnvironment = env
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        addLoggerProxy(ctypes.byref(cb))
        self.callbacks = cb
        self.fmu = FMU2Slave(guid=guid or self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def vr(self, *names):
        return [self.vars[n].valueReference for n in names]

    def init(self, start=0.0, stop=None, params=None):
        """setupExperiment, the parameters in `params` (name -> value), initialization."""
        self.fmu.setupExperiment(startTime=start, stopTime=stop)
        for name, value in (params or {}).items():
            self.set(name, value)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            self.fmu.setString([v.valueReference], [str(value)])

    def get(self, name):
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return self.fmu.getInteger([v.valueReference])[0]
        if v.type == "Boolean":
            return self.fmu.getBoolean([v.valueReference])[0]
        return self.fmu.getString([v.valueReference])[0].decode()

    def free(self, remove=True):
        self.fmu.freeInstance()
        if remove:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def errors(self):
        return [m for s, _, m in self.messages if s >= 3]

    def warnings(self):
        return [m for s, _, m in self.messages if s == 1]


N_SONARS = 16
NAV_INPUTS = ["x", "y", "theta", "goal_x", "goal_y"] + [f"sonar[{i}]" for i in range(1, N_SONARS + 1)]
# The navigator's outputs in its reference results (fmu/reference/agvnav_ref.csv): numbers, then
# flags.
NAV_REALS = ["wheel_speed_left", "wheel_speed_right", "phi", "speed", "delta_omega", "local_goal_x", "local_goal_y"]
NAV_FLAGS = ["reached", "trapped", "fallback"]


class ClosedLoop:
    """The navigator and plant FMUs coupled as the Rust simulator couples them: the navigator
    steps on the plant's current outputs, then the plant steps on the new wheel speeds."""

    def __init__(self, nav, plant, dt=0.02):
        self.nav, self.plant, self.dt, self.t = nav, plant, dt, 0.0
        self.out_vr = plant.vr(*NAV_INPUTS)
        self.in_vr = nav.vr(*NAV_INPUTS)
        self.wheels_out = nav.vr("wheel_speed_left", "wheel_speed_right")
        self.wheels_in = plant.vr("wheel_speed_left", "wheel_speed_right")
        self.flags = nav.vr("reached", "trapped")
        self.steps = 0
        # Wall seconds spent inside each FMU's doStep calls, for the benchmark's shares.
        self.nav_seconds = self.plant_seconds = 0.0

    def step(self):
        self.nav.fmu.setReal(self.in_vr, self.plant.fmu.getReal(self.out_vr))
        t0 = time.perf_counter()
        self.nav.fmu.doStep(self.t, self.dt)
        self.nav_seconds += time.perf_counter() - t0
        self.plant.fmu.setReal(self.wheels_in, self.nav.fmu.getReal(self.wheels_out))
        t1 = time.perf_counter()
        self.plant.fmu.doStep(self.t, self.dt)
        self.plant_seconds += time.perf_counter() - t1
        self.steps += 1
        self.t = self.steps * self.dt
        reached, trapped = self.nav.fmu.getBoolean(self.flags)
        return reached, trapped

    def run(self, t_end):
        """Steps until the goal is reached, a trap, a collision or t_end; returns the outcome."""
        while self.t < t_end:
            reached, trapped = self.step()
            if reached or trapped or self.plant.get("collided"):
                break
        return {"reached": reached, "trapped": trapped, "collided": self.plant.get("collided"),
                "steps": self.steps, "x": self.plant.get("true_x"), "y": self.plant.get("true_y")}


def scratch_dir():
    """A fresh temporary directory, removed when the test process ends."""
    d = Path(tempfile.mkdtemp(prefix="agvfmu-"))
    atexit.register(shutil.rmtree, d, ignore_errors=True)
    return d


def unzipped(fmu_path):
    """The FMU at `fmu_path` unpacked into a scratch_dir(): gone when the process ends, also when
    a test fails before it frees what it unpacked (fmpy's `extract` leaves its folder behind)."""
    return extract(str(fmu_path), unzipdir=str(scratch_dir()))


def elf_header(data):
    """The (class, machine) of a little-endian ELF file from its first 20 bytes: class 1 is 32-bit
    and 2 is 64-bit; machine 62 is x86-64, 40 is 32-bit ARM and 183 is AArch64."""
    assert data[:4] == b"\x7fELF" and data[5] == 1, "a little-endian ELF file"
    return data[4], int.from_bytes(data[18:20], "little")
