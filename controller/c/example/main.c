/*
 * Example: a 5 ms control loop on the Robot III posture controller, linking only libr3pc (and libm).
 * It feeds a fixed standing input (nominal joint angles, all legs in stance, zero pose command) and
 * prints status, the load shares n and the first leg's torques every 40 steps (0.2 s).
 * Usage: r3pc_example [n_steps]   (default 400 = 2 s of controller time). Exit code 0 on success.
 */
#include <stdio.h>
#include <stdlib.h>

#include "posture_controller.h"

#define EXAMPLE_PERIOD 0.005 /* s: host loop period (here equal to the controller sample period) */

static r3pc_memory controller; /* static allocation: no malloc anywhere */

int main(int argc, char **argv) {
    r3pc_params params;
    r3pc_input in;
    r3pc_output out;
    long k, n_steps = 400;
    int i, rc, status = 0;
    if (argc > 1) n_steps = strtol(argv[1], NULL, 10);
    if (n_steps <= 0) {
        fprintf(stderr, "r3pc_example: n_steps must be a positive integer, got %s\n", argv[1]);
        return 2;
    }
    r3pc_params_default(&params);
    params.sample_period = EXAMPLE_PERIOD;
    rc = r3pc_init(&controller, &params);
    if (rc != 0) {
        fprintf(stderr, "r3pc_example: r3pc_init failed with %d\n", rc);
        return 1;
    }
    r3pc_input_standing(&in);
    in.dt = EXAMPLE_PERIOD;
    printf("r3pc_example: %ld steps of %.0f ms, standing input\n", n_steps, 1e3 * EXAMPLE_PERIOD);
    for (k = 0; k < n_steps; ++k) {
        /* a real target would wait for its 5 ms timer tick and read the sensors into `in` here */
        status = r3pc_step(&controller, &in, &out);
        if (status < 0) {
            fprintf(stderr, "r3pc_example: r3pc_step failed with %d at step %ld\n", status, k);
            return 1;
        }
        if (k % 40 == 0 || k == n_steps - 1) {
            printf("t=%6.3f s status=0x%04x n=[", (double)(k + 1) * EXAMPLE_PERIOD, (unsigned)status);
            for (i = 0; i < R3PC_N_LEGS; ++i) printf("%s%.4f", i ? " " : "", out.n[i]);
            printf("] Fz=%.2f N tau_LF=[", out.F[2]);
            for (i = 0; i < 5; ++i) printf("%s%.3f", i ? " " : "", out.tau_cmd[i]);
            printf("] N.m\n");
        }
    }
    printf("r3pc_example: done, last status 0x%04x\n", (unsigned)status);
    return 0;
}
