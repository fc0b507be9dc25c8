"""Leg kinematics in CasADi (paper eqs. 1-4): foot position W_l(q_l) in B and J_l = dW_l/dq_l.

An independent second implementation of the numpy reference in ``controller/description/model.py``:
here each URDF joint is a 4x4 homogeneous transform built from the joint origin (xyz, rpy) and an
axis-angle rotation written with CasADi SX, the chain is multiplied out symbolically (eq. 3,
W_i = L_i + C_i,i+1 W_i+1), and the Jacobian is obtained by algorithmic differentiation
(``casadi.jacobian``) instead of the geometric cross-product formula the numpy reference uses (eq. 4).

The controller's step uses the geometric form of the same derivatives (eq. 4: J[:, k] = a_k x (W - o_k),
and for the mass moment d(sum_j m_j c_j)/dq_k = a_k x (S_k - M_k o_k) with the suffix sums
S_k = sum_{j>=k} m_j c_j, M_k = sum_{j>=k} m_j over the links the joint k moves), which shares the chain
products instead of differentiating them: about a third of the operations. ``leg_function(..., ad=True)``
keeps the algorithmic-differentiation form; tests check the two against each other.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .description import Leg, RobotDescription


def _rot_axis_angle(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation matrix about a constant unit ``axis`` by symbolic ``angle`` (Rodrigues, SX)."""
    k = ca.DM(axis.reshape(3, 1))
    kx = ca.skew(k)
    return ca.SX.eye(3) + ca.sin(angle) * kx + (1.0 - ca.cos(angle)) * ca.mtimes(kx, kx)


def _homogeneous(rot, pos: np.ndarray) -> ca.SX:
    """4x4 homogeneous transform from a 3x3 rotation and a constant position."""
    top = ca.horzcat(ca.SX(rot), ca.SX(ca.DM(np.asarray(pos, dtype=float).reshape(3, 1))))
    return ca.vertcat(top, ca.horzcat(ca.SX.zeros(1, 3), ca.SX.ones(1, 1)))


@dataclass(frozen=True)
class LegChain:
    """Kinematics of one leg in the body frame B (SX expressions of the leg's joint angles)."""

    foot: ca.SX  # 3 x 1, foot-sphere centre W_l
    jacobian: ca.SX  # 3 x dof, dW_l/dq_l
    axes: ca.SX | None  # 3 x dof, joint axes in B (angular Jacobian); None where not needed
    mass_moment: ca.SX  # 3 x 1, sum_k m_k c_k over the leg's links (c_k: link COM in B)
    mass_jacobian: ca.SX  # 3 x dof, d(mass_moment)/dq

    def gravity_torque(self, g_body) -> ca.SX:
        """Joint torques holding the leg's links against the gravity acceleration g_B (in B):
        Q_g = grad_q sum_k m_k g_B . c_k(q) = (d mass_moment/dq)^T g_B, tau_g = -Q_g."""
        return -ca.mtimes(self.mass_jacobian.T, g_body)


def _chain_exprs(robot: RobotDescription, leg: Leg, q: ca.SX, parts: bool = False):
    t = ca.SX.eye(4)
    axes, origins, moments, masses = [], [], [], []
    mass_moment = ca.SX.zeros(3, 1)
    for k, j in enumerate(leg.joints):
        t_origin = _homogeneous(ca.DM(j.origin_rot), j.origin_xyz)
        t_joint = _homogeneous(_rot_axis_angle(j.axis, q[k]), np.zeros(3))
        t = ca.mtimes(t, t_origin)
        origins.append(t[:3, 3])  # the joint axis passes through the joint frame's origin
        t = ca.mtimes(t, t_joint)
        axes.append(ca.mtimes(t[:3, :3], ca.DM(j.axis.reshape(3, 1))))
        link = robot.links[j.child]
        com_h = ca.mtimes(t, ca.DM(np.r_[link.inertial.com, 1.0].reshape(4, 1)))
        moments.append(link.inertial.mass * com_h[:3])
        masses.append(link.inertial.mass)
        mass_moment = mass_moment + moments[-1]
    foot = ca.mtimes(t, ca.DM(np.r_[leg.foot_offset, 1.0].reshape(4, 1)))[:3]
    if parts:
        return foot, ca.horzcat(*axes), mass_moment, origins, moments, masses
    return foot, ca.horzcat(*axes), mass_moment


