/*
 * pneumatic_actuators.c - hand-written C API around the CasADi-generated pneumatics model.
 * See pneumatic_actuators.h for the contract. C99, no malloc, no global mutable state.
 */
/* The r3pn_* entry points keep the visibility of the build (hidden with -fvisibility=hidden), so a binary
 * that embeds this library (an FMU) exports nothing of it; libr3pn.so is compiled with -DR3PN_BUILD_SHARED
 * to export them. */
#if defined(R3PN_BUILD_SHARED) && defined(__GNUC__)
#pragma GCC visibility push(default)
#endif
#include "pneumatic_actuators.h"
#if defined(R3PN_BUILD_SHARED) && defined(__GNUC__)
#pragma GCC visibility pop
#endif

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "r3pn_gen.h"
#include "r3pn_gen_model.h"

#define R3PN_MAX_ARG 64
#define R3PN_INIT_SETTLE_TIME 1.0 /* s of averaged-mode simulation at duty 0.5 in r3pn_init (>15 slowest
                                      time constants of two cylinders at full stroke on one valve pair) */

static int r3pn_finite(double v) { return v == v && v - v == 0.0; }

void r3pn_params_default(r3pn_params *p)
{
    if (!p) return;
    r3pn_itf_default(p);
}

/* Fastest pressure eigenvalue (1/s), scaled from the value measured at export at the default parameters
 * (laminar patch of ISO 6358 in the dead volume: ~ C kappa sqrt(T) / V_dead). */
static double r3pn_lambda_estimate(const r3pn_params *p)
{
    r3pn_params d;
    r3pn_itf_default(&d);
    return R3PN_GEN_LAMBDA_MAX * (p->sonic_conductance / d.sonic_conductance) *
           (p->heat_capacity_ratio / d.heat_capacity_ratio) * sqrt(p->temperature / d.temperature) *
           (d.dead_volume / p->dead_volume);
}

/* Largest |lambda h| accepted for a sub-step h of the switching drive's RK4: stable on the negative real axis up
 * to 2.785; the margin covers the estimate's scaling of lambda from the exported value (r3pn_lambda_estimate).
 * The averaged drive's Rosenbrock step is L-stable and solves the spool lag exactly: no such limit. */
#define R3PN_LAMBDA_H_MAX 2.5

/* The RK4 stability checks of the switching drive's sub-step. */
static int r3pn_substep_error(const r3pn_params *p, const char *field, double h, char *msg, unsigned long len)
{
    double lam = r3pn_lambda_estimate(p);
    if (p->valve_delay_open < h) {
        if (msg && len > 0) {
            snprintf(msg, (size_t)len, "r3pn_params.valve_delay_open = %g is invalid: must be >= %s = %g "
                     "(RK4 stability of the spool lag)", p->valve_delay_open, field, h);
        }
        return R3PN_ERR_PARAM;
    }
    if (p->valve_delay_close < h) {
        if (msg && len > 0) {
            snprintf(msg, (size_t)len, "r3pn_params.valve_delay_close = %g is invalid: must be >= %s = %g "
                     "(RK4 stability of the spool lag)", p->valve_delay_close, field, h);
        }
        return R3PN_ERR_PARAM;
    }
    if (lam * h > R3PN_LAMBDA_H_MAX) {
        if (msg && len > 0) {
            snprintf(msg, (size_t)len, "r3pn_params.%s = %g is invalid: must be <= %g s for this "
                     "dead_volume/sonic_conductance (RK4 stability, fastest pressure eigenvalue about %g 1/s)",
                     field, h, R3PN_LAMBDA_H_MAX / lam, lam);
        }
        return R3PN_ERR_PARAM;
    }
    return R3PN_OK;
}

int r3pn_param_error(const r3pn_params *p, char *msg, unsigned long len)
{
    if (!p) return R3PN_ERR_NULL;
    if (msg && len > 0) msg[0] = '\0';
    if (r3pn_itf_check(p, msg, len) != 0) return R3PN_ERR_PARAM; /* the interface table's ranges */
    /* only the drive in use is checked: the switching drive's RK4 sub-step is not used in averaged mode */
    if (p->drive_mode != R3PN_MODE_SWITCHING) return R3PN_OK;
    return r3pn_substep_error(p, "substep", p->substep, msg, len);
}

/* One sub-step of all joints: x <- substep(t, x, duty, q, qd, h). The switching drive's RK4; in averaged mode
 * (pr packed with drive mode R3PN_MODE_AVERAGED) the Rosenbrock step, whose largest relative error estimate
 * over the joints is added to *err_max (err_max may be NULL for the switching drive). */
