/*
 * posture_model.c: the PostureController FMU's model hooks around the controller C API (r3pc_).
 * The FMU's inputs, parameters and outputs are contiguous blocks of v[] in the order of
 * controller/interface.py (INPUTS without dt, PARAMS, OUTPUTS), i.e. the r3pc flat vectors.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "r3fmu_glue.h"

/* Compile-time checks that the generated FMU table matches the controller's flat vectors. */
typedef char r3fmu_pc_inputs_match[(R3FMU_INPUT_COUNT == R3PC_N_INPUT - 1) ? 1 : -1];
typedef char r3fmu_pc_params_match[(R3FMU_PARAMETER_COUNT == R3PC_N_PARAMS) ? 1 : -1];
typedef char r3fmu_pc_outputs_match[(R3FMU_OUTPUT_COUNT == R3PC_N_OUTPUT) ? 1 : -1];

static r3fmu_status r3fmu_pc_param_error(const r3pc_params *p, int rc, const char *what, char *msg, size_t n) {
    int i = r3pc_params_first_invalid(p);
    const char *name = i >= 0 ? r3pc_params_name(i) : NULL;
    snprintf(msg, n, "%s failed (code %d)%s%s", what, rc, name ? ": invalid parameter " : "", name ? name : "");
    return R3FMU_ERROR;
}

r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n) {
    r3pc_params p;
    int rc;
    (void)t0; /* the model has no time-dependent start */
    r3pc_params_unpack(v + R3FMU_PARAMETER_SLOT0, &p);
    rc = r3pc_init(&m->mem, &p);
    if (rc < 0) return r3fmu_pc_param_error(&p, rc, "r3pc_init", msg, n);
    return R3FMU_OK;
}

r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n) {
    r3pc_params p;
    int rc;
    r3pc_params_unpack(v + R3FMU_PARAMETER_SLOT0, &p);
    rc = r3pc_set_params(&m->mem, &p);
    if (rc < 0) return r3fmu_pc_param_error(&p, rc, "r3pc_set_params", msg, n);
    return R3FMU_OK;
}

/* Margin (s) by which the advanced clock must stay below the sample threshold for a call to be taken as held
 * without evaluating the step: far above the rounding of the step's own comparison, so a call this close to
 * a sample is left to the step itself (which then decides exactly as always). */
#define R3FMU_PC_HELD_MARGIN 1e-9

static int r3fmu_pc_all_finite(const double *x, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!(x[i] - x[i] == 0.0)) return 0; /* NaN and +-inf give NaN */
    return 1;
}

/* The held call of the controller's step (controller/step.py step 11), without evaluating it: when the
 * controller has started, every input and parameter is finite (no input or parameter is invalid) and the
 * clock advanced by dt stays below the sample period, the step only advances its clock and returns the held
 * outputs with the NEW_SAMPLE bit cleared. This does exactly that, including what r3pc_step_flat leaves in
 * the memory (u, y, m_next); only the CasADi work array differs (scratch). Returns the status (>= 0), or -1
 * when the call must be evaluated (a sample is due, or close to due, or an input or parameter is not finite).
 * Double builds only: in single precision the step's own rounding would have to be reproduced too. */
static int r3fmu_pc_held(r3pc_memory *mem, const double *u, double *y) {
#if R3PC_REAL_IS_FLOAT || !defined(R3PC_MEMORY_CLOCK_INDEX)
    (void)mem;
    (void)u;
    (void)y;
    return -1;
#else
    const double *held = mem->m + R3PC_MEMORY_Y_HELD_INDEX;
    double dt = u[R3PC_INPUT_DT_INDEX], clock, s;
    int i;
    if (mem->initialized != R3PC_MEMORY_MAGIC || !(mem->m[R3PC_MEMORY_STARTED_INDEX] > 0.5)) return -1;
    if (!(dt >= 0.0 && dt <= 1.0)) return -1; /* dt's range: the step would clamp it */
    if (!r3fmu_pc_all_finite(u, R3PC_N_INPUT) || !r3fmu_pc_all_finite(mem->p, R3PC_N_PARAMS)) return -1;
    clock = mem->m[R3PC_MEMORY_CLOCK_INDEX] + dt;
    if (!(clock < mem->p[R3PC_PARAM_SAMPLE_PERIOD_INDEX] - R3PC_CLOCK_TOL - R3FMU_PC_HELD_MARGIN)) return -1;
    /* the held status: the held one without NEW_SAMPLE, the step's formula (exact on integer-valued doubles) */
    s = held[R3PC_OUTPUT_STATUS_INDEX];
    s = floor(s / (2.0 * R3PC_STATUS_NEW_SAMPLE)) * (2.0 * R3PC_STATUS_NEW_SAMPLE) + fmod(s, R3PC_STATUS_NEW_SAMPLE);
    if (!(s >= 0.0 && s < 2147483647.0)) return -1;
    for (i = 0; i < R3PC_N_INPUT; ++i) mem->u[i] = u[i];
    for (i = 0; i < R3PC_N_OUTPUT; ++i) mem->y[i] = held[i];
    mem->y[R3PC_OUTPUT_STATUS_INDEX] = s;
    mem->m[R3PC_MEMORY_CLOCK_INDEX] = clock;
    for (i = 0; i < R3PC_N_MEMORY; ++i) mem->m_next[i] = mem->m[i];
    for (i = 0; i < R3PC_N_OUTPUT; ++i) y[i] = mem->y[i];
    return (int)s;
#endif
}

r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n) {
    double u[R3PC_N_INPUT];
    int rc;
    (void)t;
    /* the FMU's inputs are the controller's without dt: those before dt, dt, those after it */
    memcpy(u, v + R3FMU_INPUT_SLOT0, sizeof(double) * R3PC_INPUT_DT_INDEX);
    u[R3PC_INPUT_DT_INDEX] = h; /* dt: the controller's sample clock advances by the communication step */
    memcpy(u + R3PC_INPUT_DT_INDEX + 1, v + R3FMU_INPUT_SLOT0 + R3PC_INPUT_DT_INDEX,
           sizeof(double) * (R3FMU_INPUT_COUNT - R3PC_INPUT_DT_INDEX));
    rc = r3fmu_pc_held(&m->mem, u, v + R3FMU_OUTPUT_SLOT0);
    if (rc < 0) rc = r3pc_step_flat(&m->mem, u, v + R3FMU_OUTPUT_SLOT0);
    if (rc < 0) {
        snprintf(msg, n, "r3pc_step failed with code %d (outputs held)", rc);
        return R3FMU_ERROR;
    }
    return R3FMU_OK;
}
