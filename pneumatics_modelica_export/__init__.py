"""Robot III pneumatics: the Modelica package (``package.mo``) and its export pipeline to C.

Pipeline (``build()``, the ``pneumatics`` step of ``robot3 build``): Modelica ``JointActuator`` -> pymoca ->
CasADi implicit DAE (:mod:`.frontend`) -> explicit ODE by causalisation -> sub-steps over 24 joints
(:mod:`.discrete`: RK4 for true PWM, an L-stable Rosenbrock step for the averaged drive) -> self-contained C with prefix ``r3pn_`` (:mod:`.codegen`, C API in
``c/pneumatic_actuators.h``) -> mean force vs duty and its logistic fit, checked against the controller's
committed actuator curve (:mod:`.curve`).
"""
from __future__ import annotations


def build(force: bool = False) -> None:
    """Export the model to C (cached unless ``force``) and check that the controller's committed actuator
    curve is the fit of this model (once per export and curve file; :func:`.curve.check` raises if stale)."""
    import hashlib

    from controller.actuator_fit import CURVE_PATH

    from .codegen import export
    from .curve import check

    res = export(force=force)
    print(f"[pneumatics] library {res.shared_lib}")
    stamp = res.build_dir / "curve_checked"
    key = hashlib.sha256(CURVE_PATH.read_bytes()).hexdigest()
    if force or not stamp.exists() or stamp.read_text() != key:
        doc = check(lib_path=res.shared_lib)
        stamp.write_text(key)
        print(f"[pneumatics] actuator curve checked: F_lo={doc['F_lo']:.1f} N F_hi={doc['F_hi']:.1f} N "
              f"k={doc['k']:.3f} d0={doc['d0']:.3f} rms={doc['rms_error']:.2f} N")
