/*
 * Test and benchmark harness for the controller library (host only; not part of the library).
 *
 *   r3pc_harness run  IN.bin OUT.bin     step one instance through every input row, write the outputs
 *   r3pc_harness time IN.bin NS.bin      as run, timing each r3pc_step_flat with CLOCK_MONOTONIC (ns)
 *   r3pc_harness callgrind IN.bin K      as run; under callgrind (--collect-atstart=no
 *                                        --toggle-collect=r3pc_step_flat) dump the stats after each of
 *                                        the first K steps (one step per dump), the rest in the final dump
 *
 * IN.bin holds rows of R3PC_N_INPUT doubles (interface.INPUTS order), OUT.bin gets rows of R3PC_N_OUTPUT
 * doubles, NS.bin one double per row. Parameters are the defaults. Exit code 0 on success; in the time and
 * callgrind modes a step returning R3PC_ERR_EVAL is counted (reported on stderr) instead of fatal.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "posture_controller.h"

#ifdef R3PC_HAVE_CALLGRIND
#include <valgrind/callgrind.h>
#else
#define CALLGRIND_DUMP_STATS
#endif

static double *harness_read(const char *path, long *n_rows) {
    FILE *fh = fopen(path, "rb");
    long bytes;
    double *buf;
    if (!fh) return NULL;
    fseek(fh, 0, SEEK_END);
    bytes = ftell(fh);
    fseek(fh, 0, SEEK_SET);
    *n_rows = bytes / (long)(sizeof(double) * R3PC_N_INPUT);
    buf = (double *)malloc((size_t)(*n_rows > 0 ? *n_rows : 1) * sizeof(double) * R3PC_N_INPUT);
    if (buf && fread(buf, sizeof(double) * R3PC_N_INPUT, (size_t)*n_rows, fh) != (size_t)*n_rows) {
        free(buf);
        buf = NULL;
    }
    fclose(fh);
    return buf;
}

static double harness_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e9 * (double)t.tv_sec + (double)t.tv_nsec;
}

int main(int argc, char **argv) {
    static r3pc_memory mem;
    r3pc_params params;
    double *u, *out, y[R3PC_N_OUTPUT];
    long n, k, k_dump = 0, n_eval_failed = 0;
    int rc, mode_time, mode_cg, mode_run;
    FILE *fo = NULL;
    if (argc != 4) {
        fprintf(stderr, "usage: %s run|time|callgrind IN.bin OUT.bin|K\n", argv[0]);
        return 2;
    }
    mode_time = strcmp(argv[1], "time") == 0;
    mode_cg = strcmp(argv[1], "callgrind") == 0;
    mode_run = strcmp(argv[1], "run") == 0;
    if (!mode_time && !mode_cg && !mode_run) {
        fprintf(stderr, "r3pc_harness: unknown mode %s\n", argv[1]);
        return 2;
    }
    u = harness_read(argv[2], &n);
    if (!u) {
        fprintf(stderr, "r3pc_harness: cannot read %s\n", argv[2]);
        return 2;
    }
    out = (double *)malloc((size_t)(n > 0 ? n : 1) * sizeof(double) * (mode_time ? 1 : R3PC_N_OUTPUT));
    if (!out) return 2;
    if (mode_cg) k_dump = strtol(argv[3], NULL, 10);
    r3pc_params_default(&params);
    rc = r3pc_init(&mem, &params);
    if (rc != 0) {
        fprintf(stderr, "r3pc_harness: r3pc_init returned %d\n", rc);
        return 1;
    }
    if (mode_time) { /* warm caches and branch predictors on the first rows, then restart */
        for (k = 0; k < n && k < 1000; ++k) r3pc_step_flat(&mem, u + k * R3PC_N_INPUT, y);
        r3pc_init(&mem, &params);
    }
    for (k = 0; k < n; ++k) {
        if (mode_time) {
            double t0 = harness_ns();
            rc = r3pc_step_flat(&mem, u + k * R3PC_N_INPUT, y);
            out[k] = harness_ns() - t0;
        } else {
            rc = r3pc_step_flat(&mem, u + k * R3PC_N_INPUT, out + k * R3PC_N_OUTPUT);
            if (mode_cg && k < k_dump) CALLGRIND_DUMP_STATS;
        }
        if (rc == R3PC_ERR_EVAL && !mode_run) {
            ++n_eval_failed; /* e.g. a qrqp-generated QP that did not converge: counted, not fatal */
        } else if (rc < 0) {
            fprintf(stderr, "r3pc_harness: r3pc_step_flat returned %d at row %ld\n", rc, k);
            return 1;
        }
    }
    if (n_eval_failed) fprintf(stderr, "r3pc_harness: %ld of %ld steps returned R3PC_ERR_EVAL\n", n_eval_failed, n);
    if (!mode_cg) {
        fo = fopen(argv[3], "wb");
        if (!fo || fwrite(out, sizeof(double) * (mode_time ? 1 : R3PC_N_OUTPUT), (size_t)n, fo) != (size_t)n) {
            fprintf(stderr, "r3pc_harness: cannot write %s\n", argv[3]);
            return 2;
        }
        fclose(fo);
    }
    free(u);
    free(out);
    return 0;
}
