"""The compiled C (libr3pc.so through ctypes) equals the CasADi evaluation of posture_step.

>= 1000 random inputs over every input kind (feasible, bound-active, NaN/inf, 0 and 3 stance legs,
collinear feet, infeasible COP, load ramps, sub-sample dt), multi-step memory evolution on one instance,
random parameters; outputs and the next memory must agree bitwise or to 1e-12 (relative to max(1, |ref|)).
"""
from __future__ import annotations

import numpy as np
import pytest

from controller import interface as itf
from _codegen_support import (LAY_IN, LAY_OUT, N_OUT, InputGenerator, casadi_trajectory, codegen_build,  # noqa: F401
                              codegen_lib, codegen_step_fn)

TOL = 1e-12


def _compare(a: np.ndarray, b: np.ndarray, what: str) -> int:
    """Assert a == b (NaN == NaN) to TOL relative; returns how many entries are bitwise equal."""
    both_nan = np.isnan(a) & np.isnan(b)
    assert not np.any(np.isnan(a) ^ np.isnan(b)), f"{what}: NaN pattern differs"
    same = (a == b) | both_nan
    scale = np.maximum(1.0, np.abs(np.where(both_nan, 0.0, b)))
    with np.errstate(invalid="ignore"):
        err = np.where(same, 0.0, np.abs(a - b) / scale)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= TOL, f"{what}: C differs from CasADi by {err.max():.3e} at {worst}"
    return int(same.sum())


def test_c_equals_casadi_on_random_sequences(codegen_lib, codegen_step_fn, codegen_n_memory):
    gen = InputGenerator(seed=20261213)
    lib = codegen_lib
    n_seq, n_steps = 25, 48  # 1200 steps in all
    m0 = np.zeros(codegen_n_memory)
    statuses = []
    bitwise = total = 0
    for s in range(n_seq):
        p = gen.p0 if s % 5 == 0 else gen.random_params()
        if s % 2 == 0:
            u = gen.mixed(n_steps)
        else:  # one kind held long enough (48 x 10 ms) for the lift-off/touch-down ramps to complete
            u = np.array([gen.random(gen.KINDS[(s // 2) % len(gen.KINDS)]) for _ in range(n_steps)])
            dt = u[:, LAY_IN["dt"]]
            u[:, LAY_IN["dt"]] = np.where(np.isfinite(dt) & (dt >= 0.005), 0.01, dt)
        mem = lib.new_memory()
        assert lib.init(mem, p) == 0, f"sequence {s}: r3pc_init rejected in-range parameters"
        m0 = lib.memory_vector(mem, codegen_n_memory)
        y_ref, m_ref = casadi_trajectory(codegen_step_fn, p, u, m0)
        y_c = np.empty((n_steps, N_OUT))
        m_c = np.empty((n_steps, codegen_n_memory))
        for k in range(n_steps):
            step = lib.step_flat if k % 2 else lib.step_struct  # both entry points
            rc, y_c[k] = step(mem, u[k])
            m_c[k] = lib.memory_vector(mem, codegen_n_memory)
            assert rc >= 0, f"sequence {s} step {k}: r3pc_step returned {rc}"
            assert rc == int(y_ref[k, LAY_OUT["status"]][0]), "return value != status output"
            statuses.append(rc)
        bitwise += _compare(y_c, y_ref, f"sequence {s} outputs") + _compare(m_c, m_ref, f"sequence {s} memory")
        total += y_c.size + m_c.size
    assert len(statuses) >= 1000
    seen = 0
    for st in statuses:
        seen |= st
    # the degraded inputs must actually have exercised degraded modes of the generated code
    for bit in (itf.Status.INPUT_INVALID, itf.Status.FEW_STANCE_LEGS, itf.Status.COP_CLAMPED, itf.Status.FZ_CLAMPED,
                itf.Status.NEW_SAMPLE):
        assert seen & bit, f"no step reported {bit.name}: the degraded cases did not reach the generated code"
    print(f"\n{len(statuses)} steps, {bitwise}/{total} entries bitwise equal, status bits seen 0x{seen:04x}")


def test_outputs_finite_for_degraded_inputs(codegen_lib, codegen_n_memory):
    """Bad inputs (NaN/inf, 0 stance legs, collinear) give finite outputs from the C library."""
    gen = InputGenerator(seed=7)
    lib = codegen_lib
    mem = lib.new_memory()
    assert lib.init(mem, gen.p0) == 0
    for kind in ("nan", "inf", "zero_stance", "collinear", "infeasible_cop"):
        for _ in range(10):
            rc, y = lib.step_flat(mem, gen.random(kind))
            assert rc >= 0
            bad = [s.name for s in itf.OUTPUTS if not np.all(np.isfinite(y[LAY_OUT[s.name]]))]
            assert not bad, f"{kind} input gave non-finite outputs {bad}"
            duty = y[LAY_OUT["duty"]]
            assert np.all((duty >= 0) & (duty <= 1)), f"{kind} input gave duty outside [0, 1]"


@pytest.fixture(scope="module")
def codegen_n_memory(codegen_step_fn):
    return codegen_step_fn.size1_in(2)
