"""CasADi kinematics (eqs. 3-4) against the numpy reference of the description and finite differences."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from controller.kinematics import leg_chain, make_feet, make_leg_kinematics
from _controller_support import robot


def _random_q(rng, n):
    r = robot()
    lo, hi = r.lower, r.upper
    return lo + (hi - lo) * rng.uniform(size=(n, r.n_joints))


def test_feet_and_com_match_numpy_reference():
    r = robot()
    f = make_feet(r)
    rng = np.random.default_rng(1)
    for q in _random_q(rng, 200):
        w, com = f(q)
        np.testing.assert_allclose(np.array(w).T, r.foot_positions(q), atol=1e-14)
        np.testing.assert_allclose(np.array(com).ravel(), r.com(q), atol=1e-14)


@pytest.mark.parametrize("leg_name", ["LF", "LM", "LR", "RF", "RM", "RR"])
def test_jacobian_matches_geometric_reference_and_finite_differences(leg_name):
    r = robot()
    leg = r.leg(leg_name)
    kin = make_leg_kinematics(r, leg_name)
    rng = np.random.default_rng(2)
    for q in _random_q(rng, 50):
        ql = q[leg.q_slice]
        w, jac, axes = (np.array(v) for v in kin(ql))
        np.testing.assert_allclose(jac, r.leg_jacobian(leg_name, q), atol=1e-13)
        # central differences of the numpy reference foot position
        h = 1e-6
        fd = np.zeros_like(jac)
        for k in range(leg.dof):
            dq = np.zeros(r.n_joints)
            dq[leg.joints[k].index] = h
            li = r.legs.index(leg)
            fd[:, k] = (r.foot_positions(q + dq)[li] - r.foot_positions(q - dq)[li]) / (2 * h)
        np.testing.assert_allclose(jac, fd, atol=1e-9)
        # joint axes in B against the numpy link poses
        poses = r.link_poses(q)
        for k, j in enumerate(leg.joints):
            np.testing.assert_allclose(axes[:, k], poses[j.child][0] @ j.axis, atol=1e-14)


def test_leg_gravity_torque_is_minus_gradient_of_potential():
    """tau_g = -Q_g with Q_g = grad_q sum m_k g . c_k: check against numpy finite differences of the
    potential energy V(q) = -sum m_k g . c_k computed from the description's link poses."""
    r = robot()
    rng = np.random.default_rng(3)
    g_b = np.array([0.3, -0.5, -9.7])
    for q in _random_q(rng, 10):
        for leg in r.legs:
            tg = np.array(leg_chain(r, leg, ca.DM(q[leg.q_slice])).gravity_torque(ca.DM(g_b))).ravel()

            def potential(qq):
                poses = r.link_poses(qq)
                v = 0.0
                for j in leg.joints:
                    rot, pos = poses[j.child]
                    link = r.links[j.child]
                    v -= link.inertial.mass * g_b @ (pos + rot @ link.inertial.com)
                return v

            h = 1e-6
            for k, j in enumerate(leg.joints):
                dq = np.zeros(r.n_joints)
                dq[j.index] = h
                dv = (potential(q + dq) - potential(q - dq)) / (2 * h)
                assert tg[k] == pytest.approx(dv, abs=1e-8)  # tau_g = -Q = +dV/dq


def test_kinematics_functions_are_sx_and_self_contained():
    r = robot()
    f = make_feet(r)
    assert f.is_a("SXFunction")
    assert not f.has_free()
    q = ca.SX.sym("q", 24)
    assert ca.depends_on(f(q)[0], q)


@pytest.mark.parametrize("leg_name", ["LF", "LM", "LR", "RF", "RM", "RR"])
def test_geometric_jacobians_equal_algorithmic_differentiation(leg_name):
    """The step's cross-product Jacobians (foot and mass moment) against CasADi's AD of the same chain."""
    from controller.kinematics import leg_function

    r = robot()
    leg = r.leg(leg_name)
    geo, ad = leg_function(r, leg), leg_function(r, leg, ad=True)
    rng = np.random.default_rng(4)
    for q in _random_q(rng, 100):
        ql = q[leg.q_slice]
        for k, (a, b) in enumerate(zip(geo(ql), ad(ql))):
            np.testing.assert_allclose(np.array(a), np.array(b), atol=1e-13, err_msg=f"output {k}")
    assert geo.n_instructions() < ad.n_instructions()


