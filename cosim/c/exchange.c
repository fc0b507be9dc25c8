/* The master's exchange of one macro step in C (cosim/cexchange.py binds it; cosim/exchange.py compiles the
 * connection table into the copies it runs, and cosim/master.py's Python exchange is the reference).
 *
 * Per macro step k at time t, in Gauss-Seidel order for each FMU stage: the stage's input copies (a fixed
 * view, or row k of a scenario array), the finiteness check of the whole input buffer (its sum, as the
 * Python exchange does), one raw Set, one DoStep [t, t + h] (-h from the stage's fault time on: the fault
 * injection of the tests), one raw Get per output port; then the plant's input copies and their checks.
 * Every FMI status above Warning stops the step with a code that names the stage and the call; the caller
 * raises the same errors as the Python exchange. The FMUs' functions are called through the pointers fmpy
 * loaded (FMI 2.0 or 3.0 signatures). C99, no allocation, no global state.
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

#if defined(_WIN32)
#define R3CX_API __declspec(dllexport)
#else
#define R3CX_API __attribute__((visibility("default")))
#endif

typedef void (*r3cx_fn)(void); /* an FMI function, cast to its signature at the call */
typedef int (*fmi2_set_real)(void *, const uint32_t *, size_t, const double *);
typedef int (*fmi2_set_int)(void *, const uint32_t *, size_t, const int32_t *);
typedef int (*fmi2_get_real)(void *, const uint32_t *, size_t, double *);
typedef int (*fmi2_get_int)(void *, const uint32_t *, size_t, int32_t *);
typedef int (*fmi2_do_step)(void *, double, double, int);
typedef int (*fmi3_set_real)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*fmi3_set_int)(void *, const uint32_t *, size_t, const int32_t *, size_t);
typedef int (*fmi3_get_real)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*fmi3_get_int)(void *, const uint32_t *, size_t, int32_t *, size_t);
typedef int (*fmi3_do_step)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *, double *);

typedef struct r3cx_port {
    const uint32_t *vr;
    void *values; /* double or int32_t */
    int64_t n;
    int64_t integer;
} r3cx_port;

typedef struct r3cx_copy {
    double *dst;
    const double *src; /* a fixed view, or row 0 of a scenario array */
    int64_t n;
    int64_t row;       /* > 0: the source is row k of an array with this row length */
} r3cx_copy;

typedef struct r3cx_stage {
    int64_t fmi3;
    void *instance;
    r3cx_fn set_real, get_real, set_int, get_int, do_step;
    double fault_t;             /* from this time on the stage steps with -h */
    int64_t n_copies;
    const r3cx_copy *copies;
    r3cx_port in;
    int64_t n_out;
    const r3cx_port *outs;
    double wall;                /* accumulated wall time of Set, DoStep and Get (s) */
    _Bool flags[3];             /* FMI 3 DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn */
    double last_time;
} r3cx_stage;

enum { R3CX_DOUBLE = 0, R3CX_INT32 = 1, R3CX_BOOL = 2 }; /* r3cx_gather.kind */

typedef struct r3cx_gather {
    const void *src;            /* a buffer the run log copies every step (double, or int32 or bool converted) */
    int64_t n;
    int64_t kind;               /* R3CX_DOUBLE, R3CX_INT32 or R3CX_BOOL (one byte, 0 or 1) */
    int64_t offset;             /* where in the log's row */
} r3cx_gather;

typedef struct r3cx_plan {
    int64_t n_stages;
    r3cx_stage *stages;
    int64_t n_plant;            /* plant input copies (a copy with src == dst is only checked) */
    const r3cx_copy *plant;
    double h;
    int64_t status;             /* the failing call's FMI status */
    int64_t index;              /* the failing output port (Get) or plant input copy (non-finite) */
    int64_t n_log;              /* the run log's sources (cosim/step_log.py), copied into the row of the step */
    const r3cx_gather *log;
    int64_t n_steps;            /* rows of every scenario array: a step index outside [0, n_steps) is refused */
    int64_t n_tau;              /* with a torque route (not 0): the plant's torque input, written here */
    const double *tau;          /* the checked joint torques (a plant input copy's destination) */
    double *tau_out;            /* the plant's own torque buffer: tau_out = tau, or damp * qd + tau */
    const double *damp;         /* NULL, or the interface damping per joint (cosim/coupling.py) */
    const double *qd;           /* the step's joint velocities (the plant's sample), with damp */
} r3cx_plan;

/* codes: 0 ok; 1 the step index k is outside the schedule; else 16 * (stage + 1) + what, with what 1 a
 * non-finite input, 2 Set, 3 DoStep, 4 terminate, 5 Get; stage n_stages is the plant's inputs (what 1). The
 * failing call's FMI status is in plan->status, the port or copy in plan->index. */
