"""posture_step end to end: statics (virtual work with the numpy description), sample-and-hold, load
ramps, prefilter, integrator anti-windup, actuator inversion, degraded modes and bad input."""
from __future__ import annotations

import numpy as np
import pytest

from controller import PostureController
from controller import interface as itf
from controller import sanitize
from controller.distribution import CSTAR_MARGIN
from controller.step import MASS_SCALE
from controller.actuator_fit import load_curve, logistic_force
from _controller_support import nominal_inputs, posture_step, robot, running_memory, split

S = itf.Status
LAY_U = itf.layout(itf.INPUTS)
LAY_P = itf.layout(itf.PARAMS)
LAY_M = itf.layout(itf.MEMORY)
ST = itf.layout(itf.OUTPUTS)["status"].start  # the status entry of a flat output vector


def _call(u, p=None, m=None, backend="unrolled"):
    f = posture_step(backend)
    p = itf.defaults(itf.PARAMS) if p is None else p
    m = itf.defaults(itf.MEMORY) if m is None else m
    y, mn = f(u, p, m)
    return split(np.array(y).ravel(), itf.OUTPUTS), np.array(mn).ravel()


def _flags(y):
    return S(int(y["status"][0]))


def test_function_signature_and_backends():
    f = posture_step()
    assert f.name() == "posture_step" and f.is_a("SXFunction") and not f.has_free()
    assert f.name_in() == ["u", "p", "m"] and f.name_out() == ["y", "m_next"]
    sizes = [itf.total_size(s) for s in (itf.INPUTS, itf.PARAMS, itf.MEMORY)]
    assert [f.size1_in(i) for i in range(3)] == sizes
    assert [f.size1_out(i) for i in range(2)] == [itf.total_size(itf.OUTPUTS), sizes[2]]
    from controller.step import make_posture_step

    with pytest.raises(ValueError, match="qp_backend"):
        make_posture_step(robot(), "osqp")


def test_nominal_standing_pose():
    r = robot()
    y, m = _call(nominal_inputs())
    assert _flags(y) == S.NEW_SAMPLE
    np.testing.assert_allclose(y["pose_est"], [0, 0, r.nominal_body_height, 0, 0, 0], atol=1e-6)
    assert y["F"][2] == pytest.approx(itf.defaults(itf.PARAMS)[LAY_P["m_est"]][0] * r.gravity, rel=1e-3)
    assert y["n"].sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(y["n"][:3], y["n"][3:], atol=1e-12)  # left/right symmetric
    c = y["c"].reshape(6, 2)
    np.testing.assert_allclose(c[:3, 0], c[3:, 0], atol=1e-12)
    np.testing.assert_allclose(c[:3, 1], -c[3:, 1], atol=1e-12)
    assert (c[:3, 1] < 0).all()  # min-torque c* pushes the left feet inward (toward -y) ...
    assert (c[3:, 1] > 0).all()  # ... and the right feet toward +y
    # middle legs: the min-torque c* pushes inward hardest, up to its clamp CSTAR_MARGIN mu/sqrt(2)
    # (docs/controller.md, step 6)
    mu = itf.defaults(itf.PARAMS)[LAY_P["mu"]][0]
    assert np.abs(c[1, 1]) == pytest.approx(CSTAR_MARGIN * mu / np.sqrt(2.0), rel=1e-9)
    assert np.all((y["duty"] > 0) & (y["duty"] < 1))
    # COM moment feed-forward: the planned COP lies under the whole-robot centre of mass
    np.testing.assert_allclose(y["cop"], r.com(r.nominal_q)[:2], atol=1e-6)  # Fx ~ Kp * 3e-8 m offset


def test_body_velocity_from_joint_rates():
    """Feet fixed on the ground, body twist (v, w): qd from R J qd = -(v + w x p) per leg; with the
    springs and feed-forwards off, F = -Kd v + m g and M = -Cr w recover the twist (J qd estimate)."""
    r = robot()
    rng = np.random.default_rng(9)
    p = itf.defaults(itf.PARAMS)
    for name in ("Kp", "Kr", "Ki_z", "gravity_comp"):
        p[LAY_P[name]] = 0.0
    kd, cr = p[LAY_P["Kd"]], p[LAY_P["Cr"]]
    from controller.pose import nominal_footprint

    contacts = nominal_footprint(r)
    for _ in range(10):
        v = rng.uniform(-0.1, 0.1, 3)
        w = rng.uniform(-0.5, 0.5, 3)
        u = nominal_inputs()
        qd = np.zeros(24)
        for li, leg in enumerate(r.legs):
            # contact point as a tibia point: J_c = J + axes x (-r e_z) at the level nominal pose
            jac = r.leg_jacobian(leg.name, r.nominal_q)
            poses = r.link_poses(r.nominal_q)
            axes = np.array([poses[j.child][0] @ j.axis for j in leg.joints]).T
            jc = jac + np.cross(axes.T, -leg.foot_radius * np.array([0, 0, 1.0])).T
            rhs = -(v + np.cross(w, contacts[li]))
            qd[leg.q_slice] = np.linalg.lstsq(jc, rhs, rcond=None)[0]
        u[LAY_U["qd"]] = qd
        y, _ = _call(u, p)
        np.testing.assert_allclose(y["F"][:2], -kd[:2] * v[:2], rtol=1e-4, atol=1e-5)  # VEL_REG bias
        np.testing.assert_allclose(y["M"], -cr * w, rtol=1e-4, atol=1e-5)


