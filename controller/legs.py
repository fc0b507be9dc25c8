"""Per-leg-type kernels of the step: the legs' arithmetic once per leg type instead of once per leg.

Robot III has three leg types (front 5 DOF, middle 4, rear 3), each a left leg and its mirror image in
the body's x-z plane (S = diag(1, -1, 1)): joint origins, link centres of mass and the foot are S times
the left leg's, the joint axes -S times (a rotation axis is an axial vector), masses and actuators equal.
Then every point of the right leg at joint angles q is S times the left leg's point at the same q (the
chain's transforms are S T S), its joint axes in B are -S times the left leg's, and its joint torques
for mirrored forces are equal. A kernel therefore evaluates the left ("prototype") leg and multiplies
the y rows of its points (and the x, z rows of its axes) by the mirror sign ``s`` (+1 left, -1 right):
multiplying by +-1 is exact, so a right leg's values equal its direct evaluation up to the order of
rounding-symmetric operations.

``sense_kernel(robot, leg, call)`` is the kinematics part of the step (eqs. 3-4, moment arms, foot
rotation), ``cstar_kernel(robot, leg, call)`` the leg's c* of the horizontal distribution (eq. 18's
target), ``act_kernel(robot, leg, call)`` the torque part (steps 8 and 10: stance torques, leg-gravity
compensation, null-space PD, swing spring, torque -> duty), each a CasADi Function; with ``call=True``
it is marked ``never_inline``, so an SX stage calling it keeps a call node and the generated C holds its
body once per leg type.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import numerics as num
from .actuator import joint_duty, joint_torque_limit, moment_arm
from .description import Leg, RobotDescription
from .distribution import c_star
from .kinematics import _chain_exprs, _geometric_jacobians
from .qp import spd_solve

#: the mirror image in the body's x-z plane
MIRROR = np.diag([1.0, -1.0, 1.0])
ROLL_ANGLE_MAX = 0.3  # rad: per-axis limit of a foot's rotation used for its rolling anchor (pose estimate)
NULL_REG = 1e-12  # regularisation of the null-space projector
SWING_BLEND_W = 0.2  # 1: the swing spring acts with weight clip(1 - w / SWING_BLEND_W, 0, 1)


def _mirrors(a: Leg, b: Leg) -> bool:
    """True if leg ``b`` is exactly the mirror image of leg ``a`` (see the module docstring)."""
    if a.dof != b.dof or a.foot_radius != b.foot_radius or not np.array_equal(MIRROR @ a.foot_offset, b.foot_offset):
        return False
    for ja, jb in zip(a.joints, b.joints):
        if not (np.array_equal(MIRROR @ ja.origin_xyz, jb.origin_xyz)
                and np.array_equal(MIRROR @ ja.origin_rot @ MIRROR, jb.origin_rot)
                and np.array_equal(-MIRROR @ ja.axis, jb.axis)):
            return False
        for attr in ("a", "b", "phi0", "sign", "n_cylinders"):
            if getattr(ja.actuator, attr) != getattr(jb.actuator, attr):
                return False
    return True


def _links_mirror(robot: RobotDescription, a: Leg, b: Leg) -> bool:
    for ja, jb in zip(a.joints, b.joints):
        la, lb = robot.links[ja.child].inertial, robot.links[jb.child].inertial
        if la.mass != lb.mass or not np.array_equal(MIRROR @ la.com, lb.com):
            return False
    return True


def prototype(robot: RobotDescription, leg: Leg) -> tuple[Leg, float]:
    """(the leg whose kernel evaluates ``leg``, mirror sign): a right leg that mirrors its left
    counterpart exactly (and has its nominal angles) uses the left leg with sign -1; any other leg itself, +1."""
    if leg.side < 0:
        names = [lg.name for lg in robot.legs]
        left_name = "L" + leg.name[1:]
        if left_name in names:
            left = robot.leg(left_name)
            if (_mirrors(left, leg) and _links_mirror(robot, left, leg)
                    and np.array_equal(robot.nominal_q[left.q_slice], robot.nominal_q[leg.q_slice])):
                return left, -1.0
    return leg, 1.0


_CACHE: dict[tuple, ca.Function] = {}


def _type_name(leg: Leg) -> str:
    return {5: "front", 4: "middle", 3: "rear"}.get(leg.dof, f"dof{leg.dof}")


def sense_kernel(robot: RobotDescription, leg: Leg, call: bool = False) -> ca.Function:
    """``sense_<proto>(q_l, s, normal) -> (W, J, axes, mass_moment, mass_jacobian, arms, foot_rot, J_c)``
    for the prototype leg of ``leg`` (:func:`prototype`), mirrored by ``s``: foot centre and Jacobians
    (eqs. 3-4, geometric form), joint axes in B, moment arms of the leg's actuators, the foot rotation
    relative to the nominal stance (axes x angle changes, each component limited to +-ROLL_ANGLE_MAX) and
    the Jacobian of the contact point (foot centre - r n, a point of the tibia) for the ground normal
    ``normal`` in B: J_c = J + axes x (-r n).
    ``call``: never inlined into a calling SX Function (one body in the generated C)."""
    proto, _ = prototype(robot, leg)
    key = ("sense", id(robot), proto.name, call)
    if key not in _CACHE:
        q = ca.SX.sym(f"q_{proto.name}", proto.dof)
        s = ca.SX.sym("s")
        normal = ca.SX.sym("normal", 3)
        foot, axes, mm, origins, moments, masses = _chain_exprs(robot, proto, q, parts=True)
        jac, jm = _geometric_jacobians(foot, axes, origins, moments, masses)
        arms = ca.vertcat(*[moment_arm(j.actuator, q[k]) for k, j in enumerate(proto.joints)])
        pos = ca.vertcat(1, s, 1)  # a point's mirror
        ax = ca.vertcat(s, 1, s)  # an axial vector's mirror (-S for s = -1)
        foot, jac, mm, jm = foot * pos, jac * ca.repmat(pos, 1, proto.dof), mm * pos, jm * ca.repmat(pos, 1, proto.dof)
        axes = axes * ca.repmat(ax, 1, proto.dof)
        rot = ca.mtimes(axes, q - ca.DM(robot.nominal_q[proto.q_slice]))
        rot = ca.fmin(ca.fmax(rot, -ROLL_ANGLE_MAX), ROLL_ANGLE_MAX)
        delta = -proto.foot_radius * normal
        jc = ca.horzcat(*[jac[:, k] + ca.cross(axes[:, k], delta) for k in range(proto.dof)])
        outs = ca.cse([foot, jac, axes, mm, jm, arms, rot, jc])
        opts = {"never_inline": True} if call else {}
        name = f"sense_{_type_name(proto)}_{proto.name}"
        _CACHE[key] = ca.Function(name, [q, s, normal], outs, ["q", "s", "normal"],
                                  ["W", "J", "axes", "mass_moment", "mass_jacobian", "arms", "foot_rot", "J_c"], opts)
    return _CACHE[key]


def act_kernel(robot: RobotDescription, leg: Leg, call: bool = False) -> ca.Function:
    """``act_<proto>(jc, jw, jm, q, qd, arms, foot, foot_v, target, w, f_b, g_b, gravity_comp, null_Kp, null_Kd,
    swing_Kp, swing_Kd, curve) -> (tau, duty, n_saturated)`` of one leg (steps 8 and 10), for every leg
    of the prototype's type (:func:`prototype`; the arithmetic has no mirrored constants):

    tau = -J_c^T f_B - gravity_comp J_m^T g_B (+ on redundant legs the null-space PD
    w P (-null_Kp (q - q_nom) - null_Kd qd), P = I - J_c^T (J_c J_c^T + NULL_REG I)^-1 J_c)
    + blend(w) J^T (swing_Kp (target - W) - swing_Kd W'), with W' = J qd the foot centre's velocity (computed
    once by the caller, the gait uses it too), and the duties of the leg's actuators
    (:func:`controller.actuator.torque_to_duty`) with ``curve`` = (F_lo, F_hi, d0, F(0), F(1), 1/k) and
    the number of saturated actuators. ``jc``, ``jw``, ``jm``: contact-point, foot-centre and
    mass-moment Jacobians (3 x dof), ``f_b``: the leg's force on the body, ``g_b``: gravity, both in B."""
    proto, _ = prototype(robot, leg)
    key = ("act", id(robot), proto.name, call, num.tol("tiny"))
    if key in _CACHE:
        return _CACHE[key]
    n = proto.dof
    jc, jw, jm = (ca.SX.sym(k, 3, n) for k in ("jc", "jw", "jm"))
    q, qd, arms = (ca.SX.sym(k, n) for k in ("q", "qd", "arms"))
    foot, foot_v, target, f_b, g_b = (ca.SX.sym(k, 3) for k in ("foot", "foot_v", "target", "f_b", "g_b"))
    w, gc, null_kp, null_kd, sw_kp, sw_kd = (ca.SX.sym(k) for k in ("w", "gravity_comp", "null_Kp", "null_Kd",
                                                                       "swing_Kp", "swing_Kd"))
    curve = ca.SX.sym("curve", 6)
    f_lo, f_hi, d0, f0, f1, k_inv = (curve[i] for i in range(6))
    tau = -ca.mtimes(jc.T, f_b)
    tau = tau - gc * ca.mtimes(jm.T, g_b)
    if n > 3:  # P v = v - J_c^T (J_c J_c^T + NULL_REG I)^-1 J_c v: one 3x3 solve, not the dof x dof P
        jjt = ca.mtimes(jc, jc.T) + NULL_REG * ca.SX.eye(3)
        pd = -null_kp * (q - ca.DM(robot.nominal_q[proto.q_slice])) - null_kd * qd
        tau = tau + (pd - ca.mtimes(jc.T, spd_solve(jjt, ca.mtimes(jc, pd)))) * w
    # swing: Cartesian virtual spring on the foot centre, faded in only over the last part of the
    # lift-off ramp (w < SWING_BLEND_W) so it does not pull a still loaded foot off the ground
    f_sw = sw_kp * (target - foot) - sw_kd * foot_v
    blend = ca.fmin(ca.fmax(1 - w / SWING_BLEND_W, 0), 1)
    tau = tau + blend * ca.mtimes(jw.T, f_sw)
    duties, sat = [], 0
    for k, j in enumerate(proto.joints):
        d, s, _ = joint_duty(j.actuator.n_cylinders, tau[k], arms[k], f_lo, f_hi, d0, f0, f1, k_inv)
        duties.append(d)
        sat = sat + s
    ins = [jc, jw, jm, q, qd, arms, foot, foot_v, target, w, f_b, g_b, gc, null_kp, null_kd, sw_kp, sw_kd, curve]
    names = ["jc", "jw", "jm", "q", "qd", "arms", "foot", "foot_v", "target", "w", "f_b", "g_b", "gravity_comp", "null_Kp",
             "null_Kd", "swing_Kp", "swing_Kd", "curve"]
    opts = {"never_inline": True} if call else {}
    _CACHE[key] = ca.Function(f"act_{_type_name(proto)}_{proto.name}", ins, ca.cse([tau, ca.vertcat(*duties), sat]),
                              names, ["tau", "duty", "n_saturated"], opts)
    return _CACHE[key]


