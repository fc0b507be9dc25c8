"""Fixed-step discretisation of the explicit joint-actuator ODE and the 24-joint functions.

Integration method: classical explicit RK4 with a fixed sub-step, by default 0.2 ms in switching mode and
1/3 ms (three per 1 ms macro step) in averaged mode. In switching mode each stage averages the right-hand
side over PWM_SUBSAMPLES instants of the sub-step (see ``rk4_substep``); in averaged mode, where the
right-hand side does not depend on time, the separately generated ``substep_avg`` evaluates it once per
stage. The measured stiffness (``stiffness_report``) decides the sub-step: the largest eigenvalue magnitude
of the pressure dynamics is about 6.4e3 1/s (time constant ~0.16 ms, set by the laminar patch of the ISO
6358 flow near pressure ratio 1 in the dead volume; the closed form kRT/V_dead * C rho_ref phi(r_lam)/(1 -
r_lam) gives the same), so RK4 (stability limit |lambda h| < 2.785, i.e. h < 0.43 ms) is stable at 0.2 ms
(|lambda h| = 1.3) and at 1/3 ms (2.14; r3pn_param_error rejects |lambda h| > 2.5), while the chamber fill
time is ~20 ms. Measured against CVODES (tests/test_pneumatics_reference.py, max relative pressure error,
docs/pneumatics.md for the table): about 1e-6 at 0.2 ms and 2e-6 at 1/3 ms between PWM edges, 3.5e-3 with
PWM edges off the 0.2 ms grid (switching mode, edge resolution h / PWM_SUBSAMPLES), which is why the
switching drive keeps the shorter sub-step.
A semi-implicit method would allow larger steps, but PWM edges (every 20 ms * duty) and the 3 ms valve lags
need sub-steps well below 1 ms anyway, and explicit RK4 keeps the generated C free of linear solves.

Within a macro step the joint angle seen by the model is q + qd (t - t_start), so that the chamber volume
and its rate dV/dt = A r(q) qd stay consistent.

State order per joint (the C API's R3PN_NX_JOINT = 7): p_a, m_a, p_b, m_b, s_a, s_b, m_sup (the air drawn
from the supply, kg).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from controller.description.model import RobotDescription
from controller.interface import N_JOINTS

from .frontend import ExplicitOde
from .interface import NX_JOINT
from .modelica_data import JOINT_PARAMS, RUNTIME_PARAMS, global_params, joint_params

STATE_ORDER = ("cylinder.chamberA.p", "cylinder.chamberA.m_in", "cylinder.chamberB.p", "cylinder.chamberB.m_in",
               "valveA.s", "valveB.s", "m_drawn")
STATE_SHORT = ("p_a", "m_a", "p_b", "m_b", "s_a", "s_b", "m_sup")
NX = len(STATE_ORDER)  # states per joint (interface.NX_JOINT, checked in joint_function)
OUTPUT_ORDER = ("tau", "p_a", "p_b", "F", "x", "mdot_a", "mdot_b", "V_a", "V_b", "m_supply")
PWM_SUBSAMPLES = 4  # PWM samples per RK4 stage (see rk4_substep)


@dataclass(frozen=True)
class DiscreteModel:
    """CasADi functions of the discretised model (the ones that are generated as C)."""

    joint_ode: ca.Function      # (t, x7, u3, pj, pr) -> (xdot7, y10)
    joint_substep: ca.Function  # (t, x7, duty, q, qd, h, pj, pr) -> x7
    substep: ca.Function        # r3pn_gen_substep: (t, x[168], duty[24], q[24], qd[24], h, pr) -> x[168]
    substep_avg: ca.Function    # r3pn_gen_substep_avg: the same for averaged mode (one sample per stage)
    output: ca.Function         # r3pn_gen_output: (t, x[168], duty[24], q[24], qd[24], pr) -> y[10x24]
    pj: np.ndarray              # per-joint parameters, one row per JOINT_PARAMS entry, one column per joint
    pr_default: np.ndarray      # RUNTIME_PARAMS defaults from the description (averaged mode)


def joint_function(ode: ExplicitOde, robot: RobotDescription | None = None) -> tuple[ca.Function, np.ndarray]:
    """(t, x6, u3, pj, pr) -> (xdot, y) with states/outputs in STATE_ORDER/OUTPUT_ORDER and the
    non-run-time parameters baked in from the description."""
    g = global_params(robot)
    missing = set(ode.param_names) - set(g) - set(JOINT_PARAMS)
    if missing:
        raise KeyError(f"Modelica parameters {sorted(missing)} have no value from the description")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 3)
    pj = ca.SX.sym("pj", len(JOINT_PARAMS))
    pr = ca.SX.sym("pr", len(RUNTIME_PARAMS))
    pvals = []
    for n in ode.param_names:
        if n in JOINT_PARAMS:
            pvals.append(pj[JOINT_PARAMS.index(n)])
        elif n in RUNTIME_PARAMS:
            pvals.append(pr[RUNTIME_PARAMS.index(n)])
        else:
            pvals.append(ca.SX(g[n]))
    if len(ode.state_names) != NX or NX != NX_JOINT:
        raise KeyError(f"JointActuator states are {ode.state_names}; expected {STATE_ORDER} "
                       f"(interface.NX_JOINT = {NX_JOINT})")
    perm = [ode.state_names.index(s) for s in STATE_ORDER]
    x_model = ca.SX.zeros(NX)
    for k, i in enumerate(perm):
        x_model[i] = x[k]
    if list(ode.input_names) != ["duty", "q", "qd"]:
        raise KeyError(f"JointActuator inputs are {ode.input_names}; expected duty, q, qd")
    xdot_m, y_m = ode.f(t, x_model, u, ca.vertcat(*pvals))
    xdot = ca.vertcat(*[xdot_m[i] for i in perm])
    y = ca.vertcat(*[y_m[ode.output_names.index(o)] for o in OUTPUT_ORDER])
    pr_default = np.array([g[n] for n in RUNTIME_PARAMS])
    return ca.Function("joint_ode", [t, x, u, pj, pr], [xdot, y], ["t", "x", "u", "pj", "pr"],
                       ["xdot", "y"]), pr_default


def rk4_substep(f: ca.Function, subsamples: int = PWM_SUBSAMPLES) -> ca.Function:
    """One classical RK4 step of the joint ODE with q advanced linearly by qd over the step.

    Model time enters the ODE only through the PWM carrier. Each RK4 stage uses the mean of the model's
    right-hand side over ``PWM_SUBSAMPLES`` instants spread evenly over the sub-step, i.e. the PWM signal
    is averaged over the sub-step with a resolution of h / PWM_SUBSAMPLES: the stages never see a PWM
    edge as a discontinuity (4th order between edges), and an edge inside a sub-step is resolved to
    h / PWM_SUBSAMPLES (the parts of the right-hand side that do not depend on time are shared by
    common-subexpression elimination, so only the PWM/valve part is evaluated several times).
    ``subsamples=1`` is the averaged-mode variant: the drive-mode parameter ``switching`` is the constant 0
    in it (the C API calls it only in that mode), so the PWM carrier drops out and the right-hand side,
    without time dependence, is evaluated once per stage."""
    t, h, duty, q, qd = (ca.SX.sym(n) for n in ("t", "h", "duty", "q", "qd"))
    x = ca.SX.sym("x", NX)
    pj = ca.SX.sym("pj", f.size1_in(3))
    pr = ca.SX.sym("pr", f.size1_in(4))
    pr_model = pr
    if subsamples == 1:
        k_sw = RUNTIME_PARAMS.index("switching")
        pr_model = ca.vertcat(pr[:k_sw], ca.SX(0.0), pr[k_sw + 1:])

    def rhs(dt, xx):
        u = ca.vertcat(duty, q + qd * dt, qd)
        if subsamples == 1:
            return f(t + 0.5 * h, xx, u, pj, pr_model)[0]
        acc = 0
        for k in range(subsamples):
            acc = acc + f(t + (k + 0.5) * h / subsamples, xx, u, pj, pr_model)[0]
        return acc / subsamples

    k1 = rhs(0.0, x)
    k2 = rhs(h / 2, x + h / 2 * k1)
    k3 = rhs(h / 2, x + h / 2 * k2)
    k4 = rhs(h, x + h * k3)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("joint_substep", [t, x, duty, q, qd, h, pj, pr], [xn],
                       ["t", "x", "duty", "q", "qd", "h", "pj", "pr"], ["x_next"], {"cse": True})


def _map24(step1: ca.Function, pj: np.ndarray, name: str) -> ca.Function:
    """The 24-joint sub-step (t, x[168], duty, q, qd, h, pr) -> x[168] of a one-joint sub-step."""
    t, h = ca.MX.sym("t"), ca.MX.sym("h")
    x = ca.MX.sym("x", NX * N_JOINTS)
    duty, q, qd = (ca.MX.sym(n, N_JOINTS) for n in ("duty", "q", "qd"))
    pr = ca.MX.sym("pr", step1.size1_in(7))
    ones = ca.DM.ones(1, N_JOINTS)
    step24 = step1.map(N_JOINTS, "serial")
    Xn = step24(t * ones, ca.reshape(x, NX, N_JOINTS), duty.T, q.T, qd.T, h * ones, ca.DM(pj),
                ca.repmat(pr, 1, N_JOINTS))
    return ca.Function(name, [t, x, duty, q, qd, h, pr], [ca.reshape(Xn, NX * N_JOINTS, 1)],
                       ["t", "x", "duty", "q", "qd", "h", "pr"], ["x_next"])


def build_discrete(ode: ExplicitOde, robot: RobotDescription | None = None) -> DiscreteModel:
    """The 24-joint sub-step (both drive modes; averaged-mode variant) and output functions with per-joint
    linkage data from the description."""
    f, pr_default = joint_function(ode, robot)
    step1 = rk4_substep(f)
    pj = np.array([[jp[k] for k in JOINT_PARAMS] for jp in joint_params(robot)]).T  # JOINT_PARAMS x 24
    substep = _map24(step1, pj, "substep")
    substep_avg = _map24(rk4_substep(f, subsamples=1), pj, "substep_avg")
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", NX * N_JOINTS)
    duty, q, qd = (ca.MX.sym(n, N_JOINTS) for n in ("duty", "q", "qd"))
    pr = ca.MX.sym("pr", len(RUNTIME_PARAMS))
    X = ca.reshape(x, NX, N_JOINTS)
    ones = ca.DM.ones(1, N_JOINTS)
    out24 = f.map(N_JOINTS, "serial")
    U = ca.vertcat(duty.T, q.T, qd.T)
    _, Y = out24(t * ones, X, U, ca.DM(pj), ca.repmat(pr, 1, N_JOINTS))
    output = ca.Function("output", [t, x, duty, q, qd, pr], [Y], ["t", "x", "duty", "q", "qd", "pr"], ["y"])
    return DiscreteModel(joint_ode=f, joint_substep=step1, substep=substep, substep_avg=substep_avg,
                         output=output, pj=pj, pr_default=pr_default)


def stiffness_report(model: DiscreteModel, n_samples: int = 400, seed: int = 0) -> dict[str, float]:
    """Eigenvalues of df/dx of one joint over random operating points (pressures in [P_atm, P_s],
    piston over the stroke, duty in [0, 1]); returns the largest |lambda| (1/s), the implied RK4
    stability limit on the sub-step (s) and the fastest time constant 1/|lambda|_max (s)."""
    f = model.joint_ode
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 3)
    t = ca.SX.sym("t")
    pj_s = ca.SX.sym("pj", model.pj.shape[0])
    pr_s = ca.SX.sym("pr", model.pr_default.size)
    jac = ca.Function("dfdx", [t, x, u, pj_s, pr_s], [ca.jacobian(f(t, x, u, pj_s, pr_s)[0], x)])
    rng = np.random.default_rng(seed)
    pr = model.pr_default
    p_lo, p_hi = pr[1], pr[0]
    lam_max = 0.0
    for i in range(n_samples):
        j = i % model.pj.shape[1]  # every joint in turn (one- and two-cylinder joints differ by 2x)
        pj = model.pj[:, j]
        qmid = (np.pi / 2 - pj[3]) / pj[4]
        # half of the samples near the supply/atmosphere pressures, where the laminar patch of the
        # ISO 6358 flow (pressure ratio near 1) gives the fastest pressure dynamics
        def pressure():
            if rng.uniform() < 0.5:
                return rng.uniform(p_lo, p_hi)
            return p_hi * (1 - rng.uniform(0, 2e-3)) if rng.uniform() < 0.5 else p_lo * (1 + rng.uniform(0, 2e-3))
        s_a = rng.choice([0.0, 1.0, rng.uniform(0, 1)])
        xs = [pressure(), 0.0, pressure(), 0.0, s_a, 1.0 - s_a, 0.0]
        us = [rng.uniform(0, 1), qmid + rng.uniform(-1.0, 1.0), 0.0]  # includes both stroke ends
        ev = np.linalg.eigvals(np.array(jac(0.0, xs, us, pj, pr)))
        ev = ev[np.abs(ev) > 1e-9]
        if ev.size:
            lam_max = max(lam_max, float(np.max(np.abs(ev))))
    return {"lambda_max": lam_max, "rk4_h_limit": 2.78 / lam_max, "tau_fast": 1.0 / lam_max}
