"""Leg odometry (controller/pose.py, ``odometry``; docs/walking.md) against rigid-motion closed forms, and on
the step: x, y, yaw of a body moved by a known rigid motion over fixed feet, a swinging unloaded foot that
leaves the estimate alone, no jump when the stance set changes, the first sample equal to the footprint fit."""
from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest

from controller import interface as itf
from controller.pose import nominal_footprint, odometry

from _controller_support import posture_step, robot
from _gait_support import KinematicWorld, leg_ik, roll_shift, rz2


@functools.lru_cache(maxsize=None)
def odo_fn():
    pts, w, anc, prev = ca.SX.sym("p", 2, 6), ca.SX.sym("w", 6), ca.SX.sym("a", 2, 6), ca.SX.sym("o", 5)
    re = ca.SX.sym("reanchor")
    o = odometry(robot(), pts, w, anc, prev, re)
    return ca.Function("odo", [pts, w, anc, prev, re], [o["xy"], o["yaw"], o["cos"], o["sin"], o["anchors"]])


def _odo(points, w, anchors, prev, reanchor=0.0):
    xy, yaw, c, s, anc = odo_fn()(points, w, anchors, prev, reanchor)
    return np.array(xy).ravel(), float(yaw), float(c), float(s), np.array(anc)


def _procrustes_yaw(a, p):
    """The closed-form yaw of the unweighted 2-D Procrustes fit a = t + Rz(yaw) p (2 x k each)."""
    da, dp = a - a.mean(axis=1, keepdims=True), p - p.mean(axis=1, keepdims=True)
    return -np.arctan2(np.sum(da[0] * dp[1] - da[1] * dp[0]), np.sum(da * dp))


def test_walk_start_reanchors_so_that_a_subset_agrees_with_the_whole():
    """Standing on a slope the feet lie up to 30 mm from the nominal footprint in the levelled frame (the front and
    rear feet forward, the middle ones back: measured in walk_slope). The fit of all six to the footprint has
    yaw 0 by symmetry, but one tripod's fit alone (the walk's first lift) has the closed-form Procrustes yaw of
    those three, 4.3 deg here. Re-anchored at the start, every anchor is its foot's world point under the
    six-foot estimate, and any subset then gives that same estimate."""
    d = np.array([[16.2, 0.3], [-29.4, -8.1], [21.0, 1.4], [16.2, -0.3], [-29.4, 8.1], [21.0, -1.4]]).T * 1e-3
    pts = ANCHORS + d
    prev = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    tripod = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])  # LF, LR, RM
    xy0, yaw0, c0, s0, anc_kept = _odo(pts, np.ones(6), ANCHORS, prev)
    assert yaw0 == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(anc_kept, ANCHORS, atol=1e-15)  # loaded feet keep their anchors
    # without re-anchoring the first tripod alone jumps the yaw by its closed-form fit
    jump = _procrustes_yaw(ANCHORS[:, tripod > 0], pts[:, tripod > 0])
    assert abs(np.degrees(jump)) > 4.0
    _, yaw1, _, _, _ = _odo(pts, tripod, anc_kept, np.r_[xy0, yaw0, c0, s0])
    assert yaw1 == pytest.approx(jump, abs=1e-12)
    # re-anchored: the anchors are the world points of this estimate, and the tripod's fit equals it
    _, _, _, _, anc_new = _odo(pts, np.ones(6), ANCHORS, prev, reanchor=1.0)
    np.testing.assert_allclose(anc_new, xy0[:, None] + rz2(yaw0) @ pts, atol=1e-15)
    for w in (tripod, 1 - tripod, np.array([1.0, 1.0, 0.0, 0.0, 1.0, 0.3])):
        xy2, yaw2, _, _, _ = _odo(pts, w, anc_new, np.r_[xy0, yaw0, c0, s0])
        assert yaw2 == pytest.approx(yaw0, abs=1e-12)
        np.testing.assert_allclose(xy2, xy0, atol=1e-12)


def _seen_from(body, anchors):
    """The anchors (2 x 6, world) in the levelled body frame of a body at (x, y, yaw)."""
    return rz2(body[2]).T @ (anchors - body[:2, None])


ANCHORS = nominal_footprint(robot())[:, :2].T


def test_rigid_motion_over_fixed_feet_is_recovered_exactly():
    rng = np.random.default_rng(3)
    prev = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    for _ in range(20):
        body = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.8, 0.8)]
        w = rng.uniform(0.2, 1.0, 6)
        xy, yaw, c, s, anc = _odo(_seen_from(body, ANCHORS), w, ANCHORS, prev)
        np.testing.assert_allclose(np.r_[xy, yaw], body, atol=1e-12)
        assert (c, s) == pytest.approx((np.cos(body[2]), np.sin(body[2])), abs=1e-12)
        np.testing.assert_allclose(anc, ANCHORS, atol=1e-12)  # consistent points: the anchors stay


def test_unloaded_swinging_foot_leaves_the_estimate_and_carries_its_anchor():
    body = np.array([0.03, -0.02, 0.1])
    pts = _seen_from(body, ANCHORS)
    w = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    prev = np.array([*body, np.cos(body[2]), np.sin(body[2])])
    ref = _odo(pts, w, ANCHORS, prev)
    moved = pts.copy()
    moved[:, [1, 3]] += np.array([[0.05, -0.02], [0.01, 0.04]])
    xy, yaw, _, _, anc = _odo(moved, w, ANCHORS, prev)
    np.testing.assert_allclose(np.r_[xy, yaw], np.r_[ref[0], ref[1]], atol=1e-14)
    # the unloaded feet's anchors are their estimated world points, the loaded ones unchanged
    world = body[:2, None] + rz2(body[2]) @ moved
    np.testing.assert_allclose(anc[:, [1, 3, 5]], world[:, [1, 3, 5]], atol=1e-12)
    np.testing.assert_allclose(anc[:, [0, 2, 4]], ANCHORS[:, [0, 2, 4]], atol=1e-14)


