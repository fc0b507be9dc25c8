"""Several instances in one process are independent; getFMUstate/setFMUstate and serialise/deserialise
roundtrips reproduce a run exactly (bitwise), across instances too; reset returns to the start values."""
from __future__ import annotations

import numpy as np
import pytest

from controller.description import load_robot

from _fmu_support import FMU_NAMES, Instance

ROBOT = load_robot()
WATCH = {"PostureController": ("duty", "tau_cmd", "F", "status"), "PneumaticActuators": ("tau", "p_a", "p_b"),
         "WrenchSchedule": ("force", "moment")}


def _params(inst: Instance, amp: float) -> dict[str, float]:
    """Parameters set before initialisation: for the WrenchSchedule (no inputs) a table whose row changes every
    step (amplitude amp distinguishes instances); the other FMUs keep their start values."""
    if inst.name != "WrenchSchedule":
        return {}
    from fmus.WrenchSchedule import ROWS, parameters

    k = np.arange(ROWS)
    return parameters((k + 1) * 1e-3, amp * np.sin(0.3 * k[:, None] + np.arange(6)))


def _drive(inst: Instance, k: int, amp: float) -> None:
    """Inputs that change every step (amplitude amp distinguishes instances; the WrenchSchedule has none: its
    table, _params, changes the outputs)."""
    ph = 0.1 * k + np.arange(24)
    if inst.name == "WrenchSchedule":
        return
    if inst.name == "PneumaticActuators":
        inst.set({"duty": np.clip(0.5 + amp * np.sin(ph), 0, 1), "qd": amp * np.cos(ph)})
    else:
        inst.set({"q": ROBOT.nominal_q + 0.2 * amp * np.sin(ph), "pose_cmd": 0.02 * amp * np.r_[0, 0, 1, 0.5, 0, 0]})


def _snap(inst: Instance) -> np.ndarray:
    return np.concatenate([inst.get(s) for s in WATCH[inst.name]])


def _run(inst: Instance, k0: int, n: int, amp: float) -> list[np.ndarray]:
    out = []
    for k in range(k0, k0 + n):
        _drive(inst, k, amp)
        inst.step(1e-3)
        out.append(_snap(inst))
    return out


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_two_instances_are_independent(name, version):
    a, b, ref = Instance(name, version, "a"), Instance(name, version, "b"), Instance(name, version, "ref")
    for i, amp in ((a, 0.4), (b, 0.1), (ref, 0.4)):
        i.init(_params(i, amp))
    for k in range(40):  # interleaved, driven differently
        _drive(a, k, 0.4)
        _drive(b, k, 0.1)
        a.step(1e-3)
        b.step(1e-3)
    ra = _snap(a)
    alone = _run(ref, 0, 40, 0.4)[-1]  # a third instance driven like a, stepped alone
    np.testing.assert_array_equal(ra, alone)
    assert not np.array_equal(ra, _snap(b))
    for i in (a, b, ref):
        i.free()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmu_state_roundtrips_reproduce_the_run(name, version):
    inst = Instance(name, version)
    inst.init(_params(inst, 0.3))
    _run(inst, 0, 30, 0.3)
    fmu = inst.fmu
    t_saved = inst.time
    if version == 2:
        state = fmu.getFMUstate()
        blob = fmu.serializeFMUstate(state)
    else:
        state = fmu.getFMUState()
        blob = fmu.serializeFMUState(state)
    first = _run(inst, 30, 40, 0.3)
    # roll back with setFMUstate: the same continuation, bitwise
    (fmu.setFMUstate if version == 2 else fmu.setFMUState)(state)
    inst.time = t_saved
    np.testing.assert_array_equal(np.array(_run(inst, 30, 40, 0.3)), np.array(first))
    # a fresh instance restored from the serialised bytes continues identically
    other = Instance(name, version, "other")
    other.init(_params(other, 0.3))
    s2 = (other.fmu.deSerializeFMUstate(blob) if version == 2 else other.fmu.deserializeFMUState(blob))
    (other.fmu.setFMUstate if version == 2 else other.fmu.setFMUState)(s2)
    other.time = t_saved
    np.testing.assert_array_equal(np.array(_run(other, 30, 40, 0.3)), np.array(first))
    assert bytes(blob) == bytes(other.fmu.serializeFMUstate(s2) if version == 2 else other.fmu.serializeFMUState(s2))
    if version == 2:
        fmu.freeFMUstate(state)
        other.fmu.freeFMUstate(s2)
    else:
        fmu.freeFMUState(state)
        other.fmu.freeFMUState(s2)
    # reset: back to Instantiated with the start values; a new run equals the first run of a new instance
    fmu.reset()
    inst.init(_params(inst, 0.3))
    fresh = Instance(name, version, "fresh")
    fresh.init(_params(fresh, 0.3))
    np.testing.assert_array_equal(np.array(_run(inst, 0, 10, 0.3)), np.array(_run(fresh, 0, 10, 0.3)))
    for i in (inst, other, fresh):
        i.free()
