"""The qrqp baseline of the benchmark (qp_backend="qrqp"): its generated C must run the degraded modes.

CasADi's generated qrqp returns a failed solve as an error of the whole step (R3PC_ERR_EVAL). Two of the
baseline's problems have no solution in defined degraded modes: the hard vertical QP (COP fixed, eq. 17)
when the requested COP cannot be carried, and the horizontal QP (eq. 18) with a single loaded leg. The
baseline skips them there (controller.step_backends._qrqp_hard_vertical, _qrqp_horizontal); before that 16 % of
the benchmark's 10^5 steps failed and were timed as early exits. qrqp still fails on a few extreme or
degenerate instances (a COP request metres away, a COP on the edge of the support polygon); the
benchmark counts those, and this file bounds their rate."""
from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest

from controller import interface as itf
from _codegen_support import LAY_IN, LAY_OUT, N_OUT, InputGenerator, built

S = itf.Status


@pytest.fixture(scope="module")
def qrqp_harness():
    return built("qrqp") / "host" / "r3pc_harness"


def _run(harness, u: np.ndarray, tmp_path, mode: str = "run") -> tuple[subprocess.CompletedProcess, np.ndarray]:
    """The C harness on the input rows from the start state: ``run`` (R3PC_ERR_EVAL fatal; outputs) or
    ``time`` (failures counted on stderr)."""
    fin, fout = tmp_path / "in.bin", tmp_path / "out.bin"
    u.astype("<f8").tofile(fin)
    r = subprocess.run([str(harness), mode, str(fin), str(fout)], capture_output=True, text=True)
    ok = r.returncode == 0 and mode == "run"
    return r, (np.fromfile(fout, dtype="<f8").reshape(-1, N_OUT) if ok else np.zeros((0, N_OUT)))


def _single_leg_inputs(gen):
    u = np.array([gen.random("feasible") for _ in range(6)])
    u[:, LAY_IN["stance_weight"]] = np.eye(6)  # from the start state the weights apply at once
    return u


def _infeasible_cop_inputs(gen):
    u = np.array([gen.random("feasible") for _ in range(6)])
    sign = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1], [1, 0], [0, -1]])
    u[:, LAY_IN["pose_cmd"]] = np.hstack([sign * [0.6, 0.5], np.zeros((6, 4))])  # COP far outside the feet
    return u


@pytest.mark.parametrize("case, flag", [("single_leg", S.FEW_STANCE_LEGS), ("infeasible_cop", S.COP_CLAMPED)])
def test_qrqp_baseline_runs_the_degraded_modes(qrqp_harness, tmp_path, case, flag):
    gen = InputGenerator(seed=5)
    u = _single_leg_inputs(gen) if case == "single_leg" else _infeasible_cop_inputs(gen)
    for k, row in enumerate(u):  # each from the start state, where the request applies unfiltered
        r, y = _run(qrqp_harness, row[None, :], tmp_path)
        assert r.returncode == 0, f"{case} input {k}: qrqp baseline step failed: {r.stderr[-500:]}"
        status = int(y[0, LAY_OUT["status"]][0])
        assert status & flag, f"{case} input {k}: status 0x{status:x} lacks {flag!r}"
        assert np.all(np.isfinite(y[0]))


def test_qrqp_baseline_failure_rate_on_benchmark_inputs(qrqp_harness, tmp_path):
    gen = InputGenerator(seed=5)
    kinds = [k for k in gen.KINDS if k != "short_dt"]
    u = np.array([gen.random(kinds[k % len(kinds)]) for k in range(2000)])
    r, _ = _run(qrqp_harness, u, tmp_path, mode="time")
    assert r.returncode == 0, r.stderr[-500:]
    m = re.search(r"(\d+) of (\d+) steps returned R3PC_ERR_EVAL", r.stderr)
    failed = int(m.group(1)) if m else 0
    print(f"\nqrqp baseline: {failed} of {len(u)} steps failed (qrqp's own limits)")
    # qrqp (the comparison baseline, not the shipped solver) fails on requests far beyond the friction
    # pyramid; the default springs' stiffness sets how many of the generator's requests are that extreme
    # (21 of these 2000 with the present defaults): failures must stay rare
    assert failed <= 0.02 * len(u)