static int r3pn_substep(r3pn_state *s, double t, const double *duty, const double *q, const double *qd,
                        double h, const double *pr, int mode, double *err_max)
{
    const casadi_real *arg[R3PN_MAX_ARG];
    casadi_real *res[R3PN_MAX_ARG];
    double xn[R3PN_NX];
    double err[R3PN_N_JOINTS];
    int i;
    arg[0] = &t;
    arg[1] = s->x;
    arg[2] = duty;
    arg[3] = q;
    arg[4] = qd;
    arg[5] = &h;
    arg[6] = pr;
    res[0] = xn;
    res[1] = err;
    if (mode == R3PN_MODE_SWITCHING) {
        if (r3pn_gen_substep(arg, res, s->iw, s->w, 0) != 0) return R3PN_ERR_INTERNAL;
    } else {
        if (r3pn_gen_substep_avg(arg, res, s->iw, s->w, 0) != 0) return R3PN_ERR_INTERNAL;
        if (err_max && *err_max == *err_max) {
            for (i = 0; i < R3PN_N_JOINTS; ++i) {
                if (err[i] != err[i] || err[i] > *err_max) *err_max = err[i]; /* a NaN sticks */
            }
        }
    }
    memcpy(s->x, xn, sizeof xn);
    return R3PN_OK;
}

static int r3pn_check_work(void)
{
    casadi_int n_arg, n_res, n_iw, n_w;
    if (r3pn_gen_substep_work(&n_arg, &n_res, &n_iw, &n_w) != 0) return R3PN_ERR_INTERNAL;
    if (n_arg > R3PN_MAX_ARG || n_res > R3PN_MAX_ARG || n_iw > R3PN_WORK_INTS || n_w > R3PN_WORK_DOUBLES)
        return R3PN_ERR_INTERNAL;
    if (r3pn_gen_substep_avg_work(&n_arg, &n_res, &n_iw, &n_w) != 0) return R3PN_ERR_INTERNAL;
    if (n_arg > R3PN_MAX_ARG || n_res > R3PN_MAX_ARG || n_iw > R3PN_WORK_INTS || n_w > R3PN_WORK_DOUBLES)
        return R3PN_ERR_INTERNAL;
    if (r3pn_gen_output_work(&n_arg, &n_res, &n_iw, &n_w) != 0) return R3PN_ERR_INTERNAL;
    if (n_arg > R3PN_MAX_ARG || n_res > R3PN_MAX_ARG || n_iw > R3PN_WORK_INTS || n_w > R3PN_WORK_DOUBLES)
        return R3PN_ERR_INTERNAL;
    if (sizeof(casadi_int) != sizeof(long long)) return R3PN_ERR_INTERNAL;
    return R3PN_OK;
}

int r3pn_init(r3pn_state *s, const r3pn_params *p)
{
    double pr[R3PN_N_PR];
    double duty[R3PN_N_JOINTS], q[R3PN_N_JOINTS], qd[R3PN_N_JOINTS];
    double hs;
    int i, n, rc;
    if (!s || !p) return R3PN_ERR_NULL;
    rc = r3pn_param_error(p, NULL, 0);
    if (rc != R3PN_OK) return rc;
    rc = r3pn_check_work();
    if (rc != R3PN_OK) return rc;
    memset(s, 0, sizeof *s);
    s->par = *p;
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        double pm = 0.5 * (p->supply_pressure + p->atmosphere);
        s->x[i * R3PN_NX_JOINT + 0] = pm;
        s->x[i * R3PN_NX_JOINT + 2] = pm;
        s->x[i * R3PN_NX_JOINT + 4] = 0.5;
        s->x[i * R3PN_NX_JOINT + 5] = 0.5;
        duty[i] = 0.5;
        q[i] = 0.0;
        qd[i] = 0.0;
        s->duty_hold[i] = 0.5;
        s->q_hold[i] = 0.0;
    }
    /* settle to the cycle-averaged equilibrium of duty 0.5 with the model itself: the averaged drive's
     * Rosenbrock step is L-stable, and an equilibrium of the model is a fixed point of it for any step */
    r3pn_itf_pack(p, R3PN_MODE_AVERAGED, pr);
    hs = 1e-3;
    n = (int)ceil(R3PN_INIT_SETTLE_TIME / hs);
    for (i = 0; i < n; ++i) {
        rc = r3pn_substep(s, 0.0, duty, q, qd, hs, pr, R3PN_MODE_AVERAGED, NULL);
        if (rc != R3PN_OK) return rc;
    }
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        int k;
        for (k = 0; k < R3PN_NX_JOINT; ++k) {
            if (!r3pn_finite(s->x[i * R3PN_NX_JOINT + k])) return R3PN_ERR_INTERNAL;
        }
        s->x[i * R3PN_NX_JOINT + 1] = 0.0; /* net inflow masses and the supply air count from t = 0 */
        s->x[i * R3PN_NX_JOINT + 3] = 0.0;
        s->x[i * R3PN_NX_JOINT + 6] = 0.0;
        s->x[i * R3PN_NX_JOINT + 4] = 0.5;
        s->x[i * R3PN_NX_JOINT + 5] = 0.5;
    }
    s->t = 0.0;
    s->initialized = 1;
    return R3PN_OK;
}

