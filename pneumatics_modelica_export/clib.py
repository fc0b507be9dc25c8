"""ctypes binding of the generated C library ``libr3pn.so`` (for tests, benchmarks and the curve fit).

The structures are built from the same interface table as the C structs (:mod:`.interface`, generated into
``r3pn_interface.h``); the private state's mirror takes its sizes from the library (:func:`state_type`);
``Actuators`` wraps one r3pn_state.
"""
from __future__ import annotations

import ctypes as ct
from pathlib import Path

import numpy as np

from . import interface as itf
from .errors import PneumaticsParameterError

N = itf.N_JOINTS
NX_JOINT = itf.NX_JOINT
NX = N * NX_JOINT
MODE_AVERAGED, MODE_SWITCHING = 0, 1
_FLAGS = {f.name: f.bit for f in itf.FLAGS}
FLAG_DUTY_CLAMPED, FLAG_NAN_INPUT = _FLAGS["DUTY_CLAMPED"], _FLAGS["NAN_INPUT"]
FLAG_STATE_RESET, FLAG_END_STOP = _FLAGS["STATE_RESET"], _FLAGS["END_STOP"]
FLAG_ACCURACY_LIMIT = _FLAGS["ACCURACY_LIMIT"]
D24 = ct.c_double * N


class Params(ct.Structure):
    """r3pn_params."""

    _fields_ = [(p.api, ct.c_int if p.integer else ct.c_double) for p in itf.API]


class Input(ct.Structure):
    """r3pn_input."""

    _fields_ = [(s.name, D24) for s in itf.INPUTS]


class Output(ct.Structure):
    """r3pn_output."""

    _fields_ = [(s.name, D24) for s in itf.OUTPUTS] + [("flags", ct.c_uint)]


_STATE_TYPES: dict[str, type] = {}


def state_type(lib: ct.CDLL) -> type:
    """The ctypes mirror of ``lib``'s r3pn_state (private layout, for allocation and state inspection): the
    lengths of its work arrays come from the library (``r3pn_sizes``), and its size is checked against
    ``sizeof(r3pn_state)``, so a change of the C cannot leave a stale mirror."""
    key = str(lib._name)
    if key not in _STATE_TYPES:
        nbytes, nw, niw = ct.c_size_t(), ct.c_size_t(), ct.c_size_t()
        lib.r3pn_sizes(ct.byref(nbytes), ct.byref(nw), ct.byref(niw))

        class State(ct.Structure):
            """r3pn_state of this library."""

            _fields_ = [("initialized", ct.c_int), ("par", Params), ("t", ct.c_double), ("x", ct.c_double * NX),
                        ("duty_hold", D24), ("q_hold", D24), ("w", ct.c_double * nw.value),
                        ("iw", ct.c_longlong * niw.value)]

        if ct.sizeof(State) != nbytes.value:
            raise RuntimeError(f"{key}: sizeof(r3pn_state) = {nbytes.value} bytes but the ctypes mirror has "
                               f"{ct.sizeof(State)}; update pneumatics_modelica_export/clib.py state_type to the "
                               "struct in c/pneumatic_actuators.h")
        _STATE_TYPES[key] = State
    return _STATE_TYPES[key]


def load(path: str | Path) -> ct.CDLL:
    """Load libr3pn.so and declare the prototypes (the state pointer type is the library's own mirror,
    :func:`state_type`)."""
    lib = ct.CDLL(str(path))
    lib.r3pn_sizes.argtypes = [ct.POINTER(ct.c_size_t)] * 3
    lib.r3pn_sizes.restype = None
    st = ct.POINTER(state_type(lib))
    lib.r3pn_params_default.argtypes = [ct.POINTER(Params)]
    lib.r3pn_params_default.restype = None
    lib.r3pn_param_error.argtypes = [ct.POINTER(Params), ct.c_char_p, ct.c_ulong]
    lib.r3pn_init.argtypes = [st, ct.POINTER(Params)]
    lib.r3pn_set_pressures.argtypes = [st, ct.POINTER(ct.c_double), ct.POINTER(ct.c_double)]
    lib.r3pn_step.argtypes = [st, ct.POINTER(Input), ct.c_double, ct.POINTER(Output)]
    lib.r3pn_outputs.argtypes = [st, ct.POINTER(Input), ct.POINTER(Output)]
    lib.r3pn_time.argtypes = [st]
    lib.r3pn_time.restype = ct.c_double
    return lib


class Actuators:
    """One instance of the 24-joint model in the C library."""

    def __init__(self, lib: ct.CDLL, **overrides: float):
        self.lib = lib
        self.params = Params()
        lib.r3pn_params_default(ct.byref(self.params))
        for k, v in overrides.items():
            setattr(self.params, k, v)
        self.state = state_type(lib)()
        self.inp = Input()
        self.out = Output()
        msg = ct.create_string_buffer(256)
        rc = lib.r3pn_param_error(ct.byref(self.params), msg, 256)
        if rc != 0:
            raise PneumaticsParameterError(msg.value.decode())
        rc = lib.r3pn_init(ct.byref(self.state), ct.byref(self.params))
        if rc != 0:
            raise RuntimeError(f"r3pn_init returned {rc}")

    @property
    def x(self) -> np.ndarray:
        """State as a 24 x NX_JOINT array (p_a, m_a, p_b, m_b, s_a, s_b, m_sup)."""
        return np.ctypeslib.as_array(self.state.x).reshape(N, NX_JOINT).copy()

    def set_pressures(self, p_a, p_b) -> None:
        """Set all chamber pressures (Pa)."""
        a = (ct.c_double * N)(*np.broadcast_to(p_a, N))
        b = (ct.c_double * N)(*np.broadcast_to(p_b, N))
        rc = self.lib.r3pn_set_pressures(ct.byref(self.state), a, b)
        if rc != 0:
            raise ValueError(f"r3pn_set_pressures returned {rc}")

    def step(self, duty, q, qd, h: float) -> Output:
        """One macro step; returns the (reused) output structure."""
        self.inp.duty[:] = np.broadcast_to(np.asarray(duty, float), N).tolist()
        self.inp.q[:] = np.broadcast_to(np.asarray(q, float), N).tolist()
        self.inp.qd[:] = np.broadcast_to(np.asarray(qd, float), N).tolist()
        rc = self.lib.r3pn_step(ct.byref(self.state), ct.byref(self.inp), h, ct.byref(self.out))
        if rc != 0:
            raise RuntimeError(f"r3pn_step returned {rc}")
        return self.out
