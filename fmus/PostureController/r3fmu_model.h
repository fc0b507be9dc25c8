/* r3fmu_model.h (PostureController): the model part of the FMU instance (the hooks are declared in r3fmu_glue.h). */
#ifndef R3FMU_MODEL_H
#define R3FMU_MODEL_H

#include <stddef.h>

#include "posture_controller.h"

/* Plain data (r3pc_memory has no internal pointers): copied whole by get/setFMUstate. */
typedef struct r3fmu_model {
    r3pc_memory mem;
} r3fmu_model;

#endif