def cstar_kernel(robot: RobotDescription, leg: Leg, call: bool = False) -> ca.Function:
    """``cstar_<proto>(jc, c_bn, arms, f_max, c_mid, c_half) -> c*`` of one leg:
    :func:`controller.distribution.c_star` with the leg's torque capacities n_cyl f_max |r(q)|
    (:func:`controller.actuator.joint_torque_limit`, at least 1e-3 N m) as the scales; ``f_max`` =
    :func:`controller.actuator.force_limit`, ``c_mid``, ``c_half`` the friction box
    (:func:`controller.distribution.friction_box`)."""
    proto, _ = prototype(robot, leg)
    key = ("cstar", id(robot), proto.name, call)
    if key not in _CACHE:
        n = proto.dof
        jc, c_bn, arms = ca.SX.sym("jc", 3, n), ca.SX.sym("c_bn", 3, 3), ca.SX.sym("arms", n)
        f_max, c_mid, c_half = ca.SX.sym("f_max"), ca.SX.sym("c_mid", 2), ca.SX.sym("c_half", 2)
        tau_lim = ca.vertcat(*[joint_torque_limit(j.actuator.n_cylinders, f_max, arms[k])
                               for k, j in enumerate(proto.joints)])
        cs = c_star([jc], c_bn, [ca.fmax(tau_lim, 1e-3)], c_mid, c_half)
        opts = {"never_inline": True} if call else {}
        _CACHE[key] = ca.Function(f"cstar_{_type_name(proto)}_{proto.name}", [jc, c_bn, arms, f_max, c_mid, c_half],
                                  ca.cse([cs]), ["jc", "c_bn", "arms", "f_max", "c_mid", "c_half"], ["cstar"], opts)
    return _CACHE[key]


