"""The walking criteria (cosim.walk_metrics) against closed forms: each building block on synthetic arrays, then
the whole evaluator on a synthetic tripod walk whose every expected value follows from its construction."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller.description import load_robot
from controller.description.model import rpy_matrix
from cosim.metrics import rpy_matrices
from cosim.scenario import Scenario, Schedule
from cosim.walk_metrics import (LIFTOFF, STANCE, SWING, TOUCHDOWN, air_metrics, commanded_path, distance_to_polyline,
                                eval_walk, intervals, joint_limit_margin, polygon_margin, posture_errors, rms,
                                settle_after, stability_margin, stance_force_min, stance_load_delays, stance_slips,
                                swing_clearances,
                                travel_metrics, walk_window)

H = 1e-3


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_intervals_and_window():
    assert intervals(np.array([0, 1, 1, 0, 1, 0, 0, 1], dtype=bool)) == [(1, 3), (4, 5), (7, 8)]
    assert intervals(np.zeros(4, dtype=bool)) == []
    # start 1 s, stop 13 s, 1.5 s transient, 1 Hz: 10 whole cycles ending at the stop
    assert walk_window(1.0, 13.0, 1.5, 1.0) == (3.0, 13.0, 10)
    assert walk_window(1.0, 13.0, 1.5, 1.6) == pytest.approx((13.0 - 16 / 1.6, 13.0, 16))
    assert walk_window(1.0, 2.0, 1.5, 1.0)[2] == 0


def test_commanded_path_is_the_arc_of_a_constant_twist():
    """v = 0.1 m/s forward, w = 0.2 rad/s: a circle of radius v / w = 0.5 m about (0, 0.5) from the origin."""
    t = np.arange(0, 5.0 + H / 2, H)
    v = np.tile([0.1, 0.0, 0.2], (len(t), 1))
    p, yaw = commanded_path(t, v, [0.0, 0.0], 0.0)
    r, th = 0.5, 0.2 * t
    np.testing.assert_allclose(yaw, th, atol=1e-12)
    np.testing.assert_allclose(p[:, 0], r * np.sin(th), atol=1e-12)
    np.testing.assert_allclose(p[:, 1], r * (1 - np.cos(th)), atol=1e-12)
    # sideways command from a heading of 90 deg: moves along -x
    p2, _ = commanded_path(t, np.tile([0.0, 0.05, 0.0], (len(t), 1)), [1.0, 2.0], math.pi / 2)
    np.testing.assert_allclose(p2[-1], [1.0 - 0.05 * t[-1], 2.0], atol=1e-12)


def test_distance_to_polyline():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert distance_to_polyline([0.5, 0.3], path) == pytest.approx(0.3)
    assert distance_to_polyline([2.0, 0.5], path) == pytest.approx(1.0)
    assert distance_to_polyline([-3.0, 4.0], path) == pytest.approx(5.0)
    assert distance_to_polyline([3.0, 4.0], np.zeros((5, 2))) == pytest.approx(5.0)  # a point path


def test_travel_straight_with_drift():
    """Commanded 0.1 m/s ahead from yaw0; the body moves at 0.11 m/s along x and 0.004 m/s along y and turns at
    0.003 rad/s: every value follows from the start heading yaw0."""
    t = 3.0 + np.arange(0, 10.0 + H / 2, H)
    yaw = 0.02 + 0.003 * (t - t[0])
    pos = np.c_[0.3 + 0.11 * t, -0.1 + 0.004 * t]
    m = travel_metrics(t, pos, yaw, np.tile([0.1, 0.0, 0.0], (len(t), 1)))
    d = pos[-1] - pos[0]
    u, n = np.array([math.cos(0.02), math.sin(0.02)]), np.array([-math.sin(0.02), math.cos(0.02)])
    assert m["mean_speed"] == pytest.approx(u @ d / 10.0, rel=1e-12)
    assert m["commanded_speed"] == pytest.approx(0.1, rel=1e-12)
    assert m["speed_error"] == pytest.approx(abs(u @ d / 10.0 / 0.1 - 1.0), rel=1e-9)
    assert m["heading_drift"] == pytest.approx(0.03, rel=1e-9)
    assert m["lateral_drift"] == pytest.approx(abs(n @ d), rel=1e-9)
    assert math.isnan(m["yaw_rate_error"]) and m["mean_yaw_rate"] == pytest.approx(0.003, rel=1e-9)


def test_travel_means_after_the_transient_drift_from_the_start():
    """The path starts at the walk's start; the body turns 0.05 rad in a 1 s transient, then walks straight at
    0.1 m/s on its new heading: the means after the transient see the full speed (along the commanded heading:
    cos 0.05), the drift the transient's heading error."""
    t = np.arange(0, 6.0 + H / 2, H)
    yaw = np.where(t < 1.0, 0.05 * t, 0.05)
    pos = np.zeros((len(t), 2))
    on = t >= 1.0
    pos[on, 0] = 0.1 * (t[on] - 1.0) * math.cos(0.05)
    pos[on, 1] = 0.1 * (t[on] - 1.0) * math.sin(0.05)
    m = travel_metrics(t, pos, yaw, np.tile([0.1, 0.0, 0.0], (len(t), 1)), t_eval=1.0)
    assert m["mean_speed"] == pytest.approx(0.1 * math.cos(0.05), rel=1e-9)
    assert m["heading_drift"] == pytest.approx(0.05, rel=1e-9)
    assert m["lateral_drift"] == pytest.approx(0.5 * math.sin(0.05), rel=1e-9)
    assert m["mean_yaw_rate"] == pytest.approx(0.0, abs=1e-12)


