"""The plant's preallocated sensor sample (plant_exudyn.sensor_buffer) changes no value, only where it lives.

Reference: the same runs with a fresh ``Sensors`` object per step (the plant without ``sensors=``; the
co-simulation master with a plant that offers no buffer, so it reads each field of each step's sample).
Compared bit for bit: every sensor field of every step and the final state (plant), every message of the
run log (co-simulation: the /signals payloads, /tf, /scene and /log) and the summary's metrics.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mcap.reader import make_reader

from controller.description import load_robot
from cosim.run import ensure_fmus, run_scenario
from plant_exudyn import PlantConfig, Robot3Plant
from plant_exudyn.sensor_buffer import SensorBuffer

SHORT = ["scenario.settle=0.02", "scenario.shove.count=1", "scenario.shove.duration=0.03",
         "scenario.shove.period=0.05", "scenario.criteria.return_time=0.02"]


def _plant_run(use_buffer: bool) -> tuple[list[dict], np.ndarray]:
    robot = load_robot()
    plant = Robot3Plant(robot, PlantConfig(step_size=1e-3, imu_noise_rpy=1e-3))
    plant.reset(preload=True)
    buf = plant.sensor_buffer() if use_buffer else None
    samples: list[dict] = []

    def exchange(t, s):
        samples.append({f.name: np.array(getattr(s, f.name), copy=True) for f in dataclasses.fields(s)})
        plant.set_torques(np.full(24, 0.3 * np.sin(40 * t)))
        plant.set_shove([5.0, 0.0, 0.0] if 0.02 <= t < 0.04 else [0.0, 0.0, 0.0])

    plant.run(0.06, exchange, sensors=buf)
    return samples, np.asarray(plant.mbs.systemData.GetODE2Coordinates())


def test_plant_sample_in_place_equals_fresh_samples():
    fresh, x_fresh = _plant_run(False)
    kept, x_kept = _plant_run(True)
    assert len(fresh) == len(kept) == 60
    for k, (a, b) in enumerate(zip(fresh, kept)):
        for name, value in a.items():
            assert b[name].dtype == value.dtype and b[name].shape == value.shape, (k, name)
            np.testing.assert_array_equal(b[name], value, err_msg=f"step {k}: {name}")
    np.testing.assert_array_equal(x_kept, x_fresh)


def test_the_buffer_is_one_float_array_and_two_flag_arrays():
    buf = SensorBuffer(24, 6)
    s = buf.sensors
    for f in dataclasses.fields(s):
        v = getattr(s, f.name)
        if f.name == "t":
            continue
        if v.dtype == bool:
            assert not np.shares_memory(v, buf.values), f.name
        else:
            assert np.shares_memory(v, buf.values), f.name
    assert s.foot_pos.shape == (6, 3) and s.q.shape == (24,) and buf.values.size == 2 * 24 + 6 * 3 + 4 * 18 + 3 * 3
    with pytest.raises(ValueError, match="n_joints"):
        SensorBuffer(0, 6)


class _NoBuffer:
    """The real plant without ``sensor_buffer``: the master falls back to a fresh sample per step."""

    def __init__(self, plant):
        self._p = plant

    def __getattr__(self, name):
        if name == "sensor_buffer":
            raise AttributeError(name)
        return getattr(self._p, name)


def _messages(path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((msg.log_time, msg.data))
    return out


def test_cosim_log_with_the_buffer_equals_the_per_field_path(tmp_path):
    fmus = ensure_fmus(3)
    ref = run_scenario("shove", out_dir=tmp_path / "ref", duration=0.1, sets=SHORT, fmus=fmus, plots=False,
                       plant_wrapper=_NoBuffer)
    new = run_scenario("shove", out_dir=tmp_path / "new", duration=0.1, sets=SHORT, fmus=fmus, plots=False)
    a, b = _messages(ref.mcap), _messages(new.mcap)
    assert sorted(a) == sorted(b) == ["/log", "/scene", "/signals", "/tf"]
    for topic in a:
        assert a[topic] == b[topic], topic
    assert len(a["/signals"]) == 100
    assert ref.summary["metrics"] == new.summary["metrics"]