def test_static_consistency_virtual_work():
    """With gravity compensation, null-space PD and swing springs off, tau = -J_c^T C_BN f_l: for any
    joint motion dq, tau . dq = -f_B . dc with dc the motion of the contact point as a point of the
    tibia, computed here by finite differences of the numpy reference link poses."""
    r = robot()
    rng = np.random.default_rng(7)
    p = itf.defaults(itf.PARAMS)
    p[LAY_P["gravity_comp"]] = 0.0
    p[LAY_P["null_Kp"]] = 0.0
    p[LAY_P["null_Kd"]] = 0.0
    for _ in range(20):
        u = nominal_inputs()
        q = r.nominal_q + rng.uniform(-0.08, 0.08, 24)
        u[LAY_U["q"]] = q
        u[LAY_U["pose_cmd"]] = rng.uniform(-0.02, 0.02, 6)
        y, _ = _call(u, p)
        att = np.zeros(2)  # first call: rolling compensation used the memory's attitude (level)
        n_b = np.array([-np.sin(att[1]), np.sin(att[0]) * np.cos(att[1]), np.cos(att[0]) * np.cos(att[1])])
        roll, pitch, yaw = y["pose_est"][3:]
        rot = _rpy(roll, pitch, yaw)
        fz = y["F"][2]
        for li, leg in enumerate(r.legs):
            f_n = fz * y["n"][li] * np.r_[y["c"][2 * li:2 * li + 2], 1.0]
            f_b = rot.T @ f_n
            tau = y["tau_cmd"][leg.q_slice]
            poses = r.link_poses(q)
            rot_t, _ = poses[leg.foot_parent]
            offset_t = rot_t.T @ (-leg.foot_radius * n_b)  # contact point fixed in the tibia frame

            def contact(qq):
                ps = r.link_poses(qq)
                rt, pt = ps[leg.foot_link]
                return pt + ps[leg.foot_parent][0] @ offset_t

            for _k in range(3):
                dq = np.zeros(24)
                dq[leg.q_slice] = rng.standard_normal(leg.dof) * 1e-6
                dc = (contact(q + dq) - contact(q - dq)) / 2
                assert tau @ dq[leg.q_slice] == pytest.approx(-f_b @ dc, rel=1e-5, abs=1e-12)


def _rpy(roll, pitch, yaw):
    from _controller_support import rpy

    return rpy(roll, pitch, yaw)


def test_sample_and_hold():
    ctl = PostureController(function=posture_step())
    u = nominal_inputs()
    u[LAY_U["dt"]] = 0.001
    ys = [ctl.step_vector(u) for _ in range(11)]
    st = [S(int(y[ST])) for y in ys]
    new = [bool(s & S.NEW_SAMPLE) for s in st]
    assert new == [True, False, False, False, False, True, False, False, False, False, True]
    for k in (1, 2, 3, 4):
        np.testing.assert_array_equal(np.delete(ys[k], ST), np.delete(ys[0], ST))  # held bit for bit
    assert ctl.memory[LAY_M["clock"]][0] == pytest.approx(0.0, abs=1e-12)


def test_lift_off_ramp_and_tripod():
    """Lifting LM: its load share is bounded by the ramped weight, reaching 0 after transition_time."""
    ctl = PostureController(function=posture_step())
    u = nominal_inputs()
    u[LAY_U["dt"]] = 0.005
    ctl.step_vector(u)
    u[LAY_U["stance_weight"]] = [1, 0, 1, 1, 1, 1]
    tt = itf.defaults(itf.PARAMS)[LAY_P["transition_time"]][0]
    steps = int(round(tt / 0.005))
    n_lm = []
    for k in range(steps + 2):
        y = split(ctl.step_vector(u), itf.OUTPUTS)
        w_ramp = ctl.memory[LAY_M["w_ramp"]][1]
        assert w_ramp == pytest.approx(max(0.0, 1 - (k + 1) / steps), abs=1e-9)
        assert y["n"][1] <= w_ramp + 1e-12
        assert y["n"].sum() == pytest.approx(1.0, abs=1e-9)
        n_lm.append(y["n"][1])
    assert n_lm[-1] == 0.0
    assert np.all(np.diff(n_lm) <= 1e-12)


def test_tripod_identities_and_torque_limits():
    r = robot()
    u = nominal_inputs()
    u[LAY_U["stance_weight"]] = [1, 0, 1, 0, 1, 0]  # LF, LR, RM
    y, _ = _call(u)
    f = _flags(y)
    assert not f & (S.FEW_STANCE_LEGS | S.COLLINEAR_FEET | S.POSE_ESTIMATE_DEGRADED | S.INPUT_INVALID)
    assert y["n"][[1, 3, 5]].tolist() == [0.0, 0.0, 0.0]
    p = y["feet"].reshape(6, 3)
    assert p[:, 0] @ y["n"] == pytest.approx(y["cop"][0], abs=1e-12)
    assert p[:, 1] @ y["n"] == pytest.approx(y["cop"][1], abs=1e-12)
    assert y["wrench_residual"].max() < 1e-9
    curve = load_curve()
    fmax = min(abs(logistic_force(0.0, **curve)), abs(logistic_force(1.0, **curve)))
    lim = np.array([j.actuator.n_cylinders * fmax * abs(j.actuator.moment_arm(r.nominal_q[j.index]))
                    for j in r.joints])
    assert np.all(np.abs(y["tau_cmd"]) < lim)
    assert not f & S.ACTUATOR_SATURATED


