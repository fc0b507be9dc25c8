"""MCAP run log: read-back, message counts, official Foxglove schemas, killed-run recovery, /tf kinematics.

Data: a short run of the real Exudyn plant (joint PD about the nominal pose, one lateral shove), logged
through cosim.mcap_log / cosim.foxglove exactly as the master does.
"""
from __future__ import annotations

import jsonschema
import numpy as np
import pytest

from controller.description.model import rpy_matrix
from cosim.foxglove import SCHEMAS, _convex_hull_xy, quat_from_rpy
from cosim.mcap_log import FOXGLOVE_TOPICS, LogError, RunLogger, read_run
from tests._cosim_support import PLANT_FIELDS, log_plant_run, official_schema

T_END = 0.4


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "plant.mcap"
    rec = log_plant_run(path, t_end=T_END, kill_after=0.25, flush_period=0.1)
    return path, rec


def test_every_topic_reads_back_with_counts_matching_steps(logged):
    path, rec = logged
    run = read_run(path)
    assert run.finished
    n = int(round(T_END / 1e-3))
    assert run.count("/plant") == n == len(rec["t_ns"])
    assert run.count("/tf") == 31 * len(range(0, n, 10))  # world->body, 24 joints, 6 feet at 100 Hz
    assert run.count("/scene") == len(range(0, n, 20))
    assert run.count("/log") == rec["counts"]["/log"] >= 2
    assert {t: run.schemas[t] for t in FOXGLOVE_TOPICS} == FOXGLOVE_TOPICS
    sig = run.signal("/plant")
    for f, size in PLANT_FIELDS.items():
        assert sig[f].shape == (n, size)
        np.testing.assert_array_equal(sig[f], rec[f])  # JSON float round trip is exact (shortest repr)
    np.testing.assert_array_equal(np.round(sig["t"] * 1e9).astype(np.int64), rec["t_ns"])
    assert run.attachments["robot3.urdf"].startswith(b"<?xml")
    assert run.meta("scenario") == {"name": "plant-only", "t_end": T_END}


@pytest.mark.parametrize("topic", sorted(FOXGLOVE_TOPICS))
def test_foxglove_messages_validate_against_official_schemas(logged, topic):
    path, _ = logged
    run = read_run(path)
    name = FOXGLOVE_TOPICS[topic]
    official = official_schema(name)
    assert official["title"] == name
    validator = jsonschema.Draft7Validator(official)
    msgs = run.messages(topic)
    assert msgs
    for m in msgs:
        errors = list(validator.iter_errors(m))
        assert not errors, f"{topic}: {errors[0].message}"
    # the schema declared inside the MCAP accepts the same messages
    own = jsonschema.Draft7Validator(SCHEMAS[name])
    assert all(own.is_valid(m) for m in msgs)


def test_official_schema_rejects_malformed_messages():
    v = jsonschema.Draft7Validator(official_schema("foxglove.Log"))
    assert not v.is_valid({"timestamp": {"sec": 0, "nsec": 1_000_000_000}, "level": 2, "message": "x"})
    assert not v.is_valid({"timestamp": {"sec": 0, "nsec": 0}, "level": 7, "message": "x"})
    ft = jsonschema.Draft7Validator(official_schema("foxglove.FrameTransform"))
    assert not ft.is_valid({"translation": {"x": "0"}})


def test_killed_run_is_readable_up_to_last_flush(logged):
    path, rec = logged
    killed = read_run(str(path) + ".killed")
    assert not killed.finished
    n = killed.count("/plant")
    # everything up to the last flush before the kill is there; at most the chunk in progress is lost
    last_flush = max(f for f in rec["flushed_ns"] if f <= 0.25e9)
    assert n >= int(last_flush / 1e6) + 1
    assert n <= rec["n_logged"]
    sig = killed.signal("/plant")
    np.testing.assert_array_equal(sig["body_pos"], rec["body_pos"][:n])
    assert killed.attachments["robot3.urdf"].startswith(b"<?xml")


