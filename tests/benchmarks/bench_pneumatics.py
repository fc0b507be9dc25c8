"""Benchmark of the pneumatics export (prints figures; not collected by pytest).

- export time: Modelica -> pymoca -> causalised ODE -> RK4 functions, C generation, compilation;
- stiffness: largest |eigenvalue| of df/dx, RK4 sub-step limit, chamber fill time;
- cost of one 1 ms step of the 24-joint model in generated C (pure C timing loop, no Python; the thread's
  CPU time, the best of several runs), averaged and switching modes, us per step and real-time ratio;
  with ``--reference GITREF`` (e.g. ``main``) the same loop also runs against the library that revision
  exports (extracted with ``git archive`` into a temporary directory and built there), the two
  interleaved in the same run, so that the before/after figures compare on a shared machine;
- accuracy of the switching mode against CVODES when PWM edges do not fall on the sub-step grid.

Run: python tests/benchmarks/bench_pneumatics.py [--reference GITREF] [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[2]), str(Path(__file__).resolve().parents[1])]

from pneumatics_modelica_export import clib  # noqa: E402
from controller.cgen_toolchain import HOST_CC as CC, LIBM, STRICT  # noqa: E402
from pneumatics_modelica_export.codegen import (C_DIR, compile_library, export,  # noqa: E402
                                                generate_c, make_model)
from pneumatics_modelica_export.discrete import stiffness_report  # noqa: E402
from pneumatics_modelica_export.interface import DEFAULT_SUBSTEP, DEFAULT_SUBSTEP_AVERAGED  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "pneumatic_actuators.h"
int main(int argc, char **argv) {
    static r3pn_state s;
    r3pn_params p;
    r3pn_input in;
    r3pn_output out;
    struct timespec t0, t1;
    int i, k, n = 2000;
    double sink = 0.0;
    r3pn_params_default(&p);
    p.drive_mode = argc > 1 ? atoi(argv[1]) : 0;
    if (r3pn_init(&s, &p) != R3PN_OK) return 2;
    for (i = 0; i < R3PN_N_JOINTS; ++i) { in.q[i] = 0.0; in.qd[i] = 0.1; }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
    for (k = 0; k < n; ++k) {
        for (i = 0; i < R3PN_N_JOINTS; ++i) in.duty[i] = 0.5 + 0.4 * ((k / 50 + i) % 2 ? 1.0 : -1.0);
        if (r3pn_step(&s, &in, 1e-3, &out) != R3PN_OK) return 3;
        sink += out.tau[k % R3PN_N_JOINTS];
    }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
    printf("%.3f %g\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / n, sink);
    return 0;
}
"""


def reference_library(ref: str, tmp: Path) -> tuple[Path, Path]:
    """(static library, generated-code folder) of the pneumatics export of git revision ``ref``, built in
    ``tmp`` from that revision's tree (``git archive``), in a separate interpreter."""
    tree = tmp / "tree"
    tree.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    code = "from pneumatics_modelica_export.codegen import export; r = export(); print(r.static_lib); print(r.gen_dir)"
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, check=True, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(tree)}).stdout.split()
    return Path(out[-2]), Path(out[-1])


def bench_program(static_lib: Path, gen_dir: Path, exe: Path) -> Path:
    """BENCH_C compiled against one export's static library."""
    src = exe.with_suffix(".c")
    src.write_text(BENCH_C)
    subprocess.run([CC, *STRICT, "-I", str(C_DIR), "-I", str(gen_dir), str(src), str(static_lib), *LIBM,
                    "-o", str(exe)], check=True)
    return exe


