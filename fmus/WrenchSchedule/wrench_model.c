/*
 * wrench_model.c: the WrenchSchedule FMU's model hooks: an external wrench (force, couple) as a
 * piecewise-constant time table.
 *
 * Row i (1 <= i <= n_rows) holds from row_time[i] on; before row_time[1] the wrench is zero. The outputs at a
 * communication point t are the row holding at t: the last row with row_time[i] <= t + tol, tol = 1e-9 s
 * (relative above 1 s, as the glue compares communication points), so a row that starts at a communication
 * point is not lost to the rounding of a sum of steps. No time state: the outputs are a function of the
 * communication point, so get/setFMUstate and steps of any size need nothing else.
 */
#include <math.h>
#include <stdio.h>

#include "r3fmu_glue.h"

#define R3FMU_WS_ROWS R3FMU_SIZE_row_time

typedef char r3fmu_ws_force_size[(R3FMU_SIZE_row_force == 3 * R3FMU_WS_ROWS) ? 1 : -1];
typedef char r3fmu_ws_moment_size[(R3FMU_SIZE_row_moment == 3 * R3FMU_WS_ROWS) ? 1 : -1];
typedef char r3fmu_ws_output_size[(R3FMU_SIZE_force == 3 && R3FMU_SIZE_moment == 3) ? 1 : -1];

static double r3fmu_ws_tol(double t) { return 1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0); }

/* The row holding at t (0-based), or -1 before the first row. */
static int r3fmu_ws_row(const double *v, int n_rows, double t) {
    const double *times = v + R3FMU_SLOT_row_time;
    double lim = t + r3fmu_ws_tol(t);
    int i = -1;
    while (i + 1 < n_rows && times[i + 1] <= lim) i++;
    return i;
}

static void r3fmu_ws_publish(const r3fmu_model *m, double *v, double t) {
    int i = r3fmu_ws_row(v, m->n_rows, t);
    int j;
    for (j = 0; j < 3; j++) {
        v[R3FMU_SLOT_force + j] = i < 0 ? 0.0 : v[R3FMU_SLOT_row_force + 3 * i + j];
        v[R3FMU_SLOT_moment + j] = i < 0 ? 0.0 : v[R3FMU_SLOT_row_moment + 3 * i + j];
    }
}

r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n) {
    double nr = v[R3FMU_SLOT_n_rows];
    const double *times = v + R3FMU_SLOT_row_time;
    int i;
    if (!(nr >= 0.0 && nr <= (double)R3FMU_WS_ROWS && nr == floor(nr))) {
        snprintf(msg, n, "n_rows = %g must be a whole number in 0..%d (the rows of the table in use)", nr,
                 R3FMU_WS_ROWS);
        return R3FMU_ERROR;
    }
    m->n_rows = (int)nr;
    for (i = 0; i < m->n_rows; i++) {
        if (!isfinite(times[i])) {
            snprintf(msg, n, "row_time[%d] = %g s is not finite", i + 1, times[i]);
            return R3FMU_ERROR;
        }
        if (i > 0 && !(times[i] > times[i - 1])) {
            snprintf(msg, n, "row_time[%d] = %.9g s is not after row_time[%d] = %.9g s: the times of the "
                     "n_rows = %d rows in use must increase (sort the rows or lower n_rows)", i + 1, times[i], i,
                     times[i - 1], m->n_rows);
            return R3FMU_ERROR;
        }
    }
    r3fmu_ws_publish(m, v, t0);
    return R3FMU_OK;
}

r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n) {
    (void)m;
    (void)v;
    snprintf(msg, n, "all WrenchSchedule parameters are fixed");
    return R3FMU_ERROR;
}

r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n) {
    (void)msg;
    (void)n;
    r3fmu_ws_publish(m, v, t + h);
    return R3FMU_OK;
}
