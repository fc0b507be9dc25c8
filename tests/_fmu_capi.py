"""ctypes views of the two wrapped C APIs, called directly (no FMI glue, no fmpy).

The library is compiled here from the C API's sources *as shipped in the FMU* (everything in ``sources/``
except the FMI glue ``r3fmu_*`` and the FMU's model hooks), so the comparison uses exactly the code the
FMU wraps even while the controller or pneumatics packages are being rebuilt concurrently."""
from __future__ import annotations

import ctypes
import functools
import hashlib
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from controller import cgen_toolchain as tc

from controller import interface as itf
from pneumatics_modelica_export import clib as pclib
from pneumatics_modelica_export import interface as pitf

_D = ctypes.c_double
_vp = ctypes.c_void_p
N_IN = itf.total_size(itf.INPUTS)
_DT = itf.layout(itf.INPUTS)["dt"].start  # the step size input (not an FMU variable)
N_OUT = itf.total_size(itf.OUTPUTS)
N_PAR = itf.total_size(itf.PARAMS)


MODEL_HOOKS = {"PostureController": "posture_model.c", "PneumaticActuators": "pneumatic_model.c"}


def capi_library(name: str, version: int) -> Path:
    """Compile the wrapped C API from the FMU's shipped sources into a plain shared library (once per
    distinct source content: the FMI 2 and FMI 3 FMUs ship the same API sources)."""
    from _fmu_support import fmu_file

    d = Path(tempfile.mkdtemp(prefix=f"capi_{name}{version}_"))
    with zipfile.ZipFile(fmu_file(name, version)) as z:
        z.extractall(d)
    src = d / "sources"
    api = sorted(p for p in src.iterdir() if p.suffix in (".c", ".h") and not p.name.startswith(("r3fmu_", "fmi"))
                 and p.name != MODEL_HOOKS[name])
    h = hashlib.sha256(b"".join(p.name.encode() + p.read_bytes() for p in api)).hexdigest()
    return _compile(name, h, str(src))


@functools.cache
def _compile(name: str, content_hash: str, src_dir: str) -> Path:
    src = Path(src_dir)
    cs = [str(c) for c in sorted(src.glob("*.c")) if not c.name.startswith("r3fmu_") and c.name != MODEL_HOOKS[name]]
    lib = src.parent / f"lib{name}_capi.so"
    # -O0: a differently optimised build of the same C (3x faster to compile than -O2 for the generated file)
    subprocess.run([tc.HOST_CC, *tc.STRICT, *tc.GENERATED_EXTRA, "-O0", *tc.PIC, "-shared", "-I", str(src), *cs,
                    "-o", str(lib), *tc.LIBM], check=True)
    return lib


class Controller:
    """r3pc_ through ctypes: flat parameter, input and output vectors (interface order)."""

    def __init__(self, version: int = 2):
        self.dll = ctypes.CDLL(str(capi_library("PostureController", version)))
        for name, res, args in [("r3pc_memory_size", ctypes.c_size_t, []), ("r3pc_init", ctypes.c_int, [_vp, _vp]),
                                ("r3pc_set_params", ctypes.c_int, [_vp, _vp]),
                                ("r3pc_step_flat", ctypes.c_int, [_vp, _vp, _vp]),
                                ("r3pc_params_default", None, [_vp])]:
            f = getattr(self.dll, name)
            f.restype, f.argtypes = res, args
        self.mem = (_D * ((self.dll.r3pc_memory_size() + 7) // 8))()
        self.u = (_D * N_IN)()
        self.y = (_D * N_OUT)()

    def default_params(self) -> np.ndarray:
        b = (_D * N_PAR)()
        self.dll.r3pc_params_default(b)  # r3pc_params is a struct of doubles in PARAMS order
        return np.frombuffer(b, dtype=float).copy()

    def init(self, p: np.ndarray) -> int:
        return self.dll.r3pc_init(self.mem, (_D * N_PAR)(*p))

    def set_params(self, p: np.ndarray) -> int:
        return self.dll.r3pc_set_params(self.mem, (_D * N_PAR)(*p))

    def step(self, u_without_dt: np.ndarray, dt: float) -> tuple[int, np.ndarray]:
        u = list(u_without_dt)  # the inputs in INPUTS order without dt
        self.u[:_DT] = u[:_DT]
        self.u[_DT] = dt
        self.u[_DT + 1:] = u[_DT:]
        rc = self.dll.r3pc_step_flat(self.mem, self.u, self.y)
        return rc, np.frombuffer(self.y, dtype=float).copy()


#: the pneumatics C structs and their field names, from the pneumatics interface table (as the C is generated)
PnParams, PnInput, PnOutput = pclib.Params, pclib.Input, pclib.Output
PN_PARAM_FIELDS = tuple(p.api for p in pitf.API if not p.integer)
PN_OUTPUTS = tuple(s.name for s in pitf.OUTPUTS)


class Pneumatics:
    """r3pn_ through ctypes (the state is an opaque, generously sized, 8-byte aligned buffer)."""

    STATE_DOUBLES = 1 << 15  # > sizeof(r3pn_state) / 8 (about 4.5k doubles); r3pn_ writes only its struct

    def __init__(self, version: int = 2):
        self.dll = ctypes.CDLL(str(capi_library("PneumaticActuators", version)))
        for name, res, args in [("r3pn_params_default", None, [_vp]), ("r3pn_init", ctypes.c_int, [_vp, _vp]),
                                ("r3pn_step", ctypes.c_int, [_vp, _vp, _D, _vp]),
                                ("r3pn_outputs", ctypes.c_int, [_vp, _vp, _vp])]:
            f = getattr(self.dll, name)
            f.restype, f.argtypes = res, args
        self.state = (_D * self.STATE_DOUBLES)()
        self.inp = PnInput()
        self.out = PnOutput()

    def default_params(self) -> PnParams:
        p = PnParams()
        self.dll.r3pn_params_default(ctypes.byref(p))
        return p

    def init(self, p: PnParams) -> int:
        return self.dll.r3pn_init(self.state, ctypes.byref(p))

    def _set(self, duty, q, qd) -> None:
        self.inp.duty[:] = list(duty)
        self.inp.q[:] = list(q)
        self.inp.qd[:] = list(qd)

    def _read(self) -> dict[str, np.ndarray]:
        d = {n: np.array(getattr(self.out, n)[:]) for n in PN_OUTPUTS}
        d["flags"] = np.array([float(self.out.flags)])
        return d

    def outputs(self, duty, q, qd) -> tuple[int, dict[str, np.ndarray]]:
        self._set(duty, q, qd)
        rc = self.dll.r3pn_outputs(self.state, ctypes.byref(self.inp), ctypes.byref(self.out))
        return rc, self._read()

    def step(self, duty, q, qd, h: float) -> tuple[int, dict[str, np.ndarray]]:
        self._set(duty, q, qd)
        rc = self.dll.r3pn_step(self.state, ctypes.byref(self.inp), h, ctypes.byref(self.out))
        return rc, self._read()

