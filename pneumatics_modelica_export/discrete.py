"""Fixed-step discretisation of the explicit joint-actuator ODE and the 24-joint functions.

Two drive modes, two integration methods (docs/pneumatics.md, "Integration"):

- **Switching** (true PWM): classical explicit RK4 with a fixed sub-step, by default 0.2 ms. Each stage averages
  the right-hand side over PWM_SUBSAMPLES instants of the sub-step (``rk4_substep``), so a PWM edge inside a
  sub-step is resolved to h / PWM_SUBSAMPLES. The measured stiffness (``stiffness_report``) bounds the sub-step:
  the largest eigenvalue magnitude of the pressure dynamics is about 6.4e3 1/s (time constant ~0.16 ms, set by
  the laminar patch of the ISO 6358 flow near pressure ratio 1 in the dead volume; the closed form
  kRT/V_dead * C rho_ref phi(r_lam)/(1 - r_lam) gives the same), so RK4 (stable for |lambda h| < 2.785, i.e.
  h < 0.43 ms) is stable at 0.2 ms (|lambda h| = 1.3); r3pn_param_error rejects |lambda h| > 2.5. The PWM
  edges need the short sub-step anyway.
- **Cycle-averaged**: the right-hand side does not depend on time except through the joint angle, and the
  stiffness is the only reason for short steps, while the chamber fill time is ~20 ms. ``rosenbrock_substep``
  therefore takes one L-stable linearly implicit step per 1 ms by default:
    - the valve spools, whose equation der(s) = (cmd - s) / tau is linear in s alone with cmd and tau constant
      over the step, are advanced by their exact solution s(t) = cmd + (s0 - cmd) exp(-t / tau);
    - the chamber states (pressures, inflow masses, supply air) by the three-stage, third-order, L-stable
      Rosenbrock method ROS3 (Sandu, Verwer, Blom, Spee, Carmichael, Potra 1997, "Benchmarking stiff ODE solvers
      for atmospheric chemistry problems II: Rosenbrock solvers", Atmos. Environ. 31; the coefficients of
      ``ROS3``) with the exact Jacobian and the exact time derivative of the right-hand side. With the spools
      solved, the chamber states' Jacobian is triangular (each chamber pressure depends on itself only, the
      masses are integrals), so the method's linear solves are a forward substitution, generated as plain
      arithmetic.
  The method's embedded second-order solution estimates each step's local error; the C API repeats a macro step
  with twice as many sub-steps while the estimate exceeds AVERAGED_TOL (relative chamber pressure), at most
  AVERAGED_MAX_SUBSTEPS per macro step: fast piston travel into the dead volume is the case that needs it.
  Measured against CVODES (tests/test_pneumatics_reference.py, max relative pressure error, docs/pneumatics.md
  for the table): 2.6e-4 at one step per 1 ms against 2e-6 of RK4 at 1/3 ms, for about a fifth of the arithmetic.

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
#: the rows of the generated 24-joint output function (``DiscreteModel.output``): the outputs the C API reports
#: (r3pn_output), so that the flows and volumes, which only the one-joint ODE's y reports, are not computed there
API_OUTPUT_ORDER = ("tau", "p_a", "p_b", "F", "x", "m_supply")
PWM_SUBSAMPLES = 4  # PWM samples per RK4 stage (see rk4_substep)
#: ROS3 (Sandu et al. 1997) in the form (I / (gamma h) - J) K_i = f(t + alpha_i h, y + sum_j a_ij K_j)
#: + sum_j c_ij / h K_j + gamma_i h f_t; y_next = y + sum m_i K_i; embedded error estimate sum e_i K_i.
#: Stage 3 reuses stage 2's right-hand side (a31 = a21, a32 = 0, alpha3 = alpha2; rosenbrock_substep checks it).
_ROS3_GAMMA = 0.43586652150845899941601945119356  # the diagonal gamma, also alpha_2 = alpha_3 and gamma_1
ROS3 = {
    "gamma": _ROS3_GAMMA,
    "a21": 1.0, "a31": 1.0, "a32": 0.0,
    "c21": -1.0156171083877702091975600115545,
    "c31": 4.0759956452537699824805835358067,
    "c32": 9.2076794298330791242156818474003,
    "m": (1.0, 6.1697947043828245592553615689730, -0.4277225654321857332623837380651),
    "e": (0.5, -2.9079558716805469821718236208017, 0.2235406989781156962736090927619),
    "alpha": (0.0, _ROS3_GAMMA, _ROS3_GAMMA),
    "gammas": (_ROS3_GAMMA, 0.24291996454816804366592249683314, 2.1851380027664058511513169485832),
}
#: largest accepted local error estimate of one averaged-mode step, relative to each chamber pressure: the C API
#: repeats the macro step with twice the sub-steps above it (docs/pneumatics.md, "Integration")
AVERAGED_TOL = 1e-3
#: most sub-steps of the averaged drive in one macro step (the refinement stops here and keeps the result)
AVERAGED_MAX_SUBSTEPS = 16


@dataclass(frozen=True)
class DiscreteModel:
    """CasADi functions of the discretised model (the ones that are generated as C)."""

    joint_ode: ca.Function      # (t, x7, u3, pj, pr) -> (xdot7, y10)
    joint_substep: ca.Function  # (t, x7, duty, q, qd, h, pj, pr) -> x7 (RK4, switching drive)
    joint_substep_avg: ca.Function  # (t, x7, duty, q, qd, h, pj, pr) -> (x7, err) (ROS3, averaged drive)
    substep: ca.Function        # r3pn_gen_substep: (t, x[168], duty[24], q[24], qd[24], h, pr) -> x[168]
    substep_avg: ca.Function    # r3pn_gen_substep_avg: averaged mode, (t, x, duty, q, qd, h, pr) -> (x, err[24])
    output: ca.Function         # r3pn_gen_output: (t, x[168], duty[24], q[24], qd[24], pr) -> y[6x24], API_OUTPUT_ORDER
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


def rk4_substep(f: ca.Function) -> ca.Function:
    """One classical RK4 step of the joint ODE with q advanced linearly by qd over the step.

    Model time enters the ODE only through the PWM carrier. Each RK4 stage uses the mean of the model's
    right-hand side over ``PWM_SUBSAMPLES`` instants spread evenly over the sub-step, i.e. the PWM signal
    is averaged over the sub-step with a resolution of h / PWM_SUBSAMPLES: the stages never see a PWM
    edge as a discontinuity (4th order between edges), and an edge inside a sub-step is resolved to
    h / PWM_SUBSAMPLES (the parts of the right-hand side that do not depend on time are shared by
    common-subexpression elimination, so only the PWM/valve part is evaluated several times). The
    averaged drive has its own step, :func:`rosenbrock_substep`."""
    t, h, duty, q, qd = (ca.SX.sym(n) for n in ("t", "h", "duty", "q", "qd"))
    x = ca.SX.sym("x", NX)
    pj = ca.SX.sym("pj", f.size1_in(3))
    pr = ca.SX.sym("pr", f.size1_in(4))

    def rhs(dt, xx):
        u = ca.vertcat(duty, q + qd * dt, qd)
        acc = 0
        for k in range(PWM_SUBSAMPLES):
            acc = acc + f(t + (k + 0.5) * h / PWM_SUBSAMPLES, xx, u, pj, pr)[0]
        return acc / PWM_SUBSAMPLES

    k1 = rhs(0.0, x)
    k2 = rhs(h / 2, x + h / 2 * k1)
    k3 = rhs(h / 2, x + h / 2 * k2)
    k4 = rhs(h, x + h * k3)
    xn = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("joint_substep", [t, x, duty, q, qd, h, pj, pr], [xn],
                       ["t", "x", "duty", "q", "qd", "h", "pj", "pr"], ["x_next"], {"cse": True})


def _closed_form_states(f: ca.Function) -> list[int]:
    """The states whose equation is der(x_i) = a (x_i - c), depending on no other state and affine in x_i
    (d2f_i/dx_i2 zero: a may switch with the comparison cmd > s, as the spools' lags do, which holds over a
    step since x_i approaches c monotonically): the valve spools."""
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", NX), ca.SX.sym("u", 3)
    pj, pr = ca.SX.sym("pj", f.size1_in(3)), ca.SX.sym("pr", f.size1_in(4))
    xdot = f(t, x, u, pj, pr)[0]
    jac = ca.jacobian(xdot, x)
    out = []
    for i in range(NX):
        deps = [j for j in range(NX) if ca.depends_on(xdot[i], x[j])]
        if deps == [i] and ca.jacobian(jac[i, i], x[i]).is_zero():
            out.append(i)
    return out


def _triangular_order(dep: np.ndarray, states: list[int]) -> list[int]:
    """An order of ``states`` in which each depends (``dep[i, j]``, i != j) only on earlier ones, or
    KeyError naming the coupled states."""
    order: list[int] = []
    left = list(states)
    while left:
        ready = [i for i in left if all(j == i or j in order or not dep[i, j] for j in states)]
        if not ready:
            names = [STATE_SHORT[i] for i in left]
            raise KeyError(f"the chamber states {names} are coupled: the Rosenbrock step's solve assumes a "
                           "triangular Jacobian (see rosenbrock_substep)")
        order += ready
        left = [i for i in left if i not in ready]
    return order


def rosenbrock_substep(f: ca.Function) -> ca.Function:
    """One averaged-mode step ``(t, x, duty, q, qd, h, pj, pr) -> (x_next, err)`` of the joint ODE: the
    valve spools by their exact solution, the other states by ROS3 with the exact Jacobian and time
    derivative (module docstring). ``err`` is the embedded error estimate, max over both chamber pressures of
    |estimate| / p. The drive-mode parameter ``switching`` is the constant 0 in it (the C API calls it only
    in the averaged drive), so the PWM carrier drops out. q advances linearly by qd over the step."""
    R = ROS3
    if (R["a31"], R["a32"], R["alpha"][2]) != (R["a21"], 0.0, R["alpha"][1]):
        raise ValueError("rosenbrock_substep reuses stage 2's right-hand side for stage 3, which needs a31 = a21, "
                         f"a32 = 0 and alpha3 = alpha2; ROS3 has {R['a31']}, {R['a32']}, {R['alpha'][2]}")
    t, h, duty, q, qd, dt = (ca.SX.sym(n) for n in ("t", "h", "duty", "q", "qd", "dt"))
    x = ca.SX.sym("x", NX)
    pj = ca.SX.sym("pj", f.size1_in(3))
    k_sw = RUNTIME_PARAMS.index("switching")
    pr = ca.SX.sym("pr", f.size1_in(4))
    pr_model = ca.vertcat(pr[:k_sw], ca.SX(0.0), pr[k_sw + 1:])
    u0 = ca.vertcat(duty, q, qd)
    exact = _closed_form_states(f)
    if sorted(exact) != [STATE_SHORT.index("s_a"), STATE_SHORT.index("s_b")]:
        raise KeyError(f"expected the valve spools to be the closed-form states, found {[STATE_SHORT[i] for i in exact]}")
    # the spool's rate a (-1 / tau) and target c from the model's own equation at the step's start
    xdot0 = f(t, x, u0, pj, pr_model)[0]
    spool = {}
    for i in exact:
        a = ca.jacobian(xdot0[i], x[i])
        spool[i] = (a, x[i] - xdot0[i] / a)  # c = x - xdot / a

    def state_at(tau, xx):
        """xx with the spools replaced by their exact solution at tau after the step's start."""
        parts = [xx[k] for k in range(NX)]
        for i, (a, c) in spool.items():
            parts[i] = c + (x[i] - c) * ca.exp(a * tau)
        return ca.vertcat(*parts)

    def rhs(tau, xx):
        return f(t + tau, state_at(tau, xx), ca.vertcat(duty, q + qd * tau, qd), pj, pr_model)[0]

    rest = [k for k in range(NX) if k not in exact]
    f0 = rhs(0.0, x)
    jac = ca.jacobian(f0, x)
    f_t = ca.substitute(ca.jacobian(rhs(dt, x), dt), dt, 0.0)
    dep = np.array([[ca.depends_on(f0[i], x[j]) for j in range(NX)] for i in range(NX)])
    order = _triangular_order(dep, rest)
    d = 1.0 / (R["gamma"] * h)

    def solve(r):
        """(I / (gamma h) - J) k = r by forward substitution in ``order``; the spool entries 0."""
        k = [ca.SX(0.0)] * NX
        for a, i in enumerate(order):
            acc = r[i]
            for j in order[:a]:
                if dep[i, j]:
                    acc = acc + jac[i, j] * k[j]
            k[i] = acc / (d - jac[i, i])
        return ca.vertcat(*k)

    g1, g2, g3 = R["gammas"]
    K1 = solve(f0 + h * g1 * f_t)
    F2 = rhs(R["alpha"][1] * h, x + R["a21"] * K1)
    K2 = solve(F2 + R["c21"] / h * K1 + h * g2 * f_t)
    K3 = solve(F2 + (R["c31"] * K1 + R["c32"] * K2) / h + h * g3 * f_t)
    m, e = R["m"], R["e"]
    xn = state_at(h, x + m[0] * K1 + m[1] * K2 + m[2] * K3)
    est = e[0] * K1 + e[1] * K2 + e[2] * K3
    ia, ib = STATE_SHORT.index("p_a"), STATE_SHORT.index("p_b")
    err = ca.fmax(ca.fabs(est[ia]) / x[ia], ca.fabs(est[ib]) / x[ib])
    return ca.Function("joint_substep_avg", [t, x, duty, q, qd, h, pj, pr], [xn, err],
                       ["t", "x", "duty", "q", "qd", "h", "pj", "pr"], ["x_next", "err"], {"cse": True})


