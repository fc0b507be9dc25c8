"""Torque -> cylinder force -> valve duty (docs/controller.md, step 10).

tau = n_cyl * F * r(q) with the linkage moment arm r(q) = dL/dq of the description's actuator; the duty
inverts the logistic mean-force curve F(d) = F_lo + (F_hi - F_lo) / (1 + exp(-k (d - d0))):
d = d0 - ln((F_hi - F_lo) / (F - F_lo) - 1) / k, with F clamped to [F(0), F(1)] (saturation flagged).
"""
from __future__ import annotations

from typing import Mapping

import casadi as ca
import numpy as np

from . import numerics as num
from .actuator_fit import logistic_force
from .description import RobotDescription

MOMENT_ARM_MIN = 1e-4  # m: moment arms smaller than this are treated as this (singular linkage)


def curve_range(f_lo, f_hi, k, d0):
    """Forces F(0), F(1) at the duty limits."""
    return logistic_force(0.0, f_lo, f_hi, k, d0, xp=ca), logistic_force(1.0, f_lo, f_hi, k, d0, xp=ca)


def neutral_duty(f_lo, f_hi, k, d0):
    """Duty with zero mean force (clamped to [0, 1]): the safe neutral command."""
    d = d0 - ca.log((f_hi - f_lo) / ca.fmax(-f_lo, 1e-9) - 1) / k
    return ca.fmin(ca.fmax(d, 0), 1)


def moment_arm(act, q):
    """Linkage moment arm r(q) = dL/dq = sign a b sin(phi) / L, L = sqrt(a^2 + b^2 - 2 a b cos(phi)),
    phi = phi0 + sign q, of one joint's actuator ``act`` (signed, m/rad; the description's
    Actuator.moment_arm). sin(phi) and cos(phi) come from sin(q), cos(q) (which the kinematics also uses)
    by the angle-addition formulas, so a step evaluates one sine/cosine pair per joint instead of two."""
    sq, cq = ca.sin(q), ca.cos(q)
    s0, c0 = float(np.sin(act.phi0)), float(np.cos(act.phi0))
    sphi = s0 * cq + act.sign * c0 * sq
    cphi = c0 * cq - act.sign * s0 * sq
    length = ca.sqrt(act.a ** 2 + act.b ** 2 - 2.0 * act.a * act.b * cphi)
    return act.sign * act.a * act.b * sphi / length


def moment_arms(robot: RobotDescription, q):
    """Moment arms (:func:`moment_arm`) of every joint, q order."""
    return ca.vertcat(*[moment_arm(j.actuator, q[j.index]) for j in robot.joints])


def joint_duty(n_cylinders: int, tau, arm, f_lo, f_hi, d0, f0, f1, k_inv):
    """Duty of one joint for torque ``tau`` at moment arm ``arm`` (:func:`moment_arm`); ``f0``, ``f1``:
    :func:`curve_range`, ``k_inv``: 1 / k. Returns (duty, saturated, F_cyl)."""
    arm = ca.if_else(ca.fabs(arm) < MOMENT_ARM_MIN, ca.if_else(arm < 0, -MOMENT_ARM_MIN, MOMENT_ARM_MIN), arm)
    force = tau / (n_cylinders * arm)
    fc = ca.fmin(ca.fmax(force, f0), f1)
    ratio = (f_hi - f_lo) / ca.fmax(fc - f_lo, 1e-12) - 1
    d = d0 - ca.log(ca.fmax(ratio, num.tol("tiny"))) * k_inv
    return ca.fmin(ca.fmax(d, 0), 1), ca.logic_or(force > f1, force < f0), force