def test_travel_on_the_commanded_arc_and_on_the_spot():
    t = np.arange(0, 6.0 + H / 2, H)
    v = np.tile([0.08, 0.0, 0.25], (len(t), 1))
    p, yaw = commanded_path(t, v, [0.2, 0.1], 0.4)
    m = travel_metrics(t, p, yaw, v)  # exactly on the command
    assert m["speed_error"] < 1e-6 and m["yaw_rate_error"] < 1e-9
    assert m["heading_drift"] < 1e-12 and m["lateral_drift"] < 1e-12
    # 5 % slower on the same circle: the heading lags by 5 % of the turn, the chord stays on the circle
    p2, yaw2 = commanded_path(t, 0.95 * v, [0.2, 0.1], 0.4)
    m2 = travel_metrics(t, p2, yaw2, v)
    assert m2["yaw_rate_error"] == pytest.approx(0.05, rel=1e-9)
    assert m2["heading_drift"] == pytest.approx(0.05 * 0.25 * 6.0, rel=1e-9)
    assert m2["lateral_drift"] < 1e-3 and m2["speed_error"] == pytest.approx(0.05, abs=0.02)
    # turning on the spot at 0.33 rad/s against 0.3 and drifting 2 cm: yaw-rate error 10 %, drift 2 cm
    vs = np.tile([0.0, 0.0, 0.3], (len(t), 1))
    ps = np.c_[0.02 * t / t[-1], np.zeros(len(t))]
    ms = travel_metrics(t, ps, 0.33 * t, vs)
    assert math.isnan(ms["speed_error"]) and ms["yaw_rate_error"] == pytest.approx(0.1, rel=1e-9)
    assert ms["lateral_drift"] == pytest.approx(0.02, rel=1e-12)
    assert ms["heading_drift"] == pytest.approx(0.03 * t[-1], rel=1e-9)


def test_path_deviation_of_a_sideways_bump():
    """Straight command; the body bumps 5 mm sideways (a triangle) and returns: the peak deviation is 5 mm."""
    from cosim.walk_metrics import path_deviation

    t = np.arange(0, 3.0 + H / 2, H)
    y = 0.005 * np.clip(1.0 - np.abs(t - 1.0) / 0.5, 0.0, 1.0)
    pos = np.c_[0.1 * t, y]
    assert path_deviation(t, pos, np.zeros(len(t)), np.tile([0.1, 0.0, 0.0], (len(t), 1))) == pytest.approx(0.005)


def _plane_basis(a: float, b: float) -> np.ndarray:
    """Rotation whose z column is the unit normal of z = a x + b y + d (x column in the x-z plane)."""
    n = np.array([-a, -b, 1.0]) / math.sqrt(1 + a * a + b * b)
    x = np.cross([0.0, 1.0, 0.0], n)
    x /= np.linalg.norm(x)
    return np.c_[x, np.cross(n, x), n]


