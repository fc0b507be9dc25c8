"""The posture controller's step: DESIGN.md section 2, steps 1-11, as one CasADi Function.

``make_posture_step(robot=None, qp_backend="unrolled")`` returns ``posture_step(u, p, m) -> (y, m_next)``
with flat vectors in the order of ``interface.INPUTS``, ``interface.PARAMS``, ``interface.MEMORY`` and
``interface.OUTPUTS`` / ``interface.MEMORY``. With the default backend everything is one SX Function
(self-contained generated C, data-independent work); ``qp_backend="qrqp"`` solves the same QPs with
CasADi's ``qrqp`` (MX) for comparison and benchmarking.

Sign convention: f_l is the force leg l applies on the body (equal to the ground reaction on the foot,
massless leg), in N orientation; joint torques tau (generalized forces of the actuators on the child
links) that hold a static foot force are tau_l = -J_l^T C_BN f_l (virtual work: tau . dq = -f_B . J dq).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import interface as itf
from . import numerics as num
from .actuator import moment_arms, neutral_duty, torque_limits, torque_to_duty
from .description import RobotDescription, load_robot
from .distribution import (
    HORIZONTAL_ITER, HORIZONTAL_KINDS, QP_REG, RHO_FRICTION, VERTICAL_HARD_KINDS, VERTICAL_ITER,
    VERTICAL_KINDS, c_star, cop_from_wrench, horizontal_qp_data, leg_forces, load_bounds, select_vertical,
    solve_horizontal, solve_vertical, vertical_hard_qp_data, vertical_qp_data, vertical_start, wrench_of,
)
from .kinematics import leg_chain, robot_com
from .pose import ground_normal_in_body, pose_estimate
from .qp import make_compact_qp, make_folded_qp, make_qrqp_solver, polish_fixed_set, spd_solve, specialise

S = itf.Status
FRICTION_TOL = 1e-4  # 1: friction slack above this sets FRICTION_SLACK
VEL_REG = 1e-6  # regularisation of the body-velocity least squares
NULL_REG = 1e-12  # regularisation of the null-space projector
SWING_BLEND_W = 0.2  # 1: the swing spring acts with weight clip(1 - w / SWING_BLEND_W, 0, 1)
ROLL_ANGLE_MAX = 0.3  # rad: per-axis limit of a foot's rotation used for its rolling anchor (pose estimate)
FZ_ABS_MIN = 1e-3  # N: Fz is never below this, whatever Fz_min (the distribution divides by Fz)
#: "compact" (default): MX composition of common-subexpression-eliminated SX stages around the QP
#: iterations as ``fold`` loops (small C, fast from cache); "unrolled": one straight-line SX Function;
#: "folded": as compact without the CSE of the stages; "qrqp": CasADi qrqp for the QPs (comparison)
QP_BACKENDS = ("compact", "unrolled", "folded", "qrqp")
DEFAULT_BACKEND = "compact"


def _split(vec, signals):
    lay = itf.layout(signals)
    return {k: vec[s] for k, s in lay.items()}


def _finite(x):
    return ca.fabs(x) < ca.inf


def _sanitize_params(p):
    """Non-finite parameters -> default, out-of-range -> clamped; returns (p_safe, invalid)."""
    out = []
    bad = 0
    k = 0
    for s in itf.PARAMS:
        start = s.start_vector()
        for i in range(s.size):
            v = p[k]
            lo = -np.inf if s.min is None else s.min
            hi = np.inf if s.max is None else s.max
            fin = _finite(v)
            vc = ca.fmin(ca.fmax(v, lo), hi)
            bad = bad + ca.logic_or(ca.logic_not(fin), vc != v)
            out.append(ca.if_else(fin, vc, start[i]))
            k += 1
    return ca.vertcat(*out), bad > 0


def _sanitize_inputs(robot, u):
    """Non-finite inputs -> safe values; returns (u_safe, invalid). Ranged inputs are clamped."""
    safe = np.concatenate([robot.nominal_q, np.zeros(24), np.ones(6), np.zeros(6),
                           robot.foot_positions(robot.nominal_q).ravel(), [0.0]])
    out, bad = [], 0
    k = 0
    for s in itf.INPUTS:
        for i in range(s.size):
            v = u[k]
            fin = _finite(v)
            bad = bad + ca.logic_not(fin)
            vs = ca.if_else(fin, v, safe[k])
            if s.min is not None:
                vs = ca.fmin(ca.fmax(vs, s.min), s.max)
            out.append(vs)
            k += 1
    return ca.vertcat(*out), bad > 0


def _cmd_prefilter(r, rd, cmd, omega, ts):
    """Exact discretisation of the critically damped prefilter r'' = w^2 (cmd - r) - 2 w r'."""
    e0 = r - cmd
    ex = ca.exp(-omega * ts)
    a = rd + omega * e0
    e1 = (e0 + a * ts) * ex
    rd1 = (rd - omega * a * ts) * ex
    return cmd + e1, rd1


