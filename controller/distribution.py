"""Force distribution over the stance legs (paper eqs. 6-8 and 15-19, Appendix; docs/controller.md, steps 4-7).

Leg forces on the body, N orientation: f_l = Fz n_l (c_xl, c_yl, 1) (eqs. 6-7).

* COP (eq. 16 as corrected in docs/controller.md, step 4): x_cop = (zbar Fx - My)/Fz, y_cop = (zbar Fy + Mx)/Fz.
* Vertical load shares (eq. 17): min 1/2 sum (n_l - n*_l)^2 s.t. sum n = 1, sum n x = x_cop,
  sum n y = y_cop (eqs. 6, 15), n_min w_l <= n_l <= w_l. The COP enters as a free variable with a large
  weight RHO_COP, so an infeasible request is moved to the (weighted-)nearest feasible point; when the
  request is feasible the hard problem (COP fixed) is re-solved on the same working set and certified
  (KKT), so the paper's identities then hold to rounding.
* Horizontal directions (eq. 18-19): min 1/2 sum |c_l - c*_l|^2 s.t. rows Fx, Fy, Mz of eq. 8,
  friction pyramid about the terrain normal (on level ground |c| <= mu/sqrt(2); :func:`friction_box`) soft
  (RHO_FRICTION), and the Appendix rows Mx, My with the true
  z_l (soft through slack variables of weight RHO_APPENDIX; they vanish identically on flat ground).
* c*_l: minimum (actuator-capacity weighted) joint torque of leg l for a unit vertical load, a 2x2
  least-squares problem per leg.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import numerics as num
from .interface import N_LEGS  # legs of Robot III (the distribution's variables are per leg)
from .qp import BIG, FREE, HARD, SOFT, piecewise_active_set_qp, polish_fixed_set, primal_active_set_qp, spd_solve

RHO_COP = 1e6  # 1/m^2: weight of the COP error against the load-share deviation in eq. (17)
RHO_FRICTION = 1e2  # 1: weight of a friction-pyramid violation against the c deviation in eq. (18)
RHO_APPENDIX = 1e6  # 1/m^2: weight of the Appendix Mx, My rows (uneven feet)
COP_FEASIBLE_TOL = 1e-4  # m: a soft-COP shift below this means the request may be feasible (hard re-solve)
VERTICAL_ITER = 11  # primal active-set iterations of the vertical QP (fixed: data-independent work; the
#   convergence study tests/benchmarks/study_qp_iterations.py found posture-step inputs that need 10)
HORIZONTAL_NEWTON = 4  # generalised Newton steps of the horizontal QP before its monotone iterations (each
#   changes many friction pieces at once, at about 40 % of an iteration's work; alone they cycle on about
#   0.1 % of the instances, which the monotone iterations then finish)
HORIZONTAL_ITER = 10  # monotone active-piece iterations after them (the study found step inputs that need 8,
#   seeds 1-4 of 20000 each; without the Newton steps 16 iterations left rare inputs needing 17-18). A
#   truncated run still satisfies the rows Fx, Fy, Mz (the wrench); only the split among the legs is then
#   suboptimal
CSTAR_REG = 1e-9  # regularisation of the 2x2 c* least squares
CSTAR_MARGIN = 0.5  # c* is clamped to this fraction of the friction-pyramid half-width mu/sqrt(2)
QP_REG = 1e-12  # Tikhonov term of the QP Schur complements (double; numerics.tol("qp_reg") when building)

#: variable counts of the three QPs: the soft vertical QP (load shares n[6], COP[2]), the hard vertical QP
#: (load shares n[6], COP fixed) and the horizontal QP (directions c_x, c_y per leg [12], Appendix slacks [2])
VERTICAL_N = N_LEGS + 2
VERTICAL_HARD_N = N_LEGS
HORIZONTAL_DIRECTIONS = 2 * N_LEGS
HORIZONTAL_N = HORIZONTAL_DIRECTIONS + 2
VERTICAL_KINDS = (HARD,) * VERTICAL_HARD_N + (FREE,) * (VERTICAL_N - VERTICAL_HARD_N)
VERTICAL_HARD_KINDS = (HARD,) * VERTICAL_HARD_N
HORIZONTAL_KINDS = (SOFT,) * HORIZONTAL_DIRECTIONS + (FREE,) * (HORIZONTAL_N - HORIZONTAL_DIRECTIONS)


def cop_from_wrench(force, moment, zbar):
    """Eq. (16) as corrected in docs/controller.md, step 4: the COP (x, y) relative to the body, N orientation."""
    return ca.vertcat((zbar * force[0] - moment[1]) / force[2], (zbar * force[1] + moment[0]) / force[2])


def load_bounds(weight, n_min):
    """Bounds n_min w_l <= n_l <= w_l; with sum w < 1 the upper bounds are scaled so sum n = 1 stays
    feasible (FEW_STANCE_LEGS); with no stance weight at all, uniform placeholders (the caller zeroes n)."""
    wsum = ca.sum1(weight)
    w_eff = ca.if_else(wsum > 1e-9, weight, ca.DM.ones(6, 1))
    hi = w_eff / ca.fmin(ca.sum1(w_eff), 1.0)
    lo = n_min * hi
    return lo, hi


def vertical_qp_data(p, n_star, lo, hi, cop_req):
    """Data (target, h, lo, hi, A, b) of the soft-COP vertical QP, variables (n[6], cop[2])."""
    x = p[0, :]
    y = p[1, :]
    a = ca.vertcat(ca.horzcat(ca.DM.ones(1, 6), 0, 0), ca.horzcat(x, -1, 0), ca.horzcat(y, 0, -1))
    b = ca.vertcat(1, 0, 0)
    big = 1e9
    target = ca.vertcat(n_star, cop_req)
    h = ca.vertcat(ca.DM.ones(6, 1), RHO_COP * ca.DM.ones(2, 1))
    return target, h, ca.vertcat(lo, -big, -big), ca.vertcat(hi, big, big), a, b


def vertical_hard_qp_data(p, n_star, lo, hi, cop):
    """Data of the hard vertical QP (COP fixed), variables n[6]: eq. (17) with eqs. (6), (15)."""
    a = ca.vertcat(ca.DM.ones(1, 6), p[0, :], p[1, :])
    return n_star, ca.DM.ones(6, 1), lo, hi, a, ca.vertcat(1, cop)


def vertical_start(lo, hi, p):
    """A point feasible for the soft vertical QP: n0 = lo + (hi - lo)(1 - sum lo)/sum(hi - lo), cop0 = X n0."""
    n0 = lo + (hi - lo) * (1 - ca.sum1(lo)) / ca.fmax(ca.sum1(hi - lo), 1e-12)
    return ca.vertcat(n0, ca.mtimes(p[0, :], n0), ca.mtimes(p[1, :], n0))


def solve_vertical(p, n_star, lo, hi, cop_req):
    """Eq. (17) with bounds: returns (n_soft_and_cop[8], n_hard[6], hard_ok). The soft-COP problem is
    solved by the unrolled primal active-set method; its working set is then re-solved with the COP fixed
    (``hard_ok`` certifies that answer as the exact solution of the hard problem)."""
    t, h, l, u, a, b = vertical_qp_data(p, n_star, lo, hi, cop_req)
    soft = primal_active_set_qp(t, h, l, u, a, b, VERTICAL_KINDS, vertical_start(lo, hi, p),
                                n_iter=VERTICAL_ITER, reg=num.tol("qp_reg"))
    th, hh, lh, uh, ah, bh = vertical_hard_qp_data(p, n_star, lo, hi, cop_req)
    xh, ok = polish_fixed_set(th, hh, lh, uh, ah, bh, soft.at_lo[:6], soft.at_hi[:6], reg=num.tol("qp_reg"))
    return soft.x, xh, ok


def select_vertical(x_soft, n_hard, hard_ok, p, n_star, lo, hi, cop_req, any_stance):
    """Pick the hard solution (COP as requested) when it is certified, else the soft one (COP moved).
    Returns (n, cop, cop_error, cop_clamped)."""
    t, h, l, u, a, b = vertical_hard_qp_data(p, n_star, lo, hi, cop_req)
    hard_res = ca.mmax(ca.fabs(ca.mtimes(a, n_hard) - b))
    eb = num.tol("bound")
    hard_in = ca.logic_and(ca.mmin(n_hard - lo) > -eb, ca.mmin(hi - n_hard) > -eb)
    cop_soft = x_soft[6:8]
    feasible = ca.logic_and(ca.logic_and(ca.norm_2(cop_soft - cop_req) < COP_FEASIBLE_TOL, hard_res < num.tol("kkt_res")),
                            ca.logic_and(hard_in, hard_ok))
    n = ca.if_else(feasible, n_hard, x_soft[:6]) * any_stance
    cop = ca.if_else(feasible, cop_req, cop_soft)
    return n, cop, ca.norm_2(cop - cop_req), ca.logic_and(ca.logic_not(feasible), any_stance)


def friction_box(mu, normal):
    """The friction pyramid about the terrain normal ``normal`` (unit, N frame) as bounds on the horizontal
    directions c = (c_x, c_y) of f = Fz n (c_x, c_y, 1) (eq. 7): returns (centre[2], half_width[2]).

    Along each horizontal axis i the force direction (c_i, 1) makes the angle atan(c_i) with the vertical and
    the normal the angle theta_i, tan(theta_i) = t_i = normal_i / normal_z; the pyramid's face at
    atan(mu / sqrt(2)) = phi about the normal is reached at c_i = tan(theta_i +- phi). The box is centred at
    t_i with the smaller of the two half-widths, tan(phi) (1 + t_i^2) / (1 + |t_i| tan(phi)): exact in each
    axis plane, inscribed in the pyramid, and on level ground (t = 0) the paper's |c| <= mu / sqrt(2)."""
    tan_phi = mu / np.sqrt(2.0)
    nz = ca.fmax(normal[2], 0.1)  # terrain steeper than 84 deg is not stood on: keep the box finite
    t = ca.vertcat(normal[0] / nz, normal[1] / nz)
    return t, tan_phi * (1 + t ** 2) / (1 + ca.fabs(t) * tan_phi)


