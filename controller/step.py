"""The posture controller's step: docs/controller.md, steps 1-11 (the control law), as one CasADi Function.

``make_posture_step(robot=None, qp_backend=DEFAULT_BACKEND)`` returns ``posture_step(u, p, m) -> (y, m_next)``
with flat vectors in the order of ``interface.INPUTS``, ``interface.PARAMS``, ``interface.MEMORY`` and
``interface.OUTPUTS`` / ``interface.MEMORY``. This module holds the control law as expression-level stages
(:class:`_Stages`: up to the vertical QP, between the QPs, after the horizontal QP); how the stages and the
QP solvers are composed into one Function is the backend's (:mod:`controller.step_backends`: "compact", the
default, "unrolled", "folded" and "qrqp", the last solving the same QPs with CasADi's ``qrqp`` for
comparison and benchmarking).

Sign convention: f_l is the force leg l applies on the body (equal to the ground reaction on the foot,
massless leg), in N orientation; joint torques tau (generalized forces of the actuators on the child
links) that hold a static foot force are tau_l = -J_l^T C_BN f_l (virtual work: tau . dq = -f_B . J dq).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import interface as itf
from . import numerics as num
from . import sanitize
from .actuator import curve_range, force_limit, neutral_duty
from .description import RobotDescription, load_robot
from .distribution import (
    HORIZONTAL_DIRECTIONS, cop_from_wrench, friction_box, friction_slack, horizontal_qp_data, leg_forces,
    load_bounds, select_vertical, solve_vertical, vertical_hard_qp_data, vertical_qp_data, vertical_start, wrench_of,
)
from .gait import gait_stage
from .kinematics import LegChain, robot_com
from .legs import act_kernel, cstar_kernel, prototype, sense_kernel
from .pose import ground_normal_in_body, nominal_footprint, pose_estimate, rot_z
from .qp import spd_solve
from .sanitize import finite as _finite
from .step_backends import DEFAULT_BACKEND, QP_BACKENDS, make_step  # noqa: F401 (the backends' names, re-exported)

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


def _turn(v, cy, sy):
    """The columns of ``v`` (2 x k or 3 x k) turned about z by the angle with cosine ``cy`` and sine ``sy``
    (rows 0 and 1; a third row is kept): ``_turn(v, cy, sy)`` is Rz(yaw) v, H -> N, and ``_turn(v, cy, -sy)``
    is Rz(yaw)^T v, N -> H, for the heading frame H (N turned by the yaw)."""
    x, y = cy * v[0, :] - sy * v[1, :], sy * v[0, :] + cy * v[1, :]
    return ca.vertcat(x, y, v[2:, :])


def _wrap(a):
    """a wrapped to [-pi, pi) (exactly a inside; no sine, cosine or atan2)."""
    return a - 2 * np.pi * ca.floor((a + np.pi) / (2 * np.pi))


@dataclass(frozen=True)
class VerticalQpArgs:
    """What the vertical QPs (eq. 17) are built from: the contact points ``pts`` (3 x 6, N orientation, m,
    relative to the body), the target load shares ``n_star`` (6), their bounds ``lo``, ``hi`` (6) and the
    requested COP ``cop_req`` (2, m)."""

    pts: ca.SX
    n_star: ca.SX
    lo: ca.SX
    hi: ca.SX
    cop_req: ca.SX

    def qp_data(self) -> tuple:
        """The soft-COP QP's data (:func:`controller.distribution.vertical_qp_data`)."""
        return vertical_qp_data(self.pts, self.n_star, self.lo, self.hi, self.cop_req)

    def hard_qp_data(self) -> tuple:
        """The hard QP's data, COP as requested (:func:`controller.distribution.vertical_hard_qp_data`)."""
        return vertical_hard_qp_data(self.pts, self.n_star, self.lo, self.hi, self.cop_req)

    def start(self) -> ca.SX:
        """A feasible start of the soft QP (:func:`controller.distribution.vertical_start`)."""
        return vertical_start(self.lo, self.hi, self.pts)

    def solve_unrolled(self) -> tuple:
        """(x_soft, n_hard, hard_ok) by the unrolled solvers (:func:`controller.distribution.solve_vertical`)."""
        return solve_vertical(self.pts, self.n_star, self.lo, self.hi, self.cop_req)


@dataclass(frozen=True)
class StageOut:
    """What a stage hands on: ``ctx``, the named expressions the later stages read (keys: the stages'
    choice; the backends pack them as a whole and name only :attr:`_Stages.KERNEL_KEYS`,
    :attr:`_Stages.INPUT_KEYS` and :attr:`_Stages.FLAG_KEYS`), ``qp``, the data (target, h, lo, hi, A, b)
    of the QP solved after the stage, and, after :meth:`_Stages.to_vertical_qp`, ``vertical``, the
    vertical QPs' arguments."""

    ctx: dict
    qp: tuple
    vertical: VerticalQpArgs | None = None


