/*
 * Minimal Cortex-M4F program linking the controller library (size measurement only, never run here):
 * one static instance, default parameters, standing input, an endless 5 ms loop body.
 */
#include "posture_controller.h"

static r3pc_memory r3pc_m4_controller;
volatile double r3pc_m4_sink;

int main(void) {
    r3pc_params params;
    r3pc_input in;
    r3pc_output out;
    r3pc_params_default(&params);
    if (r3pc_init(&r3pc_m4_controller, &params) != 0) return 1;
    r3pc_input_standing(&in);
    in.dt = params.sample_period;
    for (;;) {
        int status = r3pc_step(&r3pc_m4_controller, &in, &out);
        r3pc_m4_sink = out.duty[0] + (double)status;
    }
}
