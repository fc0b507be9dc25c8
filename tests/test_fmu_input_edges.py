"""Inputs at the edge of their range, through an FMI importer (fmpy's low-level API), FMI 2.0 and 3.0.

docs/fmus.md, "values at the edge": an input set just outside its range (within 1 % of the span) is
accepted with a Warning that names it, and the model clamps it and flags it; a non-finite input is accepted
with a Warning into the model's documented degraded mode; an input far outside its range is an Error. The
clamped runs are checked against a second instance given the bound itself: the same outputs, bit for bit.
A serialised FMU state whose bytes were changed is refused (checksum).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from controller.interface import Status
from pneumatics_modelica_export.interface import FLAGS

from _fmu_support import FMICallException, Instance, status_of

WARNING, ERROR = 1, 3
H = 1e-3
FLAG = {f.name: f.bit for f in FLAGS}


def _set_real(inst: Instance):
    return inst.fmu.setReal if inst.version == 2 else inst.fmu.setFloat64


def _warnings(inst: Instance) -> list[str]:
    return [m for s, _, m in inst.log.records if s == WARNING]


def _pair(name: str, version: int) -> tuple[Instance, Instance]:
    a, b = Instance(name, version, "edge"), Instance(name, version, "bound")
    a.init()
    b.init()
    return a, b


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("excess", [1e-12, 1e-15, 4e-3])
@pytest.mark.parametrize("side", ["max", "min"])
def test_duty_just_outside_its_range_is_clamped_with_a_warning_and_the_flag(version, excess, side):
    a, b = _pair("PneumaticActuators", version)
    bound = 1.0 if side == "max" else 0.0
    value = bound + excess if side == "max" else bound - excess
    vr = a.vr["duty[5]"]
    a.log.clear()
    _set_real(a)([vr], [value])  # fmpy raises for Error and Fatal only: a Warning returns
    msgs = _warnings(a)
    assert any("duty[5]" in m and "clamped" in m for m in msgs), msgs
    _set_real(b)([b.vr["duty[5]"]], [bound])
    for _ in range(5):
        a.step(H)
        b.step(H)
    assert int(a.get("flags")[0]) & FLAG["DUTY_CLAMPED"]
    assert not int(b.get("flags")[0]) & FLAG["DUTY_CLAMPED"]
    np.testing.assert_array_equal(a.get("tau"), b.get("tau"))
    a.free()
    b.free()


@pytest.mark.parametrize("version", [2, 3])
def test_duty_far_outside_its_range_is_an_error_and_changes_nothing(version):
    inst = Instance("PneumaticActuators", version)
    inst.init()
    vr = inst.vr["duty[2]"]
    before = inst.get("duty").copy()
    for bad in (1.02, -0.011, 5.0):
        inst.log.clear()
        with pytest.raises(FMICallException) as e:
            _set_real(inst)([vr], [bad])
        assert status_of(e.value) == ERROR
        assert any("duty[2]" in m and "rejected" in m for m in inst.log.errors())
    np.testing.assert_array_equal(inst.get("duty"), before)
    inst.step(H)
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
def test_non_finite_actuator_input_is_replaced_and_flagged(version):
    a, b = _pair("PneumaticActuators", version)
    for _ in range(3):
        a.step(H)
        b.step(H)
    a.log.clear()
    _set_real(a)([a.vr["qd[7]"]], [math.nan])
    assert any("qd[7]" in m and "not finite" in m for m in _warnings(a))
    a.step(H)
    b.step(H)
    assert int(a.get("flags")[0]) & FLAG["NAN_INPUT"]
    assert np.all(np.isfinite(a.get("tau")))
    a.free()
    b.free()


@pytest.mark.parametrize("version", [2, 3])
def test_stance_weight_just_outside_its_range_is_clamped_by_the_controller(version):
    a, b = _pair("PostureController", version)
    a.log.clear()
    _set_real(a)([a.vr["stance_weight[4]"]], [1.0 + 1e-12])
    assert any("stance_weight[4]" in m for m in _warnings(a))
    _set_real(b)([b.vr["stance_weight[4]"]], [1.0])
    for _ in range(12):
        a.step(H)
        b.step(H)
    np.testing.assert_array_equal(a.get("duty"), b.get("duty"))
    assert not int(a.get("status")[0]) & Status.INPUT_INVALID
    a.free()
    b.free()


@pytest.mark.parametrize("version", [2, 3])
def test_non_finite_controller_input_holds_the_last_safe_output_with_input_invalid(version):
    inst = Instance("PostureController", version)
    inst.init()
    for _ in range(12):
        inst.step(H)
    held = inst.get("duty").copy()
    inst.log.clear()
    _set_real(inst)([inst.vr["q[3]"]], [math.inf])
    assert any("q[3]" in m and "not finite" in m for m in _warnings(inst))
    for _ in range(12):
        inst.step(H)
        assert int(inst.get("status")[0]) & Status.INPUT_INVALID
    np.testing.assert_array_equal(inst.get("duty"), held)
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["PostureController", "PneumaticActuators"])
def test_a_corrupted_serialised_state_is_refused(name, version):
    inst = Instance(name, version)
    inst.init()
    for _ in range(7):
        inst.step(H)
    fmu = inst.fmu
    state = fmu.getFMUstate() if version == 2 else fmu.getFMUState()
    blob = bytearray(fmu.serializeFMUstate(state) if version == 2 else fmu.serializeFMUState(state))
    deser = fmu.deSerializeFMUstate if version == 2 else fmu.deserializeFMUState
    good = deser(bytes(blob))  # the intact blob is taken
    for where in (len(blob) // 2, len(blob) - 1):
        bad = bytearray(blob)
        bad[where] ^= 0x10
        inst.log.clear()
        with pytest.raises(FMICallException) as e:
            deser(bytes(bad))
        assert status_of(e.value) == ERROR
        assert any("checksum" in m for m in inst.log.errors()), inst.log.errors()
    (fmu.setFMUstate if version == 2 else fmu.setFMUState)(good)
    inst.step(H)
    (fmu.freeFMUstate if version == 2 else fmu.freeFMUState)(good)
    (fmu.freeFMUstate if version == 2 else fmu.freeFMUState)(state)
    inst.free()
