"""Shared helpers of the pneumatics tests: the exported C library and two independent references.

- CVODES (BDF, tight tolerance) on the pymoca DAE of ``JointActuator`` made explicit by the causalisation
  (which test_pneumatics_modelica checks against the implicit pymoca residual);
- IDAS on the implicit pymoca residual itself (der_x and all algebraic variables as IDAS unknowns, solved by
  its own Newton), independent of the causalisation; the algebraic variables are left out of the error
  test and the initial algebraic values come from the causalised model (consistent by construction).

Both run in CasADi's virtual machine, independent of the RK4 discretisation and of the generated C. To avoid stepping
over PWM edges, the run is cut into intervals on which the PWM level is constant and the PWM carrier is
evaluated at each interval's midpoint; the joint angle follows q(t) = q0 + qd t exactly.
"""
from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from controller.description import load_robot
from pneumatics_modelica_export import clib
from pneumatics_modelica_export.codegen import export
from pneumatics_modelica_export.discrete import STATE_ORDER, build_discrete
from pneumatics_modelica_export.frontend import causalise, load_dae
from pneumatics_modelica_export.modelica_data import global_params, joint_params

ROBOT = load_robot()
Q_MID = np.array([j.actuator.q_mid for j in ROBOT.joints])


@functools.lru_cache(maxsize=1)
def library():
    """The exported shared library (built once per process; cached on disk by input hash)."""
    return clib.load(export().shared_lib)


@functools.lru_cache(maxsize=1)
def _dae():
    return load_dae()


@functools.lru_cache(maxsize=1)
def _ode():
    return causalise(_dae())


@functools.lru_cache(maxsize=1)
def discrete_model():
    """The discretised model (the CasADi functions the C is generated from), default parameters."""
    return build_discrete(_ode(), ROBOT)


@functools.lru_cache(maxsize=4)
def _reference_integrator(reltol: float):
    """CVODES (BDF, Newton, tight tolerance) on the causalised ODE of the pymoca DAE, in normalised
    interval time s in [0, 1]; t_pwm is the time at which the PWM carrier is evaluated."""
    dae = _dae()
    ode = _ode()
    s = ca.SX.sym("s")
    t_off, dt, t_pwm, duty, q0, qd = (ca.SX.sym(n) for n in ("t_off", "dt", "t_pwm", "duty", "q0", "qd"))
    x = ca.SX.sym("x", len(dae.x))
    p_model = ca.SX.sym("pm", len(dae.p))
    u = {"duty": duty, "q": q0 + qd * (t_off + dt * s), "qd": qd}
    xdot = ode.f(t_pwm, x, ca.vertcat(*[u[n] for n in dae.input_names]), p_model)[0]
    p = ca.vertcat(t_off, dt, t_pwm, duty, q0, qd, p_model)
    opts = {"abstol": 1e-12, "reltol": reltol, "max_num_steps": 100000}
    return ca.integrator("ref", "cvodes", {"x": x, "p": p, "t": s, "ode": dt * xdot}, 0.0, 1.0, opts)


#: the supply-air integral: a state of the model that feeds back into nothing
SUPPLY_STATE = "m_drawn"
SUPPLY_FLOWS = ("valveA.supplyPath.m_flow", "valveB.supplyPath.m_flow")


@functools.lru_cache(maxsize=4)
def _idas_integrator(reltol: float):
    """IDAS on the *implicit* pymoca residual (der_x and the algebraic variables as IDAS algebraic
    unknowns, solved by IDAS's own Newton): independent of the causalisation too. Algebraic variables are
    excluded from the error test (their scales span 1e-6 kg/s to 1e6 Pa). The supply-air integral
    (``SUPPLY_STATE``, and the output equal to it) is left out of the DAE and integrated instead as IDAS's
    quadrature of the two supply paths' algebraic flows: its states are x without it, its quadrature qf."""
    dae = _dae()
    s = ca.SX.sym("s")
    t_off, dt, t_pwm, duty, q0, qd = (ca.SX.sym(n) for n in ("t_off", "dt", "t_pwm", "duty", "q0", "qd"))
    k_sup = dae.state_names.index(SUPPLY_STATE)
    keep = [k for k in range(len(dae.x)) if k != k_sup]
    x_sup, dx_sup = dae.x[k_sup], dae.der_x[k_sup]
    out_sup = [a for a, n in zip(dae.alg, dae.alg_names) if n == "m_supply"]
    alg = [a for a, n in zip(dae.alg, dae.alg_names) if n != "m_supply"]
    x = ca.vertcat(*[dae.x[k] for k in keep])
    z = ca.vertcat(*[dae.der_x[k] for k in keep], *alg)
    u = {"duty": duty, "q": q0 + qd * (t_off + dt * s), "qd": qd}
    dropped = ca.vertcat(x_sup, dx_sup, *out_sup)
    rows = [r for r in dae.residual if not ca.depends_on(r, dropped)]
    assert len(rows) == len(dae.residual) - 1 - len(out_sup)
    res = ca.vertcat(*rows)
    res = ca.substitute(res, ca.vertcat(*dae.u), ca.vertcat(*[u[n] for n in dae.input_names]))
    res = ca.substitute(res, dae.t, t_pwm)  # time appears only in the PWM carrier
    flow = sum(dae.alg[dae.alg_names.index(n)] for n in SUPPLY_FLOWS)
    p = ca.vertcat(t_off, dt, t_pwm, duty, q0, qd, *dae.p)
    opts = {"abstol": 1e-4, "reltol": reltol, "calc_ic": False, "suppress_algebraic": True,
            "max_num_steps": 100000}
    return ca.integrator("ref_idas", "idas", {"x": x, "z": z, "p": p, "t": s,
                                              "ode": dt * ca.vertcat(*[dae.der_x[k] for k in keep]),
                                              "alg": res, "quad": dt * flow}, 0.0, 1.0, opts)


