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
rotation) as a CasADi Function; with ``call=True`` it is marked ``never_inline``, so an SX stage calling
it keeps a call node and the generated C holds its body once per leg type.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .actuator import moment_arm
from .description import Leg, RobotDescription
from .kinematics import _chain_exprs, _geometric_jacobians

#: the mirror image in the body's x-z plane
MIRROR = np.diag([1.0, -1.0, 1.0])
ROLL_ANGLE_MAX = 0.3  # rad: per-axis limit of a foot's rotation used for its rolling anchor (pose estimate)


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


_CACHE: dict[tuple[int, str, bool], ca.Function] = {}


def sense_kernel(robot: RobotDescription, leg: Leg, call: bool = False) -> ca.Function:
    """``sense_<proto>(q_l, s) -> (W, J, axes, mass_moment, mass_jacobian, arms, foot_rot)`` for the
    prototype leg of ``leg`` (:func:`prototype`), mirrored by ``s``: foot centre and Jacobians (eqs. 3-4,
    geometric form), joint axes in B, moment arms of the leg's actuators, and the foot rotation relative
    to the nominal stance (axes x angle changes, each component limited to +-ROLL_ANGLE_MAX).
    ``call``: never inlined into a calling SX Function (one body in the generated C)."""
    proto, _ = prototype(robot, leg)
    key = (id(robot), proto.name, call)
    if key not in _CACHE:
        q = ca.SX.sym(f"q_{proto.name}", proto.dof)
        s = ca.SX.sym("s")
        foot, axes, mm, origins, moments, masses = _chain_exprs(robot, proto, q, parts=True)
        jac, jm = _geometric_jacobians(foot, axes, origins, moments, masses)
        arms = ca.vertcat(*[moment_arm(j.actuator, q[k]) for k, j in enumerate(proto.joints)])
        pos = ca.vertcat(1, s, 1)  # a point's mirror
        ax = ca.vertcat(s, 1, s)  # an axial vector's mirror (-S for s = -1)
        foot, jac, mm, jm = foot * pos, jac * ca.repmat(pos, 1, proto.dof), mm * pos, jm * ca.repmat(pos, 1, proto.dof)
        axes = axes * ca.repmat(ax, 1, proto.dof)
        rot = ca.mtimes(axes, q - ca.DM(robot.nominal_q[proto.q_slice]))
        rot = ca.fmin(ca.fmax(rot, -ROLL_ANGLE_MAX), ROLL_ANGLE_MAX)
        outs = ca.cse([foot, jac, axes, mm, jm, arms, rot])
        opts = {"never_inline": True} if call else {}
        name = f"sense_{'front' if proto.dof == 5 else 'middle' if proto.dof == 4 else 'rear'}_{proto.name}"
        _CACHE[key] = ca.Function(name, [q, s], outs, ["q", "s"],
                                  ["W", "J", "axes", "mass_moment", "mass_jacobian", "arms", "foot_rot"], opts)
    return _CACHE[key]
