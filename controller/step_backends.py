"""Code-generation backends of the controller step: how :mod:`controller.step`'s control law (its stages,
docs/controller.md steps 1-11) and the QP solvers are composed into one CasADi Function
``posture_step(u, p, m) -> (y, m_next)``.

* "compact" (default): an MX composition of SX stage Functions, each with its common subexpressions
  eliminated, around the QP iterations as ``fold`` loops specialised to the QPs' constant structure
  (small C that runs from cache);
* "unrolled": one straight-line SX Function, the fixed-iteration QPs inlined;
* "folded": as compact, without the CSE of the stages and the specialisation of the QPs;
* "qrqp": the same QPs by CasADi's qpsol 'qrqp' (a comparison baseline).

The backends get the stages (:class:`controller.step._Stages`) passed in and read the stages' results
through :class:`controller.step.StageOut` and the context key tuples declared on the stages; this module
does not import :mod:`controller.step`. The QP sizes are those of :mod:`controller.distribution`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from . import interface as itf
from . import numerics as num
from .description import RobotDescription
from .distribution import (
    COP_FEASIBLE_TOL, HORIZONTAL_DIRECTIONS, HORIZONTAL_ITER, HORIZONTAL_KINDS, HORIZONTAL_N, HORIZONTAL_NEWTON,
    RHO_FRICTION, VERTICAL_HARD_KINDS, VERTICAL_HARD_N, VERTICAL_ITER, VERTICAL_KINDS, VERTICAL_N, solve_horizontal,
)
from .kinematics import LegChain
from .legs import prototype, sense_packed, unpack_sensed
from .pose import ground_normal_in_body
from .qp import make_compact_qp, make_folded_qp, make_qrqp_solver, polish_fixed_set, specialise
from .sanitize import sanitize_inputs_vec, sanitize_params_vec

if TYPE_CHECKING:
    from .step import _Stages

#: "compact" (default): MX composition of common-subexpression-eliminated SX stages around the QP
#: iterations as ``fold`` loops (small C, fast from cache); "unrolled": one straight-line SX Function;
#: "folded": as compact without the CSE of the stages; "qrqp": CasADi qrqp for the QPs (comparison)
QP_BACKENDS = ("compact", "unrolled", "folded", "qrqp")
DEFAULT_BACKEND = "compact"


def make_step(robot: RobotDescription, st: _Stages, qp_backend: str) -> ca.Function:
    """``posture_step(u, p, m) -> (y, m_next)`` from the stages ``st`` with the backend ``qp_backend``."""
    if qp_backend not in QP_BACKENDS:
        raise ValueError(f"qp_backend must be one of {QP_BACKENDS}, got {qp_backend!r}")
    nu, npar, nm = (itf.total_size(s) for s in (itf.INPUTS, itf.PARAMS, itf.MEMORY))
    if qp_backend == "unrolled":
        return _make_unrolled_step(st, nu, npar, nm)
    return _make_staged_step(robot, st, nu, npar, nm, qp_backend)


def _make_unrolled_step(st: _Stages, nu: int, npar: int, nm: int) -> ca.Function:
    """The 'unrolled' backend: one SX Function, the fixed-iteration active-set QPs inlined."""
    u, p, m = ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    a = st.to_vertical_qp(u, p, m)
    x1, x1h, ok = a.vertical.solve_unrolled()
    b = st.to_horizontal_qp(a.ctx, x1, x1h, ok)
    y, m_next = st.to_outputs(b.ctx, solve_horizontal(b.qp))
    y, m_next = ca.cse([y, m_next])  # common subexpressions of the inlined stages (about -10 %)
    return ca.Function("posture_step", [u, p, m], [y, m_next], ["u", "p", "m"], ["y", "m_next"])


def _selector(n: int) -> ca.Function:
    """``select_n(c, a[n], b[n]) -> c ? a : b`` as a CasADi Switch: only the chosen vector is copied."""
    a, b = ca.MX.sym("a", n), ca.MX.sym("b", n)
    return ca.Function.if_else(f"select_{n}", ca.Function(f"take_a_{n}", [a, b], [a]),
                               ca.Function(f"take_b_{n}", [a, b], [b]))


def _hold(parts: dict, m):
    """Step 11's sample-and-hold in the MX composition from the ``parts`` of
    :meth:`controller.step._Stages.to_outputs`: the new output and memory if ``use_new``, else the held
    output (or the neutral one before the first sample) with its status and the held memory with the
    advanced clock; whole vectors are selected (CasADi
    Switch) instead of every element (the values of the element-wise ``if_else`` of the SX form). Written
    so that the composition needs no work of its own beyond the two results: the held output and memory
    are read from the step's input m."""
    lay = itf.layout(itf.OUTPUTS)
    mem = itf.layout(itf.MEMORY)
    st = lay["status"].start
    assert mem["clock"] == slice(0, 1), "layout changed"
    y = _selector(parts["y_sel"].shape[0])(parts["take_sel"], parts["y_sel"], m[mem["y_held"]])
    y[st] = ca.if_else(parts["use_new"], parts["y_sel"][st], parts["status_held"])
    m_next = _selector(m.shape[0])(parts["use_new"], parts["m_new"], m)
    m_next[0] = parts["m_new"][0]  # the advanced clock in either case
    return y, m_next