def _geometric_jacobians(foot, axes, origins, moments, masses):
    """Eq. (4) in cross-product form: J[:, k] = a_k x (W - o_k); mass-moment Jacobian
    a_k x (S_k - M_k o_k) with S_k, M_k the suffix sums of m_j c_j and m_j (j >= k)."""
    n = len(origins)
    jac, jm = [None] * n, [None] * n
    s_k, m_k = ca.SX.zeros(3, 1), 0.0
    for k in reversed(range(n)):
        s_k = s_k + moments[k]
        m_k = m_k + masses[k]
        a = axes[:, k]
        jac[k] = ca.cross(a, foot - origins[k])
        jm[k] = ca.cross(a, s_k - m_k * origins[k])
    return ca.horzcat(*jac), ca.horzcat(*jm)


_CACHE: dict[tuple[int, str, bool], ca.Function] = {}


def leg_function(robot: RobotDescription, leg: Leg, ad: bool = False) -> ca.Function:
    """SX Function ``leg_<name>(q_l) -> (W, J, axes, mass_moment, mass_jacobian)`` (eqs. 3-4).

    J = dW/dq and the mass-moment Jacobian d(sum_k m_k c_k)/dq (the latter gives the leg-gravity
    torques, :meth:`LegChain.gravity_torque`): geometric (cross-product) form by default, by
    algorithmic differentiation with ``ad=True``."""
    key = (id(robot), leg.name, ad)
    if key not in _CACHE:
        q = ca.SX.sym(f"q_{leg.name}", leg.dof)
        foot, axes, mm, origins, moments, masses = _chain_exprs(robot, leg, q, parts=True)
        if ad:
            jac, jm = ca.jacobian(foot, q), ca.jacobian(mm, q)
        else:
            jac, jm = _geometric_jacobians(foot, axes, origins, moments, masses)
        _CACHE[key] = ca.Function(f"leg_{leg.name}", [q], [foot, jac, axes, mm, jm],
                                  ["q"], ["W", "J", "axes", "mass_moment", "mass_jacobian"])
    return _CACHE[key]


def leg_chain(robot: RobotDescription, leg: Leg, q) -> LegChain:
    """Kinematics of ``leg`` at joint angles ``q`` (any SX/DM expression)."""
    w, j, ax, mm, jm = leg_function(robot, leg)(q)
    return LegChain(foot=w, jacobian=j, axes=ax, mass_moment=mm, mass_jacobian=jm)


def make_leg_kinematics(robot: RobotDescription, leg_name: str) -> ca.Function:
    """CasADi Function ``kin_<leg>(q_l) -> (W, J, axes)``: foot centre W_l in B (eq. 3), its Jacobian
    J_l = dW_l/dq_l (eq. 4, by algorithmic differentiation) and the joint axes in B."""
    leg = robot.leg(leg_name)
    q = ca.SX.sym(f"q_{leg_name}", leg.dof)
    ch = leg_chain(robot, leg, q)
    return ca.Function(f"kin_{leg_name}", [q], [ch.foot, ch.jacobian, ch.axes], ["q"], ["W", "J", "axes"])


def make_feet(robot: RobotDescription) -> ca.Function:
    """CasADi Function ``feet(q[24]) -> (W[3x6], com[3])``: all foot centres in B (column per leg,
    LEG_NAMES order) and the whole-robot centre of mass in B."""
    q = ca.SX.sym("q", robot.n_joints)
    chains = [leg_chain(robot, leg, q[leg.q_slice]) for leg in robot.legs]
    return ca.Function("feet", [q], [ca.horzcat(*[c.foot for c in chains]), robot_com(robot, chains)],
                       ["q"], ["W", "com"])


def robot_com(robot: RobotDescription, chains) -> ca.SX:
    """Whole-robot centre of mass in B from the body and the legs' mass moments."""
    acc = robot.body.inertial.mass * ca.DM(robot.body.inertial.com.reshape(3, 1))
    for ch in chains:
        acc = acc + ch.mass_moment
    return acc / robot.total_mass
