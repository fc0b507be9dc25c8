"""Scenario files -> schedules, --set parsing, and the metric building blocks against closed forms."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from controller.description import LEG_NAMES, load_robot
from cosim.connections import CONNECTIONS, Connection, check_table
from cosim.metrics import Metric, _prefilter, contact_slip, rpy_matrices, slip_history, torque_ranges
from cosim.run import parse_sets
from cosim.scenario import ScenarioError, list_scenarios, load_scenario

H = 1e-3


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_bundled_scenarios_are_listed():
    assert set(list_scenarios()) == {"stand", "shove", "payload", "posture", "leg_lift", "terrain", "terrain_rough",
                                     "slope", "walk", "walk_wave", "walk_ripple", "walk_turn", "walk_rough",
                                     "walk_slope", "walk_shove"}


def test_walk_schedule_commands_the_gait(robot):
    """walk = 1 on [start, stop), the gait's index in the controller's gait table, the velocity command inside
    the walk only (with a change), the controller's start values of step_freq and swing_height; every other
    kind holds the controller's input start values (no walk)."""
    from controller.gait import GAITS
    from controller.interface import INPUTS

    start = {s.name: np.asarray(s.start_vector(), dtype=float) for s in INPUTS}
    sc = load_scenario("walk", {"walk.gait": "wave", "walk.changes": [{"time": 5.0, "velocity": [0.05, 0.01, 0.1]}]})
    sch = sc.schedule(robot, H)
    t = sch.t
    on = (t >= 1.0 - 1e-12) & (t < 13.0 - 1e-12)
    assert sch.n_steps == int(round(16.0 / H))
    np.testing.assert_array_equal(sch.walk[:, 0], on.astype(float))
    assert np.all(sch.gait == [g.name for g in GAITS].index("wave"))
    np.testing.assert_array_equal(sch.vel_cmd[on & (t < 5.0 - 1e-12)], np.tile([0.10, 0.0, 0.0], (4000, 1)))
    np.testing.assert_array_equal(sch.vel_cmd[on & (t >= 5.0 - 1e-12)], np.tile([0.05, 0.01, 0.1], (8000, 1)))
    assert np.all(sch.vel_cmd[~on] == 0.0)
    assert np.all(sch.step_freq == start["step_freq"]) and np.all(sch.swing_height == start["swing_height"])
    assert sch.events["walk"]["start"] == 1.0 and sch.events["walk"]["stop"] == 13.0
    for kind_file in ("stand", "shove"):
        other = load_scenario(kind_file).schedule(robot, H, duration=0.01)
        for name in ("walk", "gait", "vel_cmd", "step_freq", "swing_height"):
            np.testing.assert_array_equal(getattr(other, name), np.tile(start[name], (10, 1)))
    shoved = load_scenario("walk_shove").schedule(robot, H)
    assert [round(e[0], 9) for e in shoved.events["shoves"]] == [7.0] and shoved.shove[:, 1].max() == 30.0
    with pytest.raises(ScenarioError, match="gaits are"):
        load_scenario("walk", {"walk.gait": "gallop"}).schedule(robot, H)
    with pytest.raises(ScenarioError, match="inside the walk"):
        load_scenario("walk", {"walk.changes": [{"time": 14.0, "velocity": [0.0, 0.0, 0.0]}]}).schedule(robot, H)
    with pytest.raises(ScenarioError, match="forward m/s"):
        load_scenario("walk", {"walk.velocity": [0.1, 0.0]}).schedule(robot, H)


def test_walking_scenarios_run_the_controller_defaults():
    for name in list_scenarios():
        sc = load_scenario(name)
        if sc.kind == "walk":
            assert "controller" not in sc.data, name


