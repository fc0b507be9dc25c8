"""One FMU instance through fmpy's low-level API with preallocated buffers (docs/fmus.md, importing the FMUs).

Value references are resolved once from the modelDescription; every exchange goes through ctypes arrays
whose memory numpy views share (``Port.values``), so a step costs one raw ``fmi2SetReal``/``fmi3SetFloat64``,
one ``DoStep`` and one ``Get`` per direction (about 4-5 us instead of 30 us for list-based calls). FMUs are
extracted once per process (:mod:`cosim.fmu_cache`; fmpy changes the working directory while loading: not thread-safe, so load
FMUs from one thread). Every FMI call's status is checked: Discard, Error or Fatal raise :class:`FmuCallError`
naming the FMU, the call, the simulated time and the FMU's last log messages.
"""
from __future__ import annotations

import ctypes
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from fmpy import calloc, free, read_model_description

from cosim.fmu_cache import process_cache
from fmus.variables import VariableTableError, element_names, group_by_signal, split_name  # noqa: F401 (element_names re-exported)

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
REAL = ("Real", "Float64")
INTEGER = ("Integer", "Int32")


class CosimError(RuntimeError):
    """A co-simulation run failed; ``component``, ``call`` and ``time`` say where."""

    def __init__(self, message: str, component: str = "", call: str = "", time: float | None = None):
        super().__init__(message)
        self.component, self.call, self.time = component, call, time


class ConnectionTableError(CosimError):
    """A declared connection or parameter does not match an FMU's modelDescription."""


def _base(name: str) -> str:
    """The signal a scalar name belongs to (the name itself if it is malformed: only for hints)."""
    try:
        return split_name(name)[0]
    except VariableTableError:
        return name


class FmuCallError(CosimError):
    """An FMI call returned Discard, Error or Fatal."""


class SignalError(CosimError):
    """A non-finite value in an exchanged signal."""


@dataclass
class Port:
    """Preallocated value-reference and value buffers for one block of variables of one type."""

    names: tuple[str, ...]
    vr: ctypes.Array
    values: ctypes.Array
    view: np.ndarray  # numpy view sharing ``values``' memory
    integer: bool = False
    n: int = 0  # number of scalars (set from names)

    def __post_init__(self) -> None:
        self.n = len(self.names)