def torque_to_duty(robot: RobotDescription, q, tau, f_lo, f_hi, k, d0, arms=None):
    """Duty per joint (q order) for joint torques ``tau`` at angles ``q``; returns (duty, saturated, F_cyl).
    ``arms``: the moment arms at q if already computed (:func:`moment_arms`)."""
    f0, f1 = curve_range(f_lo, f_hi, k, d0)
    k_inv = ca.fmin(1 / k, 1e30)  # one reciprocal for all joints (kept a product, not 24 divisions)
    duties, sat, forces = [], [], []
    for j in robot.joints:
        arm = j.actuator.moment_arm(q[j.index], xp=ca) if arms is None else arms[j.index]
        d, s, force = joint_duty(j.actuator.n_cylinders, tau[j.index], arm, f_lo, f_hi, d0, f0, f1, k_inv)
        duties.append(d)
        sat.append(s)
        forces.append(force)
    return ca.vertcat(*duties), ca.sum1(ca.vertcat(*sat)) > 0, ca.vertcat(*forces)


def force_limit(f_lo, f_hi, k, d0):
    """Largest mean cylinder force magnitude available in both directions: min(|F(0)|, |F(1)|)."""
    f0, f1 = curve_range(f_lo, f_hi, k, d0)
    return ca.fmin(ca.fabs(f0), ca.fabs(f1))


def joint_torque_limit(n_cylinders: int, f_max, arm):
    """Largest torque magnitude of one joint: n_cyl * f_max * |r| (f_max: :func:`force_limit`, r: the
    joint's moment arm)."""
    return n_cylinders * f_max * ca.fabs(arm)


def torque_limits(robot: RobotDescription, q, f_lo, f_hi, k, d0, arms=None):
    """Largest joint torque magnitude per joint: n_cyl * min(|F(0)|, |F(1)|) * |r(q)|, q order.
    ``arms``: the moment arms at q if already computed (:func:`moment_arms`)."""
    fmax = force_limit(f_lo, f_hi, k, d0)
    arms = moment_arms(robot, q) if arms is None else arms
    return ca.vertcat(*[joint_torque_limit(j.actuator.n_cylinders, fmax, arms[j.index]) for j in robot.joints])


def torque_ranges(robot: RobotDescription, q, f_lo, f_hi, k, d0, arms=None):
    """Torque range per joint (N m, q order): n_cyl * (F(1) - F(0)) * |r(q)|, the span of torques the joint's
    cylinders give over the duty range [0, 1] (F: the mean-force curve, :func:`curve_range`; r: the moment
    arm). ``arms``: the moment arms at q if already computed (:func:`moment_arms`)."""
    f0, f1 = curve_range(f_lo, f_hi, k, d0)
    arms = moment_arms(robot, q) if arms is None else arms
    return ca.vertcat(*[j.actuator.n_cylinders * (f1 - f0) * ca.fabs(arms[j.index]) for j in robot.joints])


def nominal_torque_ranges(robot: RobotDescription | None = None,
                          curve: Mapping[str, float] | None = None) -> np.ndarray:
    """:func:`torque_ranges` (N m) at the description's nominal pose, for the actuator curve's parameters
    ``curve`` (act_F_lo, act_F_hi, act_k, act_d0; a missing one takes its default of interface.PARAMS)."""
    from .description import load_robot
    from .interface import PARAMS

    robot = load_robot() if robot is None else robot
    given = {} if curve is None else dict(curve)
    defaults = {s.name: float(s.start_vector()[0]) for s in PARAMS}
    args = [float(given.get(n, defaults[n])) for n in ("act_F_lo", "act_F_hi", "act_k", "act_d0")]
    return np.array(ca.evalf(torque_ranges(robot, ca.DM(robot.nominal_q), *args))).ravel()


def make_torque_to_duty(robot: RobotDescription) -> ca.Function:
    """CasADi Function ``torque_to_duty(q[n], tau[n], curve[4]) -> (duty[n], saturated)`` for the n joints of
    ``robot``."""
    q = ca.SX.sym("q", robot.n_joints)
    tau = ca.SX.sym("tau", robot.n_joints)
    c = ca.SX.sym("curve", 4)
    d, s, _ = torque_to_duty(robot, q, tau, c[0], c[1], c[2], c[3])
    return ca.Function("torque_to_duty", [q, tau, c], [d, s], ["q", "tau", "curve"], ["duty", "saturated"])
