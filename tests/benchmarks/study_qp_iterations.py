"""Convergence study of the fixed-iteration QP solvers (prints figures; not collected by pytest).

For every QP instance of the test generators, the iteration state of the unrolled methods is followed one
iteration at a time; an instance has converged at iteration k when the state (x and the working set /
pieces) no longer changes bitwise from iteration k on (with the right active set an iteration reproduces
itself exactly: the step is the closed form of the same pieces). Instances:

* vertical (eq. 17, soft COP, primal active set) and horizontal (eq. 18, soft friction pyramid, active
  pieces, counted after its fixed ``HORIZONTAL_NEWTON`` generalised Newton steps): the 10^4 instances of
  ``tests/test_controller_qp.py`` (``_instances``, ``_horizontal_instances``);
* both QPs as the posture step builds them from ``tests/_codegen_support.InputGenerator`` inputs of every
  kind (feasible, bound-active, NaN/inf, 0/3 stance legs, collinear feet, infeasible COP, ramps) with the
  default and random parameters.

Prints the distribution of the iterations needed and the worst case; the solvers' fixed counts
(``distribution.VERTICAL_ITER``, ``HORIZONTAL_ITER``) must be at least that worst case.

    python tests/benchmarks/study_qp_iterations.py [--n-step 20000] [--max-iter 16] [--seed 1]

Other seeds draw other inputs and parameters: with 4 Newton steps, seeds 1-4 (20000 step inputs each) need
at most 8 horizontal iterations after them (seed 2: 6); before the Newton steps (16 iterations alone) seed 2
had one horizontal QP needing 18. ``--newton K`` studies another number of Newton steps.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from controller import interface as itf  # noqa: E402
from controller.distribution import (  # noqa: E402
    HORIZONTAL_ITER, HORIZONTAL_KINDS, HORIZONTAL_NEWTON, QP_REG, RHO_FRICTION, VERTICAL_ITER, VERTICAL_KINDS,
    horizontal_qp_data, vertical_qp_data, vertical_start,
)
from controller.qp import _pas_step, _pw_init, _pw_newton, _pw_step  # noqa: E402


def _iter_functions(n_newton=HORIZONTAL_NEWTON):
    """SX Functions of one iteration of each method (as the step unrolls them), mapped later; the horizontal
    start ``h_init`` includes its ``n_newton`` Newton steps."""
    n1, m1 = 8, 3
    t, h, lo, hi = (ca.SX.sym(k, n1) for k in "thlu")
    av, b = ca.SX.sym("A", m1 * n1), ca.SX.sym("b", m1)
    a = ca.reshape(av, m1, n1)
    x, s1, s2 = ca.SX.sym("x", n1), ca.SX.sym("s1", n1), ca.SX.sym("s2", n1)
    xn, s1n, s2n, _ = _pas_step(x, s1, s2, t, h, lo, hi, a, b, VERTICAL_KINDS, QP_REG, 1e-12)
    fv = ca.Function("v_iter", [x, s1, s2, t, h, lo, hi, av, b], [xn, s1n, s2n])
    n2, m2 = 14, 5
    t, h, lo, hi = (ca.SX.sym(k, n2) for k in "thlu")
    av, b = ca.SX.sym("A", m2 * n2), ca.SX.sym("b", m2)
    a = ca.reshape(av, m2, n2)
    x, ab, be = ca.SX.sym("x", n2), ca.SX.sym("ab", n2), ca.SX.sym("be", n2)
    xn, abn, ben = _pw_step(x, ab, be, t, h, lo, hi, a, b, HORIZONTAL_KINDS, RHO_FRICTION, QP_REG)
    fh = ca.Function("h_iter", [x, ab, be, t, h, lo, hi, av, b], [xn, abn, ben])
    xi, abi, bei = _pw_init(t, h, lo, hi, a, b, HORIZONTAL_KINDS, RHO_FRICTION, QP_REG)
    for _ in range(n_newton):
        xi, abi, bei = _pw_newton(abi, bei, t, h, lo, hi, a, b, HORIZONTAL_KINDS, RHO_FRICTION, QP_REG)
    fh0 = ca.Function("h_init", [t, h, lo, hi, av, b], [xi, abi, bei])
    return fv, fh, fh0


def iterations_needed(f_iter, state0, data, max_iter, fixed=None):
    """Per instance: the first k such that the state after k iterations equals every later state up to
    max_iter (bitwise, NaN == NaN), i.e. the iterations the method needs; max_iter means it still changed
    in the last iteration studied. With ``fixed``, also the largest |x| change (the state's first block)
    between iteration ``fixed`` and ``max_iter``: what stopping at the fixed count leaves out."""
    n = state0[0].shape[1]
    states = [tuple(np.array(s) for s in state0)]
    f = f_iter.map(n)
    for _ in range(max_iter):
        states.append(tuple(np.array(v) for v in f(*states[-1], *data)))
    last = states[-1]
    conv = np.full(n, max_iter)
    still = np.ones(n, bool)
    for k in range(max_iter - 1, -1, -1):
        for s, ref in zip(states[k], last):
            still &= np.all((s == ref) | (np.isnan(s) & np.isnan(ref)), axis=0)
        conv = np.where(still, k, conv)
    if fixed is None:
        return conv
    nx = state0[0].shape[0]
    dx = np.abs(states[fixed][0][:nx] - last[0][:nx]).max(axis=0)
    return conv, float(np.nanmax(dx))


def test_instances(n):
    """QP data of tests/test_controller_qp.py's instance sets (numpy arrays, instances as columns)."""
    from test_controller_qp import _horizontal_instances, _instances

    p, w, n_star, lo, hi, cop = _instances(5, n)
    ps = ca.SX.sym("p", 3, 6)
    ns, lv, uv, c = ca.SX.sym("ns", 6), ca.SX.sym("lo", 6), ca.SX.sym("hi", 6), ca.SX.sym("cop", 2)
    d = vertical_qp_data(ps, ns, lv, uv, c)
    fdat = ca.Function("d", [ps, ns, lv, uv, c], [*d[:4], ca.vec(d[4]), d[5], vertical_start(lv, uv, ps)]).map(n)
    pf = p.transpose(0, 2, 1).reshape(3, n * 6)
    vd = [np.array(v) for v in fdat(pf, n_star, lo, hi, cop)]
    p, nn, zbar, cstar, cmax, force, moment = _horizontal_instances(6, n)
    ps, nsym, zb = ca.SX.sym("p", 3, 6), ca.SX.sym("n", 6), ca.SX.sym("zbar")
    cs, cm, fo, mo = ca.SX.sym("cs", 12), ca.SX.sym("cmax"), ca.SX.sym("F", 3), ca.SX.sym("M", 3)
    qp = horizontal_qp_data(ps, nsym, zb, cs, ca.vertcat(-cm, -cm), ca.vertcat(cm, cm), fo, mo, fo[2])  # level ground
    fh = ca.Function("hd", [ps, nsym, zb, cs, cm, fo, mo], [*qp[:4], ca.vec(qp[4]), qp[5]]).map(n)
    pf = p.transpose(0, 2, 1).reshape(3, n * 6)
    hd = [np.array(v) for v in fh(pf, nn, zbar, cstar, cmax, force, moment)]
    return vd, hd


def step_instances(n, seed=1):
    """QP data of both QPs as the posture step builds them from InputGenerator inputs (all kinds)."""
    from _codegen_support import InputGenerator
    from controller.description import load_robot
    from controller.step import _Stages
    from controller.distribution import solve_vertical

    robot = load_robot()
    nu, npar, nm = (itf.total_size(s) for s in (itf.INPUTS, itf.PARAMS, itf.MEMORY))
    u, p, m = ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    st = _Stages(robot)
    out_a = st.to_vertical_qp(u, p, m)
    t, h, lo, hi, a, b = out_a.qp
    x0 = out_a.vertical.start()
    x1, x1h, ok = out_a.vertical.solve_unrolled()
    t2, h2, lo2, hi2, a2, b2 = st.to_horizontal_qp(out_a.ctx, x1, x1h, ok).qp
    f = ca.Function("qps", [u, p, m], [t, h, lo, hi, ca.vec(a), b, x0, t2, h2, lo2, hi2, ca.vec(a2), b2]).map(n)
    gen = InputGenerator(seed=seed)
    kinds = [k for k in gen.KINDS if k != "short_dt"]
    us = np.array([gen.random(kinds[k % len(kinds)]) for k in range(n)]).T
    ps = np.array([gen.p0 if k % 3 else gen.random_params() for k in range(n)]).T
    ms = np.repeat(itf.defaults(itf.MEMORY)[:, None], n, axis=1)
    out = [np.array(v) for v in f(us, ps, ms)]
    return out[:7], out[7:]


def report(name, need, max_iter, fixed, dx):
    vals, counts = np.unique(need, return_counts=True)
    hist = ", ".join(f"{v}: {c}" for v, c in zip(vals, counts))
    worst = need.max()
    print(f"  {name}: {need.size} instances; iterations needed: median {np.median(need):.0f}, p99 "
          f"{np.percentile(need, 99):.0f}, p99.99 {np.percentile(need, 99.99):.0f}, max {worst}"
          f"{' (still changing at ' + str(max_iter) + ')' if worst >= max_iter else ''}; fixed count {fixed}")
    print(f"    histogram {{iterations: instances}}: {hist}")
    print(f"    beyond the fixed count: {(need > fixed).sum()} instances; largest change of x after iteration "
          f"{fixed}: {dx:.1e}")
    return worst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-test", type=int, default=10_000, help="instances per QP from the QP tests' generators")
    ap.add_argument("--n-step", type=int, default=20_000, help="posture-step inputs (InputGenerator)")
    ap.add_argument("--seed", type=int, default=1, help="InputGenerator seed of the posture-step inputs")
    ap.add_argument("--max-iter", type=int, default=20)
    ap.add_argument("--newton", type=int, default=HORIZONTAL_NEWTON, help="horizontal Newton steps before counting")
    a = ap.parse_args()
    t0 = time.time()
    fv, fh, fh0 = _iter_functions(a.newton)
    worst = {"vertical": 0, "horizontal": 0}

    def run(label, vd, hd):
        t, h, lo, hi, av, b, x0 = vd
        n = t.shape[1]
        z = np.zeros_like(t)
        nv, dxv = iterations_needed(fv, (x0, z, z), (t, h, lo, hi, av, b), a.max_iter, VERTICAL_ITER)
        worst["vertical"] = max(worst["vertical"], report(f"vertical [{label}]", nv, a.max_iter, VERTICAL_ITER,
                                                          dxv))
        t, h, lo, hi, av, b = hd
        s0 = [np.array(v) for v in fh0.map(n)(t, h, lo, hi, av, b)]
        nh, dxh = iterations_needed(fh, tuple(s0), (t, h, lo, hi, av, b), a.max_iter, HORIZONTAL_ITER)
        worst["horizontal"] = max(worst["horizontal"], report(f"horizontal [{label}]", nh, a.max_iter,
                                                              HORIZONTAL_ITER, dxh))

    print("QP iteration convergence study (state bitwise fixed from the reported iteration on; horizontal: "
          f"iterations after {a.newton} Newton steps)")
    run("QP tests' instances", *test_instances(a.n_test))
    run("posture-step inputs", *step_instances(a.n_step, seed=a.seed))
    print(f"worst case over all: vertical {worst['vertical']}, horizontal {worst['horizontal']} "
          f"(study wall time {time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
