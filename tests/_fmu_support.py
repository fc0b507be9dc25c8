"""Shared helpers of the FMU tests and benchmark: build (cached), extract once, instantiate through fmpy's
low-level API with a capturing logger, preallocated value buffers, and ctypes views of the wrapped C APIs.

The FMUs are built by ``fmus.build.build_fmu`` (file-locked, skipped when the stamp matches), so the second
test run does not recompile.
"""
from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

from controller import interface as itf
from controller.description import load_robot
from cosim.fmu_cache import process_cache
from fmus.build import FMU_NAMES, VERSIONS, build_fmu

__all__ = ["FMU_NAMES", "VERSIONS", "FMICallException", "fmu_file", "unzipped", "Log", "Instance", "status_of"]

_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


@functools.cache
def fmu_file(name: str, version: int) -> Path:
    """The built FMU (built at most once per process; cached on disk across runs)."""
    return build_fmu(name, version)


@functools.cache
def unzipped(name: str, version: int) -> tuple[str, object]:
    """(extraction folder, model description), extracted once per process."""
    path = fmu_file(name, version)
    return str(process_cache().folder_for_file(path)), read_model_description(str(path))


@dataclass
class Log:
    """Messages the FMU sent to the logger callback: (status, category, message)."""

    records: list[tuple[int, str, str]] = field(default_factory=list)

    def fmi2(self, env, instance_name, status, category, message) -> None:
        self.records.append((int(status), (category or b"").decode(), (message or b"").decode()))

    def fmi3(self, env, status, category, message) -> None:
        self.records.append((int(status), (category or b"").decode(), (message or b"").decode()))

    def errors(self) -> list[str]:
        return [m for s, _, m in self.records if s >= 3]

    def clear(self) -> None:
        self.records.clear()


def status_of(exc: FMICallException) -> int:
    """The FMI status code carried by an fmpy call exception."""
    return int(exc.status)


class Instance:
    """One FMU instance through fmpy's low-level API, with a capturing logger and name -> vr maps."""

    def __init__(self, name: str, version: int, instance_name: str = "inst", guid: str | None = None,
                 logging_on: bool = False):
        self.name, self.version = name, version
        self.unzipdir, self.md = unzipped(name, version)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.var = {v.name: v for v in self.md.modelVariables}
        self.log = Log()
        token = self.md.guid if guid is None else guid
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(guid=token, unzipDirectory=self.unzipdir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                       instanceName=instance_name)
        if version == 2:
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self.log.fmi2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: _libc.calloc(n, s))
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: _libc.free(p))
            self._callbacks = cb
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        else:
            self.fmu.instantiate(loggingOn=logging_on, logMessage=self.log.fmi3)
        self.time = 0.0

    # -- lifecycle
    def init(self, params: dict[str, float] | None = None, start_time: float = 0.0) -> None:
        self.time = start_time
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.set(params or {})
            self.fmu.enterInitializationMode()
        else:
            self.set(params or {})
            self.fmu.enterInitializationMode(startTime=start_time)
        self.fmu.exitInitializationMode()

    def step(self, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def free(self) -> None:
        self.fmu.freeInstance()

    # -- values by name (vector signals by prefix: "q" -> q[1]..q[n])
    def names(self, signal: str) -> list[str]:
        if signal in self.vr:
            return [signal]
        out, i = [], 1
        while f"{signal}[{i}]" in self.vr:
            out.append(f"{signal}[{i}]")
            i += 1
        if not out:
            raise KeyError(f"{self.name}: no variable {signal!r}")
        return out

    def vrs(self, signal: str) -> list[int]:
        return [self.vr[n] for n in self.names(signal)]

    def is_int(self, name: str) -> bool:
        return self.var[name].type in ("Integer", "Int32")

    def set(self, values: dict[str, object]) -> None:
        for sig, val in values.items():
            names = self.names(sig)
            vals = np.broadcast_to(np.asarray(val, dtype=float), (len(names),))
            vrs = [self.vr[n] for n in names]
            if self.is_int(names[0]):
                (self.fmu.setInteger if self.version == 2 else self.fmu.setInt32)(vrs, [int(x) for x in vals])
            else:
                (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)(vrs, [float(x) for x in vals])

    def get(self, sig: str) -> np.ndarray:
        names = self.names(sig)
        vrs = [self.vr[n] for n in names]
        if self.is_int(names[0]):
            return np.array((self.fmu.getInteger if self.version == 2 else self.fmu.getInt32)(vrs), dtype=float)
        return np.array((self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)(vrs), dtype=float)

    def outputs(self) -> dict[str, np.ndarray]:
        sigs = []
        for v in self.md.modelVariables:
            if v.causality == "output":
                s = v.name.split("[")[0]
                if s not in sigs:
                    sigs.append(s)
        return {s: self.get(s) for s in sigs}


_ROBOT = load_robot()
_CONTROLLER_INPUTS = [s for s in itf.INPUTS if s.name != "dt"]


def controller_inputs(n: int, seed: int = 1) -> tuple[list[np.ndarray], list[float]]:
    """A varied input sequence: noisy standing pose, walking in a tripod with a forward and a yaw-rate
    command from call 20 to 70 (the stop that follows ends before the lift), a pose command step, leg LM
    lifted and put down."""
    rng = np.random.default_rng(seed)
    feet = _ROBOT.foot_positions(_ROBOT.nominal_q).ravel()
    us, hs = [], []
    for k in range(n):
        w = np.ones(len(_ROBOT.legs))
        if 80 <= k < 200:
            w[1] = max(0.0, 1.0 - (k - 80) / 40.0)
        pose = np.zeros(6)
        if k >= 30:
            pose[2], pose[3] = 0.01, 0.02
        nj = _ROBOT.n_joints
        vals = {"q": _ROBOT.nominal_q + 0.01 * rng.standard_normal(nj), "qd": 0.05 * rng.standard_normal(nj),
                "stance_weight": w, "pose_cmd": pose,
                "swing_target": feet + np.tile([0.0, 0.0, 0.03], len(_ROBOT.legs)),
                "imu_rpy": 0.01 * rng.standard_normal(3), "imu_omega": 0.05 * rng.standard_normal(3),
                "walk": float(20 <= k < 70), "gait": 0.0, "vel_cmd": np.array([0.1, 0.0, 0.2]), "step_freq": 1.0,
                "swing_height": 0.03}
        us.append(np.concatenate([np.atleast_1d(vals[s.name]) for s in _CONTROLLER_INPUTS]))
        hs.append([1e-3, 1e-3, 5e-4, 2.5e-3][k % 4])
    return us, hs


def pneumatic_inputs(q0: np.ndarray, n: int) -> np.ndarray:
    """(n, 3, joints) varied, valid actuator inputs (duty, q, qd) about the joint angles ``q0``."""
    k = np.arange(n)[:, None]
    j = np.arange(len(q0))[None, :]
    duty = np.clip(0.5 + 0.4 * np.sin(0.05 * k + j), 0.0, 1.0)
    return np.stack([duty, q0 + 0.02 * np.sin(0.03 * k + j), 0.6 * np.cos(0.03 * k + j)], axis=1)