def test_shove_schedule_is_the_papers_experiment(robot):
    sc = load_scenario("shove")
    sch = sc.schedule(robot, H)
    assert sch.n_steps == int(round((1.0 + 5 * 3.0) / H))
    # five pushes of 40 N for 0.25 s, from the robot's right towards its left (+y): 10 N s each
    np.testing.assert_allclose(sch.shove[:, 1].sum() * H, 5 * 40.0 * 0.25, rtol=1e-9)
    assert np.all(sch.shove[:, [0, 2]] == 0) and np.all(sch.shove[:, 1] >= 0)
    assert [round(e[0], 9) for e in sch.events["shoves"]] == [1.0, 4.0, 7.0, 10.0, 13.0]
    on = np.flatnonzero(np.diff((sch.shove[:, 1] > 0).astype(int)) == 1) + 1
    np.testing.assert_allclose(on * H, [1.0, 4.0, 7.0, 10.0, 13.0])


def test_overrides_and_duration_cut(robot):
    sc = load_scenario("shove", {"shove.count": 2, "shove.force": 30.0})
    sch = sc.schedule(robot, H)
    assert len(sch.events["shoves"]) == 2 and sch.shove.max() == 30.0
    sch = load_scenario("shove").schedule(robot, H, duration=5.0)
    assert len(sch.events["shoves"]) == 2 and sch.n_steps == 5000
    with pytest.raises(ScenarioError, match="not a table"):
        load_scenario("shove", {"kind.x": 1})
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("no_such_scenario")


def test_posture_steps(robot):
    sch = load_scenario("posture").schedule(robot, H)
    steps = sch.events["steps"]
    assert [s[1] for s in steps] == ["x", "y", "z", "roll", "pitch", "yaw"]
    for t0, axis, value, hold in steps:
        i = ["x", "y", "z", "roll", "pitch", "yaw"].index(axis)
        k = int(round((t0 + 0.5) / H))
        assert sch.pose_cmd[k, i] == pytest.approx(0.03 if i < 3 else np.deg2rad(5.0))
        assert np.count_nonzero(sch.pose_cmd[k]) == 1
        assert sch.pose_cmd[int(round((t0 + hold + 0.5) / H)), i] == 0.0


def test_leg_lift_reaches_the_tripod_and_back(robot):
    sc = load_scenario("leg_lift")
    sch = sc.schedule(robot, H)
    p = sc.data["leg_lift"]
    t_tripod = sc.settle + 2 * p["phase"] + 2 * p["ramp"] + 0.1
    w = sch.stance_weight[int(round(t_tripod / H))]
    stance = {LEG_NAMES[i] for i in np.flatnonzero(w == 1.0)}
    assert stance == {"LF", "RM", "LR"} and np.all(w[[LEG_NAMES.index(x) for x in ("RF", "LM", "RR")]] == 0)
    # lifted feet are targeted lift_height above their nominal position, stance feet at it
    nominal = robot.foot_positions(robot.nominal_q)
    tgt = sch.swing_target[int(round(t_tripod / H))].reshape(6, 3)
    for i, leg in enumerate(LEG_NAMES):
        dz = p["lift_height"] if leg in ("RF", "LM", "RR") else 0.0
        np.testing.assert_allclose(tgt[i], nominal[i] + [0, 0, dz], atol=1e-12)
    np.testing.assert_array_equal(sch.stance_weight[-1], np.ones(6))
    # stance counts 6 -> 5 -> 4 -> 3 -> 6 over the phases
    counts = [int(np.sum(sch.stance_weight[int(round((sc.settle + k * p["phase"] + 1.0) / H))] == 1.0))
              for k in range(4)]
    assert counts == [5, 4, 3, 6]
    # the load ramps are continuous: no jump larger than h / ramp per step
    assert np.max(np.abs(np.diff(sch.stance_weight, axis=0))) <= H / p["ramp"] + 1e-12
    # swing targets: smoothstep profiles (peak speed 1.5 x the ramp's mean speed, zero speed where they start
    # and stop, so a foot arrives slowly), ending touchdown_depth below the nominal foot
    t_down = sc.settle + 3 * p["phase"]
    k_down, k_end = int(round(t_down / H)), int(round((t_down + p["touchdown_ramp"]) / H))
    for i in (LEG_NAMES.index(x) for x in ("RF", "LM", "RR")):
        z = sch.swing_target[:, 3 * i + 2]
        v = np.diff(z) / H
        peak = 1.5 * (p["lift_height"] + p["touchdown_depth"]) / p["touchdown_ramp"]
        assert np.max(np.abs(v[k_down:k_end])) == pytest.approx(peak, rel=1e-2)
        assert abs(v[k_end - 1]) < 0.02 * peak  # one step before the end: 6 h / touchdown_ramp of the peak
        assert z[-1] == pytest.approx(nominal[i, 2] - p["touchdown_depth"], abs=1e-12)
        # the load ramps back only once the target has stopped
        assert sch.stance_weight[k_end, i] < 1e-12 and sch.stance_weight[-1, i] == 1.0