def model_params(joint: int, **overrides: float) -> dict[str, float]:
    """All JointActuator parameters of one joint from the description, with overrides."""
    p = {**global_params(ROBOT), **joint_params(ROBOT)[joint]}
    p.update(overrides)
    return p


def reference_run(joint: int, x0: np.ndarray, segments, q0: float, qd: float, switching: bool,
                  reltol: float = 1e-10, solver: str = "cvodes", **overrides: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference run (``solver`` cvodes or idas) of the DAE from state x0 (C order p_a m_a p_b m_b s_a s_b m_sup) over duty ``segments``
    [(t_end, duty), ...] sampled every 1 ms. Returns times (s) and states (n x NX_JOINT, C order)."""
    dae = _dae()
    I = _reference_integrator(reltol) if solver == "cvodes" else _idas_integrator(reltol)
    par = model_params(joint, switching=1.0 if switching else 0.0, **overrides)
    pm = np.array([par[n] for n in dae.param_names])
    perm = [dae.state_names.index(n) for n in STATE_ORDER]  # the C order
    x = np.zeros(len(STATE_ORDER))
    x[perm] = x0
    f_pwm, phase = par["f_pwm"], par["pwm_phase"]  # the carrier time * f_pwm + phase (interleaved PWM)
    t, ts, xs = 0.0, [0.0], [x0.copy()]
    for t_end, duty in segments:
        # interval ends: every 1 ms and every PWM edge
        n_ms = int(round((t_end - t) / 1e-3))
        grid = [t + k * 1e-3 for k in range(1, n_ms + 1)]
        cuts = {round(g, 12) for g in grid}
        if switching:
            k0, k1 = int(np.floor(t * f_pwm)) - 1, int(np.ceil(t_end * f_pwm)) + 1
            for k in range(k0, k1):
                for e in ((k - phase) / f_pwm, (k + duty - phase) / f_pwm):
                    if t + 1e-12 < e < t_end - 1e-12:
                        cuts.add(round(e, 12))
        for t1 in sorted(cuts):
            pk = np.concatenate([[t, t1 - t, 0.5 * (t + t1), duty, q0, qd], pm])
            if solver == "cvodes":
                r = I(x0=x, p=pk)
            else:  # algebraic guess from the causalised model; IDAS's calc_ic makes it consistent
                ode = _ode()
                uk = dict(duty=duty, q=q0 + qd * t, qd=qd)
                uk = [uk[n] for n in dae.input_names]
                k_sup = dae.state_names.index(SUPPLY_STATE)
                keep = [k for k in range(len(dae.x)) if k != k_sup]
                xdot0 = np.array(ode.f(0.5 * (t + t1), x, uk, pm)[0]).ravel()
                alg0 = np.array(ode.alg(0.5 * (t + t1), x, uk, pm)).ravel()
                alg0 = alg0[[k for k, n in enumerate(dae.alg_names) if n != "m_supply"]]
                z0 = np.concatenate([xdot0[keep], alg0])
                r = I(x0=x[keep], z0=z0, p=pk)
                x_next = x.copy()
                x_next[keep] = np.array(r["xf"]).ravel()
                x_next[k_sup] = x[k_sup] + float(r["qf"])
                r = {"xf": x_next}
            x = np.array(r["xf"]).ravel()
            if any(abs(t1 - g) < 1e-12 for g in grid):
                ts.append(t1)
                xs.append(x[perm].copy())
            t = t1
        t = t_end
    return np.array(ts), np.array(xs)


def c_run(joint: int, segments, q0: float, qd: float, mode: int, substep: float | None = None,
          **overrides: float) -> tuple[np.ndarray, np.ndarray, clib.Actuators]:
    """The generated C over the same duty segments with 1 ms macro steps; all joints get the same duty,
    joint ``joint`` is returned (times, states n x 6). Joint angles: q0 + qd t for ``joint``, q_mid else."""
    kw = dict(overrides)
    if substep is not None:
        kw["substep"] = substep
    act = clib.Actuators(library(), drive_mode=mode, **kw)
    q = Q_MID.copy()
    qdv = np.zeros(clib.N)
    qdv[joint] = qd
    ts, xs = [0.0], [act.x[joint]]
    t = 0.0
    k = 0
    for t_end, duty in segments:
        n_ms = int(round((t_end - t) / 1e-3))
        for _ in range(n_ms):
            q[joint] = q0 + qd * k * 1e-3
            act.step(duty, q, qdv, 1e-3)
            k += 1
            ts.append(k * 1e-3)
            xs.append(act.x[joint])
        t = t_end
    return np.array(ts), np.array(xs), act
