/* r3fmu_model.h (PneumaticActuators): the model part of the FMU instance and its hooks (see r3fmu_glue.h). */
#ifndef R3FMU_MODEL_H
#define R3FMU_MODEL_H

#include <stddef.h>

#include "pneumatic_actuators.h"

/* Plain data (r3pn_state has no pointers): copied whole by get/setFMUstate. */
typedef struct r3fmu_model {
    r3pn_state s;
} r3fmu_model;

/* Parameters are in v[], t0 is the start time: initialise the chambers and compute the outputs for the start inputs. */
r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n);
/* Never called: all parameters are fixed. */
r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n);
/* One r3pn_step of length h with the inputs in v[]; outputs written into v[]. */
r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n);

#endif