def step_costs(programs: dict[str, Path], repeat: int) -> dict[tuple[str, int], float]:
    """Best us per 1 ms step of each program in each drive mode, the programs interleaved."""
    best: dict[tuple[str, int], float] = {}
    for _ in range(repeat):
        for mode in (0, 1):
            for name, exe in programs.items():
                us = float(subprocess.run([str(exe), str(mode)], capture_output=True, text=True,
                                          check=True).stdout.split()[0])
                best[name, mode] = min(best.get((name, mode), float("inf")), us)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reference", help="git revision whose pneumatics library to time in the same run, e.g. main")
    ap.add_argument("--repeat", type=int, default=5, help="runs of each timing loop (the best counts)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    model, t_front = make_model()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t1 = time.perf_counter()
        generate_c(model, tmp / "gen")
        t2 = time.perf_counter()
        compile_library(tmp / "gen", tmp)
        t3 = time.perf_counter()
    print(f"export: Modelica->pymoca->explicit ODE->sub-steps {t_front:.2f} s, C generation {t2 - t1:.3f} s, "
          f"compilation {t3 - t2:.2f} s, total {t3 - t0:.2f} s")
    st = stiffness_report(model)
    print(f"stiffness: |lambda|max {st['lambda_max']:.0f} 1/s (tau {st['tau_fast'] * 1e3:.3f} ms), "
          f"RK4 stable sub-step < {st['rk4_h_limit'] * 1e3:.3f} ms; default sub-steps "
          f"{DEFAULT_SUBSTEP * 1e3:.3f} ms switching (|lambda h| {st['lambda_max'] * DEFAULT_SUBSTEP:.2f}), "
          f"{DEFAULT_SUBSTEP_AVERAGED * 1e3:.3f} ms averaged (L-stable Rosenbrock step, |lambda h| "
          f"{st['lambda_max'] * DEFAULT_SUBSTEP_AVERAGED:.2f})")

    res = export()
    lib = clib.load(res.shared_lib)
    from controller.description import load_robot

    q = np.array([j.actuator.q_mid for j in load_robot().joints])
    for joint, what in ((0, "one cylinder per valve pair (LF_bcz)"), (3, "two cylinders on one valve pair (LF_cf)")):
        act = clib.Actuators(lib)
        act.set_pressures(np.full(24, act.params.atmosphere), np.full(24, act.params.atmosphere))
        ps, pa = act.params.supply_pressure, act.params.atmosphere
        for k in range(1, 2000):
            p = act.step(1.0, q, 0.0, 1e-4).p_a[joint]
            if p - pa >= 0.9 * (ps - pa):
                print(f"fill time, cap chamber at mid-stroke, atmosphere -> 90 % of supply (valve lag included), "
                      f"{what}: {k * 0.1:.1f} ms")
                break

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        programs = {"this tree": bench_program(res.static_lib, res.gen_dir, tmp / "bench")}
        if a.reference:
            programs[a.reference] = bench_program(*reference_library(a.reference, tmp), tmp / "bench_ref")
        best = step_costs(programs, a.repeat)
    for mode, mode_name in ((0, "averaged"), (1, "switching")):
        for name in programs:
            us = best[name, mode]
            print(f"C step, 24 joints, 1 ms macro step, {mode_name}, {name}: {us:.1f} us/step, "
                  f"real-time ratio {1000.0 / us:.1f}x")
        if a.reference:
            print(f"  {mode_name}: this tree / {a.reference} = {best['this tree', mode] / best[a.reference, mode]:.2f}")

    from _pneumatics_support import Q_MID, c_run, reference_run

    segs = [(0.04, 0.0), (0.10, 0.3337), (0.16, 0.7123)]  # PWM edges off the sub-step grid
    for sub in (1e-4, 5e-5):
        tc, xc, _ = c_run(3, segs, Q_MID[3], 0.0, clib.MODE_SWITCHING, substep=sub)
        tr, xr = reference_run(3, xc[0], segs, Q_MID[3], 0.0, switching=True)
        err = np.max(np.abs(xc[:, [0, 2]] - xr[:, [0, 2]]) / xr[:, [0, 2]])
        print(f"switching, duties 0.3337/0.7123 (edges off the grid), sub-step {sub * 1e3:.2f} ms: "
              f"max pressure error vs CVODES {err * 100:.3f} %")
    averaged_accuracy(model)


#: averaged-drive accuracy cases: (what, joint, q0 offset from mid-stroke (rad), qd (rad/s), duty segments)
_STEPS = [(0.04, 0.0), (0.10, 1.0), (0.16, 0.3), (0.22, 0.7), (0.26, 0.55)]
_HARD = [(0.03, 0.02), (0.08, 0.97), (0.12, 0.02), (0.17, 0.97), (0.2, 0.5)]
ACCURACY_CASES = (
    ("LF_cf (two cylinders), blocked at mid-stroke", 3, 0.0, 0.0, _STEPS),
    ("LF_ft swinging through mid-stroke at 1 rad/s", 4, -0.13, 1.0, _STEPS),
    ("LF_bcz (one cylinder), blocked at mid-stroke", 0, 0.0, 0.0, _HARD),
    ("LF_bcz, cap chamber at its dead volume", 0, -0.667, 0.0, _HARD),
    ("LF_bcz, driven into its end stop at 3 rad/s", 0, -0.45, -3.0, _HARD),
)


def averaged_accuracy(model) -> None:
    """Largest relative chamber-pressure error of the averaged drive against CVODES: the C API (its Rosenbrock
    step with the error-estimate refinement, at two sub-step bounds) beside the RK4 step of the switching
    drive run with the averaged duty at 1/3 ms (the averaged drive's earlier method), evaluated in CasADi."""
    from _pneumatics_support import Q_MID, c_run, reference_run
    from pneumatics_modelica_export.interface import RUNTIME

    pr = model.pr_default.copy()
    pr[list(RUNTIME).index("switching")] = 0.0  # pr_default is the averaged drive already; said explicitly
    print("averaged drive, max relative pressure error vs CVODES: C 1 ms | C 0.5 ms | RK4 1/3 ms")
    for what, joint, dq, qd, segs in ACCURACY_CASES:
        q0 = Q_MID[joint] + dq
        errs = []
        for sub in (1e-3, 5e-4):
            tc, xc, _ = c_run(joint, segs, q0, qd, clib.MODE_AVERAGED, substep_averaged=sub)
            tr, xr = reference_run(joint, xc[0], segs, q0, qd, switching=False)
            errs.append(np.max(np.abs(xc[:, [0, 2]] - xr[:, [0, 2]]) / xr[:, [0, 2]]))
        x, xs, t, k = xc[0].copy(), [xc[0].copy()], 0.0, 0
        for t_end, duty in segs:
            for _ in range(int(round((t_end - t) / 1e-3))):
                for j in range(3):
                    tj = k * 1e-3 + j * 1e-3 / 3
                    x = np.array(model.joint_substep(tj, x, duty, q0 + qd * tj, qd, 1e-3 / 3, model.pj[:, joint],
                                                     pr)).ravel()
                xs.append(x.copy())
                k += 1
            t = t_end
        xs = np.array(xs)
        errs.append(np.max(np.abs(xs[:, [0, 2]] - xr[:, [0, 2]]) / xr[:, [0, 2]]))
        print(f"  {what}: " + " | ".join(f"{e:.1e}" for e in errs))


if __name__ == "__main__":
    main()