#: the parts of a :func:`sense_packed` vector (the joint axes stay inside the kernel)
PACKED = ("W", "J", "J_c", "mass_moment", "mass_jacobian", "arms", "foot_rot")


def sense_packed(robot: RobotDescription, leg: Leg) -> ca.Function:
    """:func:`sense_kernel` (never inlined) with the outputs ``PACKED`` in one vector (column-major;
    :func:`unpack_sensed` splits it): for a composition that keeps each leg's kinematics in one buffer."""
    proto, _ = prototype(robot, leg)
    key = ("sense_packed", id(robot), proto.name)
    if key not in _CACHE:
        kern = sense_kernel(robot, leg)
        q, s, normal = ca.SX.sym("q", proto.dof), ca.SX.sym("s"), ca.SX.sym("normal", 3)
        out = dict(zip(kern.name_out(), kern(q, s, normal)))
        _CACHE[key] = ca.Function(f"{kern.name()}_packed", [q, s, normal], [ca.veccat(*[out[k] for k in PACKED])],
                                  ["q", "s", "normal"], ["sensed"], {"never_inline": True})
    return _CACHE[key]


def unpack_sensed(robot: RobotDescription, leg: Leg, v) -> dict:
    """The ``PACKED`` parts of a :func:`sense_packed` vector, by name (shapes those of
    :func:`sense_kernel`'s outputs)."""
    kern = sense_kernel(robot, leg)
    out, k = {}, 0
    for name in PACKED:
        r, c = kern.size_out(name)
        out[name] = ca.reshape(v[k:k + r * c], r, c)
        k += r * c
    return out