def _rpy_of(r: np.ndarray) -> np.ndarray:
    """ZYX angles of a rotation matrix."""
    return np.array([math.atan2(r[2, 1], r[2, 2]), -math.asin(r[2, 0]), math.atan2(r[1, 0], r[0, 0])])


@pytest.mark.parametrize("reference", ["plane", "gravity"])
def test_posture_errors_against_a_tilted_support_plane(reference):
    """Three loaded feet on z = 0.1 x + 0.05 y + 0.02, three unloaded feet anywhere; the body 0.233 m from the
    plane along its normal, tilted 1 deg from it (plane), or placed a vertical 0.233 m above it and tilted 1 deg
    from the vertical (gravity)."""
    a, b, d0 = 0.1, 0.05, 0.02
    rng = np.random.default_rng(5)
    xy = rng.uniform(-0.2, 0.2, size=(6, 2))
    feet = np.c_[xy, a * xy[:, 0] + b * xy[:, 1] + d0]
    feet[3:, 2] += rng.uniform(0.01, 0.05, size=3)  # swing feet above the ground: weight 0
    loaded = np.array([[1, 1, 1, 0, 0, 0]], dtype=float)
    basis = _plane_basis(a, b) if reference == "plane" else np.eye(3)
    tilt = math.radians(1.0)
    r_body = basis @ rpy_matrix([tilt, 0.0, 0.0])
    if reference == "plane":
        body = feet[0] + 0.233 * basis[:, 2] + 0.05 * basis[:, 0]  # anywhere above the plane
    else:
        bx, by = 0.03, -0.02
        body = np.array([bx, by, a * bx + b * by + d0 + 0.233])
    herr, terr = posture_errors(body[None], _rpy_of(r_body)[None], feet[None], loaded, np.array([0.23]), reference)
    assert herr[0] == pytest.approx(0.003, abs=1e-12)
    assert terr[0] == pytest.approx(tilt, abs=1e-9)
    few = posture_errors(body[None], _rpy_of(r_body)[None], feet[None], np.array([[1, 1, 0, 0, 0, 0.0]]),
                         np.array([0.23]), reference)
    assert np.isnan(few[0][0]) and np.isnan(few[1][0])  # two loaded feet: no plane
    assert rms(np.array([3.0, -4.0, np.nan])) == pytest.approx(math.sqrt(12.5))


def _standing_plant(robot, n: int) -> dict:
    """The robot standing still at its nominal pose on flat ground, every foot loaded."""
    r = np.array([leg.foot_radius for leg in robot.legs])
    feet = np.tile(robot.foot_positions(robot.nominal_q) + [0, 0, robot.nominal_body_height], (n, 1, 1))
    contact = feet.copy()
    contact[:, :, 2] -= r
    force = np.zeros((n, 6, 3))
    force[:, :, 2] = 20.0
    return {"t": np.arange(n) * H, "body_pos": np.tile([0, 0, robot.nominal_body_height], (n, 1)),
            "body_rpy": np.zeros((n, 3)), "q": np.tile(robot.nominal_q, (n, 1)), "foot_pos": feet.reshape(n, -1),
            "contact_point": contact.reshape(n, -1), "contact_force": force.reshape(n, -1),
            "in_contact": np.ones((n, 6))}


def test_stance_slip_per_phase(robot):
    """Leg 1 slides 1.2 mm along x and 0.5 mm along y during its second stance phase (its contact point and
    sphere centre together, no rotation: no rolling), then stays; the slip of that phase is their hypotenuse,
    every other phase 0."""
    n = 600
    p = _standing_plant(robot, n)
    state = np.zeros((n, 6))
    state[200:240, 1] = SWING  # leg 1: stance [0, 200), swing, stance [240, 600)
    feet = p["foot_pos"].reshape(n, 6, 3)
    cp = p["contact_point"].reshape(n, 6, 3)
    ramp = np.clip((np.arange(n) - 300) / 100.0, 0.0, 1.0)
    for arr in (feet, cp):
        arr[:, 1, 0] += 1.2e-3 * ramp
        arr[:, 1, 1] += 0.5e-3 * ramp
    p["foot_pos"], p["contact_point"] = feet.reshape(n, -1), cp.reshape(n, -1)
    slips = stance_slips(robot, p, state, np.ones(n, dtype=bool), every=1)
    assert len(slips[1]) == 2 and slips[1][0] == pytest.approx(0.0, abs=1e-15)
    assert slips[1][1] == pytest.approx(1.3e-3, rel=1e-9)
    assert all(leg == [pytest.approx(0.0, abs=1e-15)] for k, leg in enumerate(slips) if k != 1)
    fn = np.full((n, 6), 20.0)
    fn[220, 1] = 0.0  # swing: not a stance foot
    fn[500, 4] = 6.5
    assert stance_force_min(fn, state, np.ones(n, dtype=bool)) == 6.5
    assert stance_force_min(fn, state, np.arange(n) < 400) == 20.0


