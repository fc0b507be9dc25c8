"""The Modelica package and its translation: generated Robot3Actuators block, linkage against the robot
description's formulas, causalisation against pymoca's implicit residual, export-time parameter checks."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from _pneumatics_support import ROBOT, _dae, _ode, model_params
from pneumatics_modelica_export.errors import PneumaticsParameterError, StaleModelicaError
from pneumatics_modelica_export.interface import NX_JOINT
from pneumatics_modelica_export.modelica_data import (PACKAGE_MO, check_package, global_params,
                                                      robot3_actuators_modelica, validate_params)


def test_robot3_actuators_block_is_generated_from_the_description():
    check_package()  # the committed block equals a fresh generation from robot3.urdf
    text = robot3_actuators_modelica()
    for j in ROBOT.joints:
        a = j.actuator
        assert f"JointActuator {j.name}(n_cyl={float(a.n_cylinders)!r}, a={a.a!r}, b={a.b!r}, phi0={a.phi0!r}" in text
    assert text.count("JointActuator ") == 24


def test_stale_block_is_detected(tmp_path):
    stale = tmp_path / "package.mo"
    stale.write_text(PACKAGE_MO.read_text().replace("JointActuator LF_cf(n_cyl=2.0", "JointActuator LF_cf(n_cyl=1.0"))
    with pytest.raises(StaleModelicaError, match="modelica_data"):
        check_package(path=stale)


def _joint_eval(joint: int, q: float, qd: float = 0.0, x=None):
    dae, ode = _dae(), _ode()
    par = model_params(joint, switching=0.0)
    pm = np.array([par[n] for n in dae.param_names])
    if x is None:
        x = np.array([5e5 if "chamberA.p" in n else 3e5 if "chamberB.p" in n else 0.5 if ".s" in n else 0.0
                      for n in dae.state_names])
    u = {"duty": 0.5, "q": q, "qd": qd}
    xdot, y = ode.f(0.0, x, [u[n] for n in dae.input_names], pm)
    return dict(zip(ode.output_names, np.array(y).ravel())), par


@pytest.mark.parametrize("joint", range(24))
def test_linkage_in_modelica_agrees_with_description(joint):
    act = ROBOT.joints[joint].actuator
    lo, hi = ROBOT.joints[joint].lower, ROBOT.joints[joint].upper
    for q in np.linspace(lo, hi, 7):
        y, par = _joint_eval(joint, q)
        assert y["x"] == pytest.approx(act.piston_position(q), abs=1e-12)
        # tau = n F r(q): the Modelica moment arm equals the description's dL/dq
        assert y["tau"] / (act.n_cylinders * y["F"]) == pytest.approx(act.moment_arm(q), rel=1e-10)
    # and dL/dq is the derivative of the length (closed form vs central difference of the description)
    q0, eps = 0.5 * (lo + hi), 1e-6
    r_fd = (act.length(q0 + eps) - act.length(q0 - eps)) / (2 * eps)
    assert act.moment_arm(q0) == pytest.approx(r_fd, rel=1e-6)


def test_causalised_solution_satisfies_the_pymoca_residual():
    """Plug xdot and the algebraic variables of the explicit ODE into pymoca's implicit DAE residual."""
    dae, ode = _dae(), _ode()
    res = ca.Function("res", [dae.t, ca.vertcat(*dae.x), ca.vertcat(*dae.der_x), ca.vertcat(*dae.alg),
                              ca.vertcat(*dae.u), ca.vertcat(*dae.p)], [ca.vertcat(*dae.residual)])
    rng = np.random.default_rng(1)
    s = global_params()
    for k in range(40):
        joint = int(rng.integers(0, 24))
        par = model_params(joint, switching=float(k % 2))
        pm = np.array([par[n] for n in dae.param_names])
        x = []
        for n in dae.state_names:
            x.append(rng.uniform(s["p_atm"], s["p_supply"]) if n.endswith(".p") else
                     rng.uniform(0, 1) if n.endswith(".s") else rng.uniform(-1e-5, 1e-5))
        act = ROBOT.joints[joint].actuator
        u = {"duty": rng.uniform(-0.2, 1.2), "q": act.q_mid + rng.uniform(-0.4, 0.4), "qd": rng.uniform(-3, 3)}
        u = [u[n] for n in dae.input_names]
        t = rng.uniform(0, 1)
        xdot = np.array(ode.f(t, x, u, pm)[0]).ravel()
        z = np.array(ode.alg(t, x, u, pm)).ravel()
        r = np.array(res(t, x, xdot, z, u, pm)).ravel()
        scale = 1.0 + np.abs(np.concatenate([xdot, z])).max()
        assert np.all(np.isfinite(r))
        assert np.abs(r).max() <= 1e-9 * scale


