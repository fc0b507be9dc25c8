/* r3fmu_model.h (WrenchSchedule): the model part of the FMU instance (the hooks are declared in r3fmu_glue.h). */
#ifndef R3FMU_MODEL_H
#define R3FMU_MODEL_H

#include <stddef.h>

/* Plain data: copied whole by get/setFMUstate. The table itself is in v[] (fixed parameters). */
typedef struct r3fmu_model {
    int n_rows; /* rows in use, checked at initialisation */
} r3fmu_model;

#endif