def test_stance_load_delays():
    """Two legs, 1 ms samples: leg 0's stance phases begin at 0.1 s loaded and at 0.5 s unloaded, reaching the
    force 30 ms later; leg 1's begins at 0.3 s and never reaches it (its phase lasts to 0.45 s); a phase begun
    before the window is left out."""
    t = np.arange(1000) * H
    ls = np.full((1000, 2), SWING)
    fn = np.zeros((1000, 2))
    ls[100:400, 0] = STANCE
    fn[100:400, 0] = 20.0
    ls[500:800, 0] = STANCE
    fn[530:800, 0] = 6.0
    ls[300:450, 1] = STANCE
    fn[300:450, 1] = 4.0
    ls[:50, 1] = STANCE  # from the run's start: no beginning seen
    win = t >= 0.05
    d = stance_load_delays(t, fn, ls, win, 5.0)
    assert d[0] == pytest.approx([0.0, 0.030], abs=1e-12)
    assert d[1] == pytest.approx([0.150], abs=1e-12)
    late = stance_load_delays(t, fn, ls, t >= 0.2, 5.0)  # the window starts inside leg 0's first phase
    assert late[0] == pytest.approx([0.030], abs=1e-12)


def test_swing_clearance_peaks_and_mid_swing():
    """Half-sine swings of peak A_k: the peak is A_k, the least clearance over the middle half A_k sin(pi / 4)
    (the quarter points); a swing cut by the window is left out."""
    n, length = 4000, 400
    clear = np.zeros((n, 2))
    state = np.zeros((n, 2))
    peaks = {0: [(500, 0.031), (1500, 0.027)], 1: [(2500, 0.012)]}
    for leg, swings in peaks.items():
        for i0, amp in swings:
            s = np.arange(length)
            clear[i0:i0 + length, leg] = amp * np.sin(math.pi * (s + 0.5) / length)
            state[i0:i0 + length, leg] = SWING
    state[3900:, 1] = SWING  # runs to the end: cut
    out = swing_clearances(clear, state, np.ones(n, dtype=bool))
    assert [round(a, 6) for a, _ in out[0]] == [0.031, 0.027] and len(out[1]) == 1
    assert out[1][0][0] == pytest.approx(0.012, rel=1e-5)
    assert out[0][0][1] == pytest.approx(0.031 * math.sin(math.pi * 100.5 / length), rel=1e-12)
    assert swing_clearances(clear, state, np.arange(n) >= 700)[0] == [out[0][1]]  # the first swing is cut


def test_joint_limit_margin_and_stop_time(robot):
    q = np.tile(robot.nominal_q, (3, 1))
    q[1, 5] = robot.upper[5] - 0.004
    margin, j = joint_limit_margin(q, robot.lower, robot.upper)
    assert (margin, j) == (pytest.approx(0.004, abs=1e-12), 5)
    q[2, 7] = robot.lower[7] - 0.01
    assert joint_limit_margin(q, robot.lower, robot.upper) == (pytest.approx(-0.01, abs=1e-12), 7)
    t = np.arange(100) * 0.1
    stopped = (t < 5.0) | (t >= 6.3)
    assert settle_after(t, stopped, 5.0) == pytest.approx(1.3)
    assert settle_after(t, t < 5.0, 5.0) == math.inf
    assert settle_after(t, np.ones(100, dtype=bool), 5.0) == 0.0


