"""Robot III pneumatics: the Modelica package (``package.mo``) and its export pipeline to C.

Pipeline (``build()``, the ``pneumatics`` step of ``robot3 build``): Modelica ``JointActuator`` -> pymoca ->
CasADi implicit DAE (:mod:`.frontend`) -> explicit ODE by causalisation -> fixed-step RK4 over 24 joints
(:mod:`.discrete`) -> self-contained C with prefix ``r3pn_`` (:mod:`.codegen`, C API in
``c/pneumatic_actuators.h``) -> mean force vs duty and its logistic fit for the controller (:mod:`.curve`).
"""
from __future__ import annotations


def build(force: bool = False) -> None:
    """Export the model to C (cached unless ``force``) and rewrite the controller's actuator curve."""
    from .codegen import export
    from .curve import write

    res = export(force=force)
    doc = write(lib_path=res.shared_lib)
    print(f"[pneumatics] library {res.shared_lib}")
    print(f"[pneumatics] actuator curve F_lo={doc['F_lo']:.1f} N F_hi={doc['F_hi']:.1f} N k={doc['k']:.3f} "
          f"d0={doc['d0']:.3f} rms={doc['rms_error']:.2f} N")
