"""The master's exchange of a macro step in C (``cosim/c/exchange.c``), bound to one compiled plan.

:func:`compiled_exchange` turns a :class:`cosim.exchange.ExchangePlan` whose FMUs are plain shared-library
instances (:class:`cosim.fmu.Fmu` and subclasses that keep its raw Set/DoStep/Get, e.g. a sweep worker's
kept instance) into one record of pointers: every stage's input copies, input and output ports and the FMI
functions fmpy loaded, and the plant's input copies. :meth:`CompiledExchange.step` then runs a whole macro
step's FMU part in one ``ctypes`` call, with the same copies, the same finiteness checks and the same FMI
calls in the same order as the Python exchange of :class:`cosim.master.CoSimulation` (so a run is
bit-identical either way, tests/test_cosim_cexchange.py), and raises the same errors. A plan it cannot run
(an FMU that overrides the hot path, such as the target program in qemu; a plant sensor read by attribute;
an integer input port) gets ``None`` and the reason, and the master keeps the Python exchange;
``R3_COSIM_EXCHANGE=python`` selects the Python exchange always.
"""
from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path
from typing import Mapping

import numpy as np

from cosim.exchange import FMU, SCENARIO, VIEW, Copy, ExchangePlan, non_finite
from cosim.fmu import CosimError, Fmu, FmuCallError, SignalError
from plant_exudyn.kernels import KernelBuildError, compile_shared

SOURCE = Path(__file__).resolve().parent / "c" / "exchange.c"
ENV_SELECT = "R3_COSIM_EXCHANGE"
_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
NAN, SET, STEP, TERMINATE, GET = 1, 2, 3, 4, 5


class PortRec(ctypes.Structure):
    """``r3cx_port`` of cosim/c/exchange.c, field by field."""

    _fields_ = [("vr", _P), ("values", _P), ("n", _I), ("integer", _I)]


class CopyRec(ctypes.Structure):
    """``r3cx_copy`` of cosim/c/exchange.c, field by field."""

    _fields_ = [("dst", _P), ("src", _P), ("n", _I), ("row", _I)]


class StageRec(ctypes.Structure):
    """``r3cx_stage`` of cosim/c/exchange.c, field by field."""

    _fields_ = [("fmi3", _I), ("instance", _P), ("set_real", _P), ("get_real", _P), ("set_int", _P),
                ("get_int", _P), ("do_step", _P), ("fault_t", _D), ("n_copies", _I), ("copies", _P),
                ("in_", PortRec), ("n_out", _I), ("outs", _P), ("wall", _D), ("flags", ctypes.c_bool * 3),
                ("last_time", _D)]


class GatherRec(ctypes.Structure):
    """``r3cx_gather`` of cosim/c/exchange.c, field by field."""

    _fields_ = [("src", _P), ("n", _I), ("kind", _I), ("offset", _I)]


#: ``r3cx_gather.kind`` of each source dtype the compiled row copy converts to double
GATHER_KINDS = {np.dtype(np.float64): 0, np.dtype(np.int32): 1, np.dtype(np.bool_): 2}