def test_polygon_and_stability_margin():
    square = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [0, 0.5]], dtype=float)  # an inner point too
    assert polygon_margin([0.5, 0.0], square) == pytest.approx(0.5)
    assert polygon_margin([2.0, 0.0], square) == pytest.approx(-1.0)
    assert polygon_margin([2.0, 2.0], square) == pytest.approx(-math.sqrt(2))
    assert polygon_margin([0.0, 1.0], np.array([[-1, 0], [1, 0.0]])) == pytest.approx(-1.0)  # a segment
    assert polygon_margin([0.0, 0.0], np.array([[-1, 0], [1, 0.0], [0, 0.0]])) == pytest.approx(0.0)  # collinear
    # an equilateral triangle of side s about its centroid: inradius s / (2 sqrt 3)
    s = 0.3
    tri = np.array([[0, s / math.sqrt(3)], [-s / 2, -s / (2 * math.sqrt(3))], [s / 2, -s / (2 * math.sqrt(3))]])
    feet = np.concatenate([tri, [[5.0, 5.0], [6.0, -5.0], [-7.0, 0.0]]])  # far away, unloaded
    loaded = np.array([[1, 1, 1, 0, 0, 0], [1, 1, 1, 1, 1, 1]], dtype=bool)
    m = stability_margin(np.array([[0.0, 0.0], [0.0, 0.0]]), np.stack([feet, feet]), loaded)
    assert m[0] == pytest.approx(s / (2 * math.sqrt(3)), rel=1e-12)
    assert m[1] > 1.0


# ------------------------------------------------------------------------------------- the whole evaluator
V_CMD, V_TRUE, VY, YR = 0.10, 0.106, 0.002, 0.004  # m/s, m/s, m/s, rad/s
START, STOP, END, F = 1.0, 7.0, 9.5, 1.0  # s, s, s, Hz
AMP_Z = 0.002  # m, body height oscillation
SWING_PEAK = (0.025, 0.028, 0.022, 0.030, 0.026, 0.024)  # m, per leg
SLIP_LEG, SLIP = 4, 1.1e-3  # RM slips this far in one stance phase of the window
DIP_LEG, DIP = 2, 7.5  # N: one stance sample of LR
STOP_DELAY = 0.4  # s, walk_state stopping -> stopped


def _leg_states(t: np.ndarray) -> np.ndarray:
    """A tripod: LF RM LR in phase, RF LM RR half a cycle later; per cycle 0.45 stance, 0.05 lift-off, 0.45
    swing, 0.05 touch-down; every leg in stance outside the walk."""
    state = np.zeros((len(t), 6))
    for k in range(6):
        shift = 0.0 if k in (0, 4, 2) else 0.5
        ph = ((t - START) * F + shift) % 1.0
        s = np.select([ph < 0.45, ph < 0.5, ph < 0.95], [STANCE, LIFTOFF, SWING], TOUCHDOWN)
        walking = (t >= START) & (t < STOP)
        state[:, k] = np.where(walking, s, STANCE)
    return state


