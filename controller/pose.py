"""Body pose estimate from the feet (the paper's somatosensory feedback; docs/controller.md, step 2).

Least-squares plane z = a x + b y + d through the stance contact points in B (3x3 normal equations);
its normal n_B = (-a, -b, 1)/|.| gives pitch = -asin(n_Bx), roll = atan2(n_By, n_Bz) (ZYX angles).
Height = stance-weighted mean of -p_lz (p_l = R W_l, eq. 11). x, y and yaw: leg odometry, the
stance-weighted 2-D Procrustes fit of the contact points to their world anchors (exact for a rigid planar
displacement; the anchors start as the nominal footprint and follow unloaded feet; docs/walking.md).
Rolling-foot compensation: the contact point is the foot centre minus r * ground normal (previous
attitude), and x, y, yaw are fitted to the rolling anchors (contact point minus the distance the foot has
rolled since the nominal stance, r phi x e_z). With fewer than three stance feet or a singular fit, the previous attitude is held
(POSE_ESTIMATE_DEGRADED).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .description import RobotDescription
from .qp import spd_solve

STANCE_THRESHOLD = 0.5  # a leg with stance weight above this counts as a stance leg
PLANE_DET_MIN = 1e-10  # m^4 (weights 1): determinant of the plane-fit matrix below which the fit is singular


def rot_x(a, cs=None):
    """Rotation about x (SX); ``cs``: (cos a, sin a) if already known."""
    c, s = (ca.cos(a), ca.sin(a)) if cs is None else cs
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_y(a, cs=None):
    """Rotation about y (SX); ``cs``: (cos a, sin a) if already known."""
    c, s = (ca.cos(a), ca.sin(a)) if cs is None else cs
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def rot_z(a, cs=None):
    """Rotation about z (SX); ``cs``: (cos a, sin a) if already known."""
    c, s = (ca.cos(a), ca.sin(a)) if cs is None else cs
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def ground_normal_in_body(roll, pitch):
    """World z axis seen in B for ZYX angles: R^T e_z = (-sin p, sin r cos p, cos r cos p)."""
    return ca.vertcat(-ca.sin(pitch), ca.sin(roll) * ca.cos(pitch), ca.cos(roll) * ca.cos(pitch))


def nominal_footprint(robot: RobotDescription) -> np.ndarray:
    """Nominal contact points (6 x 3) in B at the standing pose, level ground: foot centre - r e_z."""
    w = robot.foot_positions(robot.nominal_q)
    r = np.array([leg.foot_radius for leg in robot.legs])
    return w - np.outer(r, [0.0, 0.0, 1.0])


def pose_estimate(robot: RobotDescription, feet_b, weight, att_prev, foot_rot_b=None, att_sensor=None,
                  w_sensor=0.0, anchors=None, odo_prev=None, plane_prev=None, odo_weight=None, reanchor=0):
    """Pose estimate expressions.

    feet_b: 3x6 foot-sphere centres W_l in B; weight: 6 stance weights; att_prev: (roll, pitch) held;
    foot_rot_b: optional 3x6 small-angle rotation of each foot in B relative to the nominal stance
    (sum of joint axis x joint-angle change). With it, x, y and yaw are fitted to rolling anchors: a round
    foot that rolls without slipping through the world rotation phi carries its centre by r phi x e_z, so
    the point A = contact - r phi x e_z stays fixed on the ground (phi = body roll, pitch + the foot's
    rotation in B, relative to the nominal stance; the yaw part drops out of phi x e_z).
    att_sensor: optional (roll, pitch) of the body against gravity from an attitude sensor, blended with the
    feet's (the support plane's) with weight ``w_sensor`` in [0, 1] (beyond the paper, which notes that a
    sensor could replace the estimate of C_1N; docs/controller.md, step 2). The feet's estimate is the
    attitude relative to the support plane; the blended one defines R and so the N frame.
    anchors: optional 2x6 world anchors of the leg odometry (default: the nominal footprint), odo_prev:
    optional previous (x, y, yaw, cos yaw, sin yaw) (default: the origin), see :func:`odometry`;
    plane_prev: optional previous support plane (a, b, d), held when the fit is singular (default: level,
    through the nominal contact points); odo_weight: optional weights of the odometry fit instead of
    ``weight`` (the step passes min(w, w_prev): a foot starts to count one sample after its weight left 0,
    when its anchor has followed it to this sample's point).
    Returns dict with pose (6), R (3x3, B->N including yaw), contacts_b (3x6), p (3x6 = R contacts_b),
    degraded (0/1), n_stance, att_feet (roll, pitch relative to the support plane), normal_b (the support
    plane's normal in B), terrain_normal (that normal in N), plane (a, b, d: the support plane in B, the
    held one where the fit is singular), anchors (the next 2x6 anchors) and odo (the next odo_prev).
    """
    radius = ca.DM([leg.foot_radius for leg in robot.legs]).T
    n_prev = ground_normal_in_body(att_prev[0], att_prev[1])
    contacts = feet_b - ca.mtimes(n_prev, radius)  # rolling-foot compensation
    x, y, z = contacts[0, :].T, contacts[1, :].T, contacts[2, :].T
    ones = ca.DM.ones(6, 1)
    phi = ca.horzcat(x, y, ones)
    wphi = phi * ca.repmat(weight, 1, 3)
    mat = ca.mtimes(wphi.T, phi)
    rhs = ca.mtimes(wphi.T, z)
    det = ca.det(mat)
    n_stance = ca.sum1(weight > STANCE_THRESHOLD)
    ok = ca.logic_and(n_stance >= 3, ca.fabs(det) > PLANE_DET_MIN)
    mat_safe = ca.if_else(ok, mat, ca.DM.eye(3))
    abd = spd_solve(mat_safe, ca.if_else(ok, rhs, ca.DM.zeros(3, 1)))
    nb = ca.vertcat(-abd[0], -abd[1], 1)
    nb = nb / ca.norm_2(nb)
    pitch_f = ca.if_else(ok, -ca.asin(nb[0]), att_prev[1])
    roll_f = ca.if_else(ok, ca.atan2(nb[1], nb[2]), att_prev[0])
    normal_b = ca.if_else(ok, nb, n_prev)
    # cosines and sines of the fitted angles from the normal itself (|n_B| = 1, n_Bz > 0):
    # cos p = sqrt(n_By^2 + n_Bz^2), sin p = -n_Bx, cos r = n_Bz / cos p, sin r = n_By / cos p; the held
    # angles' ones are those of the ground normal above (no further sine/cosine evaluations)
    cp_fit = ca.sqrt(nb[1] ** 2 + nb[2] ** 2)
    cs_pitch = (ca.if_else(ok, cp_fit, ca.cos(att_prev[1])), ca.if_else(ok, -nb[0], ca.sin(att_prev[1])))
    cs_roll = (ca.if_else(ok, nb[2] / cp_fit, ca.cos(att_prev[0])), ca.if_else(ok, nb[1] / cp_fit, ca.sin(att_prev[0])))
    if att_sensor is None:
        roll, pitch = roll_f, pitch_f
    else:  # blended with the sensor: the cosines and sines of the blended angles (exactly the feet's at w = 0)
        roll = (1 - w_sensor) * roll_f + w_sensor * att_sensor[0]
        pitch = (1 - w_sensor) * pitch_f + w_sensor * att_sensor[1]
        use = w_sensor > 0
        cs_pitch = (ca.if_else(use, ca.cos(pitch), cs_pitch[0]), ca.if_else(use, ca.sin(pitch), cs_pitch[1]))
        cs_roll = (ca.if_else(use, ca.cos(roll), cs_roll[0]), ca.if_else(use, ca.sin(roll), cs_roll[1]))
    r_rp = ca.mtimes(rot_y(pitch, cs_pitch), rot_x(roll, cs_roll))
    p_rp = ca.mtimes(r_rp, contacts)
    wsum = ca.sum1(weight)
    height = -ca.sum2(p_rp[2, :] * weight.T) / ca.fmax(wsum, 1e-9)
    # x, y, yaw: leg odometry, the stance-weighted 2-D Procrustes fit of the (rolling-compensated) contact
    # points to their world anchors; without anchors the anchors are the nominal footprint
    ph = p_rp[:2, :]
    if foot_rot_b is not None:
        phi = ca.mtimes(r_rp, foot_rot_b) + ca.repmat(ca.vertcat(roll, pitch, 0), 1, 6)
        ph = ph - ca.vertcat(phi[1, :], -phi[0, :]) * ca.repmat(radius, 2, 1)  # A = p - r phi x e_z
    odo = odometry(robot, ph, weight if odo_weight is None else odo_weight, anchors, odo_prev, reanchor)
    rz = rot_z(odo["yaw"], (odo["cos"], odo["sin"]))
    t_xy = odo["xy"]
    yaw = odo["yaw"]
    r_full = ca.mtimes(rz, r_rp)
    pose = ca.vertcat(t_xy, height, roll, pitch, yaw)
    if plane_prev is None:
        plane_prev = ca.DM([0.0, 0.0, float(nominal_footprint(robot)[:, 2].mean())])
    plane = ca.if_else(ok, abd, plane_prev)
    return {"plane": plane, "anchors": odo["anchors"],
            "odo": ca.vertcat(t_xy, yaw, odo["cos"], odo["sin"]),"pose": pose, "R": r_full, "contacts_b": contacts, "p": ca.mtimes(r_full, contacts),
            "degraded": ca.logic_not(ok), "n_stance": n_stance, "normal_prev_b": n_prev,
            "att_feet": ca.vertcat(roll_f, pitch_f), "normal_b": normal_b,
            "terrain_normal": ca.mtimes(r_full, normal_b)}


YAW_FIT_MIN = 1e-8  # m^2 (weights 1): below this spread of the weighted points about their centroid the yaw is held
WEIGHT_MIN = 1e-9  # 1: below this total stance weight x, y, yaw are held


def odometry(robot: RobotDescription, points, weight, anchors=None, odo_prev=None, reanchor=0) -> dict:
    """Leg odometry (docs/walking.md): body x, y, yaw in the world frame fixed at the start.

    ``points``: 2x6 rolling-compensated contact points in the levelled body frame (R_rp c_l, x y);
    ``weight``: 6 stance weights; ``anchors``: 2x6 world anchors (None: the nominal footprint, i.e. the
    first sample); ``odo_prev``: (x, y, yaw, cos yaw, sin yaw) of the previous sample (None: the origin).
    The pose is the weighted 2-D Procrustes fit ``anchor_l = t + Rz(yaw) point_l``: with weighted
    centroids a_bar, p_bar and centred da_l, dp_l,
    ``yaw = -atan2(sum w (da x dp), sum w (da . dp))``, ``t = a_bar - Rz(yaw) p_bar``; the yaw is continued
    from the previous one by the rotation between the two (continuous through +-pi). With no stance weight x, y, yaw are held; with a
    degenerate spread (one loaded foot) the yaw is held and t fitted with it. Each anchor then moves
    towards the foot's estimated world point by (1 - w_l): a foot with weight 0 carries its anchor with
    it (so it touches down consistent with the estimate), a loaded foot keeps it. With ``reanchor`` (1) every
    anchor moves to its foot's estimated world point: the walk's start, so that the fit of any subset of the
    feet agrees with this sample's fit of all of them. Before it the anchors are the nominal footprint, from
    which a standing robot's feet may lie 30 mm away (on a slope); the first tripod's fit alone would then
    jump the yaw by some degrees.
    Returns dict with xy (2), yaw, cos, sin, anchors (the next 2x6)."""
    if anchors is None:
        anchors = ca.DM(nominal_footprint(robot)[:, :2].T)
    if odo_prev is None:
        odo_prev = ca.DM([0.0, 0.0, 0.0, 1.0, 0.0])
    wt = weight.T  # 1 x 6
    wsum = ca.sum2(wt)
    has = wsum > WEIGHT_MIN
    inv = 1 / ca.fmax(wsum, WEIGHT_MIN)
    a_bar = ca.sum2(anchors * ca.repmat(wt, 2, 1)) * inv
    p_bar = ca.sum2(points * ca.repmat(wt, 2, 1)) * inv
    da = anchors - ca.repmat(a_bar, 1, 6)
    dp = points - ca.repmat(p_bar, 1, 6)
    cross = ca.sum2(wt * (da[0, :] * dp[1, :] - da[1, :] * dp[0, :]))
    dot = ca.sum2(wt * (da[0, :] * dp[0, :] + da[1, :] * dp[1, :]))
    r_cd = ca.sqrt(cross ** 2 + dot ** 2)
    fit = ca.logic_and(has, r_cd > YAW_FIT_MIN)
    r_inv = 1 / ca.if_else(fit, r_cd, 1)
    # cos, sin of yaw = -atan2(cross, dot) algebraically; the held yaw's from memory
    c = ca.if_else(fit, dot * r_inv, odo_prev[3])
    s = ca.if_else(fit, -cross * r_inv, odo_prev[4])
    # the yaw continued from the previous one by the rotation between them, in (-pi, pi]: continuous beyond
    # +-pi (one atan2, no wrapping)
    c_p, s_p = odo_prev[3], odo_prev[4]
    yaw = odo_prev[2] + ca.atan2(s * c_p - c * s_p, c * c_p + s * s_p)
    rz2 = ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))
    xy = ca.if_else(has, a_bar - ca.mtimes(rz2, p_bar), odo_prev[:2])
    world = ca.repmat(xy, 1, 6) + ca.mtimes(rz2, points)
    anchors_next = anchors + (world - anchors) * ca.repmat(1 - wt * (1 - reanchor), 2, 1)
    return {"xy": xy, "yaw": yaw, "cos": c, "sin": s, "anchors": anchors_next}


def make_pose_estimate(robot: RobotDescription) -> ca.Function:
    """CasADi Function ``pose_estimate(W[3x6], w[6], att_prev[2]) -> (pose[6], R[3x3], p[3x6], degraded)``
    (paper: support-plane least squares for C_1N, height = mean -z of the feet, x/y/yaw by averaging)."""
    w_b = ca.SX.sym("W", 3, 6)
    wt = ca.SX.sym("w", 6)
    att = ca.SX.sym("att_prev", 2)
    e = pose_estimate(robot, w_b, wt, att)
    return ca.Function("pose_estimate", [w_b, wt, att], [e["pose"], e["R"], e["p"], e["degraded"]],
                       ["W", "w", "att_prev"], ["pose", "R", "p", "degraded"])