class Fmu:
    """An instantiated co-simulation FMU (FMI 2.0 or 3.0) with raw, status-checked calls."""

    def __init__(self, role: str, path: str | Path, instance_name: str | None = None, log_capacity: int = 20):
        self.role = role
        self.path = Path(path)
        if not self.path.exists():
            raise CosimError(f"{role}: FMU {self.path} does not exist; run `robot3 build` first", role)
        # an .fmu archive, or a folder it was already extracted to (e.g. by a sweep worker's FMU cache)
        md_src = self.path / "modelDescription.xml" if self.path.is_dir() else self.path
        self.md = read_model_description(str(md_src))
        if self.md.coSimulation is None:
            raise CosimError(f"{role}: {self.path} has no Co-Simulation interface", role)
        self.version = self.md.fmiVersion
        self.is3 = self.version.startswith("3")
        self.guid = self.md.guid or getattr(self.md, "instantiationToken", "")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: deque[str] = deque(maxlen=log_capacity)
        self._unzip = str(self.path) if self.path.is_dir() else str(process_cache().folder_for_file(self.path))
        self._instance_name = instance_name or role
        self.time = 0.0
        self._slave = None
        self._live = False

    # ------------------------------------------------------------------ resolution
    def resolve(self, names: Sequence[str], causality: str | tuple[str, ...], what: str) -> list:
        """The modelDescription variables called ``names``; each must exist with the given causality."""
        caus = (causality,) if isinstance(causality, str) else causality
        out = []
        for n in names:
            v = self.variables.get(n)
            if v is None:
                close = sorted(k for k in self.variables if _base(k) == _base(n))[:3]
                hint = f" (similar: {', '.join(close)})" if close else ""
                raise ConnectionTableError(
                    f"{what}: {self.role} FMU {self.path.name} has no variable {n!r}{hint}; fix the connection "
                    f"table in cosim/connections.py or the FMU's variable table", self.role, "resolve")
            if v.causality not in caus:
                raise ConnectionTableError(
                    f"{what}: {self.role}.{n} has causality {v.causality!r}, expected {' or '.join(caus)}",
                    self.role, "resolve")
            if v.type not in REAL + INTEGER:
                raise ConnectionTableError(f"{what}: {self.role}.{n} has type {v.type}, expected Real/Float64",
                                           self.role, "resolve")
            out.append(v)
        return out

    def signal_names(self, causality: str) -> dict[str, list[str]]:
        """Variables of a causality grouped by signal: ``{"q": ["q[1]", ...], "dt": ["dt"]}`` in VR order."""
        return {b: [v.name for v in vs] for b, vs in group_by_signal(self.md.modelVariables, causality).items()}

    def port(self, names: Sequence[str], causality: str | tuple[str, ...], what: str) -> Port:
        """A preallocated buffer block for ``names`` (all Real, or all Integer)."""
        vs = self.resolve(names, causality, what)
        integer = vs[0].type in INTEGER
        if any((v.type in INTEGER) != integer for v in vs):
            raise ConnectionTableError(f"{what}: {self.role} variables {list(names)} mix Real and Integer types",
                                       self.role, "resolve")
        vr_t = ctypes.c_uint32
        val_t = ctypes.c_int32 if integer else ctypes.c_double
        vr = (vr_t * len(vs))(*[v.valueReference for v in vs])
        values = (val_t * len(vs))()
        view = np.ctypeslib.as_array(values)
        return Port(tuple(names), vr, values, view, integer)

    # ------------------------------------------------------------------ lifecycle
    def _log(self, status: int, category: str, message: str) -> None:
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {category}: {message}")

    def instantiate(self) -> None:
        """Load the binary and instantiate with a logger that keeps the last messages."""
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
            fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.fmi3 import FMU3Slave

        args = dict(guid=self.guid, unzipDirectory=self._unzip,
                    modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self._instance_name)
        if self.is3:
            def log3(env, status, category, message):
                self._log(int(status), (category or b"").decode(errors="replace"),
                          (message or b"").decode(errors="replace"))
            self._slave = FMU3Slave(**args)
            self._call("instantiate", lambda: self._slave.instantiate(logMessage=log3))
        else:
            def log2(env, instance, status, category, message):
                self._log(int(status), (category or b"").decode(errors="replace"),
                          (message or b"").decode(errors="replace"))
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            try:
                from fmpy.logging import addLoggerProxy
                addLoggerProxy(ctypes.byref(cb))
            except Exception:  # pragma: no cover - proxy is optional
                pass
            self._callbacks = cb
            self._slave = FMU2Slave(**args)
            self._call("instantiate", lambda: self._slave.instantiate(callbacks=cb))
        self._live = True
        f = self._slave._functions
        if self.is3:
            self._set_real, self._get_real = f["fmi3SetFloat64"], f["fmi3GetFloat64"]
            self._set_int, self._get_int = f["fmi3SetInt32"], f["fmi3GetInt32"]
            self._do_step = f["fmi3DoStep"]
            self._b = [ctypes.c_bool() for _ in range(3)]
            self._last = ctypes.c_double()
            self._ptrs = tuple(ctypes.pointer(x) for x in self._b) + (ctypes.pointer(self._last),)
        else:
            self._set_real, self._get_real = f["fmi2SetReal"], f["fmi2GetReal"]
            self._set_int, self._get_int = f["fmi2SetInteger"], f["fmi2GetInteger"]
            self._do_step = f["fmi2DoStep"]
        self._c = self._slave.component

    def _call(self, call: str, fn):
        try:
            return fn()
        except Exception as exc:
            raise self._error(call, str(exc)) from exc

    def _error(self, call: str, detail: str) -> FmuCallError:
        logs = "; ".join(self.messages) or "no log message"
        return FmuCallError(f"{self.role} FMU ({self.path.name}, FMI {self.version}) failed in {call} at "
                            f"t = {self.time:.6f} s: {detail}; FMU log: {logs}", self.role, call, self.time)

    def _check(self, status: int, call: str) -> None:
        if status > 1:
            raise self._error(call, f"status {STATUS[status] if status < 6 else status}")

    def initialize(self, start_time: float, stop_time: float, parameters: Sequence[tuple[Port, None]] = ()) -> None:
        """Enter and exit initialization mode; ``parameters`` ports are written inside it."""
        s = self._slave
        self.time = start_time
        if self.is3:
            self._call("enterInitializationMode",
                       lambda: s.enterInitializationMode(startTime=start_time, stopTime=stop_time))
        else:
            self._call("setupExperiment", lambda: s.setupExperiment(startTime=start_time, stopTime=stop_time))
            self._call("enterInitializationMode", s.enterInitializationMode)
        for p, _ in parameters:
            self.set(p, "set parameters")
        self._call("exitInitializationMode", s.exitInitializationMode)

    # ------------------------------------------------------------------ hot path
    def set(self, p: Port, call: str = "set inputs") -> None:
        """Write the port's buffer to the FMU (one raw call)."""
        if self.is3:
            st = (self._set_int if p.integer else self._set_real)(self._c, p.vr, p.n, p.values, p.n)
        else:
            st = (self._set_int if p.integer else self._set_real)(self._c, p.vr, p.n, p.values)
        if st > 1:
            self._check(st, f"{'fmi3' if self.is3 else 'fmi2'}Set ({call})")

    def get(self, p: Port, call: str = "get outputs") -> None:
        """Read the FMU's values into the port's buffer (one raw call)."""
        if self.is3:
            st = (self._get_int if p.integer else self._get_real)(self._c, p.vr, p.n, p.values, p.n)
        else:
            st = (self._get_int if p.integer else self._get_real)(self._c, p.vr, p.n, p.values)
        if st > 1:
            self._check(st, f"{'fmi3' if self.is3 else 'fmi2'}Get ({call})")

    def do_step(self, t: float, h: float) -> None:
        """One communication step [t, t + h]."""
        self.time = t
        if self.is3:
            st = self._do_step(self._c, t, h, True, *self._ptrs)
            if st > 1:
                self._check(st, "fmi3DoStep")
            if self._b[1].value:
                raise self._error("fmi3DoStep", "the FMU requested terminateSimulation")
        else:
            st = self._do_step(self._c, t, h, 1)
            if st > 1:
                self._check(st, "fmi2DoStep")

    def close(self) -> None:
        """Terminate and free the instance (errors here are logged, not raised)."""
        if not self._live:
            return
        self._live = False
        for name in ("terminate", "freeInstance"):
            try:
                getattr(self._slave, name)()
            except Exception as exc:  # noqa: BLE001 - best effort on shutdown
                self.messages.append(f"{name}: {exc}")