def test_payload_pushups(robot):
    sc = load_scenario("payload")
    sch = sc.schedule(robot, H)
    z = sch.pose_cmd[:, 2]
    assert np.all(z[: int(sc.settle / H)] == 0)
    assert z.max() == pytest.approx(0.02, abs=1e-6) and z.min() == pytest.approx(-0.02, abs=1e-6)
    assert sc.part_overrides("plant") == {"payload_mass": robot.published["payload_mass"]}
    # one controller for every experiment: the scenario files set nothing of the controller (the supported
    # mass is learnt online, m_est_online)
    assert sc.part_overrides("controller") == {}


def test_parse_sets():
    s = parse_sets(["controller.Kp[1]=3000", "plant.mu=0.6", "scenario.posture.axes=['z']", "actuators.mode=pwm"])
    assert s["controller"] == {"Kp[1]": 3000} and s["plant"] == {"mu": 0.6}
    assert s["scenario"] == {"posture.axes": ["z"]} and s["actuators"] == {"mode": "pwm"}
    with pytest.raises(ScenarioError, match="NAME=VALUE"):
        parse_sets(["controller.Kp"])
    with pytest.raises(ScenarioError, match="must start with"):
        parse_sets(["gains.Kp=1"])


def test_connection_table_is_gauss_seidel_and_complete():
    check_table()
    targets = {(c.target, c.input) for c in CONNECTIONS}
    assert {("controller", "q"), ("controller", "qd"), ("actuators", "duty"), ("plant", "tau")} <= targets
    with pytest.raises(ValueError, match="Gauss-Seidel"):
        check_table(CONNECTIONS + (Connection("actuators", "tau", "controller", "pose_cmd2", 24),))
    with pytest.raises(ValueError, match="fed twice"):
        check_table(CONNECTIONS + (Connection("plant", "q", "controller", "q", 24),))


def test_prefilter_matches_scipy_lsim():
    t = np.arange(0, 3, H)
    u = np.where(t > 0.5, 0.03, 0.0) + 0.01 * np.sin(3 * t)
    omega = 8.0
    y = _prefilter(t, u, omega)
    _, y_ref, _ = signal.lsim(([omega**2], [1, 2 * omega, omega**2]), u, t, interp=False)
    np.testing.assert_allclose(y, y_ref, atol=1e-9)


def _standing_plant(robot, n=200):
    feet = robot.foot_positions(robot.nominal_q) + [0, 0, 0.23]
    r = np.array([leg.foot_radius for leg in robot.legs])
    return {"t": np.arange(n) * H, "body_rpy": np.zeros((n, 3)), "q": np.tile(robot.nominal_q, (n, 1)),
            "foot_pos": np.tile(feet.reshape(-1), (n, 1)),
            "contact_point": np.tile((feet - np.c_[np.zeros((6, 2)), r]).reshape(-1), (n, 1)),
            "in_contact": np.ones((n, 6))}