@pytest.mark.parametrize("name,value", [("V_dead", -1e-6), ("bore", 0.0), ("stroke", -0.01), ("p_supply", 9e4),
                                        ("C", float("nan")), ("kappa", 0.5)])
def test_bad_parameters_are_rejected_at_export(name, value):
    p = {**global_params(), name: value}
    with pytest.raises(PneumaticsParameterError, match=name):
        validate_params(p)


def test_robot3_actuators_translates_with_description_values():
    """pymoca flattens the generated 24-joint model; its per-joint parameters are the description's."""
    from pneumatics_modelica_export.frontend import PACKAGE_DIR, PACKAGE_NAME, _pymoca_model

    m = _pymoca_model(PACKAGE_DIR, f"{PACKAGE_NAME}.Robot3Actuators")
    assert len(m.states) == 24 * NX_JOINT
    vals = {p.symbol.name(): p.value for p in m.parameters}
    g = global_params()
    for j in ROBOT.joints:
        a = j.actuator
        assert float(vals[f"{j.name}.n_cyl"]) == a.n_cylinders
        for key, ref in (("a", a.a), ("b", a.b), ("phi0", a.phi0), ("sgn", a.sign), ("p_supply", g["p_supply"]),
                         ("V_dead", g["V_dead"]), ("C", g["C"])):
            assert float(vals[f"{j.name}.{key}"]) == pytest.approx(ref, rel=1e-15)


def test_modelica_errors_are_typed(tmp_path):
    from pneumatics_modelica_export.errors import ModelicaExportError
    from pneumatics_modelica_export.frontend import causalise, load_dae

    (tmp_path / "package.mo").write_text(
        "package T\n"
        "  model Loop \"an algebraic loop that no equation solves linearly\"\n"
        "    Real x(start=1.0);\n    Real y;\n"
        "  equation\n    der(x) = -y;\n    y = sin(y) + x;\n  end Loop;\n"
        "  model Broken\n    Real x\n  equation\n    der(x) = 1;\n  end Broken;\n"
        "end T;\n")
    with pytest.raises(ModelicaExportError, match="pymoca failed on T.Loop"):
        load_dae(tmp_path, "T.Loop")  # the syntax error of Broken is reported with the model name
    (tmp_path / "package.mo").write_text(
        "package T\n  model Loop\n    Real x(start=1.0);\n    Real y;\n"
        "  equation\n    der(x) = -y;\n    y = sin(y) + x;\n  end Loop;\nend T;\n")
    with pytest.raises(ModelicaExportError, match="causalisation stuck"):
        causalise(load_dae(tmp_path, "T.Loop"))


def test_measured_stiffness_matches_the_laminar_patch_closed_form():
    """Fastest eigenvalue: one chamber at its dead volume, pressure ratio in the laminar patch,
    lambda = kappa R T / V_dead * C rho_ref sqrt(T_ref/T) phi(r_lam) / (1 - r_lam) (ISO 6358 slope)."""
    from pneumatics_modelica_export.codegen import make_model
    from pneumatics_modelica_export.discrete import stiffness_report

    g = global_params()
    t_ref, p_ref = 293.15, 1e5  # ISO 8778 reference atmosphere
    rho_ref = p_ref / (g["R_gas"] * t_ref)
    phi_lam = np.sqrt(1 - ((g["r_lam"] - g["b_crit"]) / (1 - g["b_crit"])) ** 2)
    slope = g["C"] * rho_ref * np.sqrt(t_ref / g["T"]) * phi_lam / (1 - g["r_lam"])  # kg/(s Pa)
    lam = g["kappa"] * g["R_gas"] * g["T"] / g["V_dead"] * slope
    model, _ = make_model()
    rep = stiffness_report(model)
    assert rep["lambda_max"] == pytest.approx(lam, rel=0.02)
    assert rep["rk4_h_limit"] > 4 * 1e-4  # the default 0.1 ms sub-step is stable with margin