@pytest.mark.parametrize("leg_name", ["LF", "LM", "LR", "RF", "RM", "RR"])
def test_leg_type_kernel_equals_the_legs_own_kinematics(leg_name):
    """controller.legs: the right legs evaluated as mirror images of the left ones (one kernel per leg
    type) give the leg's own chain (kinematics.leg_function), its moment arms (actuator.moment_arms)
    the foot rotation axes (q - q_nom), clipped, and the contact-point Jacobian J + axes x (-r n); and the
    right legs do use the mirror. The packed form (one output vector) unpacks to the same values."""
    from controller.actuator import moment_arms
    from controller.kinematics import leg_function
    from controller.legs import ROLL_ANGLE_MAX, prototype, sense_kernel, sense_packed, unpack_sensed

    r = robot()
    leg = r.leg(leg_name)
    proto, sign = prototype(r, leg)
    assert (proto.name, sign) == (("L" + leg_name[1], -1.0) if leg_name[0] == "R" else (leg_name, 1.0))
    kern, own, packed_f = sense_kernel(r, leg, call=True), leg_function(r, leg), sense_packed(r, leg)
    q24 = ca.SX.sym("q", 24)
    arms_f = ca.Function("arms", [q24], [moment_arms(r, q24)])
    rng = np.random.default_rng(5)
    for q in _random_q(rng, 100):
        ql = q[leg.q_slice]
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        got = [np.array(v) for v in kern(ql, sign, normal)]
        for k, ref in enumerate(own(ql)):
            np.testing.assert_allclose(got[k], np.array(ref), rtol=0, atol=1e-15, err_msg=f"output {k}")
        np.testing.assert_allclose(got[5].ravel(), np.array(arms_f(q)).ravel()[leg.q_slice], rtol=1e-15, atol=0)
        rot = np.clip(got[2] @ (ql - r.nominal_q[leg.q_slice]), -ROLL_ANGLE_MAX, ROLL_ANGLE_MAX)
        np.testing.assert_allclose(got[6].ravel(), rot, atol=1e-15)
        jc = got[1] + np.cross(got[2].T, -leg.foot_radius * normal).T  # contact point = centre - r n
        np.testing.assert_allclose(got[7], jc, atol=1e-15)
        packed = unpack_sensed(r, leg, ca.DM(packed_f(ql, sign, normal)))
        for k, name in enumerate(kern.name_out()):
            if name in packed:
                np.testing.assert_array_equal(np.array(packed[name]), got[k], err_msg=f"packed {name}")


@pytest.mark.parametrize("leg_name", ["LF", "LM", "LR", "RF", "RM", "RR"])
def test_leg_actuation_kernel_against_numpy(leg_name):
    """controller.legs.act_kernel: torques -J_c^T f - g_c J_m^T g + w P (PD) + blend J^T f_sw (P the
    null-space projector, numpy pinv, only on redundant legs) and duties from actuator.torque_to_duty."""
    from controller.actuator import make_torque_to_duty
    from controller.legs import NULL_REG, SWING_BLEND_W, act_kernel

    r = robot()
    leg = r.leg(leg_name)
    n = leg.dof
    kern = act_kernel(r, leg, call=True)
    duty_f = make_torque_to_duty(r)
    rng = np.random.default_rng(6)
    f_lo, f_hi, k, d0 = -300.0, 500.0, 8.0, 0.5
    d_0, d_1 = (f_lo + (f_hi - f_lo) / (1 + np.exp(-k * (d - d0))) for d in (0.0, 1.0))
    for _ in range(50):
        jc, jw, jm = (rng.normal(size=(3, n)) for _ in range(3))
        q, qd = r.nominal_q[leg.q_slice] + rng.uniform(-0.2, 0.2, n), rng.normal(size=n)
        q24 = r.nominal_q.copy()
        q24[leg.q_slice] = q
        arms = np.array([j.actuator.moment_arm(q[i]) for i, j in enumerate(leg.joints)])
        foot, target, f_b, g_b = (rng.normal(size=3) for _ in range(4))
        w, gc, kp, kd, skp, skd = rng.uniform(0, 1), 1.0, 3.0, 0.2, 200.0, 5.0
        tau, duty, n_sat = kern(jc, jw, jm, q, qd, arms, foot, jw @ qd, target, w, f_b, g_b, gc, kp, kd, skp, skd,
                                [f_lo, f_hi, d0, d_0, d_1, 1 / k])
        ref = -jc.T @ f_b - gc * jm.T @ g_b
        if n > 3:
            proj = np.eye(n) - jc.T @ np.linalg.solve(jc @ jc.T + NULL_REG * np.eye(3), jc)
            ref += w * proj @ (-kp * (q - r.nominal_q[leg.q_slice]) - kd * qd)
        blend = np.clip(1 - w / SWING_BLEND_W, 0, 1)
        ref += blend * jw.T @ (skp * (target - foot) - skd * jw @ qd)
        np.testing.assert_allclose(np.array(tau).ravel(), ref, rtol=1e-9, atol=1e-9)
        tau24 = np.zeros(24)
        tau24[leg.q_slice] = np.array(tau).ravel()
        d_ref, _ = duty_f(q24, tau24, [f_lo, f_hi, k, d0])
        np.testing.assert_allclose(np.array(duty).ravel(), np.array(d_ref).ravel()[leg.q_slice], rtol=0, atol=1e-14)
        forces = np.array(tau).ravel() / (np.array([j.actuator.n_cylinders for j in leg.joints]) * arms)
        assert float(n_sat) == np.sum((forces > d_1) | (forces < d_0))
