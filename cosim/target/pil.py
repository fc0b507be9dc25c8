"""Processor-in-the-loop: the controller as the Cortex-M4F program in qemu, in the co-simulation master's
place of the PostureController FMU.

:class:`TargetController` is an :class:`cosim.fmu.Fmu` with the PostureController FMU's variables (read from
that FMU's modelDescription: the same names, value references, causalities and starts) whose lifecycle runs
the target program in a long-running qemu (:class:`cosim.target.qemu.TargetProcess`): ``initialize`` sends
the parameters (``r3pc_init`` on the target), every ``do_step(t, h)`` sends the inputs set before it with
``dt = h`` and reads back the outputs (``r3pc_step_real`` on the target, inputs rounded to single precision
as a float sensor interface delivers them), one exchange per call over the program's named pipes, exactly
the FMU's semantics (docs/fmus.md: sample clock in the controller, outputs of the call at t, no direct
feed-through). A negative or zero step, a failed step or a parameter change after initialisation raise
:class:`cosim.fmu.FmuCallError` as the FMU's Error status would.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from controller import interface as itf
from cosim.fmu import CosimError, Fmu, FmuCallError, Port, element_names
from cosim.target.qemu import TargetError, TargetProcess, target_elf

_N_IN = itf.total_size(itf.INPUTS)
_DT = itf.layout(itf.INPUTS)["dt"].start  # the input the FMU's step size feeds (not an FMU variable)


def _index(signals: Sequence[itf.Signal]) -> dict[str, int]:
    """Scalar variable name -> position in the flat vector of ``signals``."""
    out, k = {}, 0
    for s in signals:
        for n in element_names(s.name, s.size):
            out[n] = k
            k += 1
    return out


class TargetController(Fmu):
    """The PostureController FMU's interface, computed by the target program in qemu (see the module doc)."""

    def __init__(self, role: str, fmu_path: str | Path, elf: Path | None = None, timeout: float = 30.0):
        super().__init__(role, fmu_path)
        self.elf = Path(elf) if elf is not None else target_elf()
        self.timeout = timeout
        self.md.generationTool = (f"{self.md.generationTool or ''}; run as {self.elf.name} (Cortex-M4F) in "
                                  "qemu-system-arm mps2-an386").lstrip("; ")
        inputs = {n: k for n, k in _index(itf.INPUTS).items() if k != _DT}  # flat indices of the full input
        pos = {"input": inputs, "parameter": _index(itf.PARAMS), "output": _index(itf.OUTPUTS)}
        self._slot: dict[int, tuple[str, int]] = {}  # value reference -> (causality, flat index)
        for v in self.md.modelVariables:
            if v.causality in pos:
                if v.name not in pos[v.causality]:
                    raise CosimError(f"{role}: FMU variable {v.name} ({v.causality}) is not in controller/interface.py;"
                                     " rebuild the FMU (`robot3 build`)", role, "resolve")
                self._slot[v.valueReference] = (v.causality, pos[v.causality][v.name])
        self.u = np.zeros(_N_IN)
        self.p = np.zeros(itf.total_size(itf.PARAMS))
        self.y = np.zeros(itf.total_size(itf.OUTPUTS))
        for v in self.md.modelVariables:  # start values: the standing input, default parameters, held outputs
            if v.valueReference in self._slot and v.start is not None:
                c, i = self._slot[v.valueReference]
                {"input": self.u, "parameter": self.p, "output": self.y}[c][i] = float(v.start)
        self._proc: TargetProcess | None = None
        self._initialized = False
        self.steps = 0

    # ------------------------------------------------------------------ lifecycle
    def instantiate(self) -> None:
        """Start qemu with the target program (it answers HELLO with the interface sizes it was built for)."""
        try:
            self._proc = TargetProcess(self.elf, timeout=self.timeout)
        except (TargetError, OSError) as exc:
            raise self._error("instantiate", str(exc)) from exc
        self._live = True

    def initialize(self, start_time: float, stop_time: float, parameters: Sequence[tuple[Port, None]] = ()) -> None:
        """Parameters written in initialization mode, then ``r3pc_init`` on the target."""
        self.time = start_time
        for p, _ in parameters:
            self._write(p, allow_params=True)
        rc = self._call("r3pc_init", lambda: self._proc.init(self.p))
        if rc != 0:
            raise self._error("exitInitializationMode", f"r3pc_init on the target returned {rc} (invalid parameter)")
        self._initialized = True

    def _call(self, what: str, fn):
        if self._proc is None:
            raise self._error(what, "not instantiated")
        try:
            return fn()
        except (TargetError, OSError) as exc:
            raise self._error(what, str(exc)) from exc

    # ------------------------------------------------------------------ hot path
    def _write(self, p: Port, allow_params: bool = False) -> None:
        vals = np.ctypeslib.as_array(p.values)
        for vr, x in zip(p.vr, vals):
            c, i = self._slot[vr]
            if c == "input":
                self.u[i] = x
            elif c == "parameter" and allow_params:
                self.p[i] = x
            else:
                raise self._error("set", f"variable with value reference {vr} ({c}) cannot be set now"
                                  + ("; the target program takes parameters only at initialisation" if c == "parameter"
                                     else ""))

    def set(self, p: Port, call: str = "set inputs") -> None:
        self._write(p)

    def get(self, p: Port, call: str = "get outputs") -> None:
        vals = np.ctypeslib.as_array(p.values)
        for k, vr in enumerate(p.vr):
            c, i = self._slot[vr]
            vals[k] = (self.u if c == "input" else self.p if c == "parameter" else self.y)[i]

    def do_step(self, t: float, h: float) -> None:
        """One controller call on the target with dt = h (the FMU's doStep)."""
        self.time = t
        if not self._initialized:
            raise self._error("doStep", "called before initialisation")
        if not h > 0:
            raise self._error("doStep", f"communication step size {h} must be positive")
        self.u[_DT] = h
        r = self._call("doStep", lambda: self._proc.step(self.u))
        if r.rc < 0:
            raise self._error("doStep", f"r3pc_step on the target failed with code {r.rc} (outputs held)")
        self.y[:] = r.y
        self.steps += 1

    def close(self) -> None:
        if self._proc is not None:
            try:
                self._proc.close()
            except (TargetError, OSError) as exc:
                self.messages.append(f"close: {exc}")
            self._proc = None
        self._live = False

    @property
    def ticks(self) -> list[int]:
        """SysTick ticks of every step so far (instructions / cosim.target.qemu.INSNS_PER_TICK)."""
        return [] if self._proc is None else list(self._proc.ticks)


__all__ = ["TargetController", "FmuCallError"]
