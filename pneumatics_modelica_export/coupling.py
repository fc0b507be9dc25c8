"""Coupling data of the actuator model for co-simulation masters: the torque-velocity slope.

The piston friction of ``DoubleActingCylinder`` (package.mo) is a regularised Stribeck law: near zero
piston speed its slope dF/dv = F_s / v_eps + b_v is steep (~1e4 N s/m), so the joint torque falls with the
joint velocity at s = -dtau/dqd = n_cyl r(q)^2 dF/dv (~8-16 N m s/rad). A master that couples this model
explicitly to a multibody plant at macro step h (torque computed from the previous step's velocity) is
unstable on any joint whose inertia I satisfies s h / I > 2, which holds for the light leg links of
Robot III at h = 1 ms. The slope computed here, from the exported Modelica model itself (CasADi
Jacobian of the torque output, so no friction equation is written twice), lets a master integrate that
damping implicitly (see ``cosim.coupling``).
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from controller.description import RobotDescription, load_robot

from .codegen import make_model
from .discrete import API_OUTPUT_ORDER, STATE_SHORT, DiscreteModel


@lru_cache(maxsize=1)
def _slope_function() -> tuple[ca.Function, np.ndarray]:
    model: DiscreteModel = make_model()[0]
    n = model.pj.shape[1]
    x = ca.MX.sym("x", model.output.size1_in(1))
    q = ca.MX.sym("q", n)
    qd = ca.MX.sym("qd", n)
    duty = ca.MX.sym("duty", n)
    y = model.output(0.0, x, duty, q, qd, model.pr_default)
    tau = y[API_OUTPUT_ORDER.index("tau"), :].T
    jac = ca.jacobian(tau, qd)
    return ca.Function("tau_qd_slope", [x, duty, q, qd], [-ca.diag(jac)]), model.pr_default


def torque_velocity_slope(q: np.ndarray | None = None, qd: np.ndarray | None = None,
                          robot: RobotDescription | None = None) -> np.ndarray:
    """s_j = -dtau_j/dqd_j (N m s/rad) of each joint's actuator at joint angles ``q`` (default the nominal
    stance) and joint velocities ``qd`` (default 0, where the friction slope is largest).

    The torque of joint j depends on qd_j only (the 24 actuators are independent), so the Jacobian is
    diagonal; the slope does not depend on the chamber state (friction acts on the piston speed).
    """
    r = robot or load_robot()
    f, _ = _slope_function()
    n = r.n_joints
    q = r.nominal_q if q is None else np.asarray(q, dtype=float)
    qd = np.zeros(n) if qd is None else np.asarray(qd, dtype=float)
    # a physically valid chamber state (atmospheric, valves half open); the slope does not depend on it
    x0 = {"p_a": r.supply.atmosphere, "m_a": 1e-6, "p_b": r.supply.atmosphere, "m_b": 1e-6, "s_a": 0.5, "s_b": 0.5,
          "m_sup": 0.0}
    x = np.tile([x0[k] for k in STATE_SHORT], n)
    return np.array(f(x, 0.5 * np.ones(n), q, qd)).ravel()
