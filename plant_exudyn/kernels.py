"""The plant's compiled kernels (``plant_exudyn/c/contact_kernels.c``, ``tree_kernels.c``): build, load, bind.

The kernels do the contact model's work of every step (the linear law at a state, the active-set check, the
sensor outputs, the re-linearisation test, the linear element's matrices) and the tree's kinematics of a
re-linearisation (``plant_exudyn/c/tree_kernels.c``: frames and point Jacobians) in C with the same arithmetic
as the numpy references in :mod:`plant_exudyn.contact` and :mod:`plant_exudyn.kinematics`; the model calls
them when they load and uses the numpy reference otherwise (``ContactModel.backend`` says which). Their
results agree with the reference to round-off (the sums of the Jacobian products run in another order than
numpy's BLAS): tests/test_plant_kernels.py compares them.

The shared library is compiled on first use with the system C compiler (``$CC``, else ``cc``; C99, the
project's warning flags) into ``plant_exudyn/build/r3pk-<hash of the sources>/`` (or, where the package is
not writable, the temporary directory), written under a temporary name and renamed, so parallel processes
never load a half-written file (:func:`compile_shared`, which the co-simulation's compiled exchange uses
too). ``R3_PLANT_KERNELS=numpy`` selects the reference without trying the build.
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
from typing import Sequence

import numpy as np

SOURCES = tuple(Path(__file__).resolve().parent / "c" / name for name in ("contact_kernels.c", "tree_kernels.c"))
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden")
ENV_SELECT = "R3_PLANT_KERNELS"

_P = ctypes.c_void_p
_I = ctypes.c_int64
_D = ctypes.c_double


class ContactRecord(ctypes.Structure):
    """``r3pk_contact`` of the C source, field by field (every pointer a numpy buffer kept alive by
    :class:`ContactKernels`)."""

    _fields_ = [("k", _I), ("nf", _I), ("n", _I), ("n_sites", _I), ("max_switches", _I),
                ("kn", _D), ("dn", _D), ("kt", _D), ("dt", _D), ("mu", _D), ("touch_tol", _D), ("relin_dx", _D),
                ("stacked", _P), ("xl", _P), ("normal", _P), ("gap0", _P), ("delta0", _P), ("centres", _P),
                ("radius", _P), ("sites", _P), ("active", _P), ("slip", _P), ("slip_dir", _P), ("switched", _P),
                ("x", _P), ("v", _P), ("dx", _P), ("motion", _P), ("gap", _P), ("fn", _P), ("ft", _P), ("vt", _P),
                ("delta", _P), ("feet", _P), ("out", _P), ("pending", _I), ("sample_feet", _P), ("sample_body", _P),
                ("in_contact", _P), ("foot_slip", _P)]


class SensorRecord(ctypes.Structure):
    """``r3pk_sensors`` of the C source."""

    _fields_ = [("n_tree", _I), ("nj", _I), ("has_payload", _I), ("x", _P), ("v", _P), ("values", _P),
                ("o_q", _I), ("o_qd", _I), ("o_pos", _I), ("o_rpy", _I), ("o_vel", _I), ("o_omega", _I),
                ("o_imu_rpy", _I), ("o_imu_omega", _I), ("o_pay_pos", _I), ("o_pay_vel", _I),
                ("bias_rpy", _P), ("bias_omega", _P)]


class StepRecord(ctypes.Structure):
    """``r3pk_step`` of the C source."""

    _fields_ = [("n_system", _I), ("n0", _I), ("nj", _I), ("x", _P), ("v", _P), ("lower", _P), ("upper", _P)]


class TreeRecord(ctypes.Structure):
    """``r3pk_tree`` of the C source."""

    _fields_ = [("n", _I), ("legs", _I), ("depth", _I), ("index", _P), ("t", _P), ("off", _P), ("orig", _P)]


class KernelBuildError(RuntimeError):
    """The kernels could not be compiled or loaded (the message says why and how to select the reference)."""


def compile_shared(sources: Sequence[Path], stem: str, flags: Sequence[str] = FLAGS) -> ctypes.CDLL:
    """Compile C ``sources`` into ``lib<stem>`` (hashed by the sources and flags) and load it: into
    ``build/<stem>-<hash>/`` beside the sources' folder, or, where that is not writable, the temporary
    directory; written under a temporary name and renamed (parallel processes never load a half-written
    file), built once. Raises :class:`KernelBuildError` with the compiler's message."""
    sources = [Path(f) for f in sources]
    missing = [str(f) for f in sources if not f.is_file()]
    if missing:
        raise KernelBuildError(f"the C sources {missing} are missing")
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in sources) + " ".join(flags).encode()).hexdigest()[:12]
    ext = ".dll" if sys.platform == "win32" else ".so"
    uid = os.getuid() if hasattr(os, "getuid") else 0
    dirs = [sources[0].parent.parent / "build" / f"{stem}-{digest}",
            Path(tempfile.gettempdir()) / f"robot3-{uid}" / f"{stem}-{digest}"]
    errors = []
    for d in dirs:
        lib = d / f"lib{stem}{ext}"
        try:
            if not lib.is_file():
                _compile(lib, sources, flags)
            return ctypes.CDLL(str(lib))
        except (OSError, KernelBuildError) as exc:
            errors.append(f"{d}: {exc}")
    raise KernelBuildError("; ".join(errors))


