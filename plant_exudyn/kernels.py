"""The contact model's compiled per-step kernels (``plant_exudyn/c/contact_kernels.c``): build, load, bind.

The kernels do the contact model's work of every step (the linear law at a state, the active-set check, the
sensor outputs, the re-linearisation test) in C with the same arithmetic as the numpy reference in
:mod:`plant_exudyn.contact`; the model calls them when they load and uses the numpy reference otherwise
(``ContactModel.backend`` says which). Their results agree with the reference to round-off (the sums of the
Jacobian products run in another order than numpy's BLAS): tests/test_plant_kernels.py compares them.

The shared library is compiled on first use with the system C compiler (``$CC``, else ``cc``; C99, the
project's warning flags) into ``plant_exudyn/build/kernels-<hash of the source>/`` (or, where the package is
not writable, the temporary directory), written under a temporary name and renamed, so parallel processes
never load a half-written file. ``R3_PLANT_KERNELS=numpy`` selects the reference without trying the build.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parent / "c" / "contact_kernels.c"
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden")
ENV_SELECT = "R3_PLANT_KERNELS"

_P = ctypes.c_void_p
_I = ctypes.c_int64
_D = ctypes.c_double


class ContactRecord(ctypes.Structure):
    """``r3pk_contact`` of the C source, field by field (every pointer a numpy buffer kept alive by
    :class:`BoundLinearisation`)."""

    _fields_ = [("k", _I), ("nf", _I), ("n", _I), ("n_sites", _I), ("max_switches", _I),
                ("kn", _D), ("dn", _D), ("kt", _D), ("dt", _D), ("mu", _D), ("touch_tol", _D), ("relin_dx", _D),
                ("stacked", _P), ("xl", _P), ("normal", _P), ("gap0", _P), ("delta0", _P), ("centres", _P),
                ("radius", _P), ("sites", _P), ("active", _P), ("slip", _P), ("slip_dir", _P), ("switched", _P),
                ("x", _P), ("v", _P), ("dx", _P), ("motion", _P), ("gap", _P), ("fn", _P), ("ft", _P), ("vt", _P),
                ("delta", _P), ("feet", _P), ("out", _P), ("pending", _I)]


class SensorRecord(ctypes.Structure):
    """``r3pk_sensors`` of the C source."""

    _fields_ = [("n_tree", _I), ("nj", _I), ("has_payload", _I), ("x", _P), ("v", _P), ("values", _P),
                ("o_q", _I), ("o_qd", _I), ("o_pos", _I), ("o_rpy", _I), ("o_vel", _I), ("o_omega", _I),
                ("o_imu_rpy", _I), ("o_imu_omega", _I), ("o_pay_pos", _I), ("o_pay_vel", _I),
                ("bias_rpy", _P), ("bias_omega", _P)]


class KernelBuildError(RuntimeError):
    """The kernels could not be compiled or loaded (the message says why and how to select the reference)."""


def _build_dirs(digest: str) -> list[Path]:
    name = f"kernels-{digest}"
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return [SOURCE.parent.parent / "build" / name, Path(tempfile.gettempdir()) / f"robot3-plant-{uid}" / name]


def _compile(target: Path) -> None:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise KernelBuildError("no C compiler (set CC or install gcc)")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    cmd = [cc, *FLAGS, "-o", str(tmp), str(SOURCE), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise KernelBuildError(f"{' '.join(cmd)} failed:\n{res.stderr.strip()}")
    os.replace(tmp, target)


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The loaded kernels, compiled first if needed. Raises :class:`KernelBuildError`."""
    if not SOURCE.is_file():
        raise KernelBuildError(f"the kernel source {SOURCE} is missing")
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(FLAGS).encode()).hexdigest()[:12]
    ext = ".dll" if sys.platform == "win32" else ".so"
    errors = []
    for d in _build_dirs(digest):
        lib = d / f"libr3pk{ext}"
        try:
            if not lib.is_file():
                _compile(lib)
            cdll = ctypes.CDLL(str(lib))
            break
        except (OSError, KernelBuildError) as exc:
            errors.append(f"{d}: {exc}")
    else:
        raise KernelBuildError("; ".join(errors))
    for name in ("r3pk_evaluate", "r3pk_outputs", "r3pk_moved", "r3pk_check", "r3pk_sensors_fill"):
        fn = getattr(cdll, name)
        fn.argtypes = [ctypes.c_void_p]
        fn.restype = ctypes.c_int64 if name in ("r3pk_moved", "r3pk_check") else None
    return cdll


