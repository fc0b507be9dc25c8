"""The posture controller's step: docs/controller.md, steps 1-11, as one CasADi Function.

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
from . import sanitize
from .actuator import curve_range, force_limit, neutral_duty
from .description import RobotDescription, load_robot
from .distribution import (
    COP_FEASIBLE_TOL, HORIZONTAL_ITER, HORIZONTAL_KINDS, HORIZONTAL_NEWTON, RHO_FRICTION, VERTICAL_HARD_KINDS,
    VERTICAL_ITER, VERTICAL_KINDS, cop_from_wrench, friction_box, friction_slack, horizontal_qp_data, leg_forces,
    load_bounds, select_vertical, solve_horizontal, solve_vertical, vertical_hard_qp_data, vertical_qp_data,
    vertical_start, wrench_of,
)
from .gait import gait_stage
from .kinematics import LegChain, robot_com
from .legs import act_kernel, cstar_kernel, prototype, sense_kernel, sense_packed, unpack_sensed
from .pose import ground_normal_in_body, nominal_footprint, pose_estimate
from .qp import make_compact_qp, make_folded_qp, make_qrqp_solver, polish_fixed_set, spd_solve, specialise
from .sanitize import finite as _finite, sanitize_inputs_vec, sanitize_params_vec

S = itf.Status
#: the gait stage's memory signals, in MEMORY order (after att_prev), then the odometry's
GAIT_MEMORY = ("gait_Phi", "walk_state", "leg_state", "swing_clock", "foot_mem", "td_count", "lift_pending",
               "stop_step", "stop_done", "td_missed", "vel_filt", "travel")
ODO_MEMORY = ("anchors", "odo_prev", "plane_prev")
FRICTION_TOL = 1e-4  # 1: friction slack above this sets FRICTION_SLACK
VEL_REG = 1e-6  # regularisation of the body-velocity least squares
FZ_ABS_MIN = 1e-3  # N: Fz is never below this, whatever Fz_min (the distribution divides by Fz)
M_EST_MIN = 1e-3  # kg: below this m_est the springs are not scaled by the online mass
MASS_SCALE = (1.0, 4.0)  # bounds of m_online / m_est in the spring and damper scaling (a supported mass below
#   m_est, e.g. the body partly lifted, never softens the springs below their defaults)
#: "compact" (default): MX composition of common-subexpression-eliminated SX stages around the QP
#: iterations as ``fold`` loops (small C, fast from cache); "unrolled": one straight-line SX Function;
#: "folded": as compact without the CSE of the stages; "qrqp": CasADi qrqp for the QPs (comparison)
QP_BACKENDS = ("compact", "unrolled", "folded", "qrqp")
DEFAULT_BACKEND = "compact"


def _split(vec, signals):
    lay = itf.layout(signals)
    return {k: vec[s] for k, s in lay.items()}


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


def _gait_part(vec, name):
    """The part ``name`` of the gait memory vector (GAIT_MEMORY order)."""
    k = 0
    sizes = {s.name: s.size for s in itf.MEMORY}
    for key in GAIT_MEMORY:
        if key == name:
            return vec[k:k + sizes[key]]
        k += sizes[key]
    raise KeyError(name)


def _gait_outputs(vec):
    """(leg_state, gait_phase) of the gait memory vector."""
    return _gait_part(vec, "leg_state"), _gait_part(vec, "gait_Phi")


def _integral(prev, increment, limit, on):
    """Anti-windup integral: (clip(prev + on * increment, -limit, limit), 1 if the clip acted)."""
    raw = prev + on * increment
    return ca.fmin(ca.fmax(raw, -limit), limit), ca.mmax(ca.fabs(raw) - limit) > 0


def _wrap(a):
    """a wrapped to [-pi, pi) (exactly a inside; no sine, cosine or atan2)."""
    return a - 2 * np.pi * ca.floor((a + np.pi) / (2 * np.pi))


class _Stages:
    """Expression-level stages of the step (shared by both QP backends)."""

    def __init__(self, robot: RobotDescription, calls: bool = False):
        """``calls``: the per-leg-type kernels (:mod:`controller.legs`) stay calls in the SX stages
        (one body each in the C) instead of being inlined."""
        self.robot = robot
        self.g = robot.gravity
        self.calls = calls

    def sense(self, q, normal_b):
        """Per leg: (LegChain, moment arms, foot rotation, contact-point Jacobian for the ground normal
        ``normal_b`` in B) from the leg-type kernels."""
        out = []
        for leg in self.robot.legs:
            _, sign = prototype(self.robot, leg)
            w, j, ax, mm, jm, arms, rot, jc = sense_kernel(self.robot, leg, self.calls)(q[leg.q_slice], sign, normal_b)
            out.append((LegChain(foot=w, jacobian=j, axes=ax, mass_moment=mm, mass_jacobian=jm), arms, rot, jc))
        return out

    def stage_a(self, u, p, m, sanitized=False, sensed=None, imu_bad=None):
        """Up to the vertical QP: sanitising, clock, kinematics, pose, virtual model, COP (steps 1-4).
        ``sanitized``: u and p are already sanitised (the context then has no u_bad, p_bad; ``imu_bad``
        says whether the attitude sensor's inputs were non-finite); ``sensed``: :meth:`sense`'s result if
        computed by the caller."""
        robot = self.robot
        ctx = {}
        if sanitized:
            us, ps = u, p
            imu_bad = 0 if imu_bad is None else imu_bad
        else:
            ps, p_bad = sanitize.sanitize_params(p)
            us, u_bad, imu_bad = sanitize.sanitize_inputs(robot, u)
            ctx.update(p_bad=p_bad, u_bad=u_bad)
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
        # the ground normal in B of the previous attitude (the pose estimate's contact points use it too)
        normal_b = ground_normal_in_body(M["att_prev"][0], M["att_prev"][1])
        sensed = self.sense(q, normal_b) if sensed is None else sensed
        chains = [c for c, _, _, _ in sensed]
        feet_b = ca.horzcat(*[ch.foot for ch in chains])
        # --- gait stage (docs/walking.md): while walking it owns the stance weights and swing targets
        w_prev = ca.if_else(M["started"] < 0.5, U["stance_weight"], M["w_ramp"])
        qd_l = [qd[leg.q_slice] for leg in robot.legs]
        foot_vel = ca.horzcat(*[ca.mtimes(ch.jacobian, v) for ch, v in zip(chains, qd_l)])
        gs = gait_stage(robot, U, P, M, feet_b, foot_vel, w_prev, ts, self.calls)
        # --- step 9: stance weight ramps, touch-down by kinematics (the gait's own contact decision for the
        # legs it owns)
        rate = gs["rate"]
        dw = ca.fmin(ca.fmax(gs["sw"] - w_prev, -rate), rate)
        near = _feet_near_ground(feet_b, w_prev, M["att_prev"], P["touchdown_height"])
        near = ca.if_else(gs["active"], ca.DM.ones(6, 1), near)
        w = w_prev + ca.if_else(dw > 0, dw * near, dw)
        # --- step 2: pose estimate, with the optional attitude sensor (IMU) blended in by attitude_source
        # foot rotations in B relative to the nominal stance (small angles: joint axes x angle changes,
        # limited to legs.ROLL_ANGLE_MAX where the first-order rolling distance r phi stops being meaningful)
        foot_rot = ca.horzcat(*[rot for _, _, rot, _ in sensed])
        src = P["attitude_source"]
        w_imu_req = ca.if_else(src < 0.5, 0, ca.if_else(src < 1.5, 1, P["imu_blend"]))
        imu_invalid = ca.logic_and(w_imu_req > 0, imu_bad)
        w_imu = w_imu_req * ca.logic_not(imu_invalid)  # a failed sensor: the feet alone, flagged
        first = M["started"] < 0.5
        anchors = ca.if_else(first, ca.DM(nominal_footprint(robot)[:, :2].T), ca.reshape(M["anchors"], 2, 6))
        odo_prev = ca.if_else(first, ca.DM([0.0, 0.0, 0.0, 1.0, 0.0]), M["odo_prev"])
        plane_prev = ca.if_else(first, ca.DM([0.0, 0.0, float(nominal_footprint(robot)[:, 2].mean())]),
                                M["plane_prev"])
        # the odometry counts a foot one sample after its weight left 0: its anchor followed it up to this sample
        pe = pose_estimate(robot, feet_b, w, M["att_prev"], foot_rot, U["imu_rpy"][:2], w_imu, anchors, odo_prev,
                           plane_prev, ca.fmin(w, w_prev))
        pose = pe["pose"]
        R = pe["R"]
        pts = pe["p"]
        jc = [j for _, _, _, j in sensed]  # Jacobians of the contact points (foot centre - r n)
        # body velocity (N) from stance legs: v - [p]x w = -R J qd (feet fixed on the ground)
        ata = VEL_REG * ca.SX.eye(6)
        atb = ca.SX.zeros(6, 1)
        for l, leg in enumerate(robot.legs):
            a_l = ca.horzcat(ca.SX.eye(3), -ca.skew(pts[:, l]))
            rhs = -ca.mtimes(R, ca.mtimes(jc[l], qd[leg.q_slice]))
            ata = ata + w[l] * ca.mtimes(a_l.T, a_l)
            atb = atb + w[l] * ca.mtimes(a_l.T, rhs)
        vel = spd_solve(ata, atb)
        v_lin = vel[:3]
        omega = (1 - w_imu) * vel[3:] + w_imu * ca.mtimes(R, U["imu_omega"])  # the gyro measures in B
        # --- step 3: virtual model with prefilter, command feed-forward, height and attitude integrals
        # bumpless start: the prefilter starts at the pose the robot is in (as an offset from the nominal pose,
        # the attitude the one the controller acts on), so a robot that starts away from the command (on a
        # slope with the attitude sensor, after a drop) is led to it along the prefiltered path, not by a step
        # roll and pitch relative to gravity (level) or to the support plane (conform): with the feet alone both
        # are the feet's attitude relative to the plane
        nominal = ca.DM([0, 0, robot.nominal_body_height, 0, 0, 0])
        att_ctl = ca.vertcat(ca.if_else(P["attitude_reference"] > 0.5, pe["att_feet"], pose[3:5]), pose[5])
        here = ca.vertcat(pose[:3] - nominal[:3], att_ctl)
        r_f = ca.if_else(M["started"] < 0.5, here, M["cmd_filt"])
        rd_f = ca.if_else(M["started"] < 0.5, ca.DM.zeros(6, 1), M["cmd_rate"])
        r_next, rd_next = _cmd_prefilter(r_f, rd_f, U["pose_cmd"], P["cmd_omega"], ts)
        # walking: the commanded travel (odometry frame) moves the target; its rate is fed forward
        trv, trv_rate = gs["travel"], gs["travel_rate"]
        target = r_next + nominal + ca.vertcat(trv[0], trv[1], 0, 0, 0, trv[2])
        rd_ff = rd_next + ca.vertcat(trv_rate[0], trv_rate[1], 0, 0, 0, trv_rate[2])
        e_pos = target[:3] - pose[:3]
        e_att = ca.vertcat(*[_wrap(target[3 + i] - att_ctl[i]) for i in range(3)])
        # integrators run only while the prefiltered command is (nearly) at rest: during a commanded motion
        # the tracking lag of the pneumatic legs would wind them up into an overshoot
        resting = ca.logic_and(ca.mmax(ca.fabs(rd_next[:3])) < P["int_gate_rate"][0],
                               ca.mmax(ca.fabs(rd_next[3:])) < P["int_gate_rate"][1])
        zi_next, z_lim = _integral(M["z_int"], P["Ki_z"] * e_pos[2] * ts, P["Fi_z_max"], resting)
        xyi_next, xy_lim = _integral(M["xy_int"], P["Ki_xy"] * e_pos[:2] * ts, P["Fi_xy_max"], resting)
        ai_next, a_lim = _integral(M["att_int"], P["Ki_att"] * e_att * ts, P["Mi_max"], resting)
        int_limited = ca.logic_or(ca.logic_or(z_lim, xy_lim), a_lim)
        # the supported mass, learnt online: the height integral force is the weight the gravity
        # feed-forward m_est g misses (a payload), so m_online = m_est + zi / g; the translational springs and
        # dampers scale with it (the same natural frequency and damping ratio for the supported mass)
        m_online = ca.fmax(P["m_est"] + zi_next / self.g, 0)
        scale = ca.if_else(P["m_est"] > M_EST_MIN, m_online / ca.fmax(P["m_est"], M_EST_MIN), 1)
        scale = ca.fmin(ca.fmax(scale, MASS_SCALE[0]), MASS_SCALE[1])
        weight_force = P["m_est"] * self.g
        # reference rate and acceleration of the prefiltered command (feed-forward, cmd_ff = 1): the
        # dampers act on the velocity error and m_online r'' drives the body along the prefiltered path
        ff = P["cmd_ff"]
        rdd = P["cmd_omega"] ** 2 * (U["pose_cmd"] - r_next) - 2 * P["cmd_omega"] * rd_next
        force = (scale * (P["Kp"] * e_pos - P["Kd"] * (v_lin - ff * rd_ff[:3])) + ff * m_online * rdd[:3]
                 + ca.vertcat(xyi_next, weight_force + zi_next))
        # whole-robot COM moment feed-forward: sum p x f must balance the supported weight at the COM
        com_b = robot_com(robot, chains)
        m_ff = ca.cross(ca.mtimes(R, com_b), ca.vertcat(0, 0, m_online * self.g))
        moment = P["Kr"] * e_att - P["Cr"] * (omega - ff * rd_ff[3:]) + P["gravity_comp"] * m_ff + ai_next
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
        ctx.update(dict(us=us, ps=ps, m=m, new=new, clock_next=clock_next, w=w,
                        pose=pose, R=R, pts=pts, degraded=pe["degraded"], n_stance=pe["n_stance"],
                        v_lin=v_lin, omega=omega, r_next=r_next, rd_next=rd_next, zi_next=zi_next,
                        xyi_next=xyi_next, ai_next=ai_next, m_online=m_online, imu_invalid=imu_invalid,
                        # with the feet alone the support plane defines N: its normal is e_z by construction
                        # (exactly, not up to the rounding of R n_B)
                        terrain_normal=ca.if_else(w_imu > 0, pe["terrain_normal"], ca.DM([0.0, 0.0, 1.0])),
                        att_feet=pe["att_feet"],
                        int_limited=int_limited, force=force_c, moment=moment, fz_low=fz_low, zbar=zbar,
                        cop_req=cop_req, n_star=n_star, lo=lo, hi=hi, wsum=wsum, feet_b=feet_b,
                        foot_target=ca.reshape(gs["target"], 18, 1), gait_limited=gs["limited"],
                        gait_missed=gs["missed"], gait_mem=ca.vertcat(*[gs["mem"][k] for k in GAIT_MEMORY]),
                        odo_mem=ca.vertcat(ca.reshape(pe["anchors"], 12, 1), pe["odo"], pe["plane"]),
                        jc=ca.horzcat(*jc), jw=ca.horzcat(*[ch.jacobian for ch in chains]),
                        jm=ca.horzcat(*[ch.mass_jacobian for ch in chains]),
                        arms=ca.vertcat(*[a for _, a, _, _ in sensed])))  # the kernels share sin(q), cos(q)
        ctx["qp1"] = vertical_qp_data(pts, n_star, lo, hi, cop_req)
        return ctx

    def stage_b(self, ctx, x1, x1h, hard_ok=1):
        """Vertical QP result -> n, COP; horizontal QP data with c* (steps 5-6)."""
        robot = self.robot
        P = _split(ctx["ps"], itf.PARAMS)
        any_stance = ctx["wsum"] > 1e-9
        n, cop, cop_err, clamped = select_vertical(x1, x1h, hard_ok, ctx["pts"], ctx["n_star"], ctx["lo"],
                                                   ctx["hi"], ctx["cop_req"], any_stance)
        # the friction pyramid about the terrain normal the feet give (level ground with the feet alone)
        c_mid, c_half = friction_box(P["mu"], ctx["terrain_normal"])
        c_lo, c_hi = c_mid - c_half, c_mid + c_half
        f_max = force_limit(P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"])
        c_bn = ctx["R"].T
        cstar = ca.vertcat(*[cstar_kernel(robot, leg, self.calls)(ctx["jc"][:, leg.q_slice], c_bn,
                                                                   ctx["arms"][leg.q_slice], f_max, c_mid, c_half)
                             for leg in robot.legs])
        ctx.update(dict(n=n, cop=cop, cop_err=cop_err, cop_clamped=clamped, c_lo=c_lo, c_hi=c_hi, cstar=cstar))
        ctx["qp2"] = horizontal_qp_data(ctx["pts"], n, ctx["zbar"], cstar, c_lo, c_hi, ctx["force"], ctx["moment"],
                                        ctx["force"][2])
        return ctx

    def stage_c(self, ctx, x2, parts=False):
        """Forces, torques, duties, status, sample-and-hold (steps 7-11). ``parts``: instead of
        (y, m_next) return what :func:`_hold` selects them from (the selection done by the caller)."""
        robot = self.robot
        U = _split(ctx["us"], itf.INPUTS)
        P = _split(ctx["ps"], itf.PARAMS)
        M = _split(ctx["m"], itf.MEMORY)
        c = x2[:12] * (ctx["wsum"] > 1e-9) + ctx["cstar"] * (ctx["wsum"] <= 1e-9)
        n = ctx["n"]
        slack = friction_slack(c, ctx["c_lo"], ctx["c_hi"])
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
        g_b = ca.mtimes(c_bn, ca.DM([0, 0, -self.g]))  # gravity in B: leg-gravity torques J_m^T g_B
        w = ctx["w"]
        f0, f1 = curve_range(P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"])
        k_inv = ca.fmin(1 / P["act_k"], 1e30)  # one reciprocal for all joints (kept a product, not 24 divisions)
        curve = ca.vertcat(P["act_F_lo"], P["act_F_hi"], P["act_d0"], f0, f1, k_inv)
        taus, duties, n_sat = [], [], 0
        k = 0
        for l, leg in enumerate(robot.legs):
            cols = slice(k, k + leg.dof)
            k += leg.dof
            tau, duty, sat = act_kernel(robot, leg, self.calls)(
                ctx["jc"][:, cols], ctx["jw"][:, cols], ctx["jm"][:, cols], q[leg.q_slice], qd[leg.q_slice],
                ctx["arms"][leg.q_slice], ctx["feet_b"][:, l], ctx["foot_target"][3 * l:3 * l + 3], w[l],
                ca.mtimes(c_bn, f[:, l]), g_b, P["gravity_comp"], P["null_Kp"], P["null_Kd"], P["swing_Kp"],
                P["swing_Kd"], curve)
            taus.append(tau)
            duties.append(duty)
            n_sat = n_sat + sat
        tau, duty, sat = ca.vertcat(*taus), ca.vertcat(*duties), n_sat > 0
        # --- status
        few = ctx["n_stance"] < 3
        collinear = ctx["degraded"] * (ctx["n_stance"] >= 3)
        bits = (S.FEW_STANCE_LEGS * few + S.COP_CLAMPED * ctx["cop_clamped"]
                + S.FRICTION_SLACK * (slack > FRICTION_TOL) + S.FZ_CLAMPED * ctx["fz_low"]
                + S.COLLINEAR_FEET * collinear + S.ACTUATOR_SATURATED * sat
                + S.PARAM_INVALID * ctx["p_bad"] + S.NEW_SAMPLE + S.INTEGRATOR_LIMITED * ctx["int_limited"]
                + S.WRENCH_RESIDUAL * ca.logic_or(res_f > num.tol("wrench"), res_m > num.tol("wrench"))
                + S.POSE_ESTIMATE_DEGRADED * ctx["degraded"] + S.IMU_INVALID * ctx["imu_invalid"]
                + S.GAIT_LIMITED * ctx["gait_limited"] + S.TOUCHDOWN_MISSED * ctx["gait_missed"])
        y_new = ca.vertcat(duty, tau, n, c, ctx["cop"], ctx["force"], ctx["moment"],
                           ca.reshape(ctx["pts"], 18, 1), ctx["pose"], ctx["cop_err"], slack,
                           ca.vertcat(res_f, res_m), ctx["m_online"], bits, *_gait_outputs(ctx["gait_mem"]),
                           ctx["foot_target"], _gait_part(ctx["gait_mem"], "travel"),
                           _gait_part(ctx["gait_mem"], "walk_state"))
        # --- step 11: sample-and-hold, invalid input, final finiteness guard
        ny = itf.total_size(itf.OUTPUTS)
        lay = itf.layout(itf.OUTPUTS)
        neutral = ca.SX.zeros(ny, 1)
        neutral[lay["duty"]] = ca.repmat(neutral_duty(P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"]), itf.N_JOINTS, 1)
        held = ca.if_else(M["started"] > 0.5, M["y_held"], neutral)
        st = lay["status"].start
        held_status = ca.floor(held[st] / (2 * S.NEW_SAMPLE)) * (2 * S.NEW_SAMPLE) + ca.fmod(held[st], S.NEW_SAMPLE)
        y_ok = ca.mmin(_finite(y_new)) > 0
        compute = ca.logic_and(ctx["new"], ca.logic_not(ctx["u_bad"]))
        use_new = ca.logic_and(compute, y_ok)
        status_held = (held_status + S.INPUT_INVALID * ctx["u_bad"]
                       + S.INPUT_INVALID * ca.logic_and(compute, ca.logic_not(y_ok))
                       + S.PARAM_INVALID * ctx["p_bad"] * (1 - ca.fmod(ca.floor(held_status / S.PARAM_INVALID), 2)))
        m_tail = ca.vertcat(ctx["r_next"], ctx["rd_next"], ctx["zi_next"], ctx["xyi_next"], ctx["ai_next"], w,
                            ctx["att_feet"],  # the held attitude is the feet's (the ground normal in B)
                            ctx["gait_mem"], ctx["odo_mem"])
        if parts:  # y_sel: the output unless the held one is used (the new one, or neutral before a first sample)
            return dict(m_new=ca.vertcat(ctx["clock_next"], 1, y_new, m_tail), status_held=status_held,
                        y_sel=ca.if_else(use_new, y_new, neutral), use_new=use_new,
                        take_sel=ca.logic_or(use_new, M["started"] <= 0.5))
        y = ca.if_else(use_new, y_new, held)
        y[st] = ca.if_else(use_new, bits, status_held)
        m_new = ca.vertcat(ctx["clock_next"], 1, y, m_tail)
        m_hold = ca.vertcat(ctx["clock_next"], ctx["m"][1:])
        m_next = ca.if_else(use_new, m_new, m_hold)
        return y, m_next


def make_posture_step(robot: RobotDescription | None = None, qp_backend: str = DEFAULT_BACKEND,
                      real: str = "double") -> ca.Function:
    """The controller step ``posture_step(u, p, m) -> (y, m_next)`` (docs/controller.md, steps 1-11).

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
    tail = tuple(s.name for s in itf.MEMORY[-len(GAIT_MEMORY) - len(ODO_MEMORY):])
    if tail != GAIT_MEMORY + ODO_MEMORY:
        raise ValueError(f"interface.MEMORY must end with {GAIT_MEMORY + ODO_MEMORY} (the order stage_c writes), "
                         f"has {tail}; fix interface.MEMORY or step.GAIT_MEMORY")
    st = _Stages(robot, calls=qp_backend == "compact")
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


def _selector(n: int) -> ca.Function:
    """``select_n(c, a[n], b[n]) -> c ? a : b`` as a CasADi Switch: only the chosen vector is copied."""
    a, b = ca.MX.sym("a", n), ca.MX.sym("b", n)
    return ca.Function.if_else(f"select_{n}", ca.Function(f"take_a_{n}", [a, b], [a]),
                               ca.Function(f"take_b_{n}", [a, b], [b]))


def _hold(parts: dict, m):
    """Step 11's sample-and-hold in the MX composition from :meth:`_Stages.stage_c`'s ``parts``: the new
    output and memory if ``use_new``, else the held output (or the neutral one before the first sample)
    with its status and the held memory with the advanced clock; whole vectors are selected (CasADi
    Switch) instead of every element (the values of the element-wise ``if_else`` of the SX form). Written
    so that the composition needs no work of its own beyond the two results: the held output and memory
    are read from the step's input m."""
    lay = itf.layout(itf.OUTPUTS)
    mem = itf.layout(itf.MEMORY)
    st = lay["status"].start
    assert mem["clock"] == slice(0, 1), "layout changed"
    y = _selector(parts["y_sel"].shape[0])(parts["take_sel"], parts["y_sel"], m[mem["y_held"]])
    y[st] = ca.if_else(parts["use_new"], parts["y_sel"][st], parts["status_held"])
    m_next = _selector(m.shape[0])(parts["use_new"], parts["m_new"], m)
    m_next[0] = parts["m_new"][0]  # the advanced clock in either case
    return y, m_next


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
        xvh, okv = _qrqp_hard_vertical(hard, xv, ra[7:13])
        rb = fb(ra[0], xv, xvh, okv)
        xh = _qrqp_horizontal(rb[1:7])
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
                            reg=num.tol("qp_reg"), n_newton=HORIZONTAL_NEWTON)
        xh = fh(*rb[1:7], ca.MX.zeros(14, 1))[0]
    y, mn = fc(rb[0], xh)
    return ca.Function("posture_step", [U, Pm, Mm], [y, mn], ["u", "p", "m"], ["y", "m_next"])


