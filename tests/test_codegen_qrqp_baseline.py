"""The qrqp baseline of the benchmark (qp_backend="qrqp"): its generated C must run every step.

CasADi's generated qrqp returns a failed solve as an error of the whole step (R3PC_ERR_EVAL). The hard
vertical QP (COP fixed, eq. 17) is infeasible whenever the requested COP cannot be carried, so the
baseline solves it only where the soft solution reached the request (controller.step._qrqp_hard_vertical);
before that, 38 % of the benchmark's steps failed and the benchmark timed early exits."""
from __future__ import annotations

import subprocess

import numpy as np

from controller import interface as itf
from _codegen_support import InputGenerator, built

N_STEPS = 450
LAY_OUT = itf.layout(itf.OUTPUTS)
N_OUT = itf.total_size(itf.OUTPUTS)


def _run(build_dir, u: np.ndarray, tmp_path, tag: str) -> tuple[subprocess.CompletedProcess, np.ndarray]:
    """The C harness in run mode (R3PC_ERR_EVAL is fatal there) on the input rows; (process, outputs)."""
    fin, fout = tmp_path / f"{tag}_in.bin", tmp_path / f"{tag}_out.bin"
    u.astype("<f8").tofile(fin)
    r = subprocess.run([str(build_dir / "host" / "r3pc_harness"), "run", str(fin), str(fout)],
                       capture_output=True, text=True)
    y = np.fromfile(fout, dtype="<f8").reshape(-1, N_OUT) if r.returncode == 0 else np.zeros((0, N_OUT))
    return r, y


def test_qrqp_baseline_runs_every_step(tmp_path):
    gen = InputGenerator(seed=5)
    kinds = [k for k in gen.KINDS if k != "short_dt"]
    rows = [kinds[k % len(kinds)] for k in range(N_STEPS)]
    u = np.array([gen.random(kind) for kind in rows])
    r_q, y_q = _run(built("qrqp"), u, tmp_path, "qrqp")
    # run mode makes R3PC_ERR_EVAL fatal: every step of every input kind must evaluate
    assert r_q.returncode == 0, f"qrqp baseline step failed: {r_q.stderr[-2000:]}"
    # and the steps that clamped the COP (the hard QP skipped) are among them
    clamped = (y_q[:, LAY_OUT["status"]].astype(int).ravel() & int(itf.Status.COP_CLAMPED)) > 0
    print(f"\n{clamped.sum()} of {N_STEPS} qrqp-baseline steps clamped the COP")
    assert clamped.sum() >= 40
