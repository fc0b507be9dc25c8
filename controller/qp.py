"""Bounded-work QP solver in CasADi SX for the force-distribution problems (paper eqs. 17 and 18).

Problem (diagonal Hessian, few equality rows, box bounds):

    minimise  1/2 sum_i h_i (x_i - x*_i)^2 + sum_{i soft} rho_i/2 dist(x_i, [lo_i, hi_i])^2
    subject to A x = b,   lo_i <= x_i <= hi_i  for the 'hard' variables.

Without active bounds this is the paper's closed form (eq. 17 with its three constraints):
x = x* + H^-1 A^T (A H^-1 A^T)^-1 (b - A x*), one small (m x m) LDL^T solve. Bounds are handled by
primal methods unrolled for a FIXED number of iterations, so the generated code has a
data-independent worst case and no loops:

* :func:`primal_active_set_qp` (hard boxes, eq. 17): feasible start, ratio test to the first blocking
  bound, release of the most negative bound multiplier; every iterate is feasible and the cost
  never increases, so a truncated run still returns a feasible answer.
* :func:`piecewise_active_set_qp` (soft boxes, eq. 18 with the friction pyramid): iterates on
  A x = b over the pieces of the convex piecewise-quadratic cost: a few generalised Newton steps
  (many pieces change at once, the cost may rise), then iterations taking the cheaper of the step to
  the first breakpoint and the full Newton step (monotone).
* :func:`polish_fixed_set` re-solves a working set exactly and certifies it by its KKT conditions.

With the right active set one step is the exact closed form, so converged answers satisfy the rows to
rounding. A small Tikhonov term ``reg`` on the m x m Schur complement keeps rank-deficient rows
(collinear feet, fewer than three loaded legs) finite.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca

from . import numerics as num

HARD, SOFT, FREE = "hard", "soft", "free"
BIG = 1e30  # "no bound / no blocking": larger than any ratio or multiplier, finite in float


@dataclass(frozen=True)
class QPResult:
    """Solution of the unrolled QP solvers (all SX)."""

    x: ca.SX  # n x 1 primal solution (inside the hard bounds)
    lam: ca.SX  # m x 1 equality multipliers: h (x - x*) + penalty' = A^T lam + bound multipliers
    residual: ca.SX  # max |A x - b| of the returned x (0 up to rounding once converged)
    at_lo: ca.SX | None = None  # n x 1 (0/1) working set: variable held at its lower bound
    at_hi: ca.SX | None = None  # n x 1 (0/1) working set: variable held at its upper bound


def _eliminate(pat: list[list[bool]], rest: Sequence[int], k: int) -> int:
    """Eliminate ``k`` from the symmetric pattern ``pat`` (in place: its remaining neighbours ``rest``
    become a clique); returns the number of those neighbours (the nonzeros of L's column k)."""
    nb = [i for i in rest if pat[i][k]]
    for i in nb:
        for j in nb:
            pat[i][j] = True
    return len(nb)


def _fill(pattern: list[list[bool]], order: Sequence[int]) -> int:
    """Nonzeros of the L factor of a symmetric pattern eliminated in ``order``."""
    pat = [row[:] for row in pattern]
    rest = list(order)
    nnz = 0
    while rest:
        k = rest.pop(0)
        nnz += _eliminate(pat, rest, k)
    return nnz


def elimination_order(s: ca.SX) -> list[int]:
    """Greedy minimum-degree elimination order of the structural pattern of ``s`` (constant zeros of
    an SX matrix), or the natural order when that does not reduce the fill of the factor."""
    n = s.shape[0]
    pattern = [[not ca.SX(s[i, j]).is_zero() or i == j for j in range(n)] for i in range(n)]
    pat = [row[:] for row in pattern]
    rest, order = list(range(n)), []
    while rest:
        k = min(rest, key=lambda i: (sum(pat[i][j] for j in rest if j != i), i))
        rest.remove(k)
        order.append(k)
        _eliminate(pat, rest, k)
    return order if _fill(pattern, order) < _fill(pattern, range(n)) else list(range(n))


def spd_solve(s: ca.SX, r: ca.SX, reorder: bool = False) -> ca.SX:
    """Solve s z = r for a small symmetric positive definite ``s`` by an unrolled LDL^T factorisation
    (no square roots, no pivoting; about a third of the operations of CasADi's generic SX solve).
    One reciprocal per pivot, then multiplications (capped at BIG so that CasADi does not rewrite the
    products x * (1/d) into divisions, which cost 10-20x a multiplication on the targets' FPUs).
    ``reorder``: eliminate in the minimum-degree order of the structural zeros of ``s``
    (:func:`elimination_order`; the horizontal QP's rows 0/4 and 1/3 act on disjoint variables)."""
    order = elimination_order(s) if reorder else list(range(s.shape[0]))
    if order != list(range(s.shape[0])):
        z = _ldl_solve(s[order, order], r[order])
        out = [None] * len(order)
        for k, i in enumerate(order):
            out[i] = z[k]
        return ca.vertcat(*out)
    return _ldl_solve(s, r)


def _ldl_solve(s: ca.SX, r: ca.SX) -> ca.SX:
    """The unrolled LDL^T solve of :func:`spd_solve` in the given order."""
    n = s.shape[0]
    lmat = [[None] * n for _ in range(n)]
    d = [None] * n
    dinv = [None] * n
    for j in range(n):
        dj = s[j, j]
        for k in range(j):
            dj = dj - lmat[j][k] ** 2 * d[k]
        d[j] = dj
        inv = ca.fmin(1 / dj, BIG)
        dinv[j] = inv
        for i in range(j + 1, n):
            v = s[i, j]
            for k in range(j):
                v = v - lmat[i][k] * lmat[j][k] * d[k]
            lmat[i][j] = v * inv
    y = [None] * n
    for i in range(n):
        v = r[i]
        for k in range(i):
            v = v - lmat[i][k] * y[k]
        y[i] = v
    z = [None] * n
    for i in reversed(range(n)):
        v = y[i] * dinv[i]
        for k in range(i + 1, n):
            v = v - lmat[k][i] * z[k]
        z[i] = v
    return ca.vertcat(*z)


def make_qrqp_solver(name: str, kinds: Sequence[str], m: int, rho: float = 0.0) -> ca.Function:
    """The same QP as the unrolled solvers through CasADi's ``qrqp`` (MX, printing off), as a Function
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


def _schur(a, hinv, reg):
    """A diag(hinv) A^T + reg I: the m x m Schur complement of the equality QPs (hinv: the free
    variables' reciprocal curvatures, 0 for fixed ones)."""
    m = a.shape[0]
    return ca.mtimes(a * ca.repmat(hinv.T, m, 1), a.T) + reg * ca.SX.eye(m)


def _eqp(target, h, a, b, x, fixed, reg, with_atl=False):
    """Equality-constrained QP on the free variables, fixed ones held at ``x``: returns (x_hat, lam)
    (and A^T lam if ``with_atl``). ``fixed`` is 0/1."""
    free = 1 - fixed
    hinv = free / h
    tgt = fixed * x + free * target  # 0/1 blend: fixed variables stay bitwise on their bound
    s = _schur(a, hinv, reg)
    lam = spd_solve(s, b - ca.mtimes(a, tgt))
    atl = ca.mtimes(a.T, lam)
    xh = tgt + hinv * atl
    # one step of iterative refinement removes the O(reg |lam|) row residual of the regularised solve
    dl = spd_solve(s, b - ca.mtimes(a, xh))
    atd = ca.mtimes(a.T, dl)
    if with_atl:
        return xh + hinv * atd, lam + dl, atl + atd
    return xh + hinv * atd, lam + dl


def _pas_step(x, at_lo, at_hi, target, h, lo, hi, a, b, kinds, reg, tol):
    """One iteration of :func:`primal_active_set_qp`; returns (x, at_lo, at_hi, lam).

    The working-set flags are exactly 0 or 1 and enter as 0/1 arithmetic (a variable is in at most one
    of at_lo, at_hi; products with the finite data instead of selections: no data-dependent branches
    in the generated C)."""
    n = target.shape[0]
    big = BIG
    fixed = at_lo + at_hi
    xh, lam, atl = _eqp(target, h, a, b, x, fixed, reg, with_atl=True)
    d = xh - x
    # ratio test over free hard variables
    ratios, bounds, ups = [], [], []
    for i in range(n):
        if kinds[i] != HARD:
            ratios.append(ca.SX(big))
            bounds.append(None)
            ups.append(None)
            continue
        # one division: the bound in the direction of motion; no division guard needed, an invalid
        # ratio is discarded by the (non-propagating) selection
        up = d[i] > 0
        bound = up * hi[i] + (1 - up) * lo[i]  # 0/1 blend: bitwise the bound
        moving = (ca.fabs(d[i]) > tol) * (1 - fixed[i])
        # a ratio that does not move divides by 1 and is pushed beyond BIG's reach (finite data)
        d_safe = moving * d[i] + (1 - moving)
        ratios.append((bound - x[i]) / d_safe + (1 - moving) * big)
        bounds.append(bound)
        ups.append(up)
    ratios = ca.vertcat(*ratios)
    alpha = ca.fmax(ca.fmin(ca.mmin(ratios), 1.0), 0.0)
    blocked = alpha < 1.0
    x = x + alpha * d
    # newly blocking variables join the working set (tie threshold below every ratio when nothing blocks:
    # then all ratios are >= 1)
    tie = ca.if_else(blocked, alpha * (1 + num.tol("hit_rel")) + num.tol("hit_abs"), -1.0)
    # full step: bound multipliers of the working set (sign at_hi - at_lo); release the most negative
    mu = (at_hi - at_lo) * (atl - h * (x - target))
    mu_m = mu + (1 - fixed) * big  # mu = 0 off the working set
    mu_min = ca.mmin(mu_m)
    may_release = ca.logic_and(mu_min < -num.tol("release"), ca.logic_not(blocked))
    lo_n, hi_n, xs = [], [], []
    for i in range(n):
        if kinds[i] != HARD:
            lo_n.append(ca.SX(0))
            hi_n.append(ca.SX(0))
            xs.append(x[i])
            continue
        hit = ratios[i] <= tie
        keep = 1 - (mu_m[i] <= mu_min) * may_release
        new_hi = hit * ups[i]
        hi_n.append(at_hi[i] * keep + new_hi)
        lo_n.append(at_lo[i] * keep + (hit - new_hi))
        # snap newly blocking variables exactly onto their bounds (working-set ones already are)
        xs.append(hit * bounds[i] + (1 - hit) * x[i])
    return ca.vertcat(*xs), ca.vertcat(*lo_n), ca.vertcat(*hi_n), lam


def primal_active_set_qp(target: ca.SX, h: ca.SX, lo: ca.SX, hi: ca.SX, a: ca.SX, b: ca.SX,
                         kinds: Sequence[str], x0: ca.SX, n_iter: int = 10, reg: float | None = None,
                         tol: float | None = None) -> QPResult:
    """Primal active-set method (hard boxes and free variables), unrolled for ``n_iter`` iterations.

    Starts from a point ``x0`` that satisfies A x0 = b and the bounds; every iterate stays feasible and
    the cost never increases, so a truncated run still returns a feasible, improved answer. Each
    iteration solves the equality QP on the free variables (one m x m closed-form solve), steps toward
    it up to the first blocking bound (which joins the working set) or, after a full step, releases the
    working-set bound with the most negative multiplier. Converged answers are the exact KKT point.
    """
    n = target.shape[0]
    reg = num.tol("qp_reg") if reg is None else reg
    tol = num.tol("as_step") if tol is None else tol
    x, at_lo, at_hi = x0, ca.SX.zeros(n, 1), ca.SX.zeros(n, 1)
    lam = ca.SX.zeros(a.shape[0], 1)
    for _ in range(n_iter):
        x, at_lo, at_hi, lam = _pas_step(x, at_lo, at_hi, target, h, lo, hi, a, b, kinds, reg, tol)
    x = _pas_finish(x, at_lo, at_hi, h, lo, hi, a, b, kinds, reg)
    res = ca.mmax(ca.fabs(ca.mtimes(a, x) - b))
    return QPResult(x=x, lam=lam, residual=res, at_lo=at_lo, at_hi=at_hi)


def _pas_finish(x, at_lo, at_hi, h, lo, hi, a, b, kinds, reg):
    """Two corrections onto A x = b moving only the free variables (removes the drift that the
    regularised solves leave on nearly rank-deficient working sets); kept only if the hard variables
    stay within their bounds (1e-12)."""
    hard = ca.DM([1.0 if k == HARD else 0.0 for k in kinds])
    hinv = (1 - at_lo - at_hi) / h
    s = _schur(a, hinv, reg)
    xc = x
    for _ in range(2):
        xc = xc + hinv * ca.mtimes(a.T, spd_solve(s, b - ca.mtimes(a, xc)))
    eb = num.tol("bound")
    inside = ca.logic_and(ca.mmin(hard * (xc - lo)) > -eb, ca.mmin(hard * (hi - xc)) > -eb)
    return ca.if_else(inside, xc, x)


def polish_fixed_set(target: ca.SX, h: ca.SX, lo: ca.SX, hi: ca.SX, a: ca.SX, b: ca.SX, at_lo: ca.SX,
                     at_hi: ca.SX, reg: float | None = None, tol: float | None = None):
    """Solve the equality QP with a given working set (hard boxes) and certify it: returns (x, ok) with
    ok = 1 when x is within the bounds, satisfies A x = b, and the bound multipliers are >= 0, i.e.
    x is the exact KKT point of the hard QP."""
    reg = num.tol("qp_reg") if reg is None else reg
    tol = num.tol("bound") if tol is None else tol
    fixed = at_lo + at_hi
    x0 = at_lo * lo + at_hi * hi
    x, _, atl = _eqp(target, h, a, b, x0, fixed, reg, with_atl=True)
    mu = at_hi * (atl - h * (x - target)) + at_lo * (h * (x - target) - atl)
    scale = 1 + ca.mmax(ca.fabs(atl))
    ok = ca.logic_and(ca.logic_and(ca.mmin(x - lo) > -tol, ca.mmin(hi - x) > -tol),
                      ca.logic_and(ca.mmin(mu) > -num.tol("kkt_mu") * scale,
                                   ca.mmax(ca.fabs(ca.mtimes(a, x) - b)) < num.tol("kkt_res")))
    return x, ok


def _curvature_select(h, out, rho, reciprocal):
    """Per variable h + rho out (out in {0, 1}), or its reciprocal. With constant h and rho it is an
    arithmetic selection between two constants, c0 + (c1 - c0) out (no division in the iteration; a
    reciprocal here would make every product with it a division after CasADi's x * (1/y) -> x / y
    rewrite), else the expression itself."""
    n = h.shape[0]
    rho_const = isinstance(rho, (int, float)) or ca.SX(rho).is_constant()
    vals = []
    for i in range(n):
        hi_ = ca.SX(h[i])
        oi = ca.SX(out[i])
        if rho_const and hi_.is_constant():
            h0 = float(ca.DM(hi_))
            h1 = h0 + float(ca.DM(ca.SX(rho)))
            c0, c1 = (1.0 / h0, 1.0 / h1) if reciprocal else (h0, h1)
            vals.append(ca.SX(c0) if oi.is_zero() else c0 + (c1 - c0) * oi)
        else:
            vals.append(1 / (hi_ + rho * oi) if reciprocal else hi_ + rho * oi)
    return ca.vertcat(*vals)


def _reciprocal_curvature(h, out, rho):
    """1 / (h + rho out) per variable, out in {0, 1} (see :func:`_curvature_select`)."""
    return _curvature_select(h, out, rho, True)


def _pw_eqp(above, below, target, h, lo, hi, a, b, rho, reg):
    """The equality QP of the current pieces (curvature h or h + rho, targets moved toward the crossed
    bound outside): returns (x, lam)."""
    out = above + below
    hinv = _reciprocal_curvature(h, out, rho)
    # above, below are 0/1 and exclusive: the same value as rho (above hi + below lo), rho hi and rho lo
    # formed once for equal bounds
    tgt = (h * target + above * (rho * hi) + below * (rho * lo)) * hinv
    s = _schur(a, hinv, reg)
    lam = spd_solve(s, b - ca.mtimes(a, tgt), reorder=True)
    return tgt + hinv * ca.mtimes(a.T, lam), lam


def _pw_init(target, h, lo, hi, a, b, kinds, rho, reg):
    """Start of :func:`piecewise_active_set_qp`: equality QP with every variable inside its box (the
    generalised Newton step from the all-inside pieces)."""
    zero = ca.SX.zeros(target.shape[0], 1)
    return _pw_newton(zero, zero, target, h, lo, hi, a, b, kinds, rho, reg)


def _pw_newton(above, below, target, h, lo, hi, a, b, kinds, rho, reg, xh=None):
    """One generalised (semismooth) Newton step of :func:`piecewise_active_set_qp`: the equality QP of the
    current pieces, its solution's own pieces read from its position; returns (x, above, below).

    It is the Newton step of the dual (a concave piecewise quadratic in the row multipliers; reading the
    pieces from x_h = target + H^-1 A^T lam is reading them from the multipliers). Every iterate satisfies
    A x = b, but the cost may rise and the pieces may cycle, so the method uses a few of these steps to
    change many pieces at once and then the monotone iteration :func:`_pw_step`. ``xh``: that equality
    QP's solution if the caller computed it."""
    soft = ca.DM([1.0 if k == SOFT else 0.0 for k in kinds])
    x = _pw_eqp(above, below, target, h, lo, hi, a, b, rho, reg)[0] if xh is None else xh
    return x, (x > hi) * soft, (x < lo) * soft


def _pw_step(x, above, below, target, h, lo, hi, a, b, kinds, rho, reg, xh=None):
    """One iteration of :func:`piecewise_active_set_qp`; returns (x, above, below). ``xh``: the equality QP
    solution of the current pieces (:func:`_pw_eqp`) if the caller computed it.

    The piece flags are exactly 0 or 1 and enter as 0/1 arithmetic (products with the finite data
    instead of selections: no data-dependent branches in the generated C); free variables never block.
    Per soft variable: the next breakpoint in the direction of motion is lo (below, moving up) or hi
    (inside) when moving up, hi (above) or lo (inside) when moving down; none if moving further out.

    The two candidates lie on the segment x + t d, d = xh - x: the breakpoint point (t = alpha) and the
    full step xh (t = 1). Their cost difference is evaluated exactly without evaluating the cost: the
    quadratic model Q of the current pieces equals the cost on [0, alpha] (no piece boundary is crossed
    before alpha) and has its minimum on A x = b at xh, so Q(x_lim) - Q(xh) = c (1 - alpha)^2 / 2 with
    c = d^T H_Q d, and cost(xh) - Q(xh) is the penalty difference of the variables whose piece at xh
    differs from their flag."""
    n = target.shape[0]
    soft = [k == SOFT for k in kinds]
    big = BIG
    tol = num.tol("pw_step")
    out = above + below
    if xh is None:
        xh, _ = _pw_eqp(above, below, target, h, lo, hi, a, b, rho, reg)
    d = xh - x
    ratio, up, inside = [], [], []
    for i in range(n):
        if not soft[i]:
            ratio.append(ca.SX(big))
            up.append(None)
            inside.append(None)
            continue
        u = d[i] > 0
        ins = 1 - out[i]
        up_in = u * ins
        # breakpoint ahead: hi when (moving up and inside) or above (moving down), else lo
        bound = lo[i] + (above[i] + up_in) * (hi[i] - lo[i])
        # moving further out (up while above, down while below): no breakpoint ahead
        away = below[i] + u * (above[i] - below[i])
        valid = (ca.fabs(d[i]) > tol) * (1 - away)
        # an invalid ratio divides by 1 and is pushed beyond BIG's reach (finite data: exact for valid)
        d_safe = valid * d[i] + (1 - valid)
        ratio.append(ca.fmax((bound - x[i]) / d_safe, 0) + (1 - valid) * big)
        up.append(up_in)
        inside.append(ins)
    ratio = ca.vertcat(*ratio)
    alpha = ca.fmin(ca.mmin(ratio), 1.0)
    blocked = alpha < 1.0
    # candidate 1: step to the first breakpoint, the blocking variable(s) change piece
    x_lim = x + alpha * d
    # tie threshold of the blocking variables; below every ratio (>= 0) when nothing blocks
    tie = ca.if_else(blocked, alpha * (1 + num.tol("hit_rel")) + num.tol("hit_abs"), -1.0)
    hq = _curvature_select(h, out, rho, False)
    ab_lim, be_lim, ab_full, be_full, pen = [], [], [], [], []
    for i in range(n):
        if not soft[i]:
            for lst in (ab_lim, be_lim, ab_full, be_full):
                lst.append(ca.SX(0))
            continue
        hit = ratio[i] <= tie
        # a hit variable leaves its piece: inside -> above (up) or below (down), outside -> inside
        ab_lim.append(above[i] + hit * (up[i] - above[i]))
        be_lim.append(below[i] + hit * (inside[i] - up[i] - below[i]))
        # candidate 2: the full (generalised Newton) step, pieces from the new position
        af, bf = xh[i] > hi[i], xh[i] < lo[i]
        ab_full.append(af)
        be_full.append(bf)
        # cost(xh_i) - Q_i(xh_i): penalty of the piece at xh minus the flagged piece's (up to rho/2)
        pen.append((af - above[i]) * (xh[i] - hi[i]) ** 2 + (bf - below[i]) * (lo[i] - xh[i]) ** 2)
    model = 0.5 * ca.sum1(hq * d ** 2) * (1 - alpha) ** 2  # Q(x_lim) - Q(xh)
    full = 0.5 * rho * ca.sum1(ca.vertcat(*pen)) <= model
    # 0/1 blends: one term is exactly zero, the other the chosen value (bitwise)
    keep = 1 - full
    return (full * xh + keep * x_lim, full * ca.vertcat(*ab_full) + keep * ca.vertcat(*ab_lim),
            full * ca.vertcat(*be_full) + keep * ca.vertcat(*be_lim))


def _pw_finish(x, above, below, h, a, b, rho, reg):
    """Final correction onto A x = b with the last pieces (removes the accumulated step rounding)."""
    hinv = _reciprocal_curvature(h, above + below, rho)
    s_fin = _schur(a, hinv, reg)
    x = x + hinv * ca.mtimes(a.T, spd_solve(s_fin, b - ca.mtimes(a, x), reorder=True))
    return x + hinv * ca.mtimes(a.T, spd_solve(s_fin, b - ca.mtimes(a, x), reorder=True))


def piecewise_active_set_qp(target: ca.SX, h: ca.SX, lo: ca.SX, hi: ca.SX, a: ca.SX, b: ca.SX,
                            kinds: Sequence[str], rho: ca.SX | float, n_iter: int = 8,
                            reg: float = 1e-12, n_newton: int = 0) -> QPResult:
    """Primal active-piece method for soft boxes (and free variables), unrolled for ``n_newton`` generalised
    Newton steps and then ``n_iter`` monotone iterations.

    The cost is convex piecewise quadratic (a soft variable is 'inside', 'above' or 'below' its box,
    with curvature h or h + rho). Start from the equality QP with every variable inside (feasible for
    A x = b); each Newton step (:func:`_pw_newton`) solves the equality QP of the current pieces and
    re-reads the pieces at its solution, changing many pieces at once but not necessarily lowering the
    cost. Each monotone iteration solves the same equality QP and steps toward it up to the first
    breakpoint crossing (that variable changes piece) or takes the full step, whichever costs less.
    Iterates stay on A x = b, the monotone iterations never raise the cost, and once no breakpoint blocks
    the full step the answer is the exact minimiser.
    """
    x, above, below = _pw_init(target, h, lo, hi, a, b, kinds, rho, reg)
    for _ in range(n_newton):
        x, above, below = _pw_newton(above, below, target, h, lo, hi, a, b, kinds, rho, reg)
    for _ in range(n_iter):
        x, above, below = _pw_step(x, above, below, target, h, lo, hi, a, b, kinds, rho, reg)
    x = _pw_finish(x, above, below, h, a, b, rho, reg)
    return QPResult(x=x, lam=ca.SX.zeros(a.shape[0], 1), residual=ca.mmax(ca.fabs(ca.mtimes(a, x) - b)))


def make_folded_qp(name: str, method: str, kinds: Sequence[str], m: int, n_iter: int, rho: float = 0.0,
                   reg: float = 1e-12, n_newton: int = 0) -> ca.Function:
    """The same unrolled method as a loop: MX Function ``(target, h, lo, hi, A, b, x0) -> (x, at_lo,
    at_hi)`` whose iteration body is one SX Function applied ``n_iter`` times with ``fold`` (the
    generated C contains the body once: the same arithmetic, a fraction of the code), after ``n_newton``
    Newton steps (method 'piecewise' only; one SX Function folded likewise).
    ``method``: 'active_set' (x0 used) or 'piecewise' (x0 ignored, at_lo/at_hi = below/above)."""
    _check_newton(method, n_newton)
    n = len(kinds)
    t, h, lo, hi = (ca.SX.sym(k, n) for k in ("target", "h", "lo", "hi"))
    a, b, x0 = ca.SX.sym("A", m, n), ca.SX.sym("b", m), ca.SX.sym("x0", n)
    data = [t, h, lo, hi, ca.vec(a), b]
    nd = sum(d.shape[0] for d in data)
    state = ca.SX.sym("state", 3 * n + nd)
    xs, s1, s2 = state[:n], state[n:2 * n], state[2 * n:3 * n]
    dv = state[3 * n:]
    k = 0
    unpacked = []
    for d in data:
        unpacked.append(dv[k:k + d.shape[0]])
        k += d.shape[0]
    tt, hh, ll, uu, av, bb = unpacked
    aa = ca.reshape(av, m, n)
    if method == "active_set":
        xn, s1n, s2n, _ = _pas_step(xs, s1, s2, tt, hh, ll, uu, aa, bb, kinds, reg, num.tol("as_step"))
        init = ca.vertcat(x0, ca.SX.zeros(2 * n, 1))
    elif method == "piecewise":
        xn, s2n, s1n = _pw_step(xs, s2, s1, tt, hh, ll, uu, aa, bb, kinds, rho, reg)
        xi, ab, be = _pw_init(t, h, lo, hi, a, b, kinds, rho, reg)
        init = ca.vertcat(xi, be, ab)
        xw, s2w, s1w = _pw_newton(s2, s1, tt, hh, ll, uu, aa, bb, kinds, rho, reg)
        newton = ca.Function(f"{name}_newton", [state], [ca.vertcat(xw, s1w, s2w, dv)])
    else:
        raise ValueError(f"method must be 'active_set' or 'piecewise', got {method!r}")
    body = ca.Function(f"{name}_iter", [state], [ca.vertcat(xn, s1n, s2n, dv)])
    f_init = ca.Function(f"{name}_init", [t, h, lo, hi, a, b, x0], [ca.vertcat(init, *data)])
    if method == "active_set":
        xf = _pas_finish(xs, s1, s2, hh, ll, uu, aa, bb, kinds, reg)
    else:
        xf = _pw_finish(xs, s2, s1, hh, aa, bb, rho, reg)
    lf, uf = s1, s2
    f_fin = ca.Function(f"{name}_finish", [state], [xf, lf, uf])
    loop = body.fold(n_iter)
    mt, mh, ml, mu = (ca.MX.sym(k, n) for k in ("target", "h", "lo", "hi"))
    ma, mb, mx0 = ca.MX.sym("A", m, n), ca.MX.sym("b", m), ca.MX.sym("x0", n)
    st0 = f_init(mt, mh, ml, mu, ma, mb, mx0)
    if n_newton:
        st0 = newton.fold(n_newton)(st0)
    out = f_fin(loop(st0))
    return ca.Function(name, [mt, mh, ml, mu, ma, mb, mx0], list(out),
                       ["target", "h", "lo", "hi", "A", "b", "x0"], ["x", "at_lo", "at_hi"])




def _check_newton(method: str, n_newton: int) -> None:
    """Refuse a Newton phase where it is not defined (the active-set method keeps its iterates feasible,
    which Newton steps would not) or a negative count."""
    if n_newton < 0 or (n_newton and method != "piecewise"):
        raise ValueError(f"n_newton must be >= 0 and is only defined for method 'piecewise', got {n_newton} "
                         f"for {method!r}")


def specialise(data: Sequence[ca.SX]):
    """Split QP data into its constant and its variable entries.

    Returns ``(var, rebuild)``: ``var`` the column of the entries of ``data`` (SX matrices, densified)
    that are not constants, and ``rebuild(v)`` the list of matrices of the same shapes with the
    constants in place and ``v`` (of var's length) in the variable entries. A solver built on
    ``rebuild(symbols)`` keeps the constants (unit weights, structural zeros of A, fixed bounds) that
    the problem's structure gives, so SX simplification removes their operations, as in the unrolled
    solvers, while the loop body is generated once."""
    var = []
    index = {}  # node identity -> position in var: a repeated entry (n_l in several rows of A) is passed once
    layout = []
    for d in data:
        d = ca.densify(ca.SX(d))
        cells = []
        for j in range(d.size2()):
            for i in range(d.size1()):
                e = d[i, j]
                if e.is_constant():
                    cells.append(float(ca.DM(e)))
                    continue
                key = e.element_hash()
                if key not in index:
                    index[key] = len(var)
                    var.append(e)
                cells.append(index[key])
        layout.append((d.size1(), d.size2(), cells))

    def rebuild(v):
        out = []
        for n1, n2, cells in layout:
            mat = ca.SX.zeros(n1, n2)
            for k, c in enumerate(cells):
                i, j = k % n1, k // n1
                mat[i, j] = v[c] if isinstance(c, int) else c
            out.append(mat)
        return out

    return (ca.vertcat(*var) if var else ca.SX.zeros(0, 1)), rebuild


def make_compact_qp(name: str, method: str, kinds: Sequence[str], data: Sequence[ca.SX], n_iter: int,
                    rho: float = 0.0, reg: float | None = None, n_newton: int = 0):
    """The unrolled method of :func:`make_folded_qp` specialised to the constant structure of ``data``
    (target, h, lo, hi, A, b as SX expressions of the caller's symbols, see :func:`specialise`).

    Returns ``(f, var)``: ``var`` the SX column of data entries the caller must compute and ``f`` the MX
    Function ``(var, x0) -> (x, at_lo, at_hi)``; the initialisation, the iteration body and the finish
    are SX Functions of (state, var), the body called ``n_iter`` times in sequence (the C calls one
    body; no per-iteration copies of the data and no accumulator storage). ``method``: 'active_set'
    (x0 used) or 'piecewise' (x0 ignored, at_lo/at_hi = below/above); ``n_newton`` Newton steps
    ('piecewise' only, a second SX body called that many times) precede the iterations."""
    _check_newton(method, n_newton)
    reg = num.tol("qp_reg") if reg is None else reg
    n = len(kinds)
    var, rebuild = specialise(data)
    v = ca.SX.sym("v", var.shape[0])
    t, h, lo, hi, a, b = rebuild(v)
    x0 = ca.SX.sym("x0", n)
    # working-set / piece flags exist only for the bounded variables (hard boxes for the active set, soft
    # boxes for the pieces); the others' flags are the constant 0 the methods give them
    boxed = [i for i, k in enumerate(kinds) if k == (HARD if method == "active_set" else SOFT)]
    nb = len(boxed)
    state = ca.SX.sym("state", n + 2 * nb)
    xs = state[:n]

    def spread(flags):
        full = ca.SX.zeros(n, 1)
        for k, i in enumerate(boxed):
            full[i] = flags[k]
        return full

    def pick(full):
        return ca.vertcat(*[full[i] for i in boxed])

    s1, s2 = spread(state[n:n + nb]), spread(state[n + nb:])
    mv, mx0 = ca.MX.sym("v", var.shape[0]), ca.MX.sym("x0", n)
    if method == "active_set":
        xn, s1n, s2n, _ = _pas_step(xs, s1, s2, t, h, lo, hi, a, b, kinds, reg, num.tol("as_step"))
        xf = _pas_finish(xs, s1, s2, h, lo, hi, a, b, kinds, reg)
        f_init = ca.Function(f"{name}_init", [v, x0], ca.cse([ca.vertcat(x0, ca.SX.zeros(2 * nb, 1))]))
        body = ca.Function(f"{name}_iter", [state, v], ca.cse([ca.vertcat(xn, pick(s1n), pick(s2n))]))
        st = f_init(mv, mx0)
        for _ in range(n_iter):
            st = body(st, mv)
    elif method == "piecewise":
        # the equality QP of the current pieces is one SX Function, called by the start (all pieces
        # inside), by every Newton step and by every iteration: its code exists once
        xh = ca.SX.sym("xh", n)
        eqp = ca.Function(f"{name}_eqp", [state, v], ca.cse([_pw_eqp(s2, s1, t, h, lo, hi, a, b, rho, reg)[0]]))
        _, s2w, s1w = _pw_newton(s2, s1, t, h, lo, hi, a, b, kinds, rho, reg, xh=xh)
        newton = ca.Function(f"{name}_newton", [xh, v], ca.cse([ca.vertcat(xh, pick(s1w), pick(s2w))]))
        xn, s2n, s1n = _pw_step(xs, s2, s1, t, h, lo, hi, a, b, kinds, rho, reg, xh=xh)
        body = ca.Function(f"{name}_iter", [state, xh, v], ca.cse([ca.vertcat(xn, pick(s1n), pick(s2n))]))
        xf = _pw_finish(xs, s2, s1, h, a, b, rho, reg)
        st = ca.MX.zeros(n + 2 * nb, 1)  # all pieces inside: its Newton step is the start (_pw_init)
        for _ in range(n_newton + 1):
            st = newton(eqp(st, mv), mv)
        for _ in range(n_iter):
            st = body(st, eqp(st, mv), mv)
    else:
        raise ValueError(f"method must be 'active_set' or 'piecewise', got {method!r}")
    f_fin = ca.Function(f"{name}_finish", [state, v], ca.cse([xf, s1, s2]))
    f = ca.Function(name, [mv, mx0], list(f_fin(st, mv)), ["v", "x0"], ["x", "at_lo", "at_hi"])
    return f, var