def test_slip_zero_standing_and_exact_for_sliding(robot):
    p = _standing_plant(robot)
    assert np.max(contact_slip(robot, p, 0.0, 0.2, every=1)) < 1e-12
    slide = np.linspace(0.0, 0.003, 200)
    p["foot_pos"] = p["foot_pos"].copy()
    p["contact_point"] = p["contact_point"].copy()
    p["foot_pos"][:, 0] += slide  # foot 1 slides 3 mm in x without rotating
    p["contact_point"][:, 0] += slide
    s = contact_slip(robot, p, 0.0, 0.2, every=1)
    assert s[0] == pytest.approx(0.003, rel=1e-9) and np.all(s[1:] < 1e-12)


def test_rolling_is_not_slip(robot):
    """The body (and so every foot) rolls by theta about x while each centre moves by -r theta in y: pure rolling."""
    n = 200
    p = _standing_plant(robot, n)
    theta = np.linspace(0.0, 0.1, n)  # rad; the contact point moves 2 mm on the ground
    p["body_rpy"] = np.c_[theta, np.zeros((n, 2))]
    r = robot.legs[0].foot_radius
    fp = p["foot_pos"].reshape(n, 6, 3).copy()
    fp[:, :, 1] -= (r * theta)[:, None]
    p["foot_pos"] = fp.reshape(n, -1)
    cp = fp.copy()
    cp[:, :, 2] -= r
    p["contact_point"] = cp.reshape(n, -1)
    s = contact_slip(robot, p, 0.0, 0.2, every=1)
    assert np.max(s) < 2e-6  # second order in the step; the contact point itself moved r theta = 2 mm
    assert r * 0.1 == pytest.approx(0.002)


def _slip_history_loop(robot, plant, t0, t1, every):
    """A second implementation of slip_history: one interval and one leg at a time (the definition)."""
    from controller.description.model import rpy_matrix
    from cosim.metrics import foot_rotations

    t = plant["t"]
    idx = np.flatnonzero((t >= t0 - 1e-9) & (t < t1 - 1e-9))[::every]
    rb = [rpy_matrix(a) for a in plant["body_rpy"][idx]]
    rf = foot_rotations(robot, plant["q"][idx])
    c = plant["foot_pos"][idx].reshape(len(idx), 6, 3)
    p = plant["contact_point"][idx].reshape(len(idx), 6, 3)
    on = plant["in_contact"][idx] > 0.5
    acc, out = np.zeros((6, 2)), []
    for k in range(len(idx) - 1):
        for leg in range(6):
            if on[k, leg] and on[k + 1, leg]:
                dr = (rb[k + 1] @ rf[k + 1, leg]) @ (rb[k] @ rf[k, leg]).T
                phi = 0.5 * np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]])
                arm = 0.5 * ((p[k, leg] - c[k, leg]) + (p[k + 1, leg] - c[k + 1, leg]))
                acc[leg] += (c[k + 1, leg] - c[k, leg] + np.cross(phi, arm))[:2]
        out.append(np.hypot(acc[:, 0], acc[:, 1]))
    return t[idx[1:]], np.array(out)


@pytest.mark.parametrize("every", [1, 7])
def test_slip_history_matches_the_loop_definition(robot, every):
    """The vectorised slip history against the interval-by-interval definition on a random walk of the body,
    the joints and the feet, with feet loading and unloading."""
    rng = np.random.default_rng(5)
    n = 300
    p = _standing_plant(robot, n)
    p["body_rpy"] = np.cumsum(rng.normal(0.0, 2e-3, (n, 3)), axis=0)
    p["q"] = p["q"] + np.cumsum(rng.normal(0.0, 2e-3, (n, 24)), axis=0)
    p["foot_pos"] = p["foot_pos"] + np.cumsum(rng.normal(0.0, 1e-4, (n, 18)), axis=0)
    p["contact_point"] = p["contact_point"] + np.cumsum(rng.normal(0.0, 1e-4, (n, 18)), axis=0)
    p["in_contact"] = (rng.random((n, 6)) > 0.2).astype(float)
    t_ref, ref = _slip_history_loop(robot, p, 0.01, 0.29, every)
    t, got = slip_history(robot, p, 0.01, 0.29, every)
    assert np.array_equal(t, t_ref) and got.shape == ref.shape and ref.max() > 1e-4
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