def _feet_near_ground(feet_b, w_prev, att_prev, h_td):
    """Touch-down by kinematics (beyond the paper): 1 for each foot whose centre is less than ``h_td`` above
    the support plane of the previous stance weights, levelled with the previous roll and pitch; a rising
    stance weight waits for this, so a swing foot is loaded only once it reaches the ground instead of
    being driven into it by its stance force. With no stance weight every foot counts as near."""
    normal_b = ground_normal_in_body(att_prev[0], att_prev[1])
    z_lev = ca.mtimes(normal_b.T, feet_b).T  # 6 x 1: foot-centre heights along the ground normal
    wsum = ca.sum1(w_prev)
    ground = ca.dot(w_prev, z_lev) / ca.fmax(wsum, 1e-9)
    return ca.logic_or(z_lev - ground < h_td, wsum < 1e-9)


def _integral(prev, increment, limit, on):
    """Anti-windup integral: (clip(prev + on * increment, -limit, limit), 1 if the clip acted)."""
    raw = prev + on * increment
    return ca.fmin(ca.fmax(raw, -limit), limit), ca.mmax(ca.fabs(raw) - limit) > 0


def _wrap(a):
    """a wrapped to [-pi, pi) (exactly a inside; no sine, cosine or atan2)."""
    return a - 2 * np.pi * ca.floor((a + np.pi) / (2 * np.pi))


