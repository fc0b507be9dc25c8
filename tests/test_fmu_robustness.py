"""Bad use never crashes: NaN/inf inputs, out-of-range parameters, calls in the wrong state, zero/negative
step sizes, wrong GUID/token, unknown value references, wrong types -> Error with a log message naming the
variable or the call (FMI 2.0 and 3.0); the rejected call changes nothing and the instance keeps working."""
from __future__ import annotations

import math

import numpy as np
import pytest

from _fmu_support import FMICallException, FMU_NAMES, Instance, status_of

ERROR = 3
#: FMU -> (an input or None when the FMU has none, a Real parameter, a ranged parameter)
SAMPLE = {"PostureController": ("q[3]", "Kp[2]", "m_est"), "PneumaticActuators": ("qd[3]", "supply_pressure", "substep"),
          "WrenchSchedule": (None, "row_time[1]", "n_rows")}


def _expect_error(inst: Instance, fn, *args, match: str) -> None:
    inst.log.clear()
    with pytest.raises(FMICallException) as e:
        fn(*args)
    assert status_of(e.value) == ERROR
    msgs = inst.log.errors()
    assert msgs and any(match in m for m in msgs), (match, msgs)


def _set_real(inst: Instance):
    return inst.fmu.setReal if inst.version == 2 else inst.fmu.setFloat64


def _get_real(inst: Instance):
    return inst.fmu.getReal if inst.version == 2 else inst.fmu.getFloat64


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_bad_values_are_rejected_with_the_variable_named(name, version):
    """Parameters: NaN/inf and out-of-range values are Errors. Inputs: far out of range is an Error (the
    edge of the range and non-finite inputs are the degraded modes of tests/test_fmu_input_edges.py)."""
    inp, par, par2 = SAMPLE[name]
    inst = Instance(name, version)
    vr_par, vr_par2 = inst.vr[par], inst.vr[par2]
    sr = _set_real(inst)
    for bad in (math.nan, math.inf, -math.inf):
        _expect_error(inst, sr, [vr_par], [bad], match=par)
    var = inst.var[par2]
    too_big = float(var.max) * 2 + 1 if var.max is not None else None
    too_small = float(var.min) - 1 - abs(float(var.min)) if var.min is not None else None
    bounded = [v for v in (too_big, too_small) if v is not None]
    assert bounded, f"{par2} has no range: pick a ranged parameter for this test"
    if inst.is_int(par2):
        si = inst.fmu.setInteger if version == 2 else inst.fmu.setInt32
        for v in bounded:
            _expect_error(inst, si, [vr_par2], [int(v)], match=par2)
    else:
        for v in bounded:
            _expect_error(inst, sr, [vr_par2], [v], match=par2)
    has_inputs = any(v.causality == "input" for v in inst.md.modelVariables)
    assert has_inputs == (inp is not None), f"{name}: SAMPLE names an input iff the FMU has inputs"
    if has_inputs:
        ranged_in = next(v for v in inst.md.modelVariables if v.causality == "input" and v.max is not None)
        _expect_error(inst, sr, [ranged_in.valueReference], [float(ranged_in.max) + 10.0], match=ranged_in.name)
    # a rejected multi-value call changes nothing, even the valid entries before the bad one (an input in Step
    # Mode; before initialisation for an FMU with fixed parameters only)
    par_b = par if has_inputs else par.replace("[1]", "[2]")  # the entry holding the NaN
    vrs = [inst.vr[inp], vr_par] if has_inputs else [vr_par, inst.vr[par_b]]
    if has_inputs:
        inst.init()
    before = np.array(_get_real(inst)(vrs)) if has_inputs else None
    _expect_error(inst, sr, vrs, [0.123, math.nan], match=par_b)
    if has_inputs:
        np.testing.assert_array_equal(np.array(_get_real(inst)(vrs)), before)
    else:
        inst.init()
        assert list(_get_real(inst)(vrs)) == [0.0, 0.0]  # the start values: the rejected 0.123 was not taken
    # outputs cannot be set; unknown value references and wrong types are named
    out = next(v.name for v in inst.md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64"))
    _expect_error(inst, sr, [inst.vr[out]], [1.0], match=out)
    _expect_error(inst, sr, [99999], [1.0], match="99999")
    iname = next(v.name for v in inst.md.modelVariables if v.type in ("Integer", "Int32"))
    _expect_error(inst, _get_real(inst), [inst.vr[iname]], match=iname)
    # the instance still works
    inst.step(1e-3)
    assert np.all(np.isfinite(_get_real(inst)([inst.vr[out]])))
    inst.free()


#: the FMUs whose parameters are fixed (the plant's physical constants) and those whose parameters are
#: tunable (the controller's gains); each test below checks that its FMUs have such parameters
FIXED_PARAMETER_FMUS = ("PneumaticActuators", "WrenchSchedule")
TUNABLE_PARAMETER_FMUS = ("PostureController",)


def _parameters(inst: Instance, variability: str) -> list:
    return [v for v in inst.md.modelVariables if v.causality == "parameter" and v.variability == variability]


def test_every_fmu_has_its_parameters_checked():
    assert sorted((*FIXED_PARAMETER_FMUS, *TUNABLE_PARAMETER_FMUS)) == sorted(FMU_NAMES)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FIXED_PARAMETER_FMUS)