class _Stages:
    """Expression-level stages of the step (shared by all backends of :mod:`controller.step_backends`):
    :meth:`to_vertical_qp` (steps 1-4 and 9, 11's clock), :meth:`to_horizontal_qp` (steps 5-6) and
    :meth:`to_outputs` (steps 7-11)."""

    #: context keys of the leg kernels' results (contact and foot Jacobians, mass Jacobians, moment arms,
    #: foot centres in B): the compact backend passes them from the kernels' buffers instead of the context
    KERNEL_KEYS = ("jc", "jw", "jm", "arms", "feet_b")
    #: context keys of the stage inputs (memory m, sanitised u and p), in this order
    INPUT_KEYS = ("m", "us", "ps")
    #: context keys of the invalid-input flags (u non-finite or out of range, p invalid), in this order
    FLAG_KEYS = ("u_bad", "p_bad")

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

    def to_vertical_qp(self, u, p, m, sanitized=False, sensed=None, imu_bad=None) -> StageOut:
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
        # the odometry counts a foot one sample after its weight left 0: its anchor followed it up to this sample;
        # the walk's start re-anchors every foot at its estimated world point
        pe = pose_estimate(robot, feet_b, w, M["att_prev"], foot_rot, U["imu_rpy"][:2], w_imu, anchors, odo_prev,
                           plane_prev, ca.fmin(w, w_prev), gs["start"])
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
        # the springs and dampers act along the body's heading axes H (N turned by the estimated yaw): their
        # gains are per body axis (x along the body, roll about it), and roll and pitch are angles about H's
        # axes. F and M are in N (the odometry frame's axes, the frame of the contact points), so the heading
        # frame's parts are turned into N; in N itself a roll spring would act about the world's x axis, which
        # at 90 deg of yaw is the body's pitch axis: no restoring moment, a circulatory one (docs/controller.md)
        cy, sy = pe["odo"][3], pe["odo"][4]  # cos and sin of the estimated yaw
        force_h = scale * (P["Kp"] * _turn(e_pos, cy, -sy) - P["Kd"] * _turn(v_lin - ff * rd_ff[:3], cy, -sy))
        force = (_turn(force_h, cy, sy) + ff * m_online * rdd[:3]
                 + ca.vertcat(xyi_next, weight_force + zi_next))
        # whole-robot COM moment feed-forward: sum p x f must balance the supported weight at the COM
        com_b = robot_com(robot, chains)
        m_ff = ca.cross(ca.mtimes(R, com_b), ca.vertcat(0, 0, m_online * self.g))
        moment_h = P["Kr"] * e_att - P["Cr"] * (_turn(omega, cy, -sy) - ff * rd_ff[3:]) + ai_next
        moment = _turn(moment_h, cy, sy) + P["gravity_comp"] * m_ff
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
                        int_limited=int_limited, force=force_c, moment=moment, fz_low=fz_low, zbar=zbar, cy=cy, sy=sy,
                        cop_req=cop_req, n_star=n_star, lo=lo, hi=hi, wsum=wsum, feet_b=feet_b,
                        foot_target=ca.reshape(gs["target"], 18, 1), gait_limited=gs["limited"],
                        gait_missed=gs["missed"], gait_mem=ca.vertcat(*[gs["mem"][k] for k in GAIT_MEMORY]),
                        odo_mem=ca.vertcat(ca.reshape(pe["anchors"], 12, 1), pe["odo"], pe["plane"]),
                        jc=ca.horzcat(*jc), jw=ca.horzcat(*[ch.jacobian for ch in chains]), foot_vel=foot_vel,
                        jm=ca.horzcat(*[ch.mass_jacobian for ch in chains]),
                        arms=ca.vertcat(*[a for _, a, _, _ in sensed])))  # the kernels share sin(q), cos(q)
        vertical = VerticalQpArgs(pts, n_star, lo, hi, cop_req)
        return StageOut(ctx, vertical.qp_data(), vertical)

    def to_horizontal_qp(self, ctx, x1, x1h, hard_ok=1) -> StageOut:
        """Vertical QP result -> n, COP; horizontal QP data with c* (steps 5-6)."""
        robot = self.robot
        P = _split(ctx["ps"], itf.PARAMS)
        any_stance = ctx["wsum"] > 1e-9
        n, cop, cop_err, clamped = select_vertical(x1, x1h, hard_ok, ctx["pts"], ctx["n_star"], ctx["lo"],
                                                   ctx["hi"], ctx["cop_req"], any_stance)
        # the horizontal directions c are planned in the heading frame H (N turned by the estimated yaw): the
        # friction pyramid is a box in c, not invariant under a turn about the vertical, so in N a robot would
        # plan another distribution for every heading; in H it plans the same one (the vertical QP is
        # invariant and stays in N). The pyramid about the terrain normal the feet give (level ground with the
        # feet alone)
        cy, sy = ctx["cy"], ctx["sy"]
        pts_h = _turn(ctx["pts"], cy, -sy)
        c_mid, c_half = friction_box(P["mu"], _turn(ctx["terrain_normal"], cy, -sy))
        c_lo, c_hi = c_mid - c_half, c_mid + c_half
        f_max = force_limit(P["act_F_lo"], P["act_F_hi"], P["act_k"], P["act_d0"])
        c_bh = ca.mtimes(ctx["R"].T, rot_z(None, (cy, sy)))  # H -> B (Rz(yaw): H -> N)
        cstar = ca.vertcat(*[cstar_kernel(robot, leg, self.calls)(ctx["jc"][:, leg.q_slice], c_bh,
                                                                   ctx["arms"][leg.q_slice], f_max, c_mid, c_half)
                             for leg in robot.legs])
        force_h, moment_h = _turn(ctx["force"], cy, -sy), _turn(ctx["moment"], cy, -sy)
        ctx.update(dict(n=n, cop=cop, cop_err=cop_err, cop_clamped=clamped, c_lo=c_lo, c_hi=c_hi, cstar=cstar,
                        pts_h=pts_h, c_bh=c_bh, force_h=force_h, moment_h=moment_h))
        qp2 = horizontal_qp_data(pts_h, n, ctx["zbar"], cstar, c_lo, c_hi, force_h, moment_h, ctx["force"][2])
        return StageOut(ctx, qp2)

    def to_outputs(self, ctx, x2, parts=False):
        """Forces, torques, duties, status, sample-and-hold (steps 7-11). ``parts``: instead of
        (y, m_next) return what :func:`controller.step_backends._hold` selects them from (the selection
        done by the caller)."""
        robot = self.robot
        U = _split(ctx["us"], itf.INPUTS)
        P = _split(ctx["ps"], itf.PARAMS)
        M = _split(ctx["m"], itf.MEMORY)
        c_h = x2[:HORIZONTAL_DIRECTIONS] * (ctx["wsum"] > 1e-9) + ctx["cstar"] * (ctx["wsum"] <= 1e-9)  # in H
        n = ctx["n"]
        slack = friction_slack(c_h, ctx["c_lo"], ctx["c_hi"])
        fz = ctx["force"][2]
        f = leg_forces(n, c_h, fz)  # in H
        fsum, msum = wrench_of(ctx["pts_h"], f)
        any_stance = ctx["wsum"] > 1e-9
        res_f = ca.norm_2(fsum - ctx["force_h"]) * any_stance
        res_m = ca.norm_2(msum - ctx["moment_h"]) * any_stance
        cy, sy = ctx["cy"], ctx["sy"]
        c = ca.reshape(_turn(ca.reshape(c_h, 2, 6), cy, sy), 12, 1)  # the output's directions in N
        # --- step 8: torques
        R = ctx["R"]
        c_bn = R.T
        c_bh = ctx["c_bh"]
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
                ctx["arms"][leg.q_slice], ctx["feet_b"][:, l], ctx["foot_vel"][:, l], ctx["foot_target"][3 * l:3 * l + 3], w[l],
                ca.mtimes(c_bh, f[:, l]), g_b, P["gravity_comp"], P["null_Kp"], P["null_Kd"], P["swing_Kp"],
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
        # one finiteness test of the sum: a NaN or inf in any output makes it non-finite (as does a sum that
        # overflows, outputs beyond 1e38: held as well), one compare instead of one per output
        y_ok = _finite(ca.sum1(y_new))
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
    tail = tuple(s.name for s in itf.MEMORY[-len(GAIT_MEMORY) - len(ODO_MEMORY):])
    if tail != GAIT_MEMORY + ODO_MEMORY:
        raise ValueError(f"interface.MEMORY must end with {GAIT_MEMORY + ODO_MEMORY} (the order to_outputs "
                         f"writes), has {tail}; fix interface.MEMORY or step.GAIT_MEMORY")
    return make_step(robot, _Stages(robot, calls=qp_backend == "compact"), qp_backend)