class _Stages:
    """Expression-level stages of the step (shared by both QP backends)."""

    def __init__(self, robot: RobotDescription):
        self.robot = robot
        self.g = robot.gravity

    def stage_a(self, u, p, m):
        """Up to the vertical QP: sanitising, clock, kinematics, pose, virtual model, COP (steps 1-4)."""
        robot = self.robot
        ctx = {}
        ps, p_bad = _sanitize_params(p)
        us, u_bad = _sanitize_inputs(robot, u)
        U = _split(us, itf.INPUTS)
        P = _split(ps, itf.PARAMS)
        M = _split(m, itf.MEMORY)
        ts = P["sample_period"]
        # --- step 11: sample clock
        clock = M["clock"] + U["dt"]
        new = ca.logic_or(clock >= ts - num.tol("clock"), M["started"] < 0.5)
        after = clock - ts
        clock_next = ca.if_else(new, ca.if_else(ca.logic_and(after < ts, after > 0), after, 0), clock)
        # --- step 1: kinematics
        q = U["q"]
        qd = U["qd"]
        chains = [leg_chain(robot, leg, q[leg.q_slice]) for leg in robot.legs]
        feet_b = ca.horzcat(*[ch.foot for ch in chains])
        # --- step 9: stance weight ramps, touch-down by kinematics
        rate = ts / ca.fmax(P["transition_time"], ts)
        w_prev = ca.if_else(M["started"] < 0.5, U["stance_weight"], M["w_ramp"])
        dw = ca.fmin(ca.fmax(U["stance_weight"] - w_prev, -rate), rate)
        near = _feet_near_ground(feet_b, w_prev, M["att_prev"], P["touchdown_height"])
        w = w_prev + ca.if_else(dw > 0, dw * near, dw)
        # --- step 2: pose estimate
        # foot rotations in B relative to the nominal stance (small angles: joint axes x angle changes,
        # limited to ROLL_ANGLE_MAX where the first-order rolling distance r phi stops being meaningful)
        foot_rot = ca.horzcat(*[ca.mtimes(ch.axes, q[leg.q_slice] - ca.DM(robot.nominal_q[leg.q_slice]))
                                for leg, ch in zip(robot.legs, chains)])
        foot_rot = ca.fmin(ca.fmax(foot_rot, -ROLL_ANGLE_MAX), ROLL_ANGLE_MAX)
        pe = pose_estimate(robot, feet_b, w, M["att_prev"], foot_rot)
        pose = pe["pose"]
        R = pe["R"]
        c_bn = R.T
        pts = pe["p"]
        normal_b = pe["normal_prev_b"]  # the ground normal the contact points were computed with
        jc = []
        for leg, ch in zip(robot.legs, chains):
            # Jacobian of the contact point (foot centre - r n) as a point of the tibia: J + axes x (-r n)
            delta = -leg.foot_radius * normal_b
            cols = [ch.jacobian[:, k] + ca.cross(ch.axes[:, k], delta) for k in range(leg.dof)]
            jc.append(ca.horzcat(*cols))
        # body velocity (N) from stance legs: v - [p]x w = -R J qd (feet fixed on the ground)
        ata = VEL_REG * ca.SX.eye(6)
        atb = ca.SX.zeros(6, 1)
        for l, leg in enumerate(robot.legs):
            a_l = ca.horzcat(ca.SX.eye(3), -ca.skew(pts[:, l]))
            rhs = -ca.mtimes(R, ca.mtimes(jc[l], qd[leg.q_slice]))
            ata = ata + w[l] * ca.mtimes(a_l.T, a_l)
            atb = atb + w[l] * ca.mtimes(a_l.T, rhs)
        vel = spd_solve(ata, atb)
        v_lin, omega = vel[:3], vel[3:]
        # --- step 3: virtual model with prefilter, command feed-forward, height and attitude integrals
        r_f = ca.if_else(M["started"] < 0.5, U["pose_cmd"], M["cmd_filt"])
        rd_f = ca.if_else(M["started"] < 0.5, ca.DM.zeros(6, 1), M["cmd_rate"])
        r_next, rd_next = _cmd_prefilter(r_f, rd_f, U["pose_cmd"], P["cmd_omega"], ts)
        target = r_next + ca.DM([0, 0, robot.nominal_body_height, 0, 0, 0])
        e_pos = target[:3] - pose[:3]
        e_att = ca.vertcat(*[_wrap(target[3 + i] - pose[3 + i]) for i in range(3)])
        # integrators run only while the prefiltered command is (nearly) at rest: during a commanded motion
        # the tracking lag of the pneumatic legs would wind them up into an overshoot
        resting = ca.logic_and(ca.mmax(ca.fabs(rd_next[:3])) < P["int_gate_rate"][0],
                               ca.mmax(ca.fabs(rd_next[3:])) < P["int_gate_rate"][1])
        zi_next, z_lim = _integral(M["z_int"], P["Ki_z"] * e_pos[2] * ts, P["Fi_z_max"], resting)
        xyi_next, xy_lim = _integral(M["xy_int"], P["Ki_xy"] * e_pos[:2] * ts, P["Fi_xy_max"], resting)
        ai_next, a_lim = _integral(M["att_int"], P["Ki_att"] * e_att * ts, P["Mi_max"], resting)
        int_limited = ca.logic_or(ca.logic_or(z_lim, xy_lim), a_lim)
        weight_force = P["m_est"] * self.g
        # reference rate and acceleration of the prefiltered command (feed-forward, cmd_ff = 1): the
        # dampers act on the velocity error and m_est r'' drives the body along the prefiltered path
        ff = P["cmd_ff"]
        rdd = P["cmd_omega"] ** 2 * (U["pose_cmd"] - r_next) - 2 * P["cmd_omega"] * rd_next
        force = (P["Kp"] * e_pos - P["Kd"] * (v_lin - ff * rd_next[:3]) + ff * P["m_est"] * rdd[:3]
                 + ca.vertcat(xyi_next, weight_force + zi_next))
        # whole-robot COM moment feed-forward: sum p x f must balance the weight at the COM
        com_b = robot_com(robot, chains)
        m_ff = ca.cross(ca.mtimes(R, com_b), ca.vertcat(0, 0, weight_force))
        moment = P["Kr"] * e_att - P["Cr"] * (omega - ff * rd_next[3:]) + P["gravity_comp"] * m_ff + ai_next
        fz_floor = ca.fmax(P["Fz_min"], FZ_ABS_MIN)
        fz_low = force[2] < fz_floor
        fz = ca.fmax(force[2], fz_floor)
        force_c = ca.vertcat(force[0], force[1], fz)
        # --- step 4: COP
        wsum = ca.sum1(w)
        zbar = ca.sum2(pts[2, :] * w.T) / ca.fmax(wsum, 1e-9)
        cop_req = cop_from_wrench(force_c, moment, zbar)
        # --- step 5 data
        n_star_raw = P["n_star"] * w
        ns_sum = ca.sum1(n_star_raw)
        n_star = ca.if_else(ns_sum > 1e-9, n_star_raw / ns_sum, w / ca.fmax(wsum, 1e-9))
        lo, hi = load_bounds(w, P["n_min"])
        ctx.update(dict(us=us, ps=ps, m=m, p_bad=p_bad, u_bad=u_bad, new=new, clock_next=clock_next, w=w,
                        pose=pose, R=R, pts=pts, degraded=pe["degraded"], n_stance=pe["n_stance"],
                        v_lin=v_lin, omega=omega, r_next=r_next, rd_next=rd_next, zi_next=zi_next,
                        xyi_next=xyi_next, ai_next=ai_next,
                        int_limited=int_limited, force=force_c, moment=moment, fz_low=fz_low, zbar=zbar,
                        cop_req=cop_req, n_star=n_star, lo=lo, hi=hi, wsum=wsum, feet_b=feet_b,
                        jc=ca.horzcat(*jc), jw=ca.horzcat(*[ch.jacobian for ch in chains]),
                        jm=ca.horzcat(*[ch.mass_jacobian for ch in chains]),
                        arms=moment_arms(robot, q)))  # with the kinematics: shares sin(q), cos(q)
        ctx["qp1"] = vertical_qp_data(pts, n_star, lo, hi, cop_req)
        return ctx

    def stage_b(self, ctx, x1, x1h, hard_ok=1):
        """Vertical QP result -> n, COP; horizontal QP data with c* (steps 5-6)."""
        robot = self.robot
        P = _split(ctx["ps"], itf.PARAMS)
        any_stance = ctx["wsum"] > 1e-9
        n, cop, cop_err, clamped = select_vertical(x1, x1h, hard_ok, ctx["pts"], ctx["n_star"], ctx["lo"],
                                                   ctx["hi"], ctx["cop_req"], any_stance)
        cmax = P["mu"] / np.sqrt(2.0)
        arms = ctx["arms"]
        tau_lim = torque_limits(robot, None, P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"], arms=arms)
        jcs, scales = [], []
        k = 0
        for leg in robot.legs:
            jcs.append(ctx["jc"][:, k:k + leg.dof])
            scales.append(ca.fmax(tau_lim[leg.q_slice], 1e-3))
            k += leg.dof
        cstar = c_star(jcs, ctx["R"].T, scales, cmax)
        ctx.update(dict(n=n, cop=cop, cop_err=cop_err, cop_clamped=clamped, cmax=cmax,
                        cstar=cstar, tau_lim=tau_lim))
        ctx["qp2"] = horizontal_qp_data(ctx["pts"], n, ctx["zbar"], cstar, cmax, ctx["force"], ctx["moment"],
                                        ctx["force"][2])
        return ctx

    def stage_c(self, ctx, x2):
        """Forces, torques, duties, status, sample-and-hold (steps 7-11)."""
        robot = self.robot
        U = _split(ctx["us"], itf.INPUTS)
        P = _split(ctx["ps"], itf.PARAMS)
        M = _split(ctx["m"], itf.MEMORY)
        c = x2[:12] * (ctx["wsum"] > 1e-9) + ctx["cstar"] * (ctx["wsum"] <= 1e-9)
        n = ctx["n"]
        slack = ca.fmax(ca.mmax(ca.fabs(c)) - ctx["cmax"], 0)
        fz = ctx["force"][2]
        f = leg_forces(n, c, fz)
        fsum, msum = wrench_of(ctx["pts"], f)
        any_stance = ctx["wsum"] > 1e-9
        res_f = ca.norm_2(fsum - ctx["force"]) * any_stance
        res_m = ca.norm_2(msum - ctx["moment"]) * any_stance
        # --- step 8: torques
        R = ctx["R"]
        c_bn = R.T
        q, qd = U["q"], U["qd"]
        g_b = ca.mtimes(c_bn, ca.DM([0, 0, -self.g]))
        w = ctx["w"]
        taus = []
        k = 0
        for l, leg in enumerate(robot.legs):
            jc = ctx["jc"][:, k:k + leg.dof]
            k += leg.dof
            ql, qdl = q[leg.q_slice], qd[leg.q_slice]
            tau = -ca.mtimes(jc.T, ca.mtimes(c_bn, f[:, l]))
            jw = ctx["jw"][:, k - leg.dof:k]
            tau = tau - P["gravity_comp"] * ca.mtimes(ctx["jm"][:, k - leg.dof:k].T, g_b)
            if leg.dof > 3:
                jjt = ca.mtimes(jc, jc.T) + NULL_REG * ca.SX.eye(3)
                proj = ca.SX.eye(leg.dof) - ca.mtimes(jc.T, ca.horzcat(*[spd_solve(jjt, jc[:, i]) for i in range(leg.dof)]))
                q_nom = ca.DM(robot.nominal_q[leg.q_slice])
                tau = tau + ca.mtimes(proj, -P["null_Kp"] * (ql - q_nom) - P["null_Kd"] * qdl) * w[l]
            # swing: Cartesian virtual spring on the foot centre, faded in only over the last part of the
            # lift-off ramp (w < SWING_BLEND_W) so it does not pull a still loaded foot off the ground
            w_target = U["swing_target"][3 * l:3 * l + 3]
            wdot = ca.mtimes(jw, qdl)
            f_sw = P["swing_Kp"] * (w_target - ctx["feet_b"][:, l]) - P["swing_Kd"] * wdot
            blend = ca.fmin(ca.fmax(1 - w[l] / SWING_BLEND_W, 0), 1)
            tau = tau + blend * ca.mtimes(jw.T, f_sw)
            taus.append(tau)
        tau = ca.vertcat(*taus)
        duty, sat, _ = torque_to_duty(robot, q, tau, P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"],
                                      arms=ctx["arms"])
        # --- status
        few = ctx["n_stance"] < 3
        collinear = ctx["degraded"] * (ctx["n_stance"] >= 3)
        bits = (S.FEW_STANCE_LEGS * few + S.COP_CLAMPED * ctx["cop_clamped"]
                + S.FRICTION_SLACK * (slack > FRICTION_TOL) + S.FZ_CLAMPED * ctx["fz_low"]
                + S.COLLINEAR_FEET * collinear + S.ACTUATOR_SATURATED * sat
                + S.PARAM_INVALID * ctx["p_bad"] + S.NEW_SAMPLE + S.INTEGRATOR_LIMITED * ctx["int_limited"]
                + S.WRENCH_RESIDUAL * ca.logic_or(res_f > num.tol("wrench"), res_m > num.tol("wrench"))
                + S.POSE_ESTIMATE_DEGRADED * ctx["degraded"])
        y_new = ca.vertcat(duty, tau, n, c, ctx["cop"], ctx["force"], ctx["moment"],
                           ca.reshape(ctx["pts"], 18, 1), ctx["pose"], ctx["cop_err"], slack,
                           ca.vertcat(res_f, res_m), bits)
        # --- step 11: sample-and-hold, invalid input, final finiteness guard
        ny = itf.total_size(itf.OUTPUTS)
        lay = itf.layout(itf.OUTPUTS)
        neutral = ca.SX.zeros(ny, 1)
        neutral[lay["duty"]] = ca.repmat(neutral_duty(P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"]), 24, 1)
        held = ca.if_else(M["started"] > 0.5, M["y_held"], neutral)
        st = lay["status"].start
        held_status = ca.floor(held[st] / (2 * S.NEW_SAMPLE)) * (2 * S.NEW_SAMPLE) + ca.fmod(held[st], S.NEW_SAMPLE)
        y_ok = ca.mmin(_finite(y_new)) > 0
        compute = ca.logic_and(ctx["new"], ca.logic_not(ctx["u_bad"]))
        use_new = ca.logic_and(compute, y_ok)
        y = ca.if_else(use_new, y_new, held)
        y_status = ca.if_else(use_new, bits, held_status + S.INPUT_INVALID * ctx["u_bad"]
                              + S.INPUT_INVALID * ca.logic_and(compute, ca.logic_not(y_ok))
                              + S.PARAM_INVALID * ctx["p_bad"] * (1 - ca.fmod(ca.floor(held_status / S.PARAM_INVALID), 2)))
        y[st] = y_status
        m_new = ca.vertcat(ctx["clock_next"], 1, y, ctx["r_next"], ctx["rd_next"], ctx["zi_next"],
                           ctx["xyi_next"], ctx["ai_next"], w, ctx["pose"][3:5])
        m_hold = ca.vertcat(ctx["clock_next"], M["started"], M["y_held"], M["cmd_filt"], M["cmd_rate"],
                            M["z_int"], M["xy_int"], M["att_int"], M["w_ramp"], M["att_prev"])
        m_next = ca.if_else(use_new, m_new, m_hold)
        return y, m_next


def make_posture_step(robot: RobotDescription | None = None, qp_backend: str = DEFAULT_BACKEND,
                      real: str = "double") -> ca.Function:
    """The controller step ``posture_step(u, p, m) -> (y, m_next)`` (DESIGN.md section 2, steps 1-11).

    ``qp_backend``: "compact" (default: the QP iterations as ``fold`` loops over one SX body each, the
    stages before, between and after them SX Functions with common subexpressions eliminated; an MX
    composition whose C calls each body in a loop: small code that runs from cache), "unrolled" (one SX
    Function, fixed-iteration active-set QPs inlined: self-contained straight-line C, the same
    arithmetic), "folded" (compact without the CSE of the stages) or "qrqp" (the same QPs by CasADi
    qpsol 'qrqp').

    ``real``: the precision the Function's C will run in, "double" (host) or "float" (target); it
    selects the rounding-level thresholds of :mod:`controller.numerics` (the Function itself always
    evaluates in double in CasADi).
    """
    with num.precision(real):
        return _make_posture_step(robot, qp_backend)


def _make_posture_step(robot: RobotDescription | None, qp_backend: str) -> ca.Function:
    robot = load_robot() if robot is None else robot
    if qp_backend not in QP_BACKENDS:
        raise ValueError(f"qp_backend must be one of {QP_BACKENDS}, got {qp_backend!r}")
    nu, npar, nm = (itf.total_size(s) for s in (itf.INPUTS, itf.PARAMS, itf.MEMORY))
    st = _Stages(robot)
    names_in, names_out = ["u", "p", "m"], ["y", "m_next"]
    if qp_backend == "unrolled":
        u, p, m = ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
        ctx = st.stage_a(u, p, m)
        x1, x1h, ok = solve_vertical(ctx["pts"], ctx["n_star"], ctx["lo"], ctx["hi"], ctx["cop_req"])
        ctx = st.stage_b(ctx, x1, x1h, ok)
        y, m_next = st.stage_c(ctx, solve_horizontal(ctx["qp2"]))
        y, m_next = ca.cse([y, m_next])  # common subexpressions of the inlined stages (about -10 %)
        return ca.Function("posture_step", [u, p, m], [y, m_next], names_in, names_out)
    return _make_staged_step(robot, st, nu, npar, nm, qp_backend)


def _pack(d):
    keys = sorted(d)
    return keys, ca.densify(ca.vertcat(*[ca.vec(d[k]) for k in keys])), [d[k].shape for k in keys]


def _unpack(keys, shapes, vec):
    out, k = {}, 0
    for key, sh in zip(keys, shapes):
        n = sh[0] * sh[1]
        out[key] = ca.reshape(vec[k:k + n], sh[0], sh[1])
        k += n
    return out


def _make_staged_step(robot, st, nu, npar, nm, backend):
    """MX composition of the SX stages around the QP solvers: ``backend`` 'qrqp' (CasADi qpsol),
    'folded' (the unrolled methods as loops: identical arithmetic, the iteration body generated once) or
    'compact' (as folded, each stage's common subexpressions eliminated: the same values, fewer operations)."""
    if backend == "compact":
        return _make_compact_step(robot, st, nu, npar, nm)
    u, p, m = ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    ctx = st.stage_a(u, p, m)
    qp1 = ctx.pop("qp1")
    hard = vertical_hard_qp_data(ctx["pts"], ctx["n_star"], ctx["lo"], ctx["hi"], ctx["cop_req"])
    x0v = vertical_start(ctx["lo"], ctx["hi"], ctx["pts"])
    ctx = {k: ca.SX(v) for k, v in ctx.items()}
    keys_a, vec_a, shapes_a = _pack(ctx)
    fa = ca.Function("stage_a", [u, p, m], [vec_a, *qp1, *hard, x0v])
    za = ca.SX.sym("za", vec_a.shape[0])
    x1 = ca.SX.sym("x1", 8)
    x1h = ca.SX.sym("x1h", 6)
    ok = ca.SX.sym("ok")
    ctx_b = st.stage_b(_unpack(keys_a, shapes_a, za), x1, x1h, ok)
    qp2 = ctx_b.pop("qp2")
    ctx_b = {k: ca.SX(v) for k, v in ctx_b.items()}
    keys_b, vec_b, shapes_b = _pack(ctx_b)
    fb = ca.Function("stage_b", [za, x1, x1h, ok], [vec_b, *qp2])
    zb = ca.SX.sym("zb", vec_b.shape[0])
    x2 = ca.SX.sym("x2", 14)
    y, m_next = st.stage_c(_unpack(keys_b, shapes_b, zb), x2)
    fc = ca.Function("stage_c", [zb, x2], [y, m_next])
    U, Pm, Mm = ca.MX.sym("u", nu), ca.MX.sym("p", npar), ca.MX.sym("m", nm)
    ra = fa(U, Pm, Mm)
    if backend == "qrqp":
        xv = make_qrqp_solver("vertical", VERTICAL_KINDS, 3)(*ra[1:7])
        xvh = make_qrqp_solver("vertical_hard", VERTICAL_HARD_KINDS, 3)(*ra[7:13])
        okv = ca.MX(1)
        rb = fb(ra[0], xv, xvh, okv)
        xh = make_qrqp_solver("horizontal", HORIZONTAL_KINDS, 5, rho=RHO_FRICTION)(*rb[1:7])
    else:
        fv = make_folded_qp("vertical", "active_set", VERTICAL_KINDS, 3, VERTICAL_ITER, reg=num.tol("qp_reg"))
        xv, at_lo, at_hi = fv(*ra[1:7], ra[13])
        th, hh, lh, uh, ah, bh = (ca.SX.sym(k, *v.shape) for k, v in zip("thluab", hard))
        al, au = ca.SX.sym("al", 6), ca.SX.sym("au", 6)
        pol = ca.Function("vertical_polish", [th, hh, lh, uh, ah, bh, al, au],
                          list(polish_fixed_set(th, hh, lh, uh, ah, bh, al, au, reg=num.tol("qp_reg"))))
        xvh, okv = pol(*ra[7:13], at_lo[:6], at_hi[:6])
        rb = fb(ra[0], xv, xvh, okv)
        fh = make_folded_qp("horizontal", "piecewise", HORIZONTAL_KINDS, 5, HORIZONTAL_ITER, rho=RHO_FRICTION,
                            reg=num.tol("qp_reg"))
        xh = fh(*rb[1:7], ca.MX.zeros(14, 1))[0]
    y, mn = fc(rb[0], xh)
    return ca.Function("posture_step", [U, Pm, Mm], [y, mn], ["u", "p", "m"], ["y", "m_next"])


def _make_compact_step(robot, st, nu, npar, nm):
    """The 'compact' backend: the folded step with each QP specialised to its constant structure
    (:func:`controller.qp.make_compact_qp`: unit weights, structural zeros of A and fixed bounds stay
    constants, so the loop bodies have the unrolled solvers' simplified arithmetic) and each SX stage's
    common subexpressions eliminated. Values equal the unrolled step's to rounding."""
    u, p, m = ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    ctx = st.stage_a(u, p, m)
    qp1 = ctx.pop("qp1")
    hard = vertical_hard_qp_data(ctx["pts"], ctx["n_star"], ctx["lo"], ctx["hi"], ctx["cop_req"])
    x0v = vertical_start(ctx["lo"], ctx["hi"], ctx["pts"])
    fv, var1 = make_compact_qp("vertical", "active_set", VERTICAL_KINDS, qp1, VERTICAL_ITER)
    varh, rebuild_h = specialise(hard)
    # the stages pass on only what later stages use: stage_a's context (without the memory vector, which
    # stage_c reads from the step's input), stage_b only what it adds
    ctx = {k: ca.SX(v) for k, v in ctx.items() if k != "m"}
    keys_a, vec_a, shapes_a = _pack(ctx)
    fa = ca.Function("stage_a", [u, p, m], ca.cse([vec_a, var1, varh, x0v]))
    za = ca.SX.sym("za", vec_a.shape[0])
    x1, x1h, ok = ca.SX.sym("x1", 8), ca.SX.sym("x1h", 6), ca.SX.sym("ok")
    ctx_a = _unpack(keys_a, shapes_a, za)
    ctx_b = st.stage_b(dict(ctx_a), x1, x1h, ok)
    qp2 = ctx_b.pop("qp2")
    fh, var2 = make_compact_qp("horizontal", "piecewise", HORIZONTAL_KINDS, qp2, HORIZONTAL_ITER, rho=RHO_FRICTION)
    new_b = {k: ca.SX(v) for k, v in ctx_b.items() if k not in ctx_a}
    keys_b, vec_b, shapes_b = _pack(new_b)
    fb = ca.Function("stage_b", [za, x1, x1h, ok], ca.cse([vec_b, var2]))
    zb = ca.SX.sym("zb", vec_b.shape[0])
    x2 = ca.SX.sym("x2", 14)
    mc = ca.SX.sym("m", nm)
    y, m_next = st.stage_c({**_unpack(keys_a, shapes_a, za), **_unpack(keys_b, shapes_b, zb), "m": mc}, x2)
    fc = ca.Function("stage_c", [za, zb, mc, x2], ca.cse([y, m_next]))
    vh = ca.SX.sym("vh", varh.shape[0])
    al, au = ca.SX.sym("al", 6), ca.SX.sym("au", 6)
    pol = ca.Function("vertical_polish", [vh, al, au],
                      list(polish_fixed_set(*rebuild_h(vh), al, au, reg=num.tol("qp_reg"))))
    U, Pm, Mm = ca.MX.sym("u", nu), ca.MX.sym("p", npar), ca.MX.sym("m", nm)
    ra = fa(U, Pm, Mm)
    xv, at_lo, at_hi = fv(ra[1], ra[3])
    xvh, okv = pol(ra[2], at_lo[:6], at_hi[:6])
    rb = fb(ra[0], xv, xvh, okv)
    xh = fh(rb[1], ca.MX.zeros(14, 1))[0]
    y, mn = fc(ra[0], rb[0], Mm, xh)
    return ca.Function("posture_step", [U, Pm, Mm], [y, mn], ["u", "p", "m"], ["y", "m_next"])