def c_star(jc_list, c_bn, tau_scale_list, c_mid, c_half):
    """c*_l: minimise |W (-J_l^T C_BN (c_x, c_y, 1))|^2 over (c_x, c_y), W = diag(1/tau_max): the
    horizontal direction that needs the least (capacity-weighted) joint torque per unit vertical load,
    clamped to CSTAR_MARGIN of the friction box (:func:`friction_box`: centre ``c_mid``, half-width
    ``c_half``)."""
    out = []
    for jc, ts in zip(jc_list, tau_scale_list):
        # dof x 3: weighted torque per unit force (one reciprocal per joint, capped so that the products
        # stay multiplications)
        g = -ca.mtimes(jc.T, c_bn) * ca.repmat(ca.fmin(1 / ts, BIG), 1, 3)
        g2 = g[:, :2]
        g3 = g[:, 2]
        cs = -spd_solve(ca.mtimes(g2.T, g2) + CSTAR_REG * ca.DM.eye(2), ca.mtimes(g2.T, g3))
        out.append(ca.fmin(ca.fmax(cs, c_mid - CSTAR_MARGIN * c_half), c_mid + CSTAR_MARGIN * c_half))
    return ca.vertcat(*out)


def horizontal_qp_data(p, n, zbar, cstar, c_lo, c_hi, force, moment, fz):
    """Data of the horizontal QP (eq. 18), variables (c_x1, c_y1, ..., c_x6, c_y6, s_x, s_y); the friction
    bounds ``c_lo``, ``c_hi`` (2 each: x, y) of :func:`friction_box`, the same for every leg.

    Rows: sum n c_x = Fx/Fz; sum n c_y = Fy/Fz; sum n (x c_y - y c_x) = Mz/Fz (eq. 8 rows 1, 2, 5);
    Appendix: sum n (z_l - zbar) c_y + s_x = sum n y - (Mx + zbar Fy)/Fz (Mx row),
              sum n (z_l - zbar) c_x + s_y = sum n x + (My - zbar Fx)/Fz (My row).
    """
    x, y, z = p[0, :].T, p[1, :].T, p[2, :].T
    dz = z - zbar
    rows = [[], [], [], [], []]
    for l in range(6):
        rows[0] += [n[l], 0]
        rows[1] += [0, n[l]]
        rows[2] += [-n[l] * y[l], n[l] * x[l]]
        rows[3] += [0, n[l] * dz[l]]
        rows[4] += [n[l] * dz[l], 0]
    rows[0] += [0, 0]
    rows[1] += [0, 0]
    rows[2] += [0, 0]
    rows[3] += [1, 0]
    rows[4] += [0, 1]
    a = ca.vertcat(*[ca.horzcat(*r) for r in rows])
    b = ca.vertcat(force[0] / fz, force[1] / fz, moment[2] / fz,
                   ca.dot(n, y) - (moment[0] + zbar * force[1]) / fz,
                   ca.dot(n, x) + (moment[1] - zbar * force[0]) / fz)
    target = ca.vertcat(cstar, 0, 0)
    h = ca.vertcat(ca.DM.ones(12, 1), RHO_APPENDIX * ca.DM.ones(2, 1))
    lo = ca.vertcat(ca.repmat(c_lo, 6, 1), -1e9, -1e9)
    hi = ca.vertcat(ca.repmat(c_hi, 6, 1), 1e9, 1e9)
    return target, h, lo, hi, a, b