class PlanRec(ctypes.Structure):
    """``r3cx_plan`` of cosim/c/exchange.c, field by field."""

    _fields_ = [("n_stages", _I), ("stages", _P), ("n_plant", _I), ("plant", _P), ("h", _D), ("status", _I),
                ("index", _I), ("n_log", _I), ("log", _P), ("n_steps", _I), ("n_tau", _I), ("tau", _P),
                ("tau_out", _P), ("damp", _P), ("qd", _P)]


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The compiled exchange (built on first use, :func:`plant_exudyn.kernels.compile_shared`)."""
    lib = compile_shared([SOURCE], "r3cx")
    lib.r3cx_step.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_double, ctypes.c_void_p]
    lib.r3cx_step.restype = ctypes.c_int64
    return lib


def _fn(f) -> int:
    """The address of a ctypes function (an FMI function fmpy loaded)."""
    return ctypes.cast(f, ctypes.c_void_p).value


def _port(p) -> PortRec:
    """The record of a :class:`cosim.fmu.Port` (its value references and values, ctypes arrays)."""
    return PortRec(vr=ctypes.addressof(p.vr), values=ctypes.addressof(p.values), n=p.n, integer=int(p.integer))


def _f8_1d(a: np.ndarray) -> bool:
    """A contiguous float64 vector (the C exchange copies such buffers only)."""
    return isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1 and a.flags.c_contiguous


def _copy(cp: Copy) -> CopyRec | str:
    """The record of one copy, or why it cannot run in C."""
    if cp.kind not in (SCENARIO, FMU, VIEW):
        return f"{cp.describe()}: a plant sensor read by attribute"
    if not _f8_1d(cp.dst):
        return f"{cp.describe()}: the destination is not a contiguous float64 vector"
    src = cp.src
    if cp.kind == SCENARIO:
        if not (isinstance(src, np.ndarray) and src.dtype == np.float64 and src.ndim == 2 and src.flags.c_contiguous
                and src.shape[1] == cp.dst.size):
            return f"{cp.describe()}: the scenario rows are not a contiguous float64 array of the input's width"
        return CopyRec(dst=cp.dst.ctypes.data, src=src.ctypes.data, n=cp.dst.size, row=src.shape[1])
    if not (_f8_1d(src) and src.size == cp.dst.size):
        return f"{cp.describe()}: the source is not a contiguous float64 vector of the input's size"
    return CopyRec(dst=cp.dst.ctypes.data, src=src.ctypes.data, n=cp.dst.size, row=0)


class CompiledExchange:
    """One plan bound to the compiled exchange (module docstring)."""

    def __init__(self, lib: ctypes.CDLL, plan: ExchangePlan, h: float, fault: Mapping[str, float]):
        self.plan = plan
        self._stages = (StageRec * len(plan.stages))()
        self._keep: list = []
        for i, st in enumerate(plan.stages):
            f = st.fmu
            copies = (CopyRec * max(1, len(st.copies)))(*[_copy(cp) for cp in st.copies])
            outs = (PortRec * max(1, len(st.out_ports)))(*[_port(p) for p in st.out_ports])
            self._keep += [copies, outs]
            self._stages[i] = StageRec(
                fmi3=int(f.is3), instance=f._c, set_real=_fn(f._set_real), get_real=_fn(f._get_real),
                set_int=_fn(f._set_int), get_int=_fn(f._get_int), do_step=_fn(f._do_step),
                fault_t=float(fault.get(st.role, np.inf)), n_copies=len(st.copies), copies=ctypes.addressof(copies),
                in_=_port(st.in_port), n_out=len(st.out_ports), outs=ctypes.addressof(outs), wall=0.0)
        plant = [cp for _, cp in plan.plant_inputs]
        self._plant = (CopyRec * max(1, len(plant)))(*[_copy(cp) for cp in plant])
        rows = [cp.src.shape[0] for cp in [c for st in plan.stages for c in st.copies] + plant if cp.kind == SCENARIO]
        self.n_steps = min(rows) if rows else 2 ** 62  # without scenario rows any step index is in range
        self.plan_rec = PlanRec(n_stages=len(plan.stages), stages=ctypes.addressof(self._stages),
                                n_plant=len(plant), plant=ctypes.addressof(self._plant), h=float(h), status=0,
                                n_steps=self.n_steps)
        #: call as ``step(addr, k, t, row)`` (row: the run log's row address, or None); nonzero: :meth:`raise_error`
        self.addr = ctypes.addressof(self.plan_rec)
        self.step = lib.r3cx_step

    def gather_log(self, sources) -> bool:
        """Copy the run log's sources (:meth:`cosim.step_log.StepLogger.gather_sources`: (array, offset) each,
        float64, int32 or bool, 1-D contiguous) into the row of each step in C, each value as a double (as
        ``np.concatenate`` into the row converts it); False (nothing set) if there are none or one is of
        another kind."""
        if not sources:
            return False
        recs = []
        for a, off in sources:
            if not (isinstance(a, np.ndarray) and a.ndim == 1 and a.flags.c_contiguous and a.dtype in GATHER_KINDS):
                return False
            recs.append(GatherRec(src=a.ctypes.data, n=a.size, kind=GATHER_KINDS[a.dtype], offset=int(off)))
        self._log = (GatherRec * len(recs))(*recs)
        self._keep.append([a for a, _ in sources])
        self.plan_rec.n_log, self.plan_rec.log = len(recs), ctypes.addressof(self._log)
        return True

    def route_torques(self, tau: np.ndarray, out: np.ndarray, damping: np.ndarray | None = None,
                      qd: np.ndarray | None = None) -> bool:
        """Write the checked joint torques ``tau`` (the plant input's buffer) into the plant's own torque buffer
        ``out`` at every step, in C: ``out = tau``, or ``out = damping * qd + tau`` (the interface correction of
        :class:`cosim.coupling.InterfaceDampedPlant`, ``qd`` the step's sample); the master then skips
        ``set_torques``. False (nothing set) unless every buffer is a contiguous float64 vector of one size."""
        bufs = [tau, out] + ([] if damping is None else [damping, qd])
        if not all(_f8_1d(b) for b in bufs) or len({b.size for b in bufs}) != 1:
            return False
        r = self.plan_rec
        r.tau, r.tau_out = tau.ctypes.data, out.ctypes.data
        r.damp = None if damping is None else damping.ctypes.data
        r.qd = None if qd is None else qd.ctypes.data
        self._keep.append(bufs)
        r.n_tau = tau.size
        return True

    def wall(self, i: int) -> float:
        """Wall time (s) of stage i's Set, DoStep and Get so far."""
        return float(self._stages[i].wall)

    def raise_error(self, code: int, t: float) -> None:
        """Raise what the Python exchange raises for the failure the C step returned as ``code``."""
        if code == 1:
            raise CosimError(f"exchange at t = {t:.6f} s: the macro step lies beyond the schedule's {self.n_steps} "
                             "steps (the plant ran past the run's end)", "cosim", "exchange", t)
        stage, what = divmod(int(code), 16)
        plan = self.plan
        if stage == len(plan.stages) + 1:  # the plant's inputs
            cp = plan.plant_inputs[int(self.plan_rec.index)][1]
            src, call, text = non_finite((cp,))
            raise SignalError(f"signal into the plant not finite at t = {t:.6f} s: {text}", src, call, t)
        st = plan.stages[stage - 1]
        f: Fmu = st.fmu
        status = int(self.plan_rec.status)
        prefix = "fmi3" if f.is3 else "fmi2"
        if what == NAN:
            src, call, text = non_finite(st.copies)
            raise SignalError(f"signal into {st.role} not finite at t = {t:.6f} s: {text}", src, call, t)
        if what == SET:
            f._check(status, f"{prefix}Set (set inputs)")
        f.time = t
        if what == STEP:
            f._check(status, f"{prefix}DoStep")
        if what == TERMINATE:
            raise f._error("fmi3DoStep", "the FMU requested terminateSimulation")
        if what == GET:
            f._check(status, f"{prefix}Get (get outputs)")
        raise FmuCallError(f"compiled exchange: unknown failure code {code} at t = {t:.6f} s", st.role, "exchange", t)


def compiled_exchange(plan: ExchangePlan, h: float, fault: Mapping[str, float]) -> tuple[CompiledExchange | None, str]:
    """(the plan bound to the compiled exchange, "c"), or (None, why the Python exchange runs instead)."""
    if os.environ.get(ENV_SELECT, "c").strip().lower() == "python":
        return None, f"{ENV_SELECT}=python"
    for st in plan.stages:
        f = st.fmu
        hot = ("set", "get", "do_step")
        if not isinstance(f, Fmu) or any(getattr(type(f), m) is not getattr(Fmu, m) for m in hot):
            return None, f"{st.role}: {type(f).__name__} has its own Set/DoStep/Get"
        if getattr(f, "_c", None) is None:
            return None, f"{st.role}: not instantiated"
        if st.in_port.integer:
            return None, f"{st.role}: an integer input port"
    for cp in [c for st in plan.stages for c in st.copies] + [c for _, c in plan.plant_inputs]:
        rec = _copy(cp)
        if isinstance(rec, str):
            return None, rec
    try:
        lib = library()
    except KernelBuildError as exc:
        return None, str(exc)
    return CompiledExchange(lib, plan, h, fault), "c"