def _map24(step1: ca.Function, pj: np.ndarray, name: str) -> ca.Function:
    """The 24-joint sub-step (t, x[168], duty, q, qd, h, pr) -> x[168] (and, for a step with an error
    estimate, err[24]) of a one-joint sub-step."""
    t, h = ca.MX.sym("t"), ca.MX.sym("h")
    x = ca.MX.sym("x", NX * N_JOINTS)
    duty, q, qd = (ca.MX.sym(n, N_JOINTS) for n in ("duty", "q", "qd"))
    pr = ca.MX.sym("pr", step1.size1_in(7))
    ones = ca.DM.ones(1, N_JOINTS)
    step24 = step1.map(N_JOINTS, "serial")
    res = step24(t * ones, ca.reshape(x, NX, N_JOINTS), duty.T, q.T, qd.T, h * ones, ca.DM(pj),
                 ca.repmat(pr, 1, N_JOINTS))
    res = res if isinstance(res, (list, tuple)) else [res]
    outs = [ca.reshape(res[0], NX * N_JOINTS, 1)] + [r.T for r in res[1:]]
    return ca.Function(name, [t, x, duty, q, qd, h, pr], outs,
                       ["t", "x", "duty", "q", "qd", "h", "pr"], ["x_next", "err"][:len(outs)])