def test_fixed_parameters_cannot_change_after_initialisation(name, version):
    inst = Instance(name, version)
    inst.init()
    fixed = _parameters(inst, "fixed")
    assert len(fixed) >= 2, f"{name} has no fixed parameters to check"
    assert not _parameters(inst, "tunable"), f"{name}: add it to TUNABLE_PARAMETER_FMUS too"
    for v in fixed[:2]:
        setter = inst.fmu.setReal if inst.version == 2 else inst.fmu.setFloat64
        getter = _get_real(inst)
        if v.type in ("Integer", "Int32"):
            setter = inst.fmu.setInteger if inst.version == 2 else inst.fmu.setInt32
            getter = inst.fmu.getInteger if inst.version == 2 else inst.fmu.getInt32
            _expect_error(inst, setter, [v.valueReference], [int(float(v.start))], match=v.name)
        else:
            _expect_error(inst, setter, [v.valueReference], [float(v.start) * 0.5], match=v.name)
        assert float(getter([v.valueReference])[0]) == float(v.start)  # the rejected call changed nothing
    inst.step(1e-3)
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", TUNABLE_PARAMETER_FMUS)
def test_tunable_parameters_change_after_initialisation(name, version):
    inst = Instance(name, version)
    inst.init()
    tunable = [v for v in _parameters(inst, "tunable") if v.type in ("Real", "Float64")]
    assert len(tunable) >= 2, f"{name} has no tunable parameters to check"
    assert not _parameters(inst, "fixed"), f"{name}: add it to FIXED_PARAMETER_FMUS too"
    for v in tunable[:2]:
        start = float(v.start)
        new = 0.5 * start
        assert new != start and (v.min is None or new >= float(v.min)) and (v.max is None or new <= float(v.max))
        _set_real(inst)([v.valueReference], [new])
        assert float(_get_real(inst)([v.valueReference])[0]) == new
    inst.step(1e-3)
    after = [float(_get_real(inst)([v.valueReference])[0]) for v in tunable[:2]]
    assert after == [0.5 * float(v.start) for v in tunable[:2]]  # a step keeps the tuned values
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_wrong_call_order_and_step_sizes(name, version):
    inst = Instance(name, version)
    fmu = inst.fmu
    out = next(v for v in inst.md.modelVariables if v.causality == "output")
    # Instantiated: no doStep, no getReal, no exitInitializationMode
    _expect_error(inst, fmu.doStep, 0.0, 1e-3, match="DoStep: not allowed in state Instantiated")
    _expect_error(inst, _get_real(inst), [out.valueReference], match="not allowed in state Instantiated")
    _expect_error(inst, fmu.exitInitializationMode, match="ExitInitializationMode: not allowed in state Instantiated")
    inst.init()
    # Step Mode: no second initialisation
    _expect_error(inst, fmu.enterInitializationMode, match="EnterInitializationMode: not allowed in state StepMode")
    # zero, negative and non-finite step sizes; a communication point that is not the FMU's time
    for h in (0.0, -1e-3, math.nan):
        _expect_error(inst, fmu.doStep, 0.0, h, match="communicationStepSize")
    _expect_error(inst, fmu.doStep, 0.5, 1e-3, match="currentCommunicationPoint")
    inst.step(1e-3)  # still fine
    fmu.terminate()
    _expect_error(inst, fmu.doStep, inst.time, 1e-3, match="DoStep: not allowed in state Terminated")
    _expect_error(inst, _set_real(inst), [1], [0.0], match="not allowed in state Terminated")
    # unsupported functions answer Error with a message, they are never missing
    if version == 2:
        _expect_error(inst, fmu.cancelStep, match="fmi2CancelStep: not supported")
    else:
        _expect_error(inst, fmu.enterEventMode, match="fmi3EnterEventMode: not supported")
    fmu.reset()  # back to Instantiated: usable again
    inst.init()
    inst.step(1e-3)
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_wrong_guid_or_token_fails_instantiate_with_a_message(name, version):
    inst = Instance(name, version)  # a valid instance in the same process keeps working
    inst.init()
    log_holder = {}
    with pytest.raises(Exception, match="instantiate|Instantiate"):
        bad = Instance.__new__(Instance)
        log_holder["bad"] = bad
        Instance.__init__(bad, name, version, "bad", guid="{00000000-1111-2222-3333-444444444444}")
    msgs = log_holder["bad"].log.errors()
    key = "fmuGUID" if version == 2 else "instantiationToken"
    assert any(key in m and "00000000-1111" in m for m in msgs), msgs
    inst.step(1e-3)
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
def test_null_instance_is_an_error_not_a_crash(version):
    inst = Instance("PneumaticActuators", version)
    f = inst.fmu
    with pytest.raises(FMICallException) as e:
        if version == 2:
            f.fmi2DoStep(None, 0.0, 1e-3, 1)
        else:
            import ctypes

            b, d = ctypes.c_bool(), ctypes.c_double()
            f.fmi3DoStep(None, 0.0, 1e-3, True, ctypes.byref(b), ctypes.byref(b), ctypes.byref(b), ctypes.byref(d))
    assert status_of(e.value) == ERROR
    inst.init()
    inst.step(1e-3)
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
def test_parameters_the_model_rejects_fail_initialisation_with_the_reason(version):
    """The switching drive's substep within the table's range but beyond the model's RK4 stability limit
    (checked by r3pn_init)."""
    inst = Instance("PneumaticActuators", version)
    _expect_error(inst, lambda: inst.init({"substep": 1e-3, "drive_mode": 1}), match="substep")
    inst.fmu.reset()  # recoverable: reset, keep the default sub-step
    inst.init()
    inst.step(1e-3)
    inst.free()



@pytest.mark.parametrize("fmu_type, expect", [(0, "fmi2ModelExchange is not supported"), (7, "neither")])
def test_fmi2_model_exchange_request_logs_a_preformatted_message(fmu_type, expect):
    """The logger's message is a printf format: the glue passes text without '%' and without arguments, so
    an importer that prints it verbatim and one that expands it show the same sentence."""
    import ctypes

    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    from _fmu_support import Log, _libc

    inst = Instance("PostureController", 2)  # a loaded library and a valid instance alongside
    log = Log()
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log.fmi2)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: _libc.calloc(n, s))
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: _libc.free(p))
    c = inst.fmu.fmi2Instantiate(b"me", fmu_type, inst.md.guid.encode(), b"", ctypes.byref(cb), 0, 0)
    assert not c  # NULL: nothing instantiated
    (status, category, message), = log.records
    assert status == ERROR and category == "logStatusError"
    assert expect in message and "fmi2CoSimulation" in message and "%" not in message, message
    inst.init()
    inst.step(1e-3)
    inst.free()
