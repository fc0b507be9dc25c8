"""The PostureController FMU's held-call fast path (fmus/PostureController/posture_model.c) returns exactly
what the controller's step computes: the FMU, whose calls between two samples skip the step's evaluation,
against the controller's C API compiled separately without the FMI glue (every call evaluated), compared
bitwise over long runs at the master's 1 ms step, with a sample period that is not a multiple of the step,
varying step sizes, a parameter change in Step Mode and non-finite inputs in held calls; the controller's
memory (with its sample clock) is compared bitwise after every call too."""
from __future__ import annotations

import numpy as np
import pytest

from controller import interface as itf

from _fmu_capi import Controller
from _fmu_support import Instance, controller_inputs

IN_SIGS = [s for s in itf.INPUTS if s.name != "dt"]
LAY_IN = itf.layout(IN_SIGS)
ST = itf.layout(itf.OUTPUTS)["status"].start
N_MEMORY = sum(m.size for m in itf.MEMORY)
NEW, INVALID = int(itf.Status.NEW_SAMPLE), int(itf.Status.INPUT_INVALID)


def _set(inst: Instance, u: np.ndarray) -> None:
    inst.set({s.name: u[LAY_IN[s.name]] for s in IN_SIGS})


def _outputs(inst: Instance) -> np.ndarray:
    return np.concatenate([inst.get(s.name) for s in itf.OUTPUTS])


def _fmu_memory(inst: Instance, size: int) -> np.ndarray:
    """The controller memory vector m held in the FMU's state: the serialised state ends with the model's
    r3pc_memory (``size`` bytes, r3pc_memory_size), whose first member is m."""
    fmu = inst.fmu
    if inst.version == 2:
        state = fmu.getFMUstate()
        blob, free = bytes(fmu.serializeFMUstate(state)), fmu.freeFMUstate
    else:
        state = fmu.getFMUState()
        blob, free = bytes(fmu.serializeFMUState(state)), fmu.freeFMUState
    free(state)
    return np.frombuffer(blob[len(blob) - size:], dtype=float, count=N_MEMORY)


def _sequence(n: int) -> tuple[list[np.ndarray], list[float]]:
    """n calls: mostly the master's 1 ms step (4 of 5 calls held at the default 5 ms sample period), stretches
    of other step sizes, NaN in a required input and in the IMU during calls that would be held."""
    us, _ = controller_inputs(n, seed=7)
    hs = [1e-3] * n
    for k in range(600, 700):
        hs[k] = [1e-3, 5e-4, 2.5e-3, 7e-4][k % 4]
    for k in (903, 1207, 1208):  # a required input not finite: the step flags INPUT_INVALID and holds
        us[k] = us[k].copy()
        us[k][LAY_IN["q"].start + 5] = np.nan
    for k in (1402, 1403, 1404):  # the IMU not finite (optional: the call is evaluated, and holds)
        us[k] = us[k].copy()
        us[k][LAY_IN["imu_rpy"].start] = np.inf
    return us, hs


@pytest.mark.parametrize("version", [2, 3])
def test_held_calls_are_bit_identical_to_the_evaluated_step(version):
    n = 2400
    us, hs = _sequence(n)
    lay = itf.layout(itf.PARAMS)
    c = Controller(version)
    p = c.default_params()
    assert c.init(p) == 0
    inst = Instance("PostureController", version)
    inst.init({})
    p2 = p.copy()
    p2[lay["sample_period"]] = 0.0047  # not a multiple of the step: the clock's remainder carries over
    held = flagged = 0
    for k in range(n):
        if k == 1000:
            assert c.set_params(p2) == 0
            inst.set({"sample_period": p2[lay["sample_period"]]})
        rc, y = c.step(us[k], hs[k])
        assert rc >= 0
        _set(inst, us[k])
        inst.step(hs[k])
        yf = _outputs(inst)
        if not np.array_equal(yf, y, equal_nan=True):
            bad = np.flatnonzero(yf != y)
            raise AssertionError(f"call {k} (h = {hs[k]}): outputs {bad[:8].tolist()} differ: FMU "
                                 f"{yf[bad[:4]].tolist()}, C API {y[bad[:4]].tolist()}")
        m_c = np.frombuffer(c.mem, dtype=float, count=N_MEMORY)
        m_f = _fmu_memory(inst, c.dll.r3pc_memory_size())
        if not np.array_equal(m_f, m_c):  # the clock (not an output) too, bitwise
            bad = np.flatnonzero(m_f != m_c)
            raise AssertionError(f"call {k}: memory entries {bad[:8].tolist()} differ: FMU {m_f[bad[:4]].tolist()}, "
                                 f"C API {m_c[bad[:4]].tolist()}")
        st = int(y[ST])
        held += not st & NEW
        flagged += bool(st & INVALID) and not st & NEW
    inst.free()
    # the run really held (about 4 of 5 calls), and the non-finite inputs reached held calls
    assert 0.7 * n < held < 0.85 * n
    assert flagged == 3