def test_duty_inverts_the_actuator_curve():
    r = robot()
    u = nominal_inputs()
    y, _ = _call(u)
    curve = load_curve()
    for j in r.joints:
        force = logistic_force(y["duty"][j.index], **curve)
        arm = j.actuator.moment_arm(r.nominal_q[j.index])
        assert force * j.actuator.n_cylinders * arm == pytest.approx(y["tau_cmd"][j.index], abs=1e-9)


def test_actuator_saturation_is_flagged_and_clamped():
    p = itf.defaults(itf.PARAMS)
    p[LAY_P["m_est"]] = 150.0  # asks far more than the cylinders give
    y, _ = _call(nominal_inputs(), p)
    assert _flags(y) & S.ACTUATOR_SATURATED
    assert np.all((y["duty"] >= 0) & (y["duty"] <= 1)) and np.any((y["duty"] == 0) | (y["duty"] == 1))


def test_prefilter_is_critically_damped():
    """The prefiltered command follows the closed form of r'' = w^2 (cmd - r) - 2 w r' from its state after
    the first sample (the bumpless start puts it at the estimated pose, 1e-8 m from the nominal here)."""
    ctl = PostureController(function=posture_step())
    u = nominal_inputs()
    ctl.step_vector(u)
    r0, rd0 = ctl.memory[LAY_M["cmd_filt"]][2], ctl.memory[LAY_M["cmd_rate"]][2]
    assert abs(r0) < 1e-6
    u[LAY_U["dt"]] = 0.005
    u[LAY_U["pose_cmd"]] = [0, 0, 0.03, 0, 0, 0]
    w = itf.defaults(itf.PARAMS)[LAY_P["cmd_omega"]][0]
    e0 = r0 - 0.03
    for k in range(1, 60):
        ctl.step_vector(u)
        t = 0.005 * k
        expect = 0.03 + (e0 + (rd0 + w * e0) * t) * np.exp(-w * t)
        assert ctl.memory[LAY_M["cmd_filt"]][2] == pytest.approx(expect, abs=1e-12)


def test_height_integral_antiwindup():
    ctl = PostureController(function=posture_step())
    u = nominal_inputs()
    u[LAY_U["dt"]] = 0.005
    u[LAY_U["pose_cmd"]] = [0, 0, 0.05, 0, 0, 0]  # held error (the plant does not move here)
    flags = S(0)
    for _ in range(600):  # the integral is frozen while the prefiltered command moves (int_gate_rate), ~1 s
        flags = S(int(ctl.step_vector(u)[ST]))
    fmax = itf.defaults(itf.PARAMS)[LAY_P["Fi_z_max"]][0]
    assert ctl.memory[LAY_M["z_int"]][0] == pytest.approx(fmax)
    assert flags & S.INTEGRATOR_LIMITED


REQUIRED_INPUTS = [s.name for s in itf.INPUTS if s.name not in sanitize.OPTIONAL_INPUTS]


