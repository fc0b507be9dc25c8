/* r3fmu_model.h (PostureController): the model part of the FMU instance and its hooks (see r3fmu_glue.h). */
#ifndef R3FMU_MODEL_H
#define R3FMU_MODEL_H

#include <stddef.h>

#include "posture_controller.h"

/* Plain data (r3pc_memory has no internal pointers): copied whole by get/setFMUstate. */
typedef struct r3fmu_model {
    r3pc_memory mem;
} r3fmu_model;

/* Parameters and inputs are in v[] (start values or set by the importer), t0 is the start time: initialise the controller. */
r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n);
/* A tunable parameter was set in Step Mode: hand all parameters to the controller (memory kept). */
r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n);
/* One controller call with dt = h; outputs written into v[]. */
r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n);

#endif
