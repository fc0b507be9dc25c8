/* r3fmu_model.h (WrenchSchedule): the model part of the FMU instance and its hooks (see r3fmu_glue.h). */
#ifndef R3FMU_MODEL_H
#define R3FMU_MODEL_H

#include <stddef.h>

/* Plain data: copied whole by get/setFMUstate. The table itself is in v[] (fixed parameters). */
typedef struct r3fmu_model {
    int n_rows; /* rows in use, checked at initialisation */
} r3fmu_model;

/* Parameters are in v[], t0 is the start time: check the table and write the row holding at t0 into v[]. */
r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n);
/* Never called: all parameters are fixed. */
r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n);
/* Write the row holding at t + h (the communication point the step ends at) into v[]. */
r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n);

#endif