def solve_horizontal(qp2):
    """Eq. (18) with the soft friction pyramid: the unrolled Newton and active-piece solve of
    ``horizontal_qp_data``."""
    t, h, lo, hi, a, b = qp2
    return piecewise_active_set_qp(t, h, lo, hi, a, b, HORIZONTAL_KINDS, RHO_FRICTION, n_iter=HORIZONTAL_ITER,
                                   reg=num.tol("qp_reg"), n_newton=HORIZONTAL_NEWTON).x


def leg_forces(n, c, fz):
    """Eqs. (6)-(7): f_l = Fz n_l (c_xl, c_yl, 1), as a 3x6 matrix (N orientation, force on the body)."""
    cols = [fz * n[l] * ca.vertcat(c[2 * l], c[2 * l + 1], 1) for l in range(6)]
    return ca.horzcat(*cols)


def wrench_of(p, f):
    """Net force sum f_l and moment sum p_l x f_l about the body reference point (eq. 5 left side)."""
    fs = ca.sum2(f)
    ms = 0
    for l in range(6):
        ms = ms + ca.cross(p[:, l], f[:, l])
    return fs, ms


def friction_slack(c, c_lo, c_hi):
    """Largest violation of the friction box by the directions c (12: c_x, c_y per leg), >= 0."""
    lo, hi = ca.repmat(c_lo, 6, 1), ca.repmat(c_hi, 6, 1)
    return ca.fmax(ca.fmax(ca.mmax(c - hi), ca.mmax(lo - c)), 0)