def _pack(d):
    keys = sorted(d)
    return keys, ca.densify(ca.vertcat(*[ca.vec(d[k]) for k in keys])), [d[k].shape for k in keys]


def _unpack(keys, shapes, vec):
    out, k = {}, 0
    for key, sh in zip(keys, shapes):
        n = sh[0] * sh[1]
        out[key] = ca.reshape(vec[k:k + n], sh[0], sh[1])
        k += n
    return out


def _make_staged_step(robot: RobotDescription, st: _Stages, nu: int, npar: int, nm: int, backend: str) -> ca.Function:
    """MX composition of the SX stages around the QP solvers: ``backend`` 'qrqp' (CasADi qpsol),
    'folded' (the unrolled methods as loops: identical arithmetic, the iteration body generated once) or
    'compact' (as folded, each stage's common subexpressions eliminated: the same values, fewer operations)."""
    if backend == "compact":
        return _make_compact_step(robot, st, nu, npar, nm)
    u, p, m = ca.SX.sym("u", nu), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    a = st.to_vertical_qp(u, p, m)
    qp1 = a.qp
    hard = a.vertical.hard_qp_data()
    x0v = a.vertical.start()
    ctx = {k: ca.SX(v) for k, v in a.ctx.items()}
    keys_a, vec_a, shapes_a = _pack(ctx)
    fa = ca.Function("stage_a", [u, p, m], [vec_a, *qp1, *hard, x0v])  # the C's names of the stages
    za = ca.SX.sym("za", vec_a.shape[0])
    x1 = ca.SX.sym("x1", VERTICAL_N)
    x1h = ca.SX.sym("x1h", VERTICAL_HARD_N)
    ok = ca.SX.sym("ok")
    b = st.to_horizontal_qp(_unpack(keys_a, shapes_a, za), x1, x1h, ok)
    qp2 = b.qp
    ctx_b = {k: ca.SX(v) for k, v in b.ctx.items()}
    keys_b, vec_b, shapes_b = _pack(ctx_b)
    fb = ca.Function("stage_b", [za, x1, x1h, ok], [vec_b, *qp2])
    zb = ca.SX.sym("zb", vec_b.shape[0])
    x2 = ca.SX.sym("x2", HORIZONTAL_N)
    y, m_next = st.to_outputs(_unpack(keys_b, shapes_b, zb), x2)
    fc = ca.Function("stage_c", [zb, x2], [y, m_next])
    U, Pm, Mm = ca.MX.sym("u", nu), ca.MX.sym("p", npar), ca.MX.sym("m", nm)
    ra = fa(U, Pm, Mm)
    if backend == "qrqp":
        xv = make_qrqp_solver("vertical", VERTICAL_KINDS, 3)(*ra[1:7])
        xvh, okv = _qrqp_hard_vertical(hard, xv, ra[7:13])
        rb = fb(ra[0], xv, xvh, okv)
        xh = _qrqp_horizontal(rb[1:7])
    else:
        fv = make_folded_qp("vertical", "active_set", VERTICAL_KINDS, 3, VERTICAL_ITER, reg=num.tol("qp_reg"))
        xv, at_lo, at_hi = fv(*ra[1:7], ra[13])
        th, hh, lh, uh, ah, bh = (ca.SX.sym(k, *v.shape) for k, v in zip("thluab", hard))
        al, au = ca.SX.sym("al", VERTICAL_HARD_N), ca.SX.sym("au", VERTICAL_HARD_N)
        pol = ca.Function("vertical_polish", [th, hh, lh, uh, ah, bh, al, au],
                          list(polish_fixed_set(th, hh, lh, uh, ah, bh, al, au, reg=num.tol("qp_reg"))))
        xvh, okv = pol(*ra[7:13], at_lo[:VERTICAL_HARD_N], at_hi[:VERTICAL_HARD_N])
        rb = fb(ra[0], xv, xvh, okv)
        fh = make_folded_qp("horizontal", "piecewise", HORIZONTAL_KINDS, 5, HORIZONTAL_ITER, rho=RHO_FRICTION,
                            reg=num.tol("qp_reg"), n_newton=HORIZONTAL_NEWTON)
        xh = fh(*rb[1:7], ca.MX.zeros(HORIZONTAL_N, 1))[0]
    y, mn = fc(rb[0], xh)
    return ca.Function("posture_step", [U, Pm, Mm], [y, mn], ["u", "p", "m"], ["y", "m_next"])


