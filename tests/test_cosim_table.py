"""The connection table is the whole system: the disturbance's wrench reaches the plant through it, the run
log records what it declares (cosim.connections.logged_signals), and the target replay (``mcap_case``) reads
the controller's inputs where the log records them, the IMU included. No consumer keeps a second list."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from controller import interface as itf
from cosim.connections import CONNECTIONS, PLANT_SENSORS, Connection, logged_signals, recorded
from cosim.mcap_read import read_run
from cosim.run import ensure_fmus, run_scenario

ROOT = Path(__file__).resolve().parents[1]
BIAS_RPY, BIAS_OMEGA = (0.01, -0.02, 0.03), (0.002, -0.001, 0.004)


@pytest.fixture(scope="module")
def fmus3():
    return ensure_fmus(3)


def test_every_connection_is_recorded_once_per_topic():
    rows = logged_signals()
    for c in CONNECTIONS:  # a replay of any part finds each of its inputs in the log
        r = recorded(c.source, c.output)
        assert r.size == c.size
    keys = [(r.topic, r.field) for r in rows]
    assert len(keys) == len(set(keys))
    assert ("/controller", "imu_rpy") in keys and ("/controller", "imu_omega") in keys
    assert ("/plant", "shove") in keys and ("/plant", "moment") in keys and ("/plant", "tau") in keys
    with pytest.raises(KeyError, match="not recorded"):
        recorded("plant", "nothing")


def test_a_connection_added_to_the_table_is_logged_and_replayed_without_other_edits():
    extra = CONNECTIONS + (Connection("scenario", "gait_phase", "controller", "gait_phase", 6),)
    r = recorded("scenario", "gait_phase", extra)
    assert (r.topic, r.field, r.size) == ("/controller", "gait_phase", 6)


@pytest.fixture(scope="module")
def imu_run(fmus3, tmp_path_factory):
    """A short shove with a biased IMU (no noise): the IMU reads body_rpy + bias exactly."""
    out = tmp_path_factory.mktemp("imu")
    sets = [f"plant.imu_bias_rpy={list(BIAS_RPY)}", f"plant.imu_bias_omega={list(BIAS_OMEGA)}",
            "scenario.settle=0.02", "scenario.shove.duration=0.03"]
    return run_scenario("shove", out_dir=out, duration=0.08, fmus=fmus3, plots=False, sets=sets)


def test_replayed_imu_run_gets_the_logged_imu_values(imu_run):
    from cosim.target.check import LAY_IN, mcap_case

    assert imu_run.outcome.error is None
    run = read_run(imu_run.mcap)
    plant, ctrl = run.signal("/plant"), run.signal("/controller")
    case = mcap_case(imu_run.mcap)
    u = case.u
    n = u.shape[0]
    assert n == imu_run.schedule.n_steps
    # the IMU model (plant_exudyn.imu) without noise: attitude + bias, independent of the log's IMU field
    np.testing.assert_array_equal(u[:, LAY_IN["imu_rpy"]], plant["body_rpy"][:n] + np.array(BIAS_RPY))
    np.testing.assert_array_equal(u[:, LAY_IN["imu_rpy"]], ctrl["imu_rpy"][:n])
    assert np.all(np.abs(u[:, LAY_IN["imu_omega"]] - np.array(BIAS_OMEGA)) < 0.5)
    assert np.abs(u[:, LAY_IN["imu_omega"]]).min() > 0  # not the zeros a replay used to feed
    np.testing.assert_array_equal(u[:, LAY_IN["q"]], plant["q"][:n])
    np.testing.assert_array_equal(u[:, LAY_IN["pose_cmd"]], imu_run.schedule.pose_cmd[:n])
    assert np.all(u[:, LAY_IN["dt"]] == 1e-3)


def test_the_shove_reaches_the_plant_through_the_table(imu_run, fmus3, tmp_path):
    """The same run without the disturbance's connections: no wrench, the body stays where it was."""
    run = read_run(imu_run.mcap)
    np.testing.assert_array_equal(run.signal("/plant")["shove"], imu_run.schedule.shove)
    assert imu_run.schedule.shove.any()
    table = tuple(c for c in CONNECTIONS if c.source != "disturbance")
    sets = ["scenario.settle=0.02", "scenario.shove.duration=0.03"]
    quiet = run_scenario("shove", out_dir=tmp_path, duration=0.08, fmus=fmus3, plots=False, sets=sets,
                         connections=table)
    y_shoved = run.signal("/plant")["body_pos"][-1, 1] - run.signal("/plant")["body_pos"][0, 1]
    y_quiet = quiet.run.signal("/plant")["body_pos"][-1, 1] - quiet.run.signal("/plant")["body_pos"][0, 1]
    assert y_shoved > 10 * abs(y_quiet) and y_shoved > 1e-4
    assert "shove" not in quiet.run.signal("/plant")


#: modules that derive their signals from the table: none of them may hold a literal list of signal names
DERIVED = ("cosim/master.py", "cosim/exchange.py", "cosim/step_log.py", "cosim/target/check.py", "cosim/ssp.py",
           "cosim/ssp_run.py")


def _signal_names() -> set[str]:
    names = {s.name for s in itf.INPUTS + itf.OUTPUTS} | {f for f, _ in PLANT_SENSORS}
    names |= {c.input for c in CONNECTIONS} | {c.output for c in CONNECTIONS} | {"shove"}
    return names - {"dt"}


def second_lists(path: Path) -> list[str]:
    """Literal tuples/lists/sets/dicts in ``path`` holding two or more signal names (a second signal list)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = _signal_names()
    found = []
    for node in ast.walk(tree):
        elts = None
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            elts = node.elts
        elif isinstance(node, ast.Dict):
            elts = [k for k in node.keys if k is not None]
        if elts is None:
            continue
        hits = {e.value for e in elts if isinstance(e, ast.Constant) and isinstance(e.value, str) and e.value in names}
        if len(hits) >= 2:
            found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {sorted(hits)}")
    return found


def test_no_second_signal_list_in_the_modules_derived_from_the_table(tmp_path):
    offenders = [x for rel in DERIVED if (ROOT / rel).exists() for x in second_lists(ROOT / rel)]
    assert offenders == [], "a signal list outside cosim/connections.py: derive it from the table"
    bad = tmp_path / "m.py"  # the check finds one
    bad.write_text('FIELDS = ("q", "qd", "stance_weight")\nx = {"imu_rpy": 3, "body_pos": 3}\n')
    assert len(second_lists_at(bad)) == 2


def second_lists_at(path: Path) -> list[str]:
    global ROOT
    saved, ROOT = ROOT, path.parent
    try:
        return second_lists(path)
    finally:
        ROOT = saved
