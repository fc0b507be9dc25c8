"""MCAP run log (foxglove-sdk writer): read-back, message counts, official Foxglove schemas (protobuf in the
file, every message valid against the official JSON schemas), the signal wire format against the protobuf
library, a SIGKILLed run readable up to its last flush, /tf kinematics, /scene geometry.

Data: a short run of the real Exudyn plant (joint PD about the nominal pose, one lateral shove), logged
through cosim.mcap_log / cosim.foxglove exactly as the master does.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.description import load_robot
from controller.description.model import rpy_matrix
from cosim.foxglove import TfTree, _convex_hull_xy, quat_from_rpy
from cosim.log_schemas import FOXGLOVE_TOPICS, SignalLayout, foxglove_schema, timestamp_field
from cosim.signal_groups import CombinedLayout
from cosim.mcap_log import LogError, RunLogger
from cosim.mcap_read import RunFileError, protobuf_decoder, read_run
from cosim.scenario import load_scenario
from cosim.step_log import StepLogger
from _cosim_support import PLANT_FIELDS, foxglove_errors, log_plant_run, official_schema

T_END = 0.4


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "plant.mcap"
    rec = log_plant_run(path, t_end=T_END, flush_period=0.1)
    return path, rec


def test_every_topic_reads_back_with_counts_matching_steps(logged):
    path, rec = logged
    run = read_run(path)
    assert run.finished
    n = int(round(T_END / 1e-3))
    assert run.count("/plant") == n == len(rec["t_ns"])
    assert run.count("/tf") == len(range(0, n, 10))  # one FrameTransforms (31 frames) per tick at 100 Hz
    assert run.count("/scene") == len(range(0, n, 20))
    assert run.count("/log") == rec["counts"]["/log"] >= 2
    assert {t: run.schemas[t] for t in FOXGLOVE_TOPICS} == FOXGLOVE_TOPICS
    assert run.schemas["/plant"] == "robot3.Plant"
    sig = run.signal("/plant")
    for f, size in PLANT_FIELDS.items():
        assert sig[f].shape == (n, size)
        np.testing.assert_array_equal(sig[f], rec[f])  # doubles on the wire: exact
    np.testing.assert_array_equal(np.round(sig["t"] * 1e9).astype(np.int64), rec["t_ns"])
    assert run.attachments["robot3.urdf"].startswith(b"<?xml")
    assert run.meta("scenario") == {"name": "plant-only", "t_end": T_END}


@pytest.mark.parametrize("topic", sorted(FOXGLOVE_TOPICS))
def test_foxglove_messages_validate_against_official_schemas(logged, topic):
    path, _ = logged
    run = read_run(path)
    name = FOXGLOVE_TOPICS[topic]
    encoding, schema, _ = run.channels[topic]
    # the file carries foxglove-sdk's own protobuf schema under the official name
    assert encoding == "protobuf" and schema.encoding == "protobuf" and schema.name == name
    assert schema.data == foxglove_schema(name).data
    assert run.count(topic) > 0
    assert foxglove_errors(run, topic) == []


def test_official_schemas_are_complete_and_reject_malformed_messages(logged):
    import jsonschema

    for name in FOXGLOVE_TOPICS.values():
        assert official_schema(name)["title"] == name
    v = jsonschema.Draft7Validator(official_schema("foxglove.Log"))
    good = read_run(logged[0]).messages("/log")[0]
    assert v.is_valid(good)
    assert not v.is_valid({**good, "timestamp": {"sec": 0, "nsec": 1_000_000_000}})
    assert not v.is_valid({**good, "level": 7})
    assert not v.is_valid({k: x for k, x in good.items() if k != "name"})  # every field is required
    sc = jsonschema.Draft7Validator(official_schema("foxglove.SceneUpdate"))
    upd = read_run(logged[0]).messages("/scene")[0]
    assert sc.is_valid(upd)
    ent = dict(upd["entities"][0])
    del ent["cubes"]  # what the former stub schema's messages lacked
    assert not sc.is_valid({**upd, "entities": [ent]})


def test_signal_wire_format_is_what_the_protobuf_library_reads():
    """SignalLayout's hand-joined bytes against google.protobuf's parser of the schema it declares."""
    lay = SignalLayout("/plant_x", {"a": 3, "b": 24, "c": 1})
    dec = protobuf_decoder(lay.name, lay.schema_data())
    rng = np.random.default_rng(2)
    payloads, ref = [], []
    for k, t_ns in enumerate((0, 999_999_999, 1_000_000_000, 12_345_678_901_234)):
        vals = [rng.normal(size=3), rng.normal(size=24), np.array([np.nan if k == 1 else 7.0])]
        if k == 2:  # inputs the fast path does not take: int32, a strided view, a list
            vals = [np.arange(3, dtype=np.int32), rng.normal(size=48)[::2], [0.5]]
        p = lay.encode(vals, timestamp_field(t_ns))
        m = dec(p)
        assert m["timestamp"] == {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}
        for f, v in zip(lay.fields, vals):
            np.testing.assert_array_equal(m[f], np.asarray(v, dtype=float))
        payloads.append(p)
        ref.append([np.asarray(v, dtype=float) for v in vals])
    fast = lay.decode(payloads)
    for i, f in enumerate(lay.fields):
        np.testing.assert_array_equal(fast[f], np.array([r[i] for r in ref]))
    assert lay.decode([payloads[0][:-1] + b"\x00"]) is not None  # the time stamp is outside the fixed part
    assert lay.decode([b"\x00" * lay.fixed_size]) is None  # not this layout: the reader falls back to the schema
    with pytest.raises(ValueError, match="b: 23 values, declared 24"):
        lay.encode([np.zeros(3), np.zeros(23), np.zeros(1)], timestamp_field(0))


def test_combined_signal_message_is_what_the_protobuf_library_reads(tmp_path):
    """CombinedLayout's batch encoding against google.protobuf's parser of the schema it declares, its numpy
    decoder, and the reader's groups (through a RunLogger file)."""
    groups = {"/plant": {"a": 3, "b": 24}, "/controller": {"a": 1, "c": 2}, "/actuators": {"d": 5}}
    lay = CombinedLayout("/signals", groups)
    dec = protobuf_decoder(lay.name, lay.schema_data())
    rng = np.random.default_rng(4)
    t_ns = [0, 999_999_999, 1_000_000_000, 12_345_678_901_234]
    cols = [rng.normal(size=(len(t_ns), n)) for _, _, n in lay.leaves]
    cols[1][1, 5] = np.nan
    payloads = lay.encode_rows(cols, [timestamp_field(t) for t in t_ns])
    for i, (t, p) in enumerate(zip(t_ns, payloads)):
        m = dec(p)
        assert m["timestamp"] == {"sec": t // 10**9, "nsec": t % 10**9}
        for (g, f, _), c in zip(lay.leaves, cols):
            np.testing.assert_array_equal(m[g.strip("/")][f], c[i])
    fast = lay.decode(payloads)
    for (g, f, _), c in zip(lay.leaves, cols):
        np.testing.assert_array_equal(fast[g][f], c)
    assert lay.decode([b"\x00" * lay.fixed_size]) is None
    with RunLogger(tmp_path / "c.mcap") as log:
        log.encoded_batch("/signals", t_ns, log.add_signal_groups("/signals", groups).encode_rows(
            cols, [timestamp_field(t) for t in t_ns]))
    run = read_run(tmp_path / "c.mcap")
    assert run.topics == ["/signals"] and run.count("/controller") == len(t_ns)
    np.testing.assert_array_equal(run.signal("/controller")["c"], cols[3])
    np.testing.assert_array_equal(run.signal("/plant")["t"], np.array(t_ns) * 1e-9)
    with pytest.raises(KeyError, match="signal groups: \\['/actuators', '/controller', '/plant'\\]"):
        run.signal("/nope")


def test_log_with_one_topic_per_part_still_reads(tmp_path):
    """A log written before the combined message (one signal topic per part) reads through the same calls."""
    with RunLogger(tmp_path / "old.mcap") as log:
        log.add_signal_topic("/plant", {"body_pos": 3})
        log.add_signal_topic("/controller", {"cop": 2})
        for k in range(3):
            log.signals("/plant", k * 1000, {"body_pos": [k, 2.0 * k, 3.0]})
            log.signals("/controller", k * 1000, {"cop": [0.5 * k, 0.0]})
    run = read_run(tmp_path / "old.mcap")
    assert run.signal_groups() == {} and run.count("/plant") == 3
    np.testing.assert_array_equal(run.signal("/plant")["body_pos"][:, 1], [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(run.signal("/controller")["cop"][:, 0], [0.0, 0.5, 1.0])


def test_killed_run_is_readable_up_to_last_flush(logged, tmp_path):
    """A subprocess logs the same plant run and SIGKILLs itself at 0.25 s: nothing is closed or flushed."""
    path, rec = logged
    killed = tmp_path / "killed.mcap"
    support = Path(__file__).with_name("_cosim_support.py")
    r = subprocess.run([sys.executable, str(support), str(killed), str(T_END), "0.25", "0.1"], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == -9, r.stderr  # killed by SIGKILL
    info = json.loads(r.stdout.strip().splitlines()[-1])
    run = read_run(killed)
    assert not run.finished
    n = run.count("/plant")
    # everything up to the last flush before the kill is there; at most what came after it is lost
    assert info["flushed_ns"] and n >= int(max(info["flushed_ns"]) / 1e6) + 1
    assert n <= info["n_logged"]
    np.testing.assert_array_equal(run.signal("/plant")["body_pos"], rec["body_pos"][:n])
    assert run.attachments["robot3.urdf"].startswith(b"<?xml") and run.meta("scenario")["name"] == "plant-only"
    assert foxglove_errors(run, "/tf") == [] and run.count("/tf") >= n // 10


def test_not_an_mcap_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello")
    with pytest.raises(RunFileError, match="not an MCAP file"):
        read_run(bad)
    with pytest.raises(RunFileError, match="does not exist"):
        read_run(tmp_path / "missing.mcap")


def _mat(qd: dict) -> np.ndarray:
    x, y, z, w = qd["x"], qd["y"], qd["z"], qd["w"]
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_tf_chain_reproduces_plant_foot_positions(logged):
    """Compose /tf world->body->...->foot and compare with the plant's own foot-sphere centres (Exudyn)."""
    path, rec = logged
    run = read_run(path)
    robot = rec["robot"]
    checked = 0
    for (t_log, _), msg in list(zip(run.raw["/tf"], run.messages("/tf")))[::5]:
        frames = {m["child_frame_id"]: m for m in msg["transforms"]}
        assert len(frames) == len(msg["transforms"]) == 31
        ts = {(m["timestamp"]["sec"], m["timestamp"]["nsec"]) for m in msg["transforms"]}
        assert ts == {divmod(t_log, 10**9)}
        k = int(t_log // 1_000_000)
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
                r = r @ _mat(m["rotation"])
            np.testing.assert_allclose(p, rec["foot_pos"][k].reshape(6, 3)[leg_i], atol=1e-6)
            checked += 1
    assert checked >= 6 * 8


def test_body_quaternion_matches_rpy_matrix():
    rng = np.random.default_rng(1)
    for _ in range(20):
        rpy = rng.uniform(-1, 1, 3)
        x, y, z, w = quat_from_rpy(rpy)
        np.testing.assert_allclose(_mat({"x": x, "y": y, "z": z, "w": w}), rpy_matrix(rpy), atol=1e-12)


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
    assert line["type"] == 1 and len(line["points"]) == 6  # LINE_LOOP; six feet on flat ground: a hexagon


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
        with pytest.raises(LogError, match="/a.v: 3 values, declared 2"):
            log.signals("/a", 0, {"v": np.zeros(3)})
        with pytest.raises(LogError, match="no value for field 'v'"):
            log.signals("/a", 0, {"w": np.zeros(2)})
        with pytest.raises(LogError, match="not a protobuf identifier"):
            log.add_signal_topic("/b", {"a b": 1})
        with pytest.raises(ValueError, match="log level"):
            log.log(0, "LOUD", "x")
        with pytest.raises(LogError, match="takes foxglove.SceneUpdate"):
            log.foxglove("/scene", 0, object())
        log.signals("/a", 5, {"v": np.arange(2)})  # int64: converted, not reinterpreted
    with pytest.raises(LogError, match="after the log was finished"):
        log.signals("/a", 0, {"v": [1.0, 2.0]})
    run = read_run(tmp_path / "x.mcap")
    assert run.finished and run.signal("/a")["v"].tolist() == [[0.0, 1.0]]


def test_step_logger_batches_copy_every_step_and_write_every_topic(tmp_path):
    """StepLogger buffers copies of the exchanged buffers (FMU output views that change in place every
    step) and writes them in batches: each step's logged values are that step's, across batch ends."""
    import types

    robot = load_robot()
    n, h = 123, 1e-3  # not a multiple of the batch
    sch = load_scenario("shove", {"settle": 0.02, "shove.duration": 0.03}).schedule(robot, h, duration=n * h)
    from cosim.connections import PLANT_SENSORS

    real, ints, act, act_in = np.zeros(5), np.zeros(1, dtype=np.int32), np.zeros(30), np.zeros(72)
    cmd, shove = np.zeros(30), np.zeros(3)  # the controller's command inputs as received, the plant's force
    topics = {
        "/plant": [(f, size, f) for f, size in PLANT_SENSORS] + [("tau", 24, act[:24]), ("shove", 3, shove)],
        "/controller": [("cop", 2, real[0:2]), ("n", 3, real[2:5]), ("status", 1, ints), ("stance_weight", 6, cmd[:6]),
                        ("pose_cmd", 6, cmd[6:12]), ("swing_target", 18, cmd[12:])],
        "/actuators": [("tau", 24, act[:24]), ("x", 6, act[24:]), ("duty", 24, act_in[:24])],
    }
    rng = np.random.default_rng(8)
    with RunLogger(tmp_path / "s.mcap") as log:
        slog = StepLogger(log, robot, sch, h, topics, tf_rate=100.0, scene_rate=50.0, batch=50)
        ref = []
        for k in range(n):
            real[:], ints[:], act[:], act_in[:] = rng.normal(size=5), k % 7, rng.normal(size=30), rng.normal(size=72)
            cmd[:], shove[:] = np.r_[sch.stance_weight[k], sch.pose_cmd[k], sch.swing_target[k]], sch.shove[k]
            s = types.SimpleNamespace(body_pos=rng.normal(size=3), body_rpy=0.1 * rng.normal(size=3),
                                      body_vel=rng.normal(size=3), body_omega=rng.normal(size=3),
                                      q=robot.nominal_q + 0.01 * rng.normal(size=24), qd=rng.normal(size=24),
                                      foot_pos=rng.normal(size=(6, 3)), contact_point=rng.normal(size=(6, 3)),
                                      contact_force=np.abs(rng.normal(size=(6, 3))), in_contact=rng.random(6) > 0.3,
                                      payload_pos=np.full(3, np.nan))
            ref.append((real.copy(), int(ints[0]), act.copy(), act_in[:24].copy(), s))
            slog.write(k, s)
        slog.close()
    run = read_run(tmp_path / "s.mcap")
    c, a, p = run.signal("/controller"), run.signal("/actuators"), run.signal("/plant")
    assert run.count("/signals") == run.count("/plant") == run.count("/controller") == run.count("/actuators") == n
    assert run.topics == ["/log", "/scene", "/signals", "/tf"]  # one combined signal message per step
    assert run.count("/tf") == len(range(0, n, 10)) and run.count("/scene") == len(range(0, n, 20))
    np.testing.assert_array_equal(np.round(c["t"] * 1e9).astype(np.int64), np.arange(n) * 1_000_000)
    np.testing.assert_array_equal(c["cop"], [r[0][0:2] for r in ref])
    np.testing.assert_array_equal(c["status"][:, 0], [r[1] for r in ref])
    np.testing.assert_array_equal(a["x"], [r[2][24:] for r in ref])
    np.testing.assert_array_equal(a["duty"], [r[3] for r in ref])
    np.testing.assert_array_equal(p["tau"], [r[2][:24] for r in ref])
    np.testing.assert_array_equal(p["contact_force"], [r[4].contact_force.ravel() for r in ref])
    np.testing.assert_array_equal(p["in_contact"], [r[4].in_contact.astype(float) for r in ref])
    np.testing.assert_array_equal(p["shove"], sch.shove)
    np.testing.assert_array_equal(c["swing_target"], sch.swing_target)
    np.testing.assert_array_equal(c["pose_cmd"], sch.pose_cmd)
    np.testing.assert_array_equal(c["stance_weight"], sch.stance_weight)
    assert [m["message"].split(":")[0] for m in run.messages("/log")][:2] == ["shove start", "controller status"]
    for topic in FOXGLOVE_TOPICS:
        assert foxglove_errors(run, topic) == []
    # the batched /tf equals the per-message encoding of the same step
    tf0 = run.messages("/tf")[3]
    s = ref[30][4]
    ref_tf = protobuf_decoder("foxglove.FrameTransforms", foxglove_schema("foxglove.FrameTransforms").data)(
        TfTree.from_robot(robot).transforms(30_000_000, s.body_pos, quat_from_rpy(s.body_rpy), s.q).encode())
    assert tf0 == ref_tf