def _qrqp_hard_vertical(hard, x_soft, data):
    """qrqp backend: the hard vertical QP (COP as requested, eq. 17) only where it can exist.

    qrqp reports an infeasible problem as a failed solve, and CasADi's generated C returns a failed
    solve as an error of the whole step (R3PC_ERR_EVAL), so the hard problem is solved only when the
    soft solution reached the requested COP (as in ``select_vertical``: within COP_FEASIBLE_TOL);
    otherwise it is skipped (a ``Function.conditional``: no qrqp call) and reported not certified, and
    the step uses the soft solution, exactly as the compact backend does after its KKT certificate fails.
    Returns (n_hard[6], ok)."""
    args = [ca.MX.sym(k, *v.shape) for k, v in zip("thluab", hard)]
    xs = ca.MX.sym("x_soft", 8)
    solve = make_qrqp_solver("vertical_hard", VERTICAL_HARD_KINDS, 3)
    f_solve = ca.Function("vertical_hard_solve", [*args, xs], [solve(*args), ca.MX(1)])
    f_skip = ca.Function("vertical_hard_skip", [*args, xs], [xs[:6], ca.MX(0)])
    cond = ca.Function.conditional("vertical_hard", [f_skip], f_solve)
    reached = ca.norm_2(x_soft[6:8] - data[5][1:3]) < COP_FEASIBLE_TOL
    xvh, ok = cond(reached, *data, x_soft)
    return xvh, ok