int r3pn_set_pressures(r3pn_state *s, const double p_a[R3PN_N_JOINTS], const double p_b[R3PN_N_JOINTS])
{
    int i;
    if (!s || !p_a || !p_b) return R3PN_ERR_NULL;
    if (!s->initialized) return R3PN_ERR_NOT_INIT;
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        if (!(r3pn_finite(p_a[i]) && p_a[i] > 0.0 && r3pn_finite(p_b[i]) && p_b[i] > 0.0)) return R3PN_ERR_ARG;
    }
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        s->x[i * R3PN_NX_JOINT + 0] = p_a[i];
        s->x[i * R3PN_NX_JOINT + 2] = p_b[i];
    }
    return R3PN_OK;
}

/* Sanitise the inputs into duty/q/qd, updating the hold values; returns the flags raised. */
static unsigned int r3pn_sanitise(r3pn_state *s, const r3pn_input *in, double *duty, double *q, double *qd)
{
    unsigned int flags = 0u;
    int i;
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        double d = in->duty[i];
        if (!r3pn_finite(d)) {
            d = s->duty_hold[i];
            flags |= R3PN_FLAG_NAN_INPUT;
        } else if (d < 0.0 || d > 1.0) {
            d = d < 0.0 ? 0.0 : 1.0;
            flags |= R3PN_FLAG_DUTY_CLAMPED;
        }
        duty[i] = d;
        if (r3pn_finite(in->q[i])) {
            q[i] = in->q[i];
        } else {
            q[i] = s->q_hold[i];
            flags |= R3PN_FLAG_NAN_INPUT;
        }
        if (r3pn_finite(in->qd[i])) {
            qd[i] = in->qd[i];
        } else {
            qd[i] = 0.0;
            flags |= R3PN_FLAG_NAN_INPUT;
        }
    }
    return flags;
}

static int r3pn_write_outputs(r3pn_state *s, const double *duty, const double *q, const double *qd,
                              const double *pr, unsigned int flags, r3pn_output *out)
{
    const casadi_real *arg[R3PN_MAX_ARG];
    casadi_real *res[R3PN_MAX_ARG];
    double y[R3PN_GEN_N_OUT * R3PN_N_JOINTS];
    int i;
    arg[0] = &s->t;
    arg[1] = s->x;
    arg[2] = duty;
    arg[3] = q;
    arg[4] = qd;
    arg[5] = pr;
    res[0] = y;
    if (r3pn_gen_output(arg, res, s->iw, s->w, 0) != 0) return R3PN_ERR_INTERNAL;
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        const double *yi = y + R3PN_GEN_N_OUT * i;
        out->tau[i] = yi[R3PN_GEN_ROW_TAU];
        out->p_a[i] = yi[R3PN_GEN_ROW_P_A];
        out->p_b[i] = yi[R3PN_GEN_ROW_P_B];
        out->force[i] = yi[R3PN_GEN_ROW_F];
        out->x[i] = yi[R3PN_GEN_ROW_X];
        out->air_used[i] = yi[R3PN_GEN_ROW_M_SUPPLY];
        if (out->x[i] < 0.0 || out->x[i] > R3PN_GEN_STROKE) flags |= R3PN_FLAG_END_STOP;
    }
    out->flags = flags;
    return R3PN_OK;
}