def make_distribution() -> ca.Function:
    """CasADi Function ``distribution(p[3x6], w[6], F[3], M[3], n_star[6], n_min, mu, c_star[12])`` ->
    ``(n[6], c[12], cop[2], cop_req[2], cop_error, f[3x6], residual[2], friction_slack, cop_clamped)``:
    steps 4-7 exactly as the posture step runs them (eqs. 6-8, 15-18 and the Appendix) on level ground
    (friction pyramid about e_z), for tests. ``n_star`` is normalised over the stance weights here as in the
    step; Fz must be > 0."""
    p = ca.SX.sym("p", 3, 6)
    w = ca.SX.sym("w", 6)
    force = ca.SX.sym("F", 3)
    moment = ca.SX.sym("M", 3)
    ns_raw = ca.SX.sym("n_star", 6)
    n_min = ca.SX.sym("n_min")
    mu = ca.SX.sym("mu")
    cstar = ca.SX.sym("c_star", 12)
    wsum = ca.sum1(w)
    nsw = ns_raw * w
    n_star = ca.if_else(ca.sum1(nsw) > 1e-9, nsw / ca.sum1(nsw), w / ca.fmax(wsum, 1e-9))
    zbar = ca.sum2(p[2, :] * w.T) / ca.fmax(wsum, 1e-9)
    cop_req = cop_from_wrench(force, moment, zbar)
    lo, hi = load_bounds(w, n_min)
    x1, x1h, ok = solve_vertical(p, n_star, lo, hi, cop_req)
    n, cop, cop_err, clamped = select_vertical(x1, x1h, ok, p, n_star, lo, hi, cop_req, wsum > 1e-9)
    mid, half = friction_box(mu, ca.DM([0.0, 0.0, 1.0]))
    c_lo, c_hi = mid - half, mid + half
    c = solve_horizontal(horizontal_qp_data(p, n, zbar, cstar, c_lo, c_hi, force, moment, force[2]))[:12]
    f = leg_forces(n, c, force[2])
    fs, ms = wrench_of(p, f)
    res = ca.vertcat(ca.norm_2(fs - force), ca.norm_2(ms - moment))
    slack = friction_slack(c, c_lo, c_hi)
    return ca.Function("distribution", [p, w, force, moment, ns_raw, n_min, mu, cstar],
                       [n, c, cop, cop_req, cop_err, f, res, slack, clamped],
                       ["p", "w", "F", "M", "n_star", "n_min", "mu", "c_star"],
                       ["n", "c", "cop", "cop_req", "cop_error", "f", "residual", "friction_slack", "cop_clamped"])
