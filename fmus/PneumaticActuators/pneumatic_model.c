/*
 * pneumatic_model.c: the PneumaticActuators FMU's model hooks around the pneumatics C API (r3pn_).
 */
#include <stdio.h>
#include <string.h>

#include "r3fmu_glue.h"

typedef char r3fmu_pn_duty_size[(R3FMU_SIZE_duty == R3PN_N_JOINTS) ? 1 : -1];

static void r3fmu_pn_params(const double *v, r3pn_params *p) {
    r3pn_params_default(p);
    p->supply_pressure = v[R3FMU_SLOT_supply_pressure];
    p->atmosphere = v[R3FMU_SLOT_atmosphere];
    p->temperature = v[R3FMU_SLOT_temperature];
    p->heat_capacity_ratio = v[R3FMU_SLOT_heat_capacity_ratio];
    p->sonic_conductance = v[R3FMU_SLOT_sonic_conductance];
    p->valve_delay_open = v[R3FMU_SLOT_valve_delay_open];
    p->valve_delay_close = v[R3FMU_SLOT_valve_delay_close];
    p->pwm_frequency = v[R3FMU_SLOT_pwm_frequency];
    p->dead_volume = v[R3FMU_SLOT_dead_volume];
    p->substep = v[R3FMU_SLOT_substep];
    p->drive_mode = (int)v[R3FMU_SLOT_drive_mode];
}

static void r3fmu_pn_input(const double *v, r3pn_input *in) {
    memcpy(in->duty, v + R3FMU_SLOT_duty, sizeof in->duty);
    memcpy(in->q, v + R3FMU_SLOT_q, sizeof in->q);
    memcpy(in->qd, v + R3FMU_SLOT_qd, sizeof in->qd);
}

static void r3fmu_pn_output(const r3pn_output *out, double *v) {
    memcpy(v + R3FMU_SLOT_tau, out->tau, sizeof out->tau);
    memcpy(v + R3FMU_SLOT_p_a, out->p_a, sizeof out->p_a);
    memcpy(v + R3FMU_SLOT_p_b, out->p_b, sizeof out->p_b);
    memcpy(v + R3FMU_SLOT_force, out->force, sizeof out->force);
    memcpy(v + R3FMU_SLOT_x, out->x, sizeof out->x);
    v[R3FMU_SLOT_flags] = (double)out->flags;
}

r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, char *msg, size_t n) {
    r3pn_params p;
    r3pn_input in;
    r3pn_output out;
    int rc;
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