def _compile(target: Path, sources: Sequence[Path], flags: Sequence[str]) -> None:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise KernelBuildError("no C compiler (set CC or install gcc)")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    cmd = [cc, *flags, "-o", str(tmp), *map(str, sources), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise KernelBuildError(f"{' '.join(cmd)} failed:\n{res.stderr.strip()}")
    os.replace(tmp, target)


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The loaded kernels, compiled first if needed. Raises :class:`KernelBuildError`."""
    cdll = compile_shared(SOURCES, "r3pk")
    for name in ("r3pk_evaluate", "r3pk_outputs", "r3pk_outputs_sample", "r3pk_moved", "r3pk_check",
                 "r3pk_consistent", "r3pk_sensors_fill", "r3pk_step_flags"):
        fn = getattr(cdll, name)
        fn.argtypes = [ctypes.c_void_p]
        fn.restype = (ctypes.c_int64 if name in ("r3pk_moved", "r3pk_check", "r3pk_consistent", "r3pk_step_flags")
                      else None)
    cdll.r3pk_linear.argtypes = [ctypes.c_void_p] * 5
    cdll.r3pk_linear.restype = None
    cdll.r3pk_frames.argtypes = [ctypes.c_void_p] * 7
    cdll.r3pk_frames.restype = None
    cdll.r3pk_jacobians.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_int64] + [ctypes.c_void_p] * 4
    cdll.r3pk_jacobians.restype = None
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


class ContactKernels:
    """The kernels of one contact model: the record, the buffers it points at, and the linearisation it is
    bound to (:meth:`bind`, at every new or restored linearisation). The state arrays (``active``, ``slip``,
    ``slip_dir``, ``switched``), the state inputs ``x``, ``v`` and the outputs ``out`` are the model's, fixed
    for its life; the per-site results are sized for every site at once."""

    def __init__(self, lib: ctypes.CDLL, *, n: int, nf: int, n_sites: int, max_switches: int, law, touch_tol: float,
                 relin_dx: float, radius: np.ndarray, state: tuple, x: np.ndarray, v: np.ndarray, out: np.ndarray):
        active, slip, slip_dir, switched = state
        if (active.dtype, slip.dtype, slip_dir.dtype, switched.dtype) != (np.bool_, np.bool_, np.float64, np.int8):
            raise TypeError("contact state arrays must be bool, bool, float64, int8")
        self.n, self._nf = n, nf
        self.radius = np.ascontiguousarray(radius, dtype=np.float64)
        self.dx, self.motion = np.empty(n), np.empty(((n_sites + nf) * 3, 2))
        self._gap, self._fn = np.empty(n_sites), np.empty(n_sites)
        self._ft, self._vt, self._delta = np.empty((n_sites, 3)), np.empty((n_sites, 3)), np.empty((n_sites, 3))
        self.feet = np.empty((nf, 3, 2))
        self.K, self.D, self.F = np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
        self._scratch = np.empty(6 * n)
        self._keep = (state, x, v, out)
        # the bound linearisation's arrays, sized for every site: bind copies a linearisation into them, so
        # the record's pointers are set once
        self._stacked = np.empty(((n_sites + nf) * 3, n))
        self._xl, self._normal, self._gap0 = np.empty(n), np.empty((n_sites, 3)), np.empty(n_sites)
        self._delta0, self._centres = np.empty((n_sites, 3)), np.empty((n_sites, 3))
        self._sites = np.empty(n_sites, dtype=np.int64)
        self.record = ContactRecord(
            k=0, nf=nf, n=n, n_sites=n_sites, max_switches=max_switches, kn=law.k, dn=law.d, kt=law.k_t, dt=law.d_t,
            mu=law.mu, touch_tol=touch_tol, relin_dx=relin_dx, stacked=_ptr(self._stacked), xl=_ptr(self._xl),
            normal=_ptr(self._normal), gap0=_ptr(self._gap0), delta0=_ptr(self._delta0), centres=_ptr(self._centres),
            radius=_ptr(self.radius), sites=_ptr(self._sites), active=_ptr(active), slip=_ptr(slip),
            slip_dir=_ptr(slip_dir), switched=_ptr(switched), x=_ptr(x), v=_ptr(v), dx=_ptr(self.dx),
            motion=_ptr(self.motion), gap=_ptr(self._gap), fn=_ptr(self._fn), ft=_ptr(self._ft), vt=_ptr(self._vt),
            delta=_ptr(self._delta), feet=_ptr(self.feet), out=_ptr(out), pending=0)
        #: the record's address: each kernel is called as ``kernel(addr)``
        self.addr = ctypes.addressof(self.record)
        self.evaluate, self.outputs, self.moved, self.check, self.consistent = (
            lib.r3pk_evaluate, lib.r3pk_outputs, lib.r3pk_moved, lib.r3pk_check, lib.r3pk_consistent)
        self.outputs_sample = lib.r3pk_outputs_sample  # outputs, then the sample of write_sample
        self._linear = lib.r3pk_linear
        self._linear_args = (self.addr, _ptr(self.K), _ptr(self.D), _ptr(self.F), _ptr(self._scratch))
        self.bound = None
        self.results = ()

    def bind(self, lin) -> None:
        """Copy linearisation ``lin`` (a ``plant_exudyn.contact.Linearisation``) into the record's arrays:
        at every new linearisation, and when a repeated step restores an earlier one."""
        k = len(lin.sites)
        self._stacked[:(k + self._nf) * 3] = lin.stacked.reshape(-1, self.n)
        self._xl[:] = lin.x
        self._normal[:k], self._gap0[:k], self._delta0[:k] = lin.normal, lin.gap, lin.delta
        self._centres[:len(lin.centres)] = lin.centres
        self._sites[:k] = lin.sites
        self.record.k = k
        #: views of the per-site results of this linearisation's candidates
        self.results = (self._gap[:k], self._fn[:k], self._ft[:k], self._vt[:k], self._delta[:k])
        self.bound = lin

    def write_sample(self, feet: np.ndarray, body: np.ndarray, in_contact: np.ndarray, foot_slip: np.ndarray) -> None:
        """From now on ``outputs_sample`` (``outputs``, then this) also writes a sensor sample's contact part: ``feet`` (the first 12 nf
        outputs: foot_pos, foot_vel, contact_point, the feet's forces), ``body`` (the sum of the other sites'
        forces), ``in_contact`` and ``foot_slip`` (bool, per foot). The arrays stay the caller's; they are kept
        alive here."""
        nf = self._nf
        if not (feet.dtype == body.dtype == np.float64 and in_contact.dtype == foot_slip.dtype == np.bool_
                and feet.shape == (12 * nf,) and body.shape == (3,) and in_contact.shape == foot_slip.shape == (nf,)
                and all(a.flags.c_contiguous for a in (feet, body, in_contact, foot_slip))):
            raise TypeError("write_sample: feet (12 nf float64), body (3 float64), in_contact and foot_slip (nf bool), "
                            "all contiguous")
        self._sample = (feet, body, in_contact, foot_slip)
        r = self.record
        r.sample_feet, r.sample_body = _ptr(feet), _ptr(body)
        r.in_contact, r.foot_slip = _ptr(in_contact), _ptr(foot_slip)

    def linear(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K, D, F of the bound linearisation for the current set (the kernels' buffers, rewritten by the next
        call)."""
        self._linear(*self._linear_args)
        return self.K, self.D, self.F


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