def _qrqp_hard_vertical(hard, x_soft, data):
    """qrqp backend: the hard vertical QP (COP as requested, eq. 17) only where it can exist.

    qrqp reports an infeasible problem as a failed solve, and CasADi's generated C returns a failed
    solve as an error of the whole step (R3PC_ERR_EVAL), so the hard problem is solved only when the
    soft solution reached the requested COP (as in ``select_vertical``: within COP_FEASIBLE_TOL);
    otherwise it is skipped (a ``Function.conditional``: no qrqp call) and reported not certified, and
    the step uses the soft solution, exactly as the compact backend does after its KKT certificate fails.
    Returns (n_hard[6], ok)."""
    args = [ca.MX.sym(k, *v.shape) for k, v in zip("thluab", hard)]
    xs = ca.MX.sym("x_soft", VERTICAL_N)
    solve = make_qrqp_solver("vertical_hard", VERTICAL_HARD_KINDS, 3)
    f_solve = ca.Function("vertical_hard_solve", [*args, xs], [solve(*args), ca.MX(1)])
    f_skip = ca.Function("vertical_hard_skip", [*args, xs], [xs[:VERTICAL_HARD_N], ca.MX(0)])
    cond = ca.Function.conditional("vertical_hard", [f_skip], f_solve)
    reached = ca.norm_2(x_soft[VERTICAL_HARD_N:VERTICAL_N] - data[5][1:3]) < COP_FEASIBLE_TOL  # the soft COP
    xvh, ok = cond(reached, *data, x_soft)
    return xvh, ok


def _qrqp_horizontal(data):
    """qrqp backend: the horizontal QP (eq. 18) where its rows can be met, else c = c*.

    With a single loaded leg the rows Fx, Fy, Mz act on that leg's two directions only and cannot all
    hold; qrqp then fails and the generated step would return R3PC_ERR_EVAL (12 % of the benchmark's
    steps). The baseline therefore solves only with two or more loaded legs (n_l > 0, read from row 0 of
    A) and otherwise returns the targets c*, its defined answer in that FEW_STANCE_LEGS mode (the default
    backend returns its regularised least-squares directions there)."""
    args = [ca.MX.sym(k, *v.shape) for k, v in zip("thluab", data)]
    solve = make_qrqp_solver("horizontal", HORIZONTAL_KINDS, 5, rho=RHO_FRICTION)
    f_solve = ca.Function("horizontal_solve", args, [solve(*args)])
    f_skip = ca.Function("horizontal_skip", args, [args[0]])
    cond = ca.Function.conditional("horizontal", [f_skip], f_solve)
    loaded = ca.sum2(data[4][0, 0:HORIZONTAL_DIRECTIONS:2] > 1e-9)
    return cond(loaded >= 2, *data)


