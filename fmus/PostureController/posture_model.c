/*
 * posture_model.c: the PostureController FMU's model hooks around the controller C API (r3pc_).
 * The FMU's inputs, parameters and outputs are contiguous blocks of v[] in the order of
 * controller/interface.py (INPUTS without dt, PARAMS, OUTPUTS), i.e. the r3pc flat vectors.
 */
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

r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n) {
    double u[R3PC_N_INPUT];
    int rc;
    (void)t;
    /* the FMU's inputs are the controller's without dt: those before dt, dt, those after it */
    memcpy(u, v + R3FMU_INPUT_SLOT0, sizeof(double) * R3PC_INPUT_DT_INDEX);
    u[R3PC_INPUT_DT_INDEX] = h; /* dt: the controller's sample clock advances by the communication step */
    memcpy(u + R3PC_INPUT_DT_INDEX + 1, v + R3FMU_INPUT_SLOT0 + R3PC_INPUT_DT_INDEX,
           sizeof(double) * (R3FMU_INPUT_COUNT - R3PC_INPUT_DT_INDEX));
    rc = r3pc_step_flat(&m->mem, u, v + R3FMU_OUTPUT_SLOT0);
    if (rc < 0) {
        snprintf(msg, n, "r3pc_step failed with code %d (outputs held)", rc);
        return R3FMU_ERROR;
    }
    return R3FMU_OK;
}