class StepChecks:
    """The checks at a solver step's start (``r3pk_step_flags``): copy the state into :attr:`x`, :attr:`v`,
    then :meth:`flags` is 1 if either is not finite, else 2 if a joint (``x[n0:n0 + len(lower)]``) is beyond
    ``lower`` or ``upper``, else 0."""

    NOT_FINITE, BEYOND_LIMITS = 1, 2

    def __init__(self, lib: ctypes.CDLL, *, n_system: int, n0: int, lower: np.ndarray, upper: np.ndarray):
        self.x, self.v = np.zeros(n_system), np.zeros(n_system)
        self._limits = (np.ascontiguousarray(lower, dtype=np.float64), np.ascontiguousarray(upper, dtype=np.float64))
        nj = len(self._limits[0])
        if len(self._limits[1]) != nj or n0 + nj > n_system:
            raise ValueError(f"StepChecks: {nj} lower and {len(self._limits[1])} upper limits for joints from "
                             f"coordinate {n0} of {n_system}")
        self.record = StepRecord(n_system=n_system, n0=n0, nj=nj, x=_ptr(self.x), v=_ptr(self.v),
                                 lower=_ptr(self._limits[0]), upper=_ptr(self._limits[1]))
        self._call, self._addr = lib.r3pk_step_flags, ctypes.addressof(self.record)

    def flags(self) -> int:
        return self._call(self._addr)