enum { R3CX_NAN = 1, R3CX_SET = 2, R3CX_STEP = 3, R3CX_TERMINATE = 4, R3CX_GET = 5 };

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void copy_in(const r3cx_copy *c, int64_t k)
{
    const double *src = c->row > 0 ? c->src + k * c->row : c->src;
    if (src == c->dst) return;
    for (int64_t i = 0; i < c->n; ++i) c->dst[i] = src[i];
}

static int finite_sum(const double *v, int64_t n)
{
    double s = 0.0;
    for (int64_t i = 0; i < n; ++i) s += v[i];
    return isfinite(s);
}

static int port_call(const r3cx_stage *s, const r3cx_port *p, int set)
{
    void *c = s->instance;
    size_t n = (size_t)p->n;
    if (s->fmi3) {
        if (set)
            return p->integer ? ((fmi3_set_int)s->set_int)(c, p->vr, n, (const int32_t *)p->values, n)
                              : ((fmi3_set_real)s->set_real)(c, p->vr, n, (const double *)p->values, n);
        return p->integer ? ((fmi3_get_int)s->get_int)(c, p->vr, n, (int32_t *)p->values, n)
                          : ((fmi3_get_real)s->get_real)(c, p->vr, n, (double *)p->values, n);
    }
    if (set)
        return p->integer ? ((fmi2_set_int)s->set_int)(c, p->vr, n, (const int32_t *)p->values)
                          : ((fmi2_set_real)s->set_real)(c, p->vr, n, (const double *)p->values);
    return p->integer ? ((fmi2_get_int)s->get_int)(c, p->vr, n, (int32_t *)p->values)
                      : ((fmi2_get_real)s->get_real)(c, p->vr, n, (double *)p->values);
}

/* One macro step (module comment); with a log row (not NULL), the run log's sources are copied into it once
 * the step's exchange succeeded. */
R3CX_API int64_t r3cx_step(r3cx_plan *plan, int64_t k, double t, double *row)
{
    const double h = plan->h;
    if (k < 0 || k >= plan->n_steps) return 1;
    for (int64_t i = 0; i < plan->n_stages; ++i) {
        r3cx_stage *s = plan->stages + i;
        const int64_t code = 16 * (i + 1);
        for (int64_t j = 0; j < s->n_copies; ++j) copy_in(s->copies + j, k);
        if (!s->in.integer && !finite_sum((const double *)s->in.values, s->in.n)) return code + R3CX_NAN;
        const double t0 = now();
        int st = port_call(s, &s->in, 1);
        if (st > 1) {
            s->wall += now() - t0;
            plan->status = st;
            return code + R3CX_SET;
        }
        const double hh = t >= s->fault_t ? -h : h;
        if (s->fmi3) {
            st = ((fmi3_do_step)s->do_step)(s->instance, t, hh, 1, &s->flags[0], &s->flags[1], &s->flags[2],
                                            &s->last_time);
        } else {
            st = ((fmi2_do_step)s->do_step)(s->instance, t, hh, 1);
        }
        if (st > 1 || (s->fmi3 && s->flags[1])) {
            s->wall += now() - t0;
            plan->status = st;
            return code + (st > 1 ? R3CX_STEP : R3CX_TERMINATE);
        }
        for (int64_t j = 0; j < s->n_out; ++j) {
            st = port_call(s, s->outs + j, 0);
            if (st > 1) {
                s->wall += now() - t0;
                plan->status = st;
                plan->index = j;
                return code + R3CX_GET;
            }
        }
        s->wall += now() - t0;
    }
    for (int64_t j = 0; j < plan->n_plant; ++j) {
        const r3cx_copy *c = plan->plant + j;
        copy_in(c, k);
        if (!finite_sum(c->dst, c->n)) {
            plan->index = j;
            return 16 * (plan->n_stages + 1) + R3CX_NAN;
        }
    }
    if (plan->n_tau > 0) {  /* cosim/coupling.py: tau + c qd_k, summed as numpy does, (c qd_k) + tau */
        if (plan->damp != NULL) {
            for (int64_t i = 0; i < plan->n_tau; ++i) plan->tau_out[i] = plan->damp[i] * plan->qd[i] + plan->tau[i];
        } else {
            for (int64_t i = 0; i < plan->n_tau; ++i) plan->tau_out[i] = plan->tau[i];
        }
    }
    if (row != NULL) {
        for (int64_t j = 0; j < plan->n_log; ++j) {
            const r3cx_gather *g = plan->log + j;
            double *dst = row + g->offset;
            if (g->kind == R3CX_INT32) {
                const int32_t *src = (const int32_t *)g->src;
                for (int64_t i = 0; i < g->n; ++i) dst[i] = (double)src[i];
            } else if (g->kind == R3CX_BOOL) {
                const unsigned char *src = (const unsigned char *)g->src;
                for (int64_t i = 0; i < g->n; ++i) dst[i] = src[i] ? 1.0 : 0.0;
            } else {
                const double *src = (const double *)g->src;
                for (int64_t i = 0; i < g->n; ++i) dst[i] = src[i];
            }
        }
    }
    return 0;
}
