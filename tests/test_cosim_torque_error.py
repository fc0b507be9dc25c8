"""The torque-tracking metric (cosim/torque_error.py) against synthetic closed forms: a sinusoidal error
of amplitude A on one joint over whole periods has RMS A / sqrt(2) and largest |e| A; a constant error c
on every joint of a leg has RMS and max c; shares divide by the one torque range."""
from __future__ import annotations

import numpy as np
import pytest

from controller.actuator import nominal_torque_ranges
from controller.description import load_robot
from cosim.torque_error import torque_error


def _signals(n_steps: int, h: float, tau_err: np.ndarray, n_joints: int = 24):
    t = np.arange(n_steps) * h
    rng = np.random.default_rng(3)
    tau_cmd = rng.normal(size=(n_steps, n_joints))
    return {"t": t, "tau": tau_cmd + tau_err}, {"t": t, "tau_cmd": tau_cmd}


def test_sine_and_constant_errors_match_their_closed_forms():
    r = load_robot()
    ranges = nominal_torque_ranges(r)
    h, n_steps, settle = 1e-3, 3000, 1.0
    t = np.arange(n_steps) * h
    err = np.zeros((n_steps, 24))
    amp, freq = 0.4, 5.0  # 0.4 N m at 5 Hz: 10 whole periods in the 2 s after settling
    j_sine = r.leg("LM").q_slice.start + 2
    err[:, j_sine] = amp * np.sin(2 * np.pi * freq * (t - settle))
    err[t < settle, j_sine] = 5.0  # before settling: ignored
    c = 0.25
    rr = r.leg("RR").q_slice
    err[:, rr] = c
    plant, ctl = _signals(n_steps, h, err)
    out = torque_error(r, plant, ctl, settle, ranges)
    assert out["window"][0] == pytest.approx(settle)
    lm = out["per_leg"]["LM"]
    n_lm = r.leg("LM").dof
    assert lm["max_Nm"] == pytest.approx(amp, rel=1e-6)
    assert lm["rms_Nm"] == pytest.approx(amp / np.sqrt(2) / np.sqrt(n_lm), rel=1e-9)  # one of n_lm joints
    assert lm["max_share"] == pytest.approx(amp / ranges[j_sine], rel=1e-6)
    assert lm["worst_joint"] == j_sine
    rrs = out["per_leg"]["RR"]
    assert rrs["rms_Nm"] == pytest.approx(c, rel=1e-12) and rrs["max_Nm"] == pytest.approx(c, rel=1e-12)
    assert rrs["rms_share"] == pytest.approx(np.sqrt(np.mean((c / ranges[rr]) ** 2)), rel=1e-12)
    assert out["per_leg"]["LF"]["max_Nm"] == pytest.approx(0.0, abs=1e-12)
    total = np.sqrt((n_lm * (amp / np.sqrt(2) / np.sqrt(n_lm)) ** 2 + 3 * c ** 2) / 24)
    assert out["all"]["rms_Nm"] == pytest.approx(total, rel=1e-9)


def test_misaligned_topics_are_an_error():
    r = load_robot()
    plant, ctl = _signals(100, 1e-3, np.zeros((100, 24)))
    ctl["t"] = ctl["t"] + 5e-4
    with pytest.raises(ValueError, match="same steps"):
        torque_error(r, plant, ctl, 0.0, nominal_torque_ranges(r))