def test_tf_chain_reproduces_plant_foot_positions(logged):
    """Compose /tf world->body->...->foot and compare with the plant's own foot-sphere centres (Exudyn)."""
    path, rec = logged
    run = read_run(path)
    msgs = run.messages("/tf")
    robot = rec["robot"]
    by_time: dict[int, dict[str, dict]] = {}
    for m in msgs:
        t = m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"]
        by_time.setdefault(t, {})[m["child_frame_id"]] = m

    def mat(qd):
        x, y, z, w = qd["x"], qd["y"], qd["z"], qd["w"]
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

    checked = 0
    for t_ns, frames in list(by_time.items())[::5]:
        k = int(t_ns // 1_000_000)
        for leg_i, leg in enumerate(robot.legs):
            chain, name = [], leg.foot_link
            while name != "world":
                m = frames[name]
                chain.append(m)
                name = m["parent_frame_id"]
            r, p = np.eye(3), np.zeros(3)
            for m in reversed(chain):
                tr = m["translation"]
                p = p + r @ np.array([tr["x"], tr["y"], tr["z"]])
                r = r @ mat(m["rotation"])
            np.testing.assert_allclose(p, rec["foot_pos"][k].reshape(6, 3)[leg_i], atol=1e-6)
            checked += 1
    assert checked >= 6 * 8


def test_body_quaternion_matches_rpy_matrix():
    rng = np.random.default_rng(1)
    for _ in range(20):
        rpy = rng.uniform(-1, 1, 3)
        x, y, z, w = quat_from_rpy(rpy)
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(r, rpy_matrix(rpy), atol=1e-12)


def test_scene_arrows_follow_foot_forces(logged):
    path, rec = logged
    run = read_run(path)
    scene = run.messages("/scene")
    k = 20  # second scene message = step 20
    ent = scene[1]["entities"][0]
    forces = rec["contact_force"][k].reshape(6, 3)
    loaded = rec["in_contact"][k] > 0.5
    assert len(ent["arrows"]) == int(loaded.sum())
    for a, f in zip(ent["arrows"], forces[loaded]):
        o = a["pose"]["orientation"]
        x, y, z, w = o["x"], o["y"], o["z"], o["w"]
        ex = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)])  # rotated +x axis
        np.testing.assert_allclose(ex, f / np.linalg.norm(f), atol=1e-9)
        assert a["shaft_length"] + a["head_length"] == pytest.approx(0.004 * np.linalg.norm(f))
    # support polygon: the convex hull of the loaded contact points, closed loop
    (line,) = ent["lines"]
    assert line["type"] == 1 and len(line["points"]) == 6  # six feet on flat ground: a hexagon


def test_convex_hull_against_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(30):
        pts = rng.uniform(-1, 1, (7, 2))
        hull = _convex_hull_xy(pts)
        # every point lies on the left of (or on) each counter-clockwise hull edge
        for a, b in zip(hull, np.roll(hull, -1)):
            e = pts[b] - pts[a]
            cross = e[0] * (pts[:, 1] - pts[a, 1]) - e[1] * (pts[:, 0] - pts[a, 0])
            assert np.all(cross >= -1e-12)


def test_logger_misuse_raises_clear_errors(tmp_path):
    with RunLogger(tmp_path / "x.mcap") as log:
        with pytest.raises(LogError, match="not declared"):
            log.signals("/nope", 0, {})
        log.add_signal_topic("/a", {"v": 2})
        with pytest.raises(LogError, match="already declared"):
            log.add_signal_topic("/a", {"v": 2})
        with pytest.raises(ValueError, match="log level"):
            log.log(0, "LOUD", "x")
    with pytest.raises(LogError, match="after the log was finished"):
        log.signals("/a", 0, {"v": [1.0, 2.0]})
    assert read_run(tmp_path / "x.mcap").finished