def test_rpy_matrices_match_rpy_matrix():
    from controller.description.model import rpy_matrix

    a = np.random.default_rng(2).uniform(-3.0, 3.0, (40, 3))
    np.testing.assert_allclose(rpy_matrices(a), [rpy_matrix(x) for x in a], rtol=0, atol=1e-15)


def test_metric_comparisons():
    assert Metric("a", 1.0, 2.0, "<").passed and not Metric("a", 2.0, 2.0, "<").passed
    assert Metric("a", 2.0, 2.0, "<=").passed and Metric("a", 3.0, 2.0, ">").passed
    assert not Metric("a", float("nan"), 2.0, "<").passed and not Metric("a", np.inf, 1.0, ">=").passed


def test_torque_ranges_from_actuator_curve(robot):
    rng = torque_ranges(robot, {})
    j = robot.joints[0]
    from controller.interface import PARAMS
    p = {s.name: s.start_vector()[0] for s in PARAMS}
    f_lo, f_hi, k, d0 = (p[n] for n in ("act_F_lo", "act_F_hi", "act_k", "act_d0"))
    force = [f_lo + (f_hi - f_lo) / (1 + np.exp(-k * (d - d0))) for d in (0.0, 1.0)]  # the curve at duty 0, 1
    expected = j.actuator.n_cylinders * (force[1] - force[0]) * abs(j.actuator.moment_arm(robot.nominal_q[0]))
    assert rng[0] == pytest.approx(expected, rel=1e-12) and np.all(rng > 0)
    assert rng[0] < j.actuator.n_cylinders * (f_hi - f_lo) * abs(j.actuator.moment_arm(robot.nominal_q[0]))


def test_support_plane_of_the_terrain_criteria_is_the_least_squares_plane():
    """cosim.metrics._plane_frames: contact points on a known plane give its normal and centroid exactly;
    points off a plane give the least-squares plane (a second implementation: numpy lstsq)."""
    from cosim.metrics import _plane_frames

    rng = np.random.default_rng(4)
    xy = rng.uniform(-0.3, 0.3, (5, 6, 2))
    a, b, d = 0.2, -0.1, 0.05
    z = a * xy[..., 0] + b * xy[..., 1] + d
    pts = np.concatenate([xy, z[..., None]], axis=2)
    normal, centroid = _plane_frames(pts)
    expect = np.array([-a, -b, 1.0]) / np.linalg.norm([-a, -b, 1.0])
    np.testing.assert_allclose(normal, np.tile(expect, (5, 1)), atol=1e-12)
    np.testing.assert_allclose(centroid, pts.mean(axis=1), atol=1e-15)
    pts[..., 2] += rng.normal(0, 0.01, (5, 6))
    normal, _ = _plane_frames(pts)
    for k in range(5):
        coef = np.linalg.lstsq(np.c_[pts[k, :, :2], np.ones(6)], pts[k, :, 2], rcond=None)[0]
        ref = np.array([-coef[0], -coef[1], 1.0])
        np.testing.assert_allclose(normal[k], ref / np.linalg.norm(ref), atol=1e-12)


def test_attitude_sensor_equipment_selects_the_sensor():
    """A scenario whose robot carries the attitude sensor ([sensors] attitude = true) runs the controller with
    attitude_source 1; no scenario file sets anything else of the controller."""
    for name in ("slope", "walk_slope"):
        assert load_scenario(name).part_overrides("controller") == {"attitude_source": 1.0}
    for name in list_scenarios():
        if name not in ("slope", "walk_slope"):
            assert load_scenario(name).part_overrides("controller") == {}, name
