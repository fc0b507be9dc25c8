/*
 * pneumatic_model.c: the PneumaticActuators FMU's model hooks around the pneumatics C API (r3pn_).
 */
#include <stdio.h>
#include <string.h>

#include "r3fmu_glue.h"

typedef char r3fmu_pn_duty_size[(R3FMU_SIZE_duty == R3PN_N_JOINTS) ? 1 : -1];

/* The FMU's variables and the C API's fields have the same names (both come from the pneumatics interface
 * table): the copies are the table's X-macro lists of r3pn_interface.h. */
#define R3FMU_PN_SET_DOUBLE(f) p->f = v[R3FMU_SLOT_##f];
#define R3FMU_PN_SET_INT(f) p->f = (int)v[R3FMU_SLOT_##f];
#define R3FMU_PN_GET_INPUT(f) memcpy(in->f, v + R3FMU_SLOT_##f, sizeof in->f);
#define R3FMU_PN_PUT_OUTPUT(f) memcpy(v + R3FMU_SLOT_##f, out->f, sizeof out->f);

static void r3fmu_pn_params(const double *v, r3pn_params *p) {
    memset(p, 0, sizeof *p); /* defined padding: r3pn_init copies p into the state, whose bytes are checksummed */
    r3pn_params_default(p);
    R3PN_PARAMS_DOUBLE(R3FMU_PN_SET_DOUBLE)
    R3PN_PARAMS_INT(R3FMU_PN_SET_INT)
}

static void r3fmu_pn_input(const double *v, r3pn_input *in) {
    R3PN_INPUTS(R3FMU_PN_GET_INPUT)
}

static void r3fmu_pn_output(const r3pn_output *out, double *v) {
    R3PN_OUTPUTS(R3FMU_PN_PUT_OUTPUT)
    v[R3FMU_SLOT_flags] = (double)out->flags;
}

r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n) {
    r3pn_params p;
    r3pn_input in;
    r3pn_output out;
    int rc;
    (void)t0; /* the model has no time-dependent start */
    r3fmu_pn_params(v, &p);
    if (r3pn_param_error(&p, msg, (unsigned long)n) != R3PN_OK) return R3FMU_ERROR;
    rc = r3pn_init(&m->s, &p);
    if (rc != R3PN_OK) {
        snprintf(msg, n, "r3pn_init failed with code %d", rc);
        return R3FMU_ERROR;
    }
    r3fmu_pn_input(v, &in);
    rc = r3pn_outputs(&m->s, &in, &out);
    if (rc != R3PN_OK) {
        snprintf(msg, n, "r3pn_outputs failed with code %d", rc);
        return R3FMU_ERROR;
    }
    r3fmu_pn_output(&out, v);
    return R3FMU_OK;
}

r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n) {
    (void)m;
    (void)v;
    snprintf(msg, n, "all PneumaticActuators parameters are fixed");
    return R3FMU_ERROR;
}

r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n) {
    r3pn_input in;
    r3pn_output out;
    int rc;
    (void)t;
    r3fmu_pn_input(v, &in);
    rc = r3pn_step(&m->s, &in, h, &out);
    if (rc != R3PN_OK) {
        snprintf(msg, n, "r3pn_step failed with code %d (state unchanged)", rc);
        return R3FMU_ERROR;
    }
    r3fmu_pn_output(&out, v);
    if (out.flags & R3PN_FLAG_STATE_RESET) {
        snprintf(msg, n, "r3pn_step produced a non-finite state and rolled it back (flags %u)", out.flags);
        return R3FMU_WARNING;
    }
    return R3FMU_OK;
}