@functools.lru_cache(maxsize=1)
def available() -> tuple[ctypes.CDLL | None, str]:
    """(library, "c") when the kernels load, else (None, reason); ``R3_PLANT_KERNELS=numpy`` skips the
    build. A failed build warns once and the contact model runs its numpy reference."""
    choice = os.environ.get(ENV_SELECT, "c").strip().lower()
    if choice == "numpy":
        return None, f"{ENV_SELECT}=numpy"
    if choice != "c":
        raise KernelBuildError(f"{ENV_SELECT}={choice!r}: use 'c' (default) or 'numpy'")
    try:
        return library(), "c"
    except KernelBuildError as exc:
        warnings.warn(f"plant_exudyn: the compiled contact kernels are not available ({exc}); the contact model "
                      f"runs its numpy reference (same results, slower). Set {ENV_SELECT}=numpy to silence this.",
                      RuntimeWarning, stacklevel=2)
        return None, str(exc)


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


class BoundLinearisation:
    """One linearisation bound to the kernels: the record and the buffers it points at."""

    def __init__(self, lib: ctypes.CDLL, *, n: int, nf: int, n_sites: int, max_switches: int, law, touch_tol: float,
                 relin_dx: float, stacked: np.ndarray, xl: np.ndarray, normal: np.ndarray, gap0: np.ndarray,
                 delta0: np.ndarray, centres: np.ndarray, radius: np.ndarray, sites: np.ndarray, state: tuple,
                 x: np.ndarray, v: np.ndarray, out: np.ndarray):
        k = len(sites)
        f8 = np.float64
        self.arrays = [np.ascontiguousarray(a, dtype=f8) for a in (stacked, xl, normal, gap0, delta0, centres, radius)]
        self.sites = np.ascontiguousarray(sites, dtype=np.int64)
        active, slip, slip_dir, switched = state
        if active.dtype != np.bool_ or slip.dtype != np.bool_ or switched.dtype != np.int8 or slip_dir.dtype != f8:
            raise TypeError("contact state arrays must be bool, bool, float64, int8")
        self.dx, self.motion = np.empty(n), np.empty(((k + nf) * 3, 2))
        self.gap, self.fn = np.empty(k), np.empty(k)
        self.ft, self.vt, self.delta = np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3))
        self.feet = np.empty((nf, 3, 2))
        self._keep = (state, x, v, out)
        st, xl_, nrm, g0, d0, cen, rad = self.arrays
        self.record = rec = ContactRecord(
            k=k, nf=nf, n=n, n_sites=n_sites, max_switches=max_switches, kn=law.k, dn=law.d, kt=law.k_t, dt=law.d_t,
            mu=law.mu, touch_tol=touch_tol, relin_dx=relin_dx, stacked=_ptr(st), xl=_ptr(xl_), normal=_ptr(nrm),
            gap0=_ptr(g0), delta0=_ptr(d0), centres=_ptr(cen), radius=_ptr(rad), sites=_ptr(self.sites),
            active=_ptr(active), slip=_ptr(slip), slip_dir=_ptr(slip_dir), switched=_ptr(switched), x=_ptr(x),
            v=_ptr(v), dx=_ptr(self.dx), motion=_ptr(self.motion), gap=_ptr(self.gap), fn=_ptr(self.fn),
            ft=_ptr(self.ft), vt=_ptr(self.vt), delta=_ptr(self.delta), feet=_ptr(self.feet), out=_ptr(out), pending=0)
        #: the record's address: each kernel is called as ``kernel(addr)``
        self.addr = ctypes.addressof(rec)
        self.evaluate, self.outputs, self.moved, self.check = (lib.r3pk_evaluate, lib.r3pk_outputs, lib.r3pk_moved,
                                                               lib.r3pk_check)


class BoundSensors:
    """The state part of one sensor buffer's sample bound to the kernels (``r3pk_sensors_fill``): copy the
    system coordinates into :attr:`x`, :attr:`v` and call ``fill(addr)``."""

    def __init__(self, lib: ctypes.CDLL, *, n_tree: int, n_joints: int, n_system: int, has_payload: bool,
                 values: np.ndarray, offsets: dict, bias_rpy: np.ndarray, bias_omega: np.ndarray):
        if values.dtype != np.float64 or not values.flags.c_contiguous:
            raise TypeError("the sensor buffer must be one contiguous float64 array")
        self.x, self.v = np.zeros(n_system), np.zeros(n_system)
        self._bias = (np.ascontiguousarray(bias_rpy, dtype=np.float64).reshape(3),
                      np.ascontiguousarray(bias_omega, dtype=np.float64).reshape(3))
        self._values = values
        o = offsets
        self.record = rec = SensorRecord(
            n_tree=n_tree, nj=n_joints, has_payload=int(has_payload), x=_ptr(self.x), v=_ptr(self.v),
            values=_ptr(values), o_q=o["q"], o_qd=o["qd"], o_pos=o["body_pos"], o_rpy=o["body_rpy"],
            o_vel=o["body_vel"], o_omega=o["body_omega"], o_imu_rpy=o["imu_rpy"], o_imu_omega=o["imu_omega"],
            o_pay_pos=o["payload_pos"], o_pay_vel=o["payload_vel"], bias_rpy=_ptr(self._bias[0]),
            bias_omega=_ptr(self._bias[1]))
        self.addr = ctypes.addressof(rec)
        self.fill = lib.r3pk_sensors_fill
