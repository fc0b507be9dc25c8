"""Bounded-work QP solver in CasADi SX for the force-distribution problems (paper eqs. 17 and 18).

Problem (diagonal Hessian, few equality rows, box bounds):

    minimise  1/2 sum_i h_i (x_i - x*_i)^2 + sum_{i soft} rho_i/2 dist(x_i, [lo_i, hi_i])^2
    subject to A x = b,   lo_i <= x_i <= hi_i  for the 'hard' variables.

Without active bounds this is the paper's closed form (eq. 17 with its three constraints):
x = x* + H^-1 A^T (A H^-1 A^T)^-1 (b - A x*), one small (m x m) solve. Bounds are handled on the
dual: x(lam) = clip(x* + H^-1 A^T lam) is the primal minimiser for multipliers lam, and a damped
semismooth Newton method (equivalently a primal-dual active-set method with a line search on the
concave dual) is unrolled for a FIXED number of iterations, so the generated code has a
data-independent worst case and no loops. With the right active set, one full step is the exact
closed form, so converged answers satisfy A x = b to rounding. x(lam) lies inside the hard bounds by
construction, so the answer is always finite and feasible in the bounds. A small Tikhonov term
``reg`` on the m x m Schur complement keeps rank-deficient rows (collinear feet, fewer than three
loaded legs) finite.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca

HARD, SOFT, FREE = "hard", "soft", "free"


@dataclass(frozen=True)
class QPResult:
    """Solution of :func:`box_eq_qp` (all SX)."""

    x: ca.SX  # n x 1 primal solution (inside the hard bounds)
    lam: ca.SX  # m x 1 equality multipliers: h (x - x*) + penalty' = A^T lam + bound multipliers
    residual: ca.SX  # max |A x - b| of the returned x (0 up to rounding once converged)


def _primal(target, h, lo, hi, g, kinds, rho, eps=0.0):
    """Minimiser x(g) of sum phi_i(x_i) - g^T x and its slope dx/dg, per variable kind (a clipped hard
    variable gets the slope ``eps``/h instead of 0: the regularised Newton matrix of the early iterations)."""
    xs, ds = [], []
    for i, kind in enumerate(kinds):
        z = target[i] + g[i] / h[i]
        if kind == HARD:
            inside = ca.logic_and(z > lo[i], z < hi[i])
            xs.append(ca.fmin(ca.fmax(z, lo[i]), hi[i]))
            ds.append(ca.if_else(inside, 1 / h[i], eps / h[i]))
        elif kind == SOFT:
            up = (h[i] * target[i] + rho * hi[i] + g[i]) / (h[i] + rho)
            dn = (h[i] * target[i] + rho * lo[i] + g[i]) / (h[i] + rho)
            xs.append(ca.if_else(z > hi[i], up, ca.if_else(z < lo[i], dn, z)))
            ds.append(ca.if_else(ca.logic_or(z > hi[i], z < lo[i]), 1 / (h[i] + rho), 1 / h[i]))
        else:
            xs.append(z)
            ds.append(1 / h[i])
    return ca.vertcat(*xs), ca.vertcat(*ds)


def _dual_value(target, h, lo, hi, a, b, lam, kinds, rho):
    """Concave dual function q(lam) = min_x L(x, lam) (the line-search merit)."""
    x, _ = _primal(target, h, lo, hi, ca.mtimes(a.T, lam), kinds, rho)
    val = 0
    for i, kind in enumerate(kinds):
        val = val + 0.5 * h[i] * (x[i] - target[i]) ** 2
        if kind == SOFT:
            val = val + 0.5 * rho * (ca.fmax(x[i] - hi[i], 0) ** 2 + ca.fmax(lo[i] - x[i], 0) ** 2)
    return val - ca.dot(lam, ca.mtimes(a, x) - b)


def box_eq_qp(target: ca.SX, h: ca.SX, lo: ca.SX, hi: ca.SX, a: ca.SX, b: ca.SX, kinds: Sequence[str],
              rho: ca.SX | float = 0.0, n_iter: int = 10, lam0: ca.SX | None = None, reg: float = 1e-12,
              steps: Sequence[float] = (1.0, 0.5, 0.25, 0.0625), eps: float = 1e-3,
              n_exact: int = 2) -> QPResult:
    """Unrolled, damped semismooth-Newton (primal-dual active-set) solve of the QP in the module docstring.

    ``kinds[i]`` is 'hard' (box is a constraint), 'soft' (box violation penalised with ``rho``) or
    'free' (no box); ``h`` must be positive. Each of the ``n_iter`` iterations forms the active-set
    Schur complement S = A diag(dx/dg) A^T (+ reg I), takes the Newton step d = S^-1 (b - A x) on the
    multipliers and keeps the candidate lam + alpha d (alpha in ``steps``) with the largest dual value,
    so the dual ascends monotonically; with the right active set the full step is the exact closed form.
    The first ``n_iter - n_exact`` iterations give clipped hard variables the slope ``eps`` in S (a
    Levenberg-Marquardt-like regularisation that keeps S well conditioned when most variables sit at
    bounds); the last ``n_exact`` iterations use the exact slopes, so they end on the exact solution.
    """
    n = target.shape[0]
    m = a.shape[0]
    if len(kinds) != n:
        raise ValueError(f"kinds has {len(kinds)} entries, the QP has {n} variables")
    lam = ca.SX.zeros(m, 1) if lam0 is None else lam0
    for it in range(n_iter):
        e = eps if it < n_iter - n_exact else 0.0
        x, dx = _primal(target, h, lo, hi, ca.mtimes(a.T, lam), kinds, rho, e)
        s = ca.mtimes(a * ca.repmat(dx.T, m, 1), a.T) + reg * ca.SX.eye(m)
        d = ca.solve(s, b - ca.mtimes(a, x))
        best = lam + steps[0] * d
        qbest = _dual_value(target, h, lo, hi, a, b, best, kinds, rho)
        for alpha in steps[1:]:
            cand = lam + alpha * d
            qc = _dual_value(target, h, lo, hi, a, b, cand, kinds, rho)
            better = qc > qbest
            best = ca.if_else(better, cand, best)
            qbest = ca.if_else(better, qc, qbest)
        lam = best
    x, _ = _primal(target, h, lo, hi, ca.mtimes(a.T, lam), kinds, rho)
    return QPResult(x=x, lam=lam, residual=ca.mmax(ca.fabs(ca.mtimes(a, x) - b)))


def make_qrqp_solver(name: str, kinds: Sequence[str], m: int, rho: float = 0.0) -> ca.Function:
    """The same QP as :func:`box_eq_qp` through CasADi's ``qrqp`` (MX, printing off), as a Function
    ``(target, h, lo, hi, A, b) -> (x, ok)``. Soft boxes become hard boxes on ``x - v`` with a penalty
    rho/2 |v|^2 on extra variables ``v``. Used as the ``qp_backend="qrqp"`` variant and as a test
    reference."""
    n = len(kinds)
    soft = [i for i, k in enumerate(kinds) if k == SOFT]
    ns = len(soft)
    nz = n + ns
    nc = m + ns
    target = ca.MX.sym("target", n)
    h = ca.MX.sym("h", n)
    lo = ca.MX.sym("lo", n)
    hi = ca.MX.sym("hi", n)
    a = ca.MX.sym("A", m, n)
    b = ca.MX.sym("b", m)
    hdiag = ca.vertcat(h, rho * ca.MX.ones(ns, 1)) if ns else h
    hmat = ca.diag(hdiag)
    g = ca.vertcat(-h * target, ca.MX.zeros(ns, 1)) if ns else -h * target
    rows = [ca.horzcat(a, ca.MX.zeros(m, ns))] if ns else [a]
    lba = [b]
    uba = [b]
    if ns:
        sel = ca.DM.zeros(ns, nz)
        for k, i in enumerate(soft):
            sel[k, i] = 1.0
            sel[k, n + k] = -1.0
        rows.append(ca.MX(sel))
        lba.append(ca.vertcat(*[lo[i] for i in soft]))
        uba.append(ca.vertcat(*[hi[i] for i in soft]))
    amat = ca.vertcat(*rows)
    inf = ca.inf
    lbx = ca.vertcat(*[lo[i] if k == HARD else -inf for i, k in enumerate(kinds)], -inf * ca.DM.ones(ns, 1))
    ubx = ca.vertcat(*[hi[i] if k == HARD else inf for i, k in enumerate(kinds)], inf * ca.DM.ones(ns, 1))
    hsp = ca.Sparsity.diag(nz)
    asp = ca.Sparsity.dense(nc, nz)
    solver = ca.conic(f"{name}_qrqp", "qrqp", {"h": hsp, "a": asp},
                      {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False})
    sol = solver(h=ca.densify(hmat) if False else hmat, g=g, a=amat, lba=ca.vertcat(*lba), uba=ca.vertcat(*uba),
                 lbx=lbx, ubx=ubx)
    return ca.Function(name, [target, h, lo, hi, a, b], [sol["x"][:n]], ["target", "h", "lo", "hi", "A", "b"],
                       ["x"])
