"""A short tripod walk through the whole co-simulation (FMUs + Exudyn plant): the walking commands reach the
controller, the robot moves forward at the commanded speed after the start transient (measured here from the
plant's log, independently of cosim.walk_metrics), every leg steps per the controller's leg_state, the posture
stays within its bounds, and the run's figures, /scene footholds and summary are written."""
from __future__ import annotations

import numpy as np
import pytest

from controller.description import load_robot
from cosim.walk_metrics import STANCE, SWING

V = 0.10  # m/s
START, STOP, AFTER = 0.3, 3.3, 2.2  # s: three gait cycles of walking at the default 1 Hz, and the stop
SETS = [f"scenario.walk.start={START}", f"scenario.walk.stop={STOP}", f"scenario.walk.after={AFTER}",
        f"scenario.walk.velocity=[{V}, 0.0, 0.0]", "scenario.criteria.transient=1.0"]


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    from cosim.run import run_scenario

    out = tmp_path_factory.mktemp("walk")
    return run_scenario("walk", out_dir=out, sets=SETS, build=False)


def test_the_commands_reach_the_controller(walked):
    c = walked.run.signal("/controller")
    sch = walked.schedule
    n = len(c["t"])
    for name in ("walk", "gait", "vel_cmd", "step_freq", "swing_height"):
        np.testing.assert_array_equal(c[name], getattr(sch, name)[:n])
    on = (c["t"] >= START) & (c["t"] < STOP)
    assert np.all(c["walk"][on] == 1.0) and np.all(c["walk"][~on] == 0.0)
    assert np.all(c["vel_cmd"][on] == [V, 0.0, 0.0])


def test_the_robot_walks_forward_at_the_command(walked):
    p, c = walked.run.signal("/plant"), walked.run.signal("/controller")
    assert walked.outcome.error is None, walked.outcome.error
    t = p["t"]
    t0, t1 = STOP - 2.0, STOP  # two whole cycles after the 1 s transient
    i0, i1 = np.searchsorted(t, [t0, t1])
    speed = (p["body_pos"][i1, 0] - p["body_pos"][i0, 0]) / (t[i1] - t[i0])
    assert abs(speed / V - 1.0) <= 0.10, speed
    m = {x["name"]: x for x in walked.summary["metrics"]}
    assert m["mean_speed"]["value"] == pytest.approx(speed, rel=0.02)  # the metric: along the commanded heading
    # every leg swung at least once, and was in stance at the start and once stopped
    state = np.rint(c["leg_state"]).astype(int)
    assert all(np.any(state[:, k] == SWING) for k in range(6))
    assert np.all(state[0] == STANCE) and np.all(state[-1] == STANCE)
    assert m["steps_min"]["value"] >= 1 and m["steps_min"]["passed"]
    assert int(round(c["walk_state"][-1, 0])) == 0  # stopped by the end


def test_posture_bounds_while_walking(walked):
    m = {x["name"]: x for x in walked.summary["metrics"]}
    assert m["height_rms_error"]["value"] <= 0.005 and m["attitude_rms_error"]["value"] <= 1.5
    o = walked.summary["outcome"]
    assert not o["fell"] and not o["tipped"]
    robot = load_robot()
    p = walked.run.signal("/plant")
    assert np.max(np.abs(p["body_pos"][:, 2] - robot.nominal_body_height)) < 0.02


def test_outputs_of_a_walking_run(walked):
    names = {p.name for p in walked.plots}
    assert {"gait_diagram.png", "walk_tracking.png", "summary.png"} <= names
    # the air drawn from the supply: per metre is the flow over the speed along the command, and the joints'
    # drawn air only grows (the supply pressure is above every chamber's)
    m = {x["name"]: x["value"] for x in walked.summary["metrics"]}
    assert m["air_mass_flow"] > 0
    assert m["air_per_metre"] == pytest.approx(m["air_mass_flow"] / m["mean_speed"], rel=1e-9)
    total = walked.run.signal("/actuators")["air_used"].sum(axis=1)
    assert total[0] >= 0 and np.all(np.diff(total) >= 0)
    assert not any("air used per metre" in n for n in walked.summary["notes"])
    scene = walked.run.messages("/scene")
    # while walking, the swing targets and touch-down points are drawn as spheres beside the COP
    assert max(len(s["entities"][0]["spheres"]) for s in scene) > 3