def _synthetic_walk(robot):
    t = np.arange(int(round(END / H))) * H
    n = len(t)
    x = np.where(t < START, 0.0, V_TRUE * (np.minimum(t, STOP) - START))
    y = np.where(t < START, 0.0, VY * (np.minimum(t, STOP) - START))
    yaw = YR * t
    z = robot.nominal_body_height + AMP_Z * np.sin(2 * math.pi * 2 * F * t)
    body = np.c_[x, y, z]
    state = _leg_states(t)
    r = np.array([leg.foot_radius for leg in robot.legs])
    nominal = robot.foot_positions(robot.nominal_q)
    feet = np.zeros((n, 6, 3))
    for k in range(6):
        st = state[:, k] == STANCE
        # a stance foot stays where it touched down: at the body's position of its phase's midpoint
        runs = np.flatnonzero(np.diff(np.r_[0, st.astype(int), 0]))
        for i0, i1 in zip(runs[::2], runs[1::2]):
            im = (i0 + i1) // 2
            feet[i0:i1, k, :2] = body[im, :2] + nominal[k, :2]
        for j in range(2):  # between stance phases: linear from one foothold to the next
            feet[~st, k, j] = np.interp(t[~st], t[st], feet[st, k, j])
        sw = state[:, k] == SWING
        ph = ((t - START) * F + (0.0 if k in (0, 4, 2) else 0.5)) % 1.0
        feet[:, k, 2] = r[k] + np.where(sw, SWING_PEAK[k] * np.sin(math.pi * (ph - 0.5) / 0.45), 0.0)
    # one stance phase of RM inside the window (from 4.0 s: a stance [4.0, 4.45)) slides SLIP along x
    i_a, i_b = int(round(4.05 / H)), int(round(4.35 / H))
    extra = SLIP * np.clip((np.arange(n) - i_a) / (i_b - i_a), 0.0, 1.0) * (t < 4.45)
    feet[:, SLIP_LEG, 0] += extra
    contact = feet.copy()
    contact[:, :, 2] -= r
    force = np.zeros((n, 6, 3))
    force[:, :, 2] = np.select([state == STANCE, state == SWING], [40.0, 0.0], 20.0)
    force[int(round(5.2 / H)), DIP_LEG, 2] = DIP if state[int(round(5.2 / H)), DIP_LEG] == STANCE else 40.0
    assert state[int(round(5.2 / H)), DIP_LEG] == STANCE and state[int(round(4.2 / H)), SLIP_LEG] == STANCE
    in_contact = (state != SWING).astype(float)
    plant = {"t": t, "body_pos": body, "body_rpy": np.c_[np.zeros(n), np.zeros(n), yaw],
             "q": np.tile(robot.nominal_q, (n, 1)), "foot_pos": feet.reshape(n, -1),
             "contact_point": contact.reshape(n, -1), "contact_force": force.reshape(n, -1), "in_contact": in_contact}
    ws = np.select([t < START, t < STOP, t < STOP + STOP_DELAY], [0, 1, 2], 0).astype(float)
    ctl = {"t": t, "leg_state": state, "walk_state": ws[:, None]}
    vel = np.zeros((n, 3))
    vel[(t >= START) & (t < STOP), 0] = V_CMD
    sch = Schedule(h=H, n_steps=n, pose_cmd=np.zeros((n, 6)), stance_weight=np.ones((n, 6)),
                   swing_target=np.zeros((n, 18)), shove=np.zeros((n, 3)),
                   events={"walk": {"start": START, "stop": STOP, "step_freq": F}},
                   walk=((t >= START) & (t < STOP)).astype(float)[:, None], gait=np.zeros((n, 1)), vel_cmd=vel,
                   step_freq=np.full((n, 1), F), swing_height=np.full((n, 1), 0.03))
    return plant, ctl, sch


AIR_RATE = 2.0e-5  # kg/s per joint drawn by the synthetic actuators


class _Run:
    def __init__(self, plant: dict, controller: dict):
        actuators = {"t": plant["t"], "air_used": np.outer(plant["t"], np.full(24, AIR_RATE))}
        self._topics = {"/plant": plant, "/controller": controller, "/actuators": actuators}

    def signal(self, topic: str) -> dict:
        return self._topics[topic]