def _make_compact_step(robot: RobotDescription, st: _Stages, nu: int, npar: int, nm: int) -> ca.Function:
    """The 'compact' backend: the folded step with each QP specialised to its constant structure
    (:func:`controller.qp.make_compact_qp`: unit weights, structural zeros of A and fixed bounds stay
    constants, so the loop bodies have the unrolled solvers' simplified arithmetic) and each SX stage's
    common subexpressions eliminated. Values equal the unrolled step's to rounding."""
    # sanitising as vector operations of the MX composition (loops over constant tables in the C); the
    # sanitised u and p go to the stages as inputs instead of through the stages' contexts
    # each leg's kinematics by its leg-type kernel in the composition, one buffer per leg that the stages
    # read where they use it (in the SX stages the call results would all be live from the call on)
    # u in two parts (each sanitised by its own MX Function, small enough for the shared work area)
    u_split = itf.layout(itf.INPUTS)["qd"].stop
    assert itf.layout(itf.INPUTS)["q"].stop <= u_split <= itf.layout(itf.INPUTS)["imu_rpy"].start
    u_parts = [ca.SX.sym("u_a", u_split), ca.SX.sym("u_b", nu - u_split)]
    u, p, m = ca.vertcat(*u_parts), ca.SX.sym("p", npar), ca.SX.sym("m", nm)
    sense_fn = [sense_packed(robot, leg) for leg in robot.legs]
    sense_in = [ca.SX.sym(f"sensed_{leg.name}", f.nnz_out(0)) for leg, f in zip(robot.legs, sense_fn)]
    sensed = []
    for leg, v in zip(robot.legs, sense_in):
        k = unpack_sensed(robot, leg, v)
        sensed.append((LegChain(foot=k["W"], jacobian=k["J"], axes=None, mass_moment=k["mass_moment"],
                                mass_jacobian=k["mass_jacobian"]), k["arms"], k["foot_rot"], k["J_c"]))
    imu_bad = ca.SX.sym("imu_bad")
    a = st.to_vertical_qp(u, p, m, sanitized=True, sensed=sensed, imu_bad=imu_bad)
    ctx, qp1 = a.ctx, a.qp
    hard = a.vertical.hard_qp_data()
    x0v = a.vertical.start()
    fv, var1 = make_compact_qp("vertical", "active_set", VERTICAL_KINDS, qp1, VERTICAL_ITER)
    varh, rebuild_h = specialise(hard)
    # the stages pass on only what later stages use (found by dependency): to_vertical_qp's context (without
    # the inputs, which the later stages read from the composition), to_horizontal_qp only what it adds
    kernel_parts = st.KERNEL_KEYS  # parts of the kernels' buffers
    inputs = {*st.INPUT_KEYS, *kernel_parts}
    from_kernels = {k: ctx[k] for k in kernel_parts}
    ctx = {k: ca.SX(v) for k, v in ctx.items() if k not in inputs}
    sym_a = {k: ca.SX.sym(k, *v.shape) for k, v in ctx.items()}
    x1, x1h, ok = ca.SX.sym("x1", VERTICAL_N), ca.SX.sym("x1h", VERTICAL_HARD_N), ca.SX.sym("ok")
    m_key, u_key, p_key = st.INPUT_KEYS
    b = st.to_horizontal_qp({**sym_a, **from_kernels, p_key: p}, x1, x1h, ok)
    ctx_b, qp2 = b.ctx, b.qp
    fh, var2 = make_compact_qp("horizontal", "piecewise", HORIZONTAL_KINDS, qp2, HORIZONTAL_ITER, rho=RHO_FRICTION,
                               n_newton=HORIZONTAL_NEWTON)
    new_b = {k: ca.SX(v) for k, v in ctx_b.items() if k not in sym_a and k not in from_kernels and k != p_key}
    sym_b = {k: ca.SX.sym(k, *v.shape) for k, v in new_b.items()}
    x2 = ca.SX.sym("x2", HORIZONTAL_N)
    bad = ca.SX.sym("bad", len(st.FLAG_KEYS))  # u_bad, p_bad
    parts = st.to_outputs({**sym_a, **sym_b, **from_kernels, m_key: m, u_key: u, p_key: p,
                           **{k: bad[i] for i, k in enumerate(st.FLAG_KEYS)}}, x2, parts=True)
    keys_c = sorted(parts)
    out_c = ca.veccat(*[parts[k] for k in keys_c])
    keys_b = [k for k in sorted(sym_b) if ca.depends_on(out_c, ca.vec(sym_b[k]))]
    vec_b = ca.veccat(*[new_b[k] for k in keys_b])
    later = ca.veccat(out_c, vec_b, var2)
    keys_a = [k for k in sorted(sym_a) if ca.depends_on(later, ca.vec(sym_a[k]))]
    za = ca.veccat(*[sym_a[k] for k in keys_a])
    zb = ca.veccat(*[sym_b[k] for k in keys_b])
    fa = ca.Function("stage_a", [*u_parts, p, m, imu_bad, *sense_in],
                     ca.cse([ca.veccat(*[ctx[k] for k in keys_a]), var1, varh, x0v]))
    fb = ca.Function("stage_b", [za, p, x1, x1h, ok, *sense_in], ca.cse([vec_b, var2]))
    fc = ca.Function("stage_c", [za, zb, *u_parts, p, m, bad, x2, *sense_in], ca.cse([ca.SX(parts[k]) for k in keys_c]))
    vh = ca.SX.sym("vh", varh.shape[0])
    # the vertical QP's active bounds; the loads' (the hard problem's variables) are the first ones
    al, au = ca.SX.sym("al", VERTICAL_N), ca.SX.sym("au", VERTICAL_N)
    pol = ca.Function("vertical_polish", [vh, al, au],
                      list(polish_fixed_set(*rebuild_h(vh), al[:VERTICAL_HARD_N], au[:VERTICAL_HARD_N],
                                            reg=num.tol("qp_reg"))))
    # sanitising as MX Functions of their own: its temporaries then share the work area of the called
    # Functions instead of each taking its own part of the work vector
    U, Pm, Mm = ca.MX.sym("u", nu), ca.MX.sym("p", npar), ca.MX.sym("m", nm)
    never = {"never_inline": True}
    fsu = [ca.Function(f"sanitize_u{k}", [U], list(sanitize_inputs_vec(robot, U, rows)), never)
           for k, rows in enumerate((slice(0, u_split), slice(u_split, nu)))]
    fsp = ca.Function("sanitize_p", [Pm], list(sanitize_params_vec(Pm)), never)
    (us_a, bad_a, _), (us_b, bad_b, imu_bad_mx) = (f(U) for f in fsu)  # the attitude sensor lies in part b
    ps, p_bad = fsp(Pm)
    bad_mx = ca.vertcat(ca.logic_or(bad_a, bad_b), p_bad)
    att = Mm[itf.layout(itf.MEMORY)["att_prev"]]
    normal = ground_normal_in_body(att[0], att[1])
    sense_out = [f(us_a[leg.q_slice], prototype(robot, leg)[1], normal)  # q lies in the first part of u
                 for leg, f in zip(robot.legs, sense_fn)]
    ra = fa(us_a, us_b, ps, Mm, imu_bad_mx, *sense_out)
    xv, at_lo, at_hi = fv(ra[1], ra[3])
    xvh, okv = pol(ra[2], at_lo, at_hi)
    rb = fb(ra[0], ps, xv, xvh, okv, *sense_out)
    xh = fh(rb[1], ca.MX.zeros(HORIZONTAL_N, 1))[0]
    y, mn = _hold(dict(zip(keys_c, fc(ra[0], rb[0], us_a, us_b, ps, Mm, bad_mx, xh, *sense_out))), Mm)
    return ca.Function("posture_step", [U, Pm, Mm], [y, mn], ["u", "p", "m"], ["y", "m_next"])
