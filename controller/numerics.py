"""Precision-dependent tolerances of the controller's expressions.

The same algorithm is generated twice: in double for the host library (bitwise equal to CasADi's own
evaluation) and in single precision for the Cortex-M4F target (``casadi_real`` float, so the FPU is
used). Certificates and thresholds that compare a rounding-level quantity (a QP's row residual, a
multiplier's sign, a bound's distance, a ratio-test step) must scale with the machine epsilon, so they
are read from the active profile while the CasADi expressions are built:

    with precision("float"):
        f = make_posture_step(...)       # thresholds of the float profile are baked into f

Thresholds about physical quantities (COP shift, friction slack, ...) do not depend on the precision.
Double values are the ones the controller always had (docs/controller.md, the fixed-work QP solvers).
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

#: name -> (double value, float value); float values are about 1e2..1e3 x the float rounding level
#: (eps = 1.2e-7 relative, the quantities compared are O(1) load shares, directions and N, N m forces)
_TOL = {
    "qp_reg": (1e-12, 1e-9),  # Tikhonov term of the QP Schur complements (rank-deficient rows stay finite)
    "as_step": (1e-12, 1e-6),  # active set: smallest step component that enters the ratio test
    "pw_step": (1e-15, 1e-7),  # active pieces: smallest step component that enters the ratio test
    "hit_rel": (1e-12, 1e-5),  # ratio test: relative tie tolerance of the blocking variables
    "hit_abs": (1e-15, 1e-7),  # ratio test: absolute tie tolerance
    "release": (1e-13, 1e-6),  # active set: a bound multiplier below -this is released
    "bound": (1e-12, 1e-6),  # a variable this far outside its bound still counts as inside
    "kkt_mu": (1e-9, 1e-5),  # certificate: bound multipliers >= -this * scale
    "kkt_res": (1e-9, 1e-5),  # certificate: equality-row residual below this
    "wrench": (1e-6, 1e-3),  # N and N m: residual wrench above this sets WRENCH_RESIDUAL
    "clock": (1e-12, 1e-6),  # s: sample-clock comparison slack
    "tiny": (1e-300, 1e-30),  # smallest positive argument of a logarithm
}
PRECISIONS = ("double", "float")
_active = ["double"]


def tol(name: str) -> float:
    """The tolerance ``name`` of the active precision profile."""
    return _TOL[name][PRECISIONS.index(_active[-1])]


def active() -> str:
    """The active precision profile ("double" or "float")."""
    return _active[-1]


@contextmanager
def precision(real: str) -> Iterator[None]:
    """Build expressions with the tolerances of ``real`` ("double" or "float")."""
    if real not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {real!r}")
    _active.append(real)
    try:
        yield
    finally:
        _active.pop()


#: accuracy of the single-precision build's outputs, per output signal (absolute, in the signal's unit): the
#: float tests compare it with the double evaluation, the target check the Cortex-M4F program with the host
#: float build. duty and n have range [0, 1], c about +-0.5 (compared relative to max(1, |c|): a request far
#: beyond the friction pyramid carries the virtual model's own rounding), COP and pose in m / rad, feet in m.
FLOAT_OUTPUT_TOL = {"duty": 1e-3, "n": 1e-3, "c": 1e-2, "cop": 1e-3, "pose_est": 1e-3, "feet": 1e-4}
#: sequences that ramp three legs off until the stance feet are collinear (all on one side): while the lifted
#: legs' weights are small, the regularised, nearly rank-deficient QP rows amplify rounding, so those sequences
#: get this factor on every tolerance; a FRICTION_SLACK bit may flip there where the reference's slack is within
#: the loosened c tolerance of the threshold, and the precisions may choose different (each defined) degraded
#: modes once the support-plane fit is degenerate (COLLINEAR_FEET, POSE_ESTIMATE_DEGRADED)
FLOAT_LOOSE_FACTOR = 20.0
#: rad: an estimated roll or pitch beyond this (the robot would lie on its side) makes the support-plane fit
#: and everything after it ill-conditioned (atan2 and asin near +-90 deg): outputs are not compared there
FLOAT_TILT_LIMIT = 1.0
#: joint torques: this fraction of each joint's torque range at the nominal pose
#: (:func:`controller.actuator.nominal_torque_ranges`), or of |tau| where a command exceeds the range
FLOAT_TORQUE_TOL = 2e-3