class TreeKernels:
    """The kinematics kernels of one tree (``plant_exudyn.kinematics.TreeKinematics``): ``frames`` into
    buffers of its own (copied out by the caller), ``jacobians`` of points on its links."""

    def __init__(self, lib: ctypes.CDLL, *, n: int, index: np.ndarray, t: np.ndarray, offsets: np.ndarray):
        legs, depth = index.shape
        self._index = np.ascontiguousarray(index, dtype=np.int64)
        self._t = np.ascontiguousarray(t, dtype=np.float64).reshape(legs, depth, 3, 3)
        self._off = np.ascontiguousarray(offsets, dtype=np.float64).reshape(legs, depth, 3)
        self._orig = np.zeros((n, 3))  # the kernel's scratch for the joint origins
        self.record = TreeRecord(n=n, legs=legs, depth=depth, index=_ptr(self._index), t=_ptr(self._t),
                                 off=_ptr(self._off), orig=_ptr(self._orig))
        self.addr = ctypes.addressof(self.record)
        self.x = np.zeros(n)
        self.rot, self.org = np.zeros((legs, depth, 3, 3)), np.zeros((legs, depth, 3))
        self.w, self.wxo, self.body_rot = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((3, 3))
        self._frames_args = (self.addr, _ptr(self.x), _ptr(self.rot), _ptr(self.org), _ptr(self.w), _ptr(self.wxo),
                             _ptr(self.body_rot))
        self._frames, self._jac = lib.r3pk_frames, lib.r3pk_jacobians
        self._n = n

    def frames(self, x: np.ndarray) -> None:
        """Evaluate the frames at ``x`` into this object's buffers."""
        self.x[:] = x
        self._frames(*self._frames_args)

    def jacobians(self, w: np.ndarray, wxo: np.ndarray, pos: np.ndarray, support: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """J_v, J_w (k, 3, n) of points ``pos`` (k, 3) on links moved by ``support`` (k, n)."""
        f8 = np.float64
        w, wxo = np.ascontiguousarray(w, dtype=f8), np.ascontiguousarray(wxo, dtype=f8)
        pos, support = np.ascontiguousarray(pos, dtype=f8), np.ascontiguousarray(support, dtype=f8)
        k = len(pos)
        jv, jw = np.empty((k, 3, self._n)), np.empty((k, 3, self._n))
        self._jac(self.addr, _ptr(w), _ptr(wxo), k, _ptr(pos), _ptr(support), _ptr(jv), _ptr(jw))
        return jv, jw