def test_eval_walk_on_a_synthetic_tripod_walk(robot):
    from plant_exudyn.terrain import Plane

    plant, ctl, sch = _synthetic_walk(robot)
    crit = {"transient": 1.5, "speed_error_max": 0.1, "heading_drift_max": 0.05, "lateral_drift_max": 0.05,
            "height_rms_max": 0.005, "attitude_rms_max": 1.5, "slip_max": 0.001, "stance_force_min": 5.0,
            "clearance_min": 0.01, "stop_time_max": 2.0, "stopped_force_min": 5.0}
    sc = Scenario("synthetic", {"kind": "walk", "criteria": crit})
    m = {x.name: x for x in eval_walk(sc, robot, _Run(plant, ctl), sch, {},
                                      terrain=Plane(normal=np.array([0.0, 0.0, 1.0]), point=np.zeros(3)))}
    t0, t1 = STOP - 4.0, STOP  # 4 whole cycles after the 1.5 s transient
    yaw0 = YR * START  # the commanded path starts from the pose at the walk's start
    u = np.array([math.cos(yaw0), math.sin(yaw0)])
    d = np.array([V_TRUE, VY]) * (t1 - t0)
    assert m["mean_speed"].value == pytest.approx(u @ d / (t1 - t0), rel=1e-9)
    assert m["speed_error"].value == pytest.approx(u @ d / (t1 - t0) / V_CMD - 1.0, rel=1e-6)
    assert m["speed_error"].passed
    # the air: 24 joints at AIR_RATE over the window's distance along the command
    assert m["air_mass_flow"].value == pytest.approx(24 * AIR_RATE, rel=1e-9)
    assert m["air_per_metre"].value == pytest.approx(24 * AIR_RATE / (u @ d / (t1 - t0)), rel=1e-9)
    assert m["heading_drift"].value == pytest.approx(YR * (t1 - START), rel=1e-9)
    d_all = np.array([V_TRUE, VY]) * (t1 - START)
    assert m["lateral_drift"].value == pytest.approx(abs(np.array([-u[1], u[0]]) @ d_all), rel=1e-9)
    # height: 2 mm sine, RMS 2 / sqrt(2) mm over whole cycles (one extra end sample); the body is level
    assert m["height_rms_error"].value == pytest.approx(AMP_Z / math.sqrt(2), rel=2e-3)
    assert m["attitude_rms_error"].value == pytest.approx(0.0, abs=1e-9)
    assert m["stance_slip_max"].value == pytest.approx(SLIP, rel=1e-9) and not m["stance_slip_max"].passed
    assert m["stance_force_min"].value == DIP and m["stance_force_min"].passed
    # every stance phase carries 40 N from its first sample
    assert m["unloaded_stance_starts"].value == 0 and m["stance_load_delay_max"].value == 0.0
    # swing clearance above flat ground: the least of the per-leg peaks sin(pi (ph - 0.5) / 0.45) sampled
    assert m["swing_clearance_min"].value == pytest.approx(min(SWING_PEAK), rel=1e-4)
    assert m["steps_min"].value == 4  # 4 whole swings of every leg in the 4 cycles
    margin = np.min(np.minimum(robot.nominal_q - robot.lower, robot.upper - robot.nominal_q))
    assert m["joint_limit_margin"].value == pytest.approx(margin, abs=1e-12)
    assert m["stop_time"].value == pytest.approx(STOP_DELAY, abs=1e-9) and m["stop_time"].passed
    assert m["stopped_force_min"].value == 40.0
    assert math.isfinite(m["stability_margin_min"].value) and m["stability_margin_min"].limit == -math.inf
    failed = sorted(k for k, x in m.items() if not x.passed)
    assert failed == ["stance_slip_max"]


def test_eval_walk_too_short_is_not_evaluated(robot):
    plant, ctl, sch = _synthetic_walk(robot)
    sch.events["walk"] = {"start": START, "stop": START + 1.0, "step_freq": F}
    sc = Scenario("synthetic", {"kind": "walk", "criteria": {"speed_error_max": 0.1}})
    out = eval_walk(sc, robot, _Run(plant, ctl), sch, {})
    assert out and all(not x.evaluated for x in out)
    assert all("whole gait cycles" in x.reason for x in out)


def test_air_metrics_of_a_constant_draw():
    # 24 joints drawing 1e-5 kg/s each from t = 0.2 s (zero before), sampled at 1 ms; the window 1 .. 3 s at
    # 0.1 m/s: 2 s x 2.4e-4 kg/s = 4.8e-4 kg over 0.2 m -> 2.4e-3 kg/m, whatever the sampling
    t = np.arange(0.0, 4.0, H)
    rate = np.full(24, 1e-5)
    air = np.outer(np.clip(t - 0.2, 0.0, None), rate)
    m = {x.name: x.value for x in air_metrics(t, air, 1.0005, 3.0005, 0.1, 0.1)}
    assert m["air_mass_flow"] == pytest.approx(24e-5, rel=1e-12)
    assert m["air_per_metre"] == pytest.approx(24e-5 * 2.0 / 0.2, rel=1e-12)
    # no travel along the command: not a number, not a division by zero
    assert np.isnan({x.name: x.value for x in air_metrics(t, air, 1.0, 3.0, 0.0, 0.1)}["air_per_metre"])
    # no travel commanded (turning on the spot): no air per metre at all, the mass flow as before
    spin = {x.name: x for x in air_metrics(t, air, 1.0005, 3.0005, 0.0, commanded_speed=0.0)}
    assert set(spin) == {"air_mass_flow"} and spin["air_mass_flow"].passed
    assert spin["air_mass_flow"].value == pytest.approx(24e-5, rel=1e-12)