def test_no_jump_over_a_stance_change():
    """A foot replanted while unloaded, then loaded over a ramp while the body holds still, then the body
    moves with it in stance: the estimate never jumps and follows the motion."""
    body = np.array([0.01, 0.0, 0.05])
    prev = np.array([*body, np.cos(body[2]), np.sin(body[2])])
    anchors = ANCHORS.copy()
    w = np.ones(6)
    w[0] = 0.0
    new_foot_world = ANCHORS[:, 0] + np.array([0.04, 0.01])
    for k in range(5):  # the foot swings to its new place, unloaded
        world = ANCHORS.copy()
        world[:, 0] = ANCHORS[:, 0] + (k + 1) / 5 * np.array([0.04, 0.01])
        xy, yaw, c, s, anchors = _odo(_seen_from(body, world), w, anchors, prev)
        np.testing.assert_allclose(np.r_[xy, yaw], body, atol=1e-12)
        prev = np.r_[xy, yaw, c, s]
    world = ANCHORS.copy()
    world[:, 0] = new_foot_world
    for wl in np.linspace(0.1, 1.0, 10):  # loaded over a ramp
        w[0] = wl
        xy, yaw, c, s, anchors = _odo(_seen_from(body, world), w, anchors, prev)
        np.testing.assert_allclose(np.r_[xy, yaw], body, atol=1e-12)
        prev = np.r_[xy, yaw, c, s]
    body2 = body + np.array([0.02, 0.01, -0.03])
    xy, yaw, *_ = _odo(_seen_from(body2, world), w, anchors, prev)
    np.testing.assert_allclose(np.r_[xy, yaw], body2, atol=1e-12)


def test_no_stance_weight_holds_and_one_foot_holds_the_yaw():
    prev = np.array([0.2, -0.1, 0.3, np.cos(0.3), np.sin(0.3)])
    xy, yaw, *_ = _odo(np.zeros((2, 6)), np.zeros(6), ANCHORS, prev)
    np.testing.assert_allclose(np.r_[xy, yaw], prev[:3], atol=0)
    body = np.array([0.25, -0.05, 0.3])
    w = np.zeros(6)
    w[2] = 1.0
    xy, yaw, *_ = _odo(_seen_from(body, ANCHORS), w, ANCHORS, prev)
    np.testing.assert_allclose(np.r_[xy, yaw], body, atol=1e-12)  # yaw held (here the true one), x, y fitted


def test_yaw_is_continuous_through_pi():
    prev = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    for yaw_true in np.linspace(0.0, 7.0, 71):
        body = np.array([0.1, 0.0, yaw_true])
        xy, yaw, c, s, _ = _odo(_seen_from(body, ANCHORS), np.ones(6), ANCHORS, prev)
        assert yaw == pytest.approx(yaw_true, abs=1e-12)
        prev = np.r_[xy, yaw, c, s]


def test_first_sample_equals_the_footprint_fit():
    """At t = 0 the anchors are the nominal footprint: the estimate of a body displaced over the standing
    feet is the 2-D Procrustes fit of all feet to the footprint (numpy, a second implementation)."""
    rob = robot()
    body = np.array([0.004, -0.003, 0.02])
    q = rob.nominal_q.copy()
    for l, leg in enumerate(rob.legs):
        anchor = ANCHORS[:, l]
        tgt_xy = rz2(body[2]).T @ (anchor - body[:2])
        z = rob.foot_positions(rob.nominal_q)[l, 2]
        for _ in range(12):
            q = leg_ik(rob, leg, q, np.r_[tgt_xy + roll_shift(rob, leg, q), z])
    u = itf.standing_input(rob)
    u[itf.layout(itf.INPUTS)["q"]] = q
    y, _ = posture_step("compact")(u, itf.defaults(itf.PARAMS), itf.defaults(itf.MEMORY))
    pose = np.array(y).ravel()[itf.layout(itf.OUTPUTS)["pose_est"]]
    np.testing.assert_allclose(pose[[0, 1, 5]], body, atol=1e-6)
    # numpy Procrustes of the rolling anchors seen from the body against the footprint
    pts = np.array([rob.foot_positions(q)[l, :2] - roll_shift(rob, leg, q) for l, leg in enumerate(rob.legs)]).T
    dn, dp = ANCHORS - ANCHORS.mean(1, keepdims=True), pts - pts.mean(1, keepdims=True)
    yaw = -np.arctan2(np.sum(dn[0] * dp[1] - dn[1] * dp[0]), np.sum(dn * dp))
    t = ANCHORS.mean(1) - rz2(yaw) @ pts.mean(1)
    # (the step levels the points by its estimated roll and pitch, about 1e-7 rad here, the reference not)
    np.testing.assert_allclose(pose[[0, 1, 5]], np.r_[t, yaw], atol=1e-7)


def test_walking_odometry_follows_the_body_on_the_step():
    """The whole step in the kinematic world (feet rolling without slipping): walking and turning, the
    estimate equals the body's true x, y, yaw (to the inverse kinematics' convergence) with feet replanted
    many times."""
    w = KinematicWorld(posture_step("compact"))
    w.set(walk=1.0, gait=0.0, vel_cmd=[0.06, 0.02, 0.25])
    for k in range(400):
        body_before = w.body.copy()
        o = w.step()
        # the controller saw the body where it was before this sample's world move
        np.testing.assert_allclose(o["pose_est"][[0, 1, 5]], body_before, atol=1e-6, err_msg=f"sample {k}")
    assert w.body[2] > 0.2 and np.hypot(*w.body[:2]) > 0.1
