/* r3fmu_model.h (PneumaticActuators): the model part of the FMU instance (the hooks are declared in r3fmu_glue.h). */
#ifndef R3FMU_MODEL_H
#define R3FMU_MODEL_H

#include <stddef.h>

#include "pneumatic_actuators.h"

/* Plain data (r3pn_state has no pointers): copied whole by get/setFMUstate. */
typedef struct r3fmu_model {
    r3pn_state s;
} r3fmu_model;

#endif