@pytest.mark.parametrize("sig", REQUIRED_INPUTS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_holds_previous_output(sig, bad):
    ctl = PostureController(function=posture_step())
    u = nominal_inputs()
    y0 = ctl.step_vector(u)
    ub = u.copy()
    ub[LAY_U[sig].start] = bad
    y1 = ctl.step_vector(ub)
    assert np.all(np.isfinite(y1))
    assert S(int(y1[ST])) & S.INPUT_INVALID
    np.testing.assert_array_equal(np.delete(y1, ST), np.delete(y0, ST))
    # the first call with bad input: the safe neutral duty (zero mean cylinder force)
    ctl.reset()
    y2 = split(ctl.step_vector(ub), itf.OUTPUTS)
    curve = load_curve()
    np.testing.assert_allclose(logistic_force(y2["duty"], **curve), 0.0, atol=1e-9)
    assert np.all(y2["tau_cmd"] == 0)


@pytest.mark.parametrize("name", [s.name for s in itf.PARAMS])
@pytest.mark.parametrize("bad", [np.nan, 1e12, -1e12])
def test_absurd_parameter_is_clamped_and_flagged(name, bad):
    p = itf.defaults(itf.PARAMS)
    p[LAY_P[name]] = bad
    y, m = _call(nominal_inputs(), p)
    assert np.all(np.isfinite(np.concatenate(list(y.values())))) and np.all(np.isfinite(m))
    assert _flags(y) & S.PARAM_INVALID
    assert np.all((y["duty"] >= 0) & (y["duty"] <= 1))


def test_zero_stance_legs():
    u = nominal_inputs()
    u[LAY_U["stance_weight"]] = 0.0
    y, m = _call(u)
    f = _flags(y)
    assert f & S.FEW_STANCE_LEGS and f & S.POSE_ESTIMATE_DEGRADED
    assert np.all(y["n"] == 0)
    assert np.all(np.isfinite(np.concatenate(list(y.values()))))


def test_two_stance_legs_and_collinear_feet():
    u = nominal_inputs()
    u[LAY_U["stance_weight"]] = [1, 0, 0, 0, 0, 1]
    y, _ = _call(u)
    assert _flags(y) & S.FEW_STANCE_LEGS and np.isfinite(y["duty"]).all()
    assert y["n"].sum() == pytest.approx(1.0, abs=1e-9)
    u[LAY_U["stance_weight"]] = [1, 1, 1, 0, 0, 0]  # all on the left: a line, COP off it
    y, _ = _call(u)
    f = _flags(y)
    assert f & S.COLLINEAR_FEET or f & S.COP_CLAMPED
    assert f & S.COP_CLAMPED and y["cop_error"][0] > 0.05
    assert np.all(np.isfinite(np.concatenate(list(y.values()))))


def test_qrqp_backend_gives_the_same_step():
    rng = np.random.default_rng(8)
    r = robot()
    for k in range(5):
        u = nominal_inputs()
        u[LAY_U["q"]] = r.nominal_q + rng.uniform(-0.05, 0.05, 24)
        if k == 4:
            u[LAY_U["stance_weight"]] = [1, 0, 1, 0, 1, 0]
        ya, ma = _call(u)
        yb, mb = _call(u, backend="qrqp")
        for key in ya:
            np.testing.assert_allclose(ya[key], yb[key], atol=1e-8, err_msg=key)
        np.testing.assert_allclose(ma, mb, atol=1e-8)


def test_qrqp_backend_on_infeasible_cop_requests():
    """A COP request outside the support polygon: the qrqp backend skips the (infeasible) hard QP and
    returns the soft solution, the same as the default step (COP moved to the nearest carriable point)."""
    rng = np.random.default_rng(11)
    for k in range(4):
        u = nominal_inputs()
        u[LAY_U["pose_cmd"]] = [rng.choice([-1, 1]) * 0.6, rng.choice([-1, 1]) * 0.5, 0, 0, 0, 0]
        ya, ma = _call(u)
        assert _flags(ya) & S.COP_CLAMPED and ya["cop_error"][0] > 0.05
        yb, mb = _call(u, backend="qrqp")
        for key in ("n", "cop", "cop_error", "status"):
            np.testing.assert_allclose(ya[key], yb[key], atol=1e-7, err_msg=key)


def _no_ff_params():
    p = itf.defaults(itf.PARAMS)
    for name in ("gravity_comp", "null_Kp", "null_Kd"):
        p[LAY_P[name]] = 0.0
    return p


def test_swing_leg_cartesian_spring():
    """A swing leg (weight 0) gets tau = J^T (K (W_target - W) - D J qd) (numpy Jacobian), no load."""
    r = robot()
    p = _no_ff_params()
    k_sw, d_sw = p[LAY_P["swing_Kp"]][0], p[LAY_P["swing_Kd"]][0]
    u = nominal_inputs()
    u[LAY_U["stance_weight"]] = [1, 0, 1, 1, 1, 1]
    target = r.foot_positions(r.nominal_q).copy()
    target[1] += [0.01, -0.005, 0.03]
    u[LAY_U["swing_target"]] = target.ravel()
    qd = np.zeros(24)
    leg = r.leg("LM")
    qd[leg.q_slice] = [0.1, -0.2, 0.3, 0.05]
    u[LAY_U["qd"]] = qd
    y, _ = _call(u, p)
    jac = r.leg_jacobian("LM", r.nominal_q)
    expect = jac.T @ (k_sw * (target[1] - r.foot_positions(r.nominal_q)[1]) - d_sw * jac @ qd[leg.q_slice])
    np.testing.assert_allclose(y["tau_cmd"][leg.q_slice], expect, atol=1e-12)
    assert y["n"][1] == 0.0


def test_null_space_pd_leaves_the_foot_force_unchanged():
    """The null-space joint PD changes the torques of the redundant legs only by J_c dtau = 0 (no foot
    force change), pulls toward nominal_q, and is zero on the 3-DOF rear legs."""
    r = robot()
    rng = np.random.default_rng(11)
    u = nominal_inputs()
    u[LAY_U["q"]] = r.nominal_q + rng.uniform(-0.1, 0.1, 24)
    p0 = _no_ff_params()
    p1 = p0.copy()
    p1[LAY_P["null_Kp"]] = 5.0
    y0, _ = _call(u, p0)
    y1, _ = _call(u, p1)
    poses = r.link_poses(u[LAY_U["q"]])
    for leg in r.legs:
        dtau = y1["tau_cmd"][leg.q_slice] - y0["tau_cmd"][leg.q_slice]
        jac = r.leg_jacobian(leg.name, u[LAY_U["q"]])
        axes = np.array([poses[j.child][0] @ j.axis for j in leg.joints]).T
        jc = jac + np.cross(axes.T, -leg.foot_radius * np.array([0, 0, 1.0])).T
        if leg.dof == 3:
            np.testing.assert_allclose(dtau, 0.0, atol=1e-9)
        else:
            assert np.linalg.norm(dtau) > 1e-5
            np.testing.assert_allclose(jc @ dtau, 0.0, atol=1e-9)
            dq = u[LAY_U["q"]][leg.q_slice] - r.nominal_q[leg.q_slice]
            assert dtau @ dq < 0  # a restoring (dissipative toward nominal) torque


@pytest.mark.parametrize("backend", ["folded", "compact"])
def test_folded_backend_is_the_same_arithmetic(backend):
    """qp_backend='folded' (QP iterations as fold loops) and 'compact' (also CSE'd stages, the default)
    reproduce the unrolled step to rounding, including degraded modes (three, two and zero stance legs,
    invalid input)."""
    rng = np.random.default_rng(12)
    r = robot()
    cases = []
    for sw in ([1] * 6, [1, 0, 1, 0, 1, 0], [1, 0, 0, 0, 0, 1], [0] * 6):
        u = nominal_inputs()
        u[LAY_U["q"]] = r.nominal_q + rng.uniform(-0.08, 0.08, 24)
        u[LAY_U["qd"]] = rng.uniform(-0.5, 0.5, 24)
        u[LAY_U["pose_cmd"]] = rng.uniform(-0.03, 0.03, 6)
        u[LAY_U["stance_weight"]] = sw
        cases.append(u)
    bad = cases[0].copy()
    bad[LAY_U["qd"].start + 3] = np.nan
    cases.append(bad)
    for u in cases:
        ya, ma = _call(u)
        yb, mb = _call(u, backend=backend)
        for key in ya:
            np.testing.assert_allclose(yb[key], ya[key], rtol=1e-12, atol=1e-12, err_msg=key)
        np.testing.assert_allclose(mb, ma, rtol=1e-12, atol=1e-12)


def test_fz_clamp_and_friction_slack_flags():
    u = nominal_inputs()
    p = itf.defaults(itf.PARAMS)
    p[LAY_P["m_est"]] = 0.0
    u[LAY_U["pose_cmd"]] = [0, 0, -0.1, 0, 0, 0]  # body far above the (lowered) target: Fz < 0
    y, _ = _call(u, p)
    assert _flags(y) & S.FZ_CLAMPED
    assert y["F"][2] == pytest.approx(p[LAY_P["Fz_min"]][0])
    assert y["n"].sum() == pytest.approx(1.0, abs=1e-9) and np.isfinite(y["tau_cmd"]).all()
    p[LAY_P["Fz_min"]] = 0.0  # in range, but the distribution still needs Fz > 0
    y, _ = _call(u, p)
    assert _flags(y) & S.FZ_CLAMPED and not _flags(y) & S.INPUT_INVALID
    assert 0 < y["F"][2] <= 1e-3 and np.isfinite(y["tau_cmd"]).all()
    u = nominal_inputs()
    p = itf.defaults(itf.PARAMS)
    p[LAY_P["mu"]] = 0.05
    u[LAY_U["pose_cmd"]] = [0, 0.05, 0, 0, 0, 0]  # 150 N sideways on 133 N of weight
    y, _ = _call(u, p)
    assert _flags(y) & S.FRICTION_SLACK
    assert y["friction_slack"][0] == pytest.approx(np.abs(y["c"]).max() - 0.05 / np.sqrt(2), abs=1e-12)
    assert y["friction_slack"][0] > 0.1
    # the wrench is still met (the pyramid is the soft part)
    f = (y["F"][2] * y["n"][:, None] * np.column_stack([y["c"].reshape(6, 2), np.ones(6)])).sum(0)
    np.testing.assert_allclose(f, y["F"], atol=1e-9)


def status_of(y, sel):
    lay = itf.layout(itf.OUTPUTS)
    return [S(int(v)) for v in y[lay["status"]][0][sel][:5]]


def test_fuzz_outputs_always_finite_and_bounded():
    """2000 random calls: joint angles anywhere in (and beyond) their limits, random rates, fractional
    stance weights, random commands, parameters anywhere in [min, max] of the interface (some beyond),
    random memory: every output and the next memory are finite, duty in [0, 1], sum n in {0, 1}."""
    r = robot()
    rng = np.random.default_rng(13)
    n = 2000
    f = posture_step().map(n)
    u = np.repeat(nominal_inputs()[:, None], n, axis=1)
    u[LAY_U["q"]] = rng.uniform(r.lower - 0.3, r.upper + 0.3, (n, 24)).T
    u[LAY_U["qd"]] = rng.uniform(-20, 20, (24, n))
    u[LAY_U["stance_weight"]] = np.where(rng.uniform(size=(6, n)) < 0.3, 0.0, rng.uniform(0, 1.2, (6, n)))
    u[LAY_U["pose_cmd"]] = rng.uniform(-0.2, 0.2, (6, n))
    u[LAY_U["swing_target"]] += rng.uniform(-0.1, 0.1, (18, n))
    u[LAY_U["dt"]] = rng.uniform(0, 0.02, n)
    p = np.zeros((itf.total_size(itf.PARAMS), n))
    for s in itf.PARAMS:
        lo, hi = s.min, s.max
        span = hi - lo
        p[LAY_P[s.name]] = rng.uniform(lo - 0.05 * span, hi + 0.05 * span, (s.size, n))
    m = np.repeat(itf.defaults(itf.MEMORY)[:, None], n, axis=1)
    m[LAY_M["started"]] = rng.uniform(size=n) < 0.5
    m[LAY_M["z_int"]] = rng.uniform(-300, 300, n)
    m[LAY_M["att_prev"]] = rng.uniform(-0.5, 0.5, (2, n))
    y, mn = (np.array(v) for v in f(u, p, m))
    assert np.isfinite(y).all() and np.isfinite(mn).all()
    lay = itf.layout(itf.OUTPUTS)
    duty = y[lay["duty"]]
    assert (duty >= 0).all() and (duty <= 1).all()
    nsum = y[lay["n"]].sum(0)
    bad = ~((np.abs(nsum - 1) < 1e-6) | (np.abs(nsum) < 1e-12))
    assert not bad.any(), (nsum[bad][:5], status_of(y, bad))
    status = y[lay["status"]][0]
    assert np.all(status == np.round(status)) and status.max() < 2 ** len(list(S))


def test_truly_collinear_stance_feet():
    """LF, LM, LR feet placed on one line (joint angles solved with scipy on the numpy kinematics):
    COLLINEAR_FEET and POSE_ESTIMATE_DEGRADED, the COP moved onto what the line allows, finite outputs."""
    from scipy.optimize import least_squares

    r = robot()
    q = r.nominal_q.copy()
    line_y, line_z = r.foot_positions(q)[2][1:]
    for li, x in ((0, 0.17), (1, 0.0)):
        leg = r.legs[li]

        def miss(ql, leg=leg, li=li, x=x):
            qq = q.copy()
            qq[leg.q_slice] = ql
            return r.foot_positions(qq)[li] - [x, line_y, line_z]

        sol = least_squares(miss, q[leg.q_slice], bounds=([j.lower for j in leg.joints], [j.upper for j in leg.joints]),
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        q[leg.q_slice] = sol.x
    feet = r.foot_positions(q)
    assert np.abs(feet[:3, 1] - line_y).max() < 1e-9 and np.abs(feet[:3, 2] - line_z).max() < 1e-9
    u = nominal_inputs()
    u[LAY_U["q"]] = q
    u[LAY_U["stance_weight"]] = [1, 1, 1, 0, 0, 0]
    y, _ = _call(u)
    f = _flags(y)
    assert f & S.COLLINEAR_FEET and f & S.POSE_ESTIMATE_DEGRADED and f & S.COP_CLAMPED
    assert not f & S.FEW_STANCE_LEGS
    assert np.all(np.isfinite(np.concatenate(list(y.values()))))
    assert y["n"].sum() == pytest.approx(1.0, abs=1e-9) and np.all(y["n"][3:] == 0)
    p = y["feet"].reshape(6, 3)
    assert p[:3, 1] @ y["n"][:3] == pytest.approx(y["cop"][1], abs=1e-9)  # the COP lies on the line
    assert y["cop_error"][0] > 0.1


@pytest.mark.parametrize("w, blend", [(0.5, 0.0), (0.2, 0.0), (0.1, 0.5), (0.0, 1.0)])
def test_swing_spring_fades_in_at_the_end_of_the_lift_off_ramp(w, blend):
    """The swing spring's share is clip(1 - w / 0.2, 0, 1): a still loaded foot is not pulled up."""
    r = robot()
    p = _no_ff_params()
    k_sw = p[LAY_P["swing_Kp"]][0]
    u = nominal_inputs()
    u[LAY_U["stance_weight"]] = [1, w, 1, 1, 1, 1]
    y0, _ = _call(u, p)
    target = r.foot_positions(r.nominal_q).copy()
    target[1] += [0.0, 0.0, 0.02]
    u[LAY_U["swing_target"]] = target.ravel()
    y1, _ = _call(u, p)
    leg = r.leg("LM")
    jac = r.leg_jacobian("LM", r.nominal_q)
    np.testing.assert_allclose(y1["tau_cmd"][leg.q_slice] - y0["tau_cmd"][leg.q_slice],
                               blend * jac.T @ (k_sw * np.array([0.0, 0.0, 0.02])), atol=1e-12)


def _prefilter_closed_form(step: float, w: float, t: float) -> tuple[float, float, float]:
    """Critically damped prefilter response to a step of height ``step`` at t = 0: (r, r', r'')."""
    e = np.exp(-w * t)
    return step * (1 - (1 + w * t) * e), step * w * w * t * e, step * w * w * (1 - w * t) * e


def test_command_feed_forward_is_damper_on_rate_plus_mass_times_acceleration():
    """cmd_ff = 1 adds s Kd r' + m_online r'' to F (s = m_online / m_est, the springs' mass scaling) and
    Cr r' to M (closed form of the prefilter), nothing else."""
    defaults = itf.defaults(itf.PARAMS)
    w, ts = defaults[LAY_P["cmd_omega"]][0], 0.005
    kd, cr = defaults[LAY_P["Kd"]], defaults[LAY_P["Cr"]]
    m_est = defaults[LAY_P["m_est"]][0]
    cmd = np.array([0.01, -0.02, 0.03, 0.05, -0.04, 0.03])
    u = nominal_inputs()
    u[LAY_U["dt"]] = ts
    u[LAY_U["pose_cmd"]] = cmd
    ctl0 = PostureController(function=posture_step(), params={"cmd_ff": 0.0})
    ctl1 = PostureController(function=posture_step(), params={"cmd_ff": 1.0})
    for ctl in (ctl0, ctl1):
        ctl.memory = running_memory(ts)  # running, at rest at a zero command: the prefilter starts from rest at 0
    for k in range(1, 40):
        y0, y1 = split(ctl0.step_vector(u), itf.OUTPUTS), split(ctl1.step_vector(u), itf.OUTPUTS)
        _, rd, rdd = (np.array(v) for v in zip(*[_prefilter_closed_form(c, w, ts * k) for c in cmd]))
        m_on = y1["m_est_online"][0]
        assert m_on == y0["m_est_online"][0]  # the same height errors: the same integral
        expect_f = np.clip(m_on / m_est, *MASS_SCALE) * kd * rd[:3] + m_on * rdd[:3]
        expect_m = cr * rd[3:]
        assert np.allclose(y1["F"] - y0["F"], expect_f, rtol=1e-9, atol=1e-9), k
        assert np.allclose(y1["M"] - y0["M"], expect_m, rtol=1e-9, atol=1e-9), k


def test_attitude_integral_accumulates_and_is_limited():
    """Ki_att: M gains Ki e ts per sample (held error, nothing moves here) up to Mi_max, then INTEGRATOR_LIMITED."""
    ki = np.array([200.0, 400.0, 300.0])
    ctl = PostureController(function=posture_step(), params={"Ki_att": ki, "cmd_omega": 100.0})
    u = nominal_inputs()
    u[LAY_U["dt"]] = 0.005
    att = np.array([0.02, -0.03, 0.01])
    u[LAY_U["pose_cmd"]] = [0, 0, 0, *att]
    u0 = u.copy()
    u0[LAY_U["pose_cmd"]] = 0.0
    ctl.step_vector(u0)
    for _ in range(60):  # the prefilter (100 rad/s) settles to the command first
        ctl.step_vector(u)
    ai0 = ctl.memory[LAY_M["att_int"]].copy()
    ctl.step_vector(u)
    assert np.allclose(ctl.memory[LAY_M["att_int"]] - ai0, ki * att * 0.005, rtol=1e-4, atol=1e-6)
    flags = S(0)
    for _ in range(4000):
        flags = S(int(ctl.step_vector(u)[ST]))
    mi = itf.defaults(itf.PARAMS)[LAY_P["Mi_max"]]
    assert np.allclose(np.abs(ctl.memory[LAY_M["att_int"]]), mi) and flags & S.INTEGRATOR_LIMITED
    assert np.allclose(np.sign(ctl.memory[LAY_M["att_int"]]), np.sign(att))


def test_xy_integral_accumulates_and_is_limited():
    """Ki_xy: F_x, F_y gain Ki e ts per sample (held error) up to Fi_xy_max, then INTEGRATOR_LIMITED."""
    ki = np.array([2000.0, 3000.0])
    ctl = PostureController(function=posture_step(), params={"Ki_xy": ki, "cmd_omega": 100.0})
    u = nominal_inputs()
    u[LAY_U["dt"]] = 0.005
    u0 = u.copy()
    ctl.step_vector(u0)
    e = np.array([0.01, -0.02])
    u[LAY_U["pose_cmd"]] = [*e, 0, 0, 0, 0]
    for _ in range(60):
        ctl.step_vector(u)
    xi0 = ctl.memory[LAY_M["xy_int"]].copy()
    y0 = split(ctl.step_vector(u), itf.OUTPUTS)
    xi1 = ctl.memory[LAY_M["xy_int"]].copy()
    assert np.allclose(xi1 - xi0, ki * e * 0.005, rtol=1e-4, atol=1e-6)
    flags = S(0)
    for _ in range(4000):
        flags = S(int(ctl.step_vector(u)[ST]))
    fmax = itf.defaults(itf.PARAMS)[LAY_P["Fi_xy_max"]]
    assert np.allclose(ctl.memory[LAY_M["xy_int"]], np.sign(e) * fmax) and flags & S.INTEGRATOR_LIMITED
    # the integral enters F one to one: F_xy = s Kp e + xi with the springs' mass scaling s = m_online / m_est
    # (the pose does not move here; the height integral drifts a little on the estimate's rounding)
    y1 = split(ctl.step_vector(u), itf.OUTPUTS)
    m_est = itf.defaults(itf.PARAMS)[LAY_P["m_est"]][0]
    s0, s1 = (np.clip(y["m_est_online"][0] / m_est, *MASS_SCALE) for y in (y0, y1))
    spring0 = (y0["F"][:2] - xi1) / s0
    spring1 = (y1["F"][:2] - ctl.memory[LAY_M["xy_int"]]) / s1
    assert np.allclose(spring1, spring0, atol=1e-6)


def test_integrators_frozen_while_the_command_moves():
    """int_gate_rate: no integration while the prefiltered rate exceeds the gate, integration once it is below."""
    ctl = PostureController(function=posture_step(), params={"int_gate_rate": [2e-3, 0.02],
                                                             "Ki_att": [300.0, 300.0, 300.0]})
    w = itf.defaults(itf.PARAMS)[LAY_P["cmd_omega"]][0]
    u = nominal_inputs()
    u[LAY_U["dt"]] = 0.005
    u[LAY_U["pose_cmd"]] = [0, 0, 0.03, 0.05, 0, 0]
    u0 = u.copy()
    u0[LAY_U["pose_cmd"]] = 0.0
    ctl.step_vector(u0)
    zi0, ai0 = ctl.memory[LAY_M["z_int"]][0], ctl.memory[LAY_M["att_int"]][0]
    moving = []
    for k in range(1, 200):
        ctl.step_vector(u)
        _, rd_z, _ = _prefilter_closed_form(0.03, w, 0.005 * k)
        _, rd_r, _ = _prefilter_closed_form(0.05, w, 0.005 * k)
        frozen = abs(rd_z) >= 2e-3 or abs(rd_r) >= 0.02
        zi, ai = ctl.memory[LAY_M["z_int"]][0], ctl.memory[LAY_M["att_int"]][0]
        if frozen:
            moving.append(k)
            assert zi == zi0 and ai == ai0, k
    assert len(moving) > 20 and zi > zi0 + 1.0 and ai > ai0 + 0.1  # integrated after the command came to rest


def test_touchdown_waits_for_the_foot_to_reach_the_ground():
    """Touch-down by kinematics: a rising stance weight is held while the foot centre is more than
    touchdown_height above the other stance feet (heights from the numpy reference kinematics), then rises
    at the load-ramp rate."""
    r = robot()
    ts = 0.005
    params = itf.defaults(itf.PARAMS)
    rate = ts / params[LAY_P["transition_time"]][0]
    h_td = params[LAY_P["touchdown_height"]][0]
    leg = r.legs[5]  # RR

    def raised(dq: float) -> tuple[np.ndarray, float]:
        q = r.nominal_q.copy()
        q[leg.q_slice.start + 1] += dq  # femur joint
        feet = r.foot_positions(q)
        return q, float(feet[5, 2] - feet[:5, 2].mean())

    q_up, lift = max((raised(dq) for dq in (0.08, -0.08)), key=lambda ql: ql[1])
    assert lift > 5 * h_td
    ctl = PostureController(function=posture_step())
    u = nominal_inputs()
    u[LAY_U["dt"]] = ts
    u[LAY_U["stance_weight"]] = [1, 1, 1, 1, 1, 0]
    u[LAY_U["q"]] = q_up
    ctl.step_vector(u)
    assert ctl.memory[LAY_M["w_ramp"]][5] == 0.0
    u[LAY_U["stance_weight"]] = 1.0  # touch-down commanded while the foot is still in the air
    for _ in range(20):
        ctl.step_vector(u)
        assert ctl.memory[LAY_M["w_ramp"]][5] == 0.0
    u[LAY_U["q"]] = r.nominal_q  # the foot reaches the ground: the load ramps at its rate
    for k in range(1, 11):
        ctl.step_vector(u)
        assert ctl.memory[LAY_M["w_ramp"]][5] == pytest.approx(k * rate, abs=1e-12)
    # lift-off is never held: the weight falls at the ramp rate whatever the foot height
    u[LAY_U["stance_weight"]] = [1, 1, 1, 1, 1, 0]
    u[LAY_U["q"]] = q_up
    w0 = ctl.memory[LAY_M["w_ramp"]][5]
    ctl.step_vector(u)
    assert ctl.memory[LAY_M["w_ramp"]][5] == pytest.approx(max(w0 - rate, 0.0), abs=1e-12)


@pytest.mark.parametrize("name, value", [("cmd_filt", np.nan), ("cmd_filt", np.inf), ("att_prev", -np.inf),
                                         ("w_ramp", np.nan)])
def test_a_non_finite_computed_output_is_held_with_input_invalid(name, value):
    """Step 11's final guard: memory corrupted with a NaN or an infinity (inputs and parameters are sanitised,
    the memory is not) makes the new sample's outputs non-finite; the step returns the held outputs instead,
    unchanged but for the status, which gains INPUT_INVALID. The guard tests the outputs' sum, which is
    non-finite whenever one output is."""
    f = posture_step("compact")
    u, p, m = nominal_inputs(), itf.defaults(itf.PARAMS), itf.defaults(itf.MEMORY)
    y1, m1 = (np.array(v).ravel() for v in f(u, p, m))
    lay_m, lay_y, lay_u = itf.layout(itf.MEMORY), itf.layout(itf.OUTPUTS), itf.layout(itf.INPUTS)
    u[lay_u["dt"]] = p[itf.layout(itf.PARAMS)["sample_period"]]  # a new sample is due
    m_bad = m1.copy()
    m_bad[lay_m[name].start] = value
    y2 = np.array(f(u, p, m_bad)[0]).ravel()
    st = lay_y["status"].start
    assert int(y2[st]) & itf.Status.INPUT_INVALID
    keep = np.ones(y1.size, dtype=bool)
    keep[st] = False
    np.testing.assert_array_equal(y2[keep], y1[keep])
    # the same memory without the corruption computes a new, finite sample without the flag
    y3 = np.array(f(u, p, m1)[0]).ravel()
    assert np.isfinite(y3).all() and not int(y3[st]) & itf.Status.INPUT_INVALID