def build_discrete(ode: ExplicitOde, robot: RobotDescription | None = None) -> DiscreteModel:
    """The 24-joint sub-steps (RK4 for the switching drive, ROS3 for the averaged drive) and output function
    with per-joint linkage data from the description."""
    f, pr_default = joint_function(ode, robot)
    step1 = rk4_substep(f)
    step_avg = rosenbrock_substep(f)
    pj = np.array([[jp[k] for k in JOINT_PARAMS] for jp in joint_params(robot)]).T  # JOINT_PARAMS x 24
    substep = _map24(step1, pj, "substep")
    substep_avg = _map24(step_avg, pj, "substep_avg")
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", NX * N_JOINTS)
    duty, q, qd = (ca.MX.sym(n, N_JOINTS) for n in ("duty", "q", "qd"))
    pr = ca.MX.sym("pr", len(RUNTIME_PARAMS))
    X = ca.reshape(x, NX, N_JOINTS)
    ones = ca.DM.ones(1, N_JOINTS)
    out24 = f.map(N_JOINTS, "serial")
    U = ca.vertcat(duty.T, q.T, qd.T)
    _, Y = out24(t * ones, X, U, ca.DM(pj), ca.repmat(pr, 1, N_JOINTS))
    Y = Y[[OUTPUT_ORDER.index(o) for o in API_OUTPUT_ORDER], :]
    output = ca.Function("output", [t, x, duty, q, qd, pr], [Y], ["t", "x", "duty", "q", "qd", "pr"], ["y"])
    return DiscreteModel(joint_ode=f, joint_substep=step1, joint_substep_avg=step_avg, substep=substep,
                         substep_avg=substep_avg,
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