def _qrqp_horizontal(data):
    """qrqp backend: the horizontal QP (eq. 18) where its rows can be met, else c = c*.

    With a single loaded leg the rows Fx, Fy, Mz act on that leg's two directions only and cannot all
    hold; qrqp then fails and the generated step would return R3PC_ERR_EVAL (12 % of the benchmark's
    steps). The baseline therefore solves only with two or more loaded legs (n_l > 0, read from row 0 of
    A) and otherwise returns the targets c*, its defined answer in that FEW_STANCE_LEGS mode (the default
    backend returns its regularised least-squares directions there)."""
    args = [ca.MX.sym(k, *v.shape) for k, v in zip("thluab", data)]
    solve = make_qrqp_solver("horizontal", HORIZONTAL_KINDS, 5, rho=RHO_FRICTION)
    f_solve = ca.Function("horizontal_solve", args, [solve(*args)])
    f_skip = ca.Function("horizontal_skip", args, [args[0]])
    cond = ca.Function.conditional("horizontal", [f_skip], f_solve)
    loaded = ca.sum2(data[4][0, 0:12:2] > 1e-9)
    return cond(loaded >= 2, *data)


def _make_compact_step(robot, st, nu, npar, nm):
    """The 'compact' backend: the folded step with each QP specialised to its constant structure
    (:func:`controller.qp.make_compact_qp`: unit weights, structural zeros of A and fixed bounds stay
    constants, so the loop bodies have the unrolled solvers' simplified arithmetic) and each SX stage's
    common subexpressions eliminated. Values equal the unrolled step's to rounding."""
    # sanitising as vector operations of the MX composition (loops over constant tables in the C); the
    # sanitised u and p go to the stages as inputs instead of through the stages' contexts
    # each leg's kinematics by its leg-type kernel in the composition, one buffer per leg that the stages
    # read where they use it (in the SX stages the call results would all be live from the call on)
    # u in two parts (each sanitised by its own MX Function, small enough for the shared work area)
    u_split = itf.layout(itf.INPUTS)["qd"].stop
    assert itf.layout(itf.INPUTS)["q"].stop <= u_split <= itf.layout(itf.INPUTS)["imu_rpy"].start
    u_parts = [ca.SX.sym("u_a", u_split), ca.SX.sym("u_b", nu - u_split)]
    u, p, m = ca.vertcat(*u_parts), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    sense_fn = [sense_packed(robot, leg) for leg in robot.legs]
    sense_in = [ca.SX.sym(f"sensed_{leg.name}", f.nnz_out(0)) for leg, f in zip(robot.legs, sense_fn)]
    sensed = []
    for leg, v in zip(robot.legs, sense_in):
        k = unpack_sensed(robot, leg, v)
        sensed.append((LegChain(foot=k["W"], jacobian=k["J"], axes=None, mass_moment=k["mass_moment"],
                                mass_jacobian=k["mass_jacobian"]), k["arms"], k["foot_rot"], k["J_c"]))
    imu_bad = ca.SX.sym("imu_bad")
    ctx = st.stage_a(u, p, m, sanitized=True, sensed=sensed, imu_bad=imu_bad)
    qp1 = ctx.pop("qp1")
    hard = vertical_hard_qp_data(ctx["pts"], ctx["n_star"], ctx["lo"], ctx["hi"], ctx["cop_req"])
    x0v = vertical_start(ctx["lo"], ctx["hi"], ctx["pts"])
    fv, var1 = make_compact_qp("vertical", "active_set", VERTICAL_KINDS, qp1, VERTICAL_ITER)
    varh, rebuild_h = specialise(hard)
    # the stages pass on only what later stages use (found by dependency): stage_a's context (without the
    # inputs, which the later stages read from the composition), stage_b only what it adds
    kernel_parts = ("jc", "jw", "jm", "arms", "feet_b")  # parts of the kernels' buffers
    inputs = {"m", "us", "ps", *kernel_parts}
    from_kernels = {k: ctx[k] for k in kernel_parts}
    ctx = {k: ca.SX(v) for k, v in ctx.items() if k not in inputs}
    sym_a = {k: ca.SX.sym(k, *v.shape) for k, v in ctx.items()}
    x1, x1h, ok = ca.SX.sym("x1", 8), ca.SX.sym("x1h", 6), ca.SX.sym("ok")
    ctx_b = st.stage_b({**sym_a, **from_kernels, "ps": p}, x1, x1h, ok)
    qp2 = ctx_b.pop("qp2")
    fh, var2 = make_compact_qp("horizontal", "piecewise", HORIZONTAL_KINDS, qp2, HORIZONTAL_ITER, rho=RHO_FRICTION,
                               n_newton=HORIZONTAL_NEWTON)
    new_b = {k: ca.SX(v) for k, v in ctx_b.items() if k not in sym_a and k not in from_kernels and k != "ps"}
    sym_b = {k: ca.SX.sym(k, *v.shape) for k, v in new_b.items()}
    x2 = ca.SX.sym("x2", 14)
    bad = ca.SX.sym("bad", 2)  # u_bad, p_bad
    parts = st.stage_c({**sym_a, **sym_b, **from_kernels, "m": m, "us": u, "ps": p, "u_bad": bad[0],
                        "p_bad": bad[1]}, x2, parts=True)
    keys_c = sorted(parts)
    out_c = ca.veccat(*[parts[k] for k in keys_c])
    keys_b = [k for k in sorted(sym_b) if ca.depends_on(out_c, ca.vec(sym_b[k]))]
    vec_b = ca.veccat(*[new_b[k] for k in keys_b])
    later = ca.veccat(out_c, vec_b, var2)
    keys_a = [k for k in sorted(sym_a) if ca.depends_on(later, ca.vec(sym_a[k]))]
    za = ca.veccat(*[sym_a[k] for k in keys_a])
    zb = ca.veccat(*[sym_b[k] for k in keys_b])
    fa = ca.Function("stage_a", [*u_parts, p, m, imu_bad, *sense_in],
                     ca.cse([ca.veccat(*[ctx[k] for k in keys_a]), var1, varh, x0v]))
    fb = ca.Function("stage_b", [za, p, x1, x1h, ok, *sense_in], ca.cse([vec_b, var2]))
    fc = ca.Function("stage_c", [za, zb, *u_parts, p, m, bad, x2, *sense_in], ca.cse([ca.SX(parts[k]) for k in keys_c]))
    vh = ca.SX.sym("vh", varh.shape[0])
    al, au = ca.SX.sym("al", 8), ca.SX.sym("au", 8)  # the vertical QP's active bounds; the loads' are the first 6
    pol = ca.Function("vertical_polish", [vh, al, au],
                      list(polish_fixed_set(*rebuild_h(vh), al[:6], au[:6], reg=num.tol("qp_reg"))))
    # sanitising as MX Functions of their own: its temporaries then share the work area of the called
    # Functions instead of each taking its own part of the work vector
    U, Pm, Mm = ca.MX.sym("u", nu), ca.MX.sym("p", npar), ca.MX.sym("m", nm)
    never = {"never_inline": True}
    fsu = [ca.Function(f"sanitize_u{k}", [U], list(sanitize_inputs_vec(robot, U, rows)), never)
           for k, rows in enumerate((slice(0, u_split), slice(u_split, nu)))]
    fsp = ca.Function("sanitize_p", [Pm], list(sanitize_params_vec(Pm)), never)
    (us_a, bad_a, _), (us_b, bad_b, imu_bad_mx) = (f(U) for f in fsu)  # the attitude sensor lies in part b
    ps, p_bad = fsp(Pm)
    bad_mx = ca.vertcat(ca.logic_or(bad_a, bad_b), p_bad)
    att = Mm[itf.layout(itf.MEMORY)["att_prev"]]
    normal = ground_normal_in_body(att[0], att[1])
    sense_out = [f(us_a[leg.q_slice], prototype(robot, leg)[1], normal)  # q lies in the first part of u
                 for leg, f in zip(robot.legs, sense_fn)]
    ra = fa(us_a, us_b, ps, Mm, imu_bad_mx, *sense_out)
    xv, at_lo, at_hi = fv(ra[1], ra[3])
    xvh, okv = pol(ra[2], at_lo, at_hi)
    rb = fb(ra[0], ps, xv, xvh, okv, *sense_out)
    xh = fh(rb[1], ca.MX.zeros(14, 1))[0]
    y, mn = _hold(dict(zip(keys_c, fc(ra[0], rb[0], us_a, us_b, ps, Mm, bad_mx, xh, *sense_out))), Mm)
    return ca.Function("posture_step", [U, Pm, Mm], [y, mn], ["u", "p", "m"], ["y", "m_next"])
