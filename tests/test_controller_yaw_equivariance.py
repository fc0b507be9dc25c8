"""The virtual model under a yaw of the world (docs/controller.md, step 3).

A robot whose odometry reads a yaw psi, commanded the same pose relative to its heading, is the same robot
in a turned world: its joint torques and load shares must not change, and its wrench F, M (in N, the
odometry frame's axes) and its estimated position must turn with the world, F(psi) = Rz(psi) F(0). This is
what keeps the springs' gains per body axis (Kp x along the body, Kr roll about it) while the robot turns
on a walk; with the springs acting along N's own axes the roll spring would act about the body's pitch axis
at 90 deg of yaw (no restoring moment), which is what tipped ``walk_turn`` after its quarter turn.
"""
from __future__ import annotations

import numpy as np
import pytest

from controller import interface as itf
from controller.pose import nominal_footprint
from _controller_support import nominal_inputs, posture_step, robot, running_memory, split

LAY_U = itf.layout(itf.INPUTS)
LAY_P = itf.layout(itf.PARAMS)
LAY_M = itf.layout(itf.MEMORY)


def _rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _step(psi: float, q: np.ndarray, qd: np.ndarray, cmd_h: np.ndarray) -> dict[str, np.ndarray]:
    """One sample of a running controller whose world is turned by ``psi`` about z: the odometry's anchors
    and previous pose turned, and the pose command ``cmd_h`` (x, y, z, roll, pitch, yaw offsets from the
    nominal pose, x and y along the heading) given in the turned world."""
    rz = _rz(psi)
    cmd = cmd_h.copy()
    cmd[:2] = rz[:2, :2] @ cmd_h[:2]
    cmd[5] += psi
    p = itf.defaults(itf.PARAMS)
    m = running_memory(p[LAY_P["sample_period"]][0], cmd)
    anchors = nominal_footprint(robot())[:, :2] @ rz[:2, :2].T  # 6 x 2, turned about the origin
    m[LAY_M["anchors"]] = anchors.ravel()  # column-major 2 x 6: x0, y0, x1, y1, ...
    m[LAY_M["odo_prev"]] = [0.0, 0.0, psi, np.cos(psi), np.sin(psi)]
    u = nominal_inputs()
    u[LAY_U["q"]] = q
    u[LAY_U["qd"]] = qd
    u[LAY_U["pose_cmd"]] = cmd
    y, _ = posture_step()(u, p, m)
    return split(np.array(y).ravel(), itf.OUTPUTS)


@pytest.mark.parametrize("psi", [0.4, np.pi / 2, 2.3, -1.9])
def test_a_turned_world_gives_the_same_torques_and_a_turned_wrench(psi):
    rng = np.random.default_rng(11)
    r = robot()
    for _ in range(4):
        q = r.nominal_q + rng.uniform(-0.05, 0.05, 24)
        qd = rng.uniform(-0.3, 0.3, 24)
        # a commanded offset in every axis: the springs of x, y, roll and pitch (different gains) all act
        cmd_h = np.array([0.004, -0.003, 0.002, 0.03, -0.02, 0.01])
        y0, y1 = _step(0.0, q, qd, cmd_h), _step(psi, q, qd, cmd_h)
        rz = _rz(psi)
        assert abs(y0["M"][0]) > 1.0 and abs(y0["M"][1]) > 1.0  # roll and pitch springs in play
        np.testing.assert_allclose(y1["F"], rz @ y0["F"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(y1["M"], rz @ y0["M"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(y1["n"], y0["n"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(y1["tau_cmd"], y0["tau_cmd"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(y1["pose_est"][:2], rz[:2, :2] @ y0["pose_est"][:2], rtol=0, atol=1e-10)
        np.testing.assert_allclose(y1["pose_est"][2:5], y0["pose_est"][2:5], rtol=0, atol=1e-10)
        assert y1["pose_est"][5] == pytest.approx(np.arctan2(np.sin(y0["pose_est"][5] + psi),
                                                             np.cos(y0["pose_est"][5] + psi)), abs=1e-10)


def test_the_attitude_stiffness_is_symmetric_at_any_yaw():
    """The moment's response to small roll and pitch errors about N's axes, dM_N / dtheta_N, is the
    rotational stiffness of the virtual spring: symmetric positive definite (a conservative spring) at any
    yaw, Rz diag(Kr_roll, Kr_pitch) Rz^T; acting along N's axes it would be diag(Kr) Rz^T, not symmetric
    (circulatory) once the yaw is not a multiple of 90 deg, with no restoring part at all at 90 deg."""
    p = itf.defaults(itf.PARAMS)
    kr, ki, ts = p[LAY_P["Kr"]], p[LAY_P["Ki_att"]], p[LAY_P["sample_period"]][0]
    r = robot()
    qd = np.zeros(24)
    for psi in (0.0, 0.7, np.pi / 2, 2.6):
        rz = _rz(psi)
        base = _step(psi, r.nominal_q, qd, np.zeros(6))["M"]
        k = np.zeros((2, 2))
        d = 1e-4
        for j in range(2):
            # a small rotation of the body about N's axis j is a commanded rotation the other way, expressed
            # as roll and pitch about the heading axes: theta_H = Rz^T theta_N
            th_n = np.zeros(3)
            th_n[j] = d
            th_h = rz.T @ th_n
            cmd = np.array([0.0, 0.0, 0.0, -th_h[0], -th_h[1], 0.0])
            k[:, j] = -(_step(psi, r.nominal_q, qd, cmd)["M"][:2] - base[:2]) / d
        # the running attitude integral adds its first sample, Ki_att ts per rad (resting command)
        expected = rz[:2, :2] @ np.diag(kr[:2] + ki[:2] * ts) @ rz[:2, :2].T
        np.testing.assert_allclose(k, expected, rtol=0, atol=0.5)
        np.testing.assert_allclose(k, k.T, rtol=0, atol=0.5)