int r3pn_step(r3pn_state *s, const r3pn_input *in, double h, r3pn_output *out)
{
    double duty[R3PN_N_JOINTS], q[R3PN_N_JOINTS], qd[R3PN_N_JOINTS], qk[R3PN_N_JOINTS];
    double x0[R3PN_NX], pr[R3PN_N_PR];
    double dq_hold[R3PN_N_JOINTS], qh_hold[R3PN_N_JOINTS];
    double hs, t0;
    unsigned int flags;
    int i, k, n, rc;
    if (!s || !in || !out) return R3PN_ERR_NULL;
    if (!s->initialized) return R3PN_ERR_NOT_INIT;
    if (!(r3pn_finite(h) && h > 0.0 && h <= 10.0)) return R3PN_ERR_ARG;
    memcpy(dq_hold, s->duty_hold, sizeof dq_hold);
    memcpy(qh_hold, s->q_hold, sizeof qh_hold);
    flags = r3pn_sanitise(s, in, duty, q, qd);
    memcpy(x0, s->x, sizeof x0);
    t0 = s->t;
    r3pn_itf_pack(&s->par, s->par.drive_mode, pr);
    hs = s->par.drive_mode == R3PN_MODE_SWITCHING ? s->par.substep : s->par.substep_averaged;
    n = (int)ceil(h / hs - 1e-9);
    if (n < 1) n = 1;
    for (;;) {
        double err = 0.0;
        hs = h / n;
        for (k = 0; k < n; ++k) {
            double tk = t0 + k * hs;
            for (i = 0; i < R3PN_N_JOINTS; ++i) qk[i] = q[i] + qd[i] * (k * hs);
            rc = r3pn_substep(s, tk, duty, qk, qd, hs, pr, s->par.drive_mode, &err);
            if (rc != R3PN_OK) {
                memcpy(s->x, x0, sizeof x0);
                return rc;
            }
        }
        /* averaged drive: the macro step again with twice the sub-steps while the error estimate is too large
         * (a non-finite estimate too: the state check below then rolls back what is left) */
        if (s->par.drive_mode == R3PN_MODE_SWITCHING || err <= R3PN_GEN_AVG_TOL) break;
        if (2 * n > R3PN_GEN_AVG_MAX_SUBSTEPS) {
            flags |= R3PN_FLAG_ACCURACY_LIMIT;
            break;
        }
        memcpy(s->x, x0, sizeof x0);
        n *= 2;
    }
    for (i = 0; i < R3PN_NX; ++i) {
        if (!r3pn_finite(s->x[i])) {
            memcpy(s->x, x0, sizeof x0);
            flags |= R3PN_FLAG_STATE_RESET;
            break;
        }
    }
    s->t = t0 + h;
    for (i = 0; i < R3PN_N_JOINTS; ++i) {
        qk[i] = q[i] + qd[i] * h;
        s->duty_hold[i] = duty[i];
        s->q_hold[i] = qk[i];
    }
    rc = r3pn_write_outputs(s, duty, qk, qd, pr, flags, out);
    if (rc != R3PN_OK) {
        memcpy(s->x, x0, sizeof x0);
        memcpy(s->duty_hold, dq_hold, sizeof dq_hold);
        memcpy(s->q_hold, qh_hold, sizeof qh_hold);
        s->t = t0;
    }
    return rc;
}

int r3pn_outputs(r3pn_state *s, const r3pn_input *in, r3pn_output *out)
{
    double duty[R3PN_N_JOINTS], q[R3PN_N_JOINTS], qd[R3PN_N_JOINTS], pr[R3PN_N_PR];
    double dq_hold[R3PN_N_JOINTS], qh_hold[R3PN_N_JOINTS];
    unsigned int flags;
    int rc;
    if (!s || !in || !out) return R3PN_ERR_NULL;
    if (!s->initialized) return R3PN_ERR_NOT_INIT;
    memcpy(dq_hold, s->duty_hold, sizeof dq_hold);
    memcpy(qh_hold, s->q_hold, sizeof qh_hold);
    flags = r3pn_sanitise(s, in, duty, q, qd);
    memcpy(s->duty_hold, dq_hold, sizeof dq_hold); /* no state change */
    memcpy(s->q_hold, qh_hold, sizeof qh_hold);
    r3pn_itf_pack(&s->par, s->par.drive_mode, pr);
    rc = r3pn_write_outputs(s, duty, q, qd, pr, flags, out);
    return rc;
}

double r3pn_time(const r3pn_state *s) { return s ? s->t : 0.0; }

void r3pn_sizes(size_t *state_bytes, size_t *work_doubles, size_t *work_ints)
{
    if (state_bytes) *state_bytes = sizeof(r3pn_state);
    if (work_doubles) *work_doubles = R3PN_WORK_DOUBLES;
    if (work_ints) *work_ints = R3PN_WORK_INTS;
}
