"""Live view: ``robot3 run stand --live`` serves the run over foxglove-sdk's WebSocket server while it runs.

A real WebSocket client (the ``websockets`` package, the SDK's subprotocol) connects during a short,
real-time-paced run in a subprocess (port 0: the server picks a free port and the command prints it),
subscribes to every channel the server advertises as it advertises them, and decodes what arrives with the
advertised schemas: the four topics with their schema names, protobuf messages that decode to a standing
robot, /tf messages valid against the official Foxglove JSON schema, simulated time never ahead of the
wall clock, and the same run's MCAP written as usual.
"""
from __future__ import annotations

import asyncio
import base64
import json
import struct
import subprocess
import sys
import time

import jsonschema
import numpy as np
import pytest

from controller.description import load_robot
from cosim.mcap_read import protobuf_decoder, read_run

from _cosim_support import official_schema

pytestmark = pytest.mark.slow

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
TOPICS = {"/signals": "robot3.Signals",
          "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/log": "foxglove.Log"}


async def _listen(url: str, enough: int,
                  timeout: float) -> tuple[dict[int, dict], dict[int, list[tuple[int, float, bytes]]]]:
    """Connect, subscribe to every advertised channel, collect (log time, wall time, payload) per channel
    until /signals has ``enough`` messages, the server closes or ``timeout`` s passed."""
    import websockets

    channels: dict[int, dict] = {}
    received: dict[int, list[tuple[int, float, bytes]]] = {}
    sub_of: dict[int, int] = {}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        end = time.monotonic() + timeout
        plant = None
        while time.monotonic() < end and (plant is None or len(received.get(plant, [])) < enough):
            plant = next((i for i, ch in channels.items() if ch["topic"] == "/signals"), None)
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.05, end - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        sub_of[len(sub_of) + 1] = ch["id"]
                        subs.append({"id": len(sub_of), "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame[0] == 1:  # message data: subscription id, log time, payload
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                received.setdefault(sub_of[sub], []).append((log_time, time.monotonic(), bytes(frame[13:])))
    return channels, received


def test_live_run_streams_every_topic_to_a_websocket_client(tmp_path):
    cmd = [sys.executable, "-m", "cosim.cli", "run", "stand", "--duration", "4.0", "--live", "--port", "0",
           "--pace", "realtime", "--quiet", "--out", str(tmp_path)]
    err_file = tmp_path / "stderr.txt"
    with open(err_file, "w") as err_fh:  # a file, not a pipe: a full pipe would block the run
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err_fh, text=True)
    try:
        url = None
        deadline = time.monotonic() + 300
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("live view: "):
                url = line.split()[2]
        assert url and url.startswith("ws://127.0.0.1:"), f"no live view line; stderr: {err_file.read_text()}"
        channels, received = asyncio.run(_listen(url, enough=1500, timeout=120))
        proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (0, 1), err_file.read_text()  # 1: a criterion failed, never a run error (2)
    by_topic = {ch["topic"]: ch for ch in channels.values()}
    assert {t: by_topic[t]["schemaName"] for t in TOPICS} == TOPICS
    assert all(by_topic[t]["encoding"] == "protobuf" for t in TOPICS)
    got = {by_topic_id["topic"]: received.get(cid, []) for cid, by_topic_id in channels.items()}
    for topic in ("/signals", "/tf", "/scene"):
        assert len(got[topic]) >= 5, (topic, len(got[topic]))
    decode = {t: protobuf_decoder(by_topic[t]["schemaName"], base64.b64decode(by_topic[t]["schema"])) for t in TOPICS}
    robot = load_robot()
    signals = [decode["/signals"](p) for _, _, p in got["/signals"]]
    z = np.array([m["plant"]["body_pos"][2] for m in signals])
    assert all(len(m["controller"]["duty"]) == len(m["actuators"]["duty"]) == 24 for m in signals)
    assert np.all(np.abs(z - robot.nominal_body_height) < 0.02)  # the robot stands while we watch
    log_times = np.array([t for t, _, _ in got["/signals"]])
    assert np.all(np.diff(log_times) == 1_000_000)  # every macro step, in order, none dropped
    validator = jsonschema.Draft7Validator(official_schema("foxglove.FrameTransforms"))
    for _, _, p in got["/tf"]:
        m = decode["/tf"](p)
        assert validator.is_valid(m) and len(m["transforms"]) == 31
    # real-time pacing: simulated time never runs ahead of the wall clock (one logging batch of slack)
    (t0, w0, _), (t1, w1, _) = got["/signals"][0], got["/signals"][-1]
    assert (t1 - t0) * 1e-9 <= (w1 - w0) + 0.1
    run = read_run(tmp_path / "run.mcap")
    assert run.finished and run.count("/plant") == 4000


def test_pacer_holds_simulated_time_to_the_wall_clock():
    from cosim.live import Pacer

    now, slept = [100.0], []

    def sleep(dt):
        slept.append(dt)
        now[0] += dt

    pace = Pacer(clock=lambda: now[0], sleep=sleep, slack=0.002)
    pace(0.001)  # the first step sets the origin: wall 100.0 is simulated 0.001
    now[0] += 0.0004
    pace(0.002)  # 0.6 ms ahead: within the slack, no sleep
    assert slept == []
    now[0] += 0.0001
    pace(0.010)  # 8.5 ms ahead of the wall clock (1.5 ms have passed since 0.001): sleeps exactly that
    assert slept == [pytest.approx(0.0085)]
    now[0] += 0.5
    pace(0.011)  # behind (a slow step): never sleeps to catch up the other way
    assert len(slept) == 1


def test_live_options_are_checked():
    from cosim.live import LiveError, LiveOptions

    with pytest.raises(LiveError, match="--pace 'slow'"):
        LiveOptions(pace="slow")
    with pytest.raises(LiveError, match="--port 70000"):
        LiveOptions(port=70000)
