/*
 * r3fmu_harness.c: a plain C importer for the robot3 FMUs (memcheck harness, the C-level benchmark, and the
 * Windows run of the win64 DLLs under wine). C99; builds with gcc on Linux (dlopen) and with
 * x86_64-w64-mingw32-gcc for Windows (LoadLibrary).
 *
 *   r3fmu_harness LIB FMI_VERSION TOKEN N_STEPS IN_VR0 N_IN OUT_VR0 N_OUT [H [INPUTS OUTPUTS]]
 *
 * Loads LIB (the FMU binary), instantiates it with TOKEN, initialises, and runs N_STEPS doSteps of H
 * (default 1e-3 s): each step sets the N_IN Real inputs from value reference IN_VR0 on, calls doStep and
 * reads the N_OUT Real outputs from OUT_VR0 on. The inputs are their start values minus a small
 * deterministic wiggle in [0, 1e-3] (starts lie at or below their max), or, with INPUTS (a binary file of
 * N_STEPS x N_IN little-endian doubles), row k at step k; then every step's outputs are written to OUTPUTS
 * (N_STEPS x N_OUT doubles), so results compare bit for bit across platforms without any decimal
 * conversion by the C library. Every 100 steps it snapshots, serialises, deserialises and
 * restores the FMU state. It also checks that instantiating with a wrong token fails cleanly, then
 * terminates, frees and unloads.
 * Prints the mean wall time of doStep alone and of the whole loop iteration (us) and the last output
 * checksum. Exit 0 on success.
 */
#ifndef _WIN32
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE h_lib;
static h_lib h_open(const char *path) { return LoadLibraryA(path); }
static void *h_symbol(h_lib lib, const char *name) { return (void *)(size_t)GetProcAddress(lib, name); }
static void h_close(h_lib lib) { FreeLibrary(lib); }
static const char *h_open_error(void) { return "LoadLibraryA failed"; }
static double h_now(void) {
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
#else
#include <dlfcn.h>
typedef void *h_lib;
static h_lib h_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *h_symbol(h_lib lib, const char *name) { return dlsym(lib, name); }
static void h_close(h_lib lib) { dlclose(lib); }
static const char *h_open_error(void) { return dlerror(); }
static double h_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#endif

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#define H_MAX_VARS 512

static int h_errors_logged;

static void h_logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                      fmi2String message, ...) {
    char buf[2048];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    if (status >= fmi2Error) h_errors_logged++;
    if (getenv("R3FMU_HARNESS_VERBOSE")) fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category, buf);
}

static void h_logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    if (status >= fmi3Error) h_errors_logged++;
    if (getenv("R3FMU_HARNESS_VERBOSE")) fprintf(stderr, "[%d %s] %s\n", (int)status, category, message);
}

/* Inputs of every step: from the INPUTS file, else NULL for the start-value wiggle; outputs to OUTPUTS. */
typedef struct {
    const double *rows; /* n_steps x n_in, or NULL */
    FILE *out;          /* every step's outputs, or NULL */
} h_plan;

/* The wiggle moves an input away from its start value into its range: down, or up from a start of 0 (the
 * lower bound of the switch-like inputs such as walk and gait). */
static void h_inputs(const h_plan *plan, long k, unsigned nin, const double *start, double *u) {
    unsigned i;
    double d;
    for (i = 0; i < nin; i++) {
        d = 5e-4 * (1.0 + sin(0.01 * (double)k + (double)i));
        u[i] = plan->rows ? plan->rows[(size_t)k * nin + i] : (start[i] == 0.0 ? start[i] + d : start[i] - d);
    }
}

static void h_dump(const h_plan *plan, unsigned nout, const double *y) {
    if (plan->out) fwrite(y, sizeof *y, nout, plan->out);
}

#define H_SYM(var, type, name)                                                                              \
    type var = (type)(size_t)h_symbol(lib, name);                                                              \
    if (!var) {                                                                                             \
        fprintf(stderr, "missing symbol %s\n", name);                                                       \
        return 2;                                                                                           \
    }

#define H_CHECK(call)                                                                                       \
    do {                                                                                                    \
        int h_st = (int)(call);                                                                             \
        if (h_st > 1) {                                                                                     \
            fprintf(stderr, "%s failed with status %d\n", #call, h_st);                                    \
            return 3;                                                                                       \
        }                                                                                                   \
    } while (0)

static int run2(h_lib lib, const char *token, long n, unsigned in0, unsigned nin, unsigned out0, unsigned nout,
                double h, const h_plan *plan) {
    fmi2CallbackFunctions cb = {h_logger2, calloc, free, NULL, NULL};
    fmi2Component c, bad;
    fmi2ValueReference vin[H_MAX_VARS], vout[H_MAX_VARS];
    fmi2Real start[H_MAX_VARS], u[H_MAX_VARS], y[H_MAX_VARS];
    fmi2FMUstate s = NULL, s2 = NULL;
    fmi2Byte *ser;
    size_t sz;
    double t = 0.0, t0, t1, t_step = 0.0, sum = 0.0;
    long k;
    unsigned i;
    H_SYM(inst, fmi2InstantiateTYPE *, "fmi2Instantiate")
    H_SYM(freei, fmi2FreeInstanceTYPE *, "fmi2FreeInstance")
    H_SYM(setup, fmi2SetupExperimentTYPE *, "fmi2SetupExperiment")
    H_SYM(enter, fmi2EnterInitializationModeTYPE *, "fmi2EnterInitializationMode")
    H_SYM(exiti, fmi2ExitInitializationModeTYPE *, "fmi2ExitInitializationMode")
    H_SYM(getr, fmi2GetRealTYPE *, "fmi2GetReal")
    H_SYM(setr, fmi2SetRealTYPE *, "fmi2SetReal")
    H_SYM(dostep, fmi2DoStepTYPE *, "fmi2DoStep")
    H_SYM(term, fmi2TerminateTYPE *, "fmi2Terminate")
    H_SYM(gets, fmi2GetFMUstateTYPE *, "fmi2GetFMUstate")
    H_SYM(sets, fmi2SetFMUstateTYPE *, "fmi2SetFMUstate")
    H_SYM(frees, fmi2FreeFMUstateTYPE *, "fmi2FreeFMUstate")
    H_SYM(sersize, fmi2SerializedFMUstateSizeTYPE *, "fmi2SerializedFMUstateSize")
    H_SYM(ser_f, fmi2SerializeFMUstateTYPE *, "fmi2SerializeFMUstate")
    H_SYM(deser, fmi2DeSerializeFMUstateTYPE *, "fmi2DeSerializeFMUstate")
    bad = inst("bad", fmi2CoSimulation, "{not-the-guid}", "", &cb, fmi2False, fmi2False);
    if (bad != NULL || h_errors_logged != 1) {
        fprintf(stderr, "wrong GUID was accepted or not logged\n");
        return 4;
    }
    c = inst("harness", fmi2CoSimulation, token, "", &cb, fmi2False, fmi2False);
    if (!c) return 5;
    for (i = 0; i < nin; i++) vin[i] = in0 + i;
    for (i = 0; i < nout; i++) vout[i] = out0 + i;
    H_CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    H_CHECK(enter(c));
    H_CHECK(getr(c, vin, nin, start));
    H_CHECK(exiti(c));
    t0 = h_now();
    for (k = 0; k < n; k++) {
        h_inputs(plan, k, nin, start, u);
        H_CHECK(setr(c, vin, nin, u));
        t1 = h_now();
        H_CHECK(dostep(c, t, h, fmi2True));
        t_step += h_now() - t1;
        t += h;
        H_CHECK(getr(c, vout, nout, y));
        h_dump(plan, nout, y);
        if (k % 100 == 50) {
            H_CHECK(gets(c, &s));
            H_CHECK(sersize(c, s, &sz));
            ser = (fmi2Byte *)malloc(sz);
            H_CHECK(ser_f(c, s, ser, sz));
            H_CHECK(deser(c, ser, sz, &s2));
            H_CHECK(sets(c, s2));
            free(ser);
            H_CHECK(frees(c, &s));
            H_CHECK(frees(c, &s2));
        }
    }
    t0 = h_now() - t0;
    for (i = 0; i < nout; i++) sum += y[i];
    H_CHECK(term(c));
    freei(c);
    printf("us_per_step %.4f us_per_loop %.4f checksum %.17g\n", 1e6 * t_step / (double)(n > 0 ? n : 1),
           1e6 * t0 / (double)(n > 0 ? n : 1), sum);
    return 0;
}

static int run3(h_lib lib, const char *token, long n, unsigned in0, unsigned nin, unsigned out0, unsigned nout,
                double h, const h_plan *plan) {
    fmi3Instance c, bad;
    fmi3ValueReference vin[H_MAX_VARS], vout[H_MAX_VARS];
    fmi3Float64 start[H_MAX_VARS], u[H_MAX_VARS], y[H_MAX_VARS];
    fmi3FMUState s = NULL, s2 = NULL;
    fmi3Byte *ser;
    fmi3Boolean ev, ts, er;
    fmi3Float64 last;
    size_t sz;
    double t = 0.0, t0, t1, t_step = 0.0, sum = 0.0;
    long k;
    unsigned i;
    H_SYM(inst, fmi3InstantiateCoSimulationTYPE *, "fmi3InstantiateCoSimulation")
    H_SYM(freei, fmi3FreeInstanceTYPE *, "fmi3FreeInstance")
    H_SYM(enter, fmi3EnterInitializationModeTYPE *, "fmi3EnterInitializationMode")
    H_SYM(exiti, fmi3ExitInitializationModeTYPE *, "fmi3ExitInitializationMode")
    H_SYM(getr, fmi3GetFloat64TYPE *, "fmi3GetFloat64")
    H_SYM(setr, fmi3SetFloat64TYPE *, "fmi3SetFloat64")
    H_SYM(dostep, fmi3DoStepTYPE *, "fmi3DoStep")
    H_SYM(term, fmi3TerminateTYPE *, "fmi3Terminate")
    H_SYM(gets, fmi3GetFMUStateTYPE *, "fmi3GetFMUState")
    H_SYM(sets, fmi3SetFMUStateTYPE *, "fmi3SetFMUState")
    H_SYM(frees, fmi3FreeFMUStateTYPE *, "fmi3FreeFMUState")
    H_SYM(sersize, fmi3SerializedFMUStateSizeTYPE *, "fmi3SerializedFMUStateSize")
    H_SYM(ser_f, fmi3SerializeFMUStateTYPE *, "fmi3SerializeFMUState")
    H_SYM(deser, fmi3DeserializeFMUStateTYPE *, "fmi3DeserializeFMUState")
    bad = inst("bad", "{not-the-token}", "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, h_logger3,
               NULL);
    if (bad != NULL || h_errors_logged != 1) {
        fprintf(stderr, "wrong instantiationToken was accepted or not logged\n");
        return 4;
    }
    c = inst("harness", token, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, h_logger3, NULL);
    if (!c) return 5;
    for (i = 0; i < nin; i++) vin[i] = in0 + i;
    for (i = 0; i < nout; i++) vout[i] = out0 + i;
    H_CHECK(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    H_CHECK(getr(c, vin, nin, start, nin));
    H_CHECK(exiti(c));
    t0 = h_now();
    for (k = 0; k < n; k++) {
        h_inputs(plan, k, nin, start, u);
        H_CHECK(setr(c, vin, nin, u, nin));
        t1 = h_now();
        H_CHECK(dostep(c, t, h, fmi3True, &ev, &ts, &er, &last));
        t_step += h_now() - t1;
        t += h;
        H_CHECK(getr(c, vout, nout, y, nout));
        h_dump(plan, nout, y);
        if (k % 100 == 50) {
            H_CHECK(gets(c, &s));
            H_CHECK(sersize(c, s, &sz));
            ser = (fmi3Byte *)malloc(sz);
            H_CHECK(ser_f(c, s, ser, sz));
            H_CHECK(deser(c, ser, sz, &s2));
            H_CHECK(sets(c, s2));
            free(ser);
            H_CHECK(frees(c, &s));
            H_CHECK(frees(c, &s2));
        }
    }
    t0 = h_now() - t0;
    for (i = 0; i < nout; i++) sum += y[i];
    H_CHECK(term(c));
    freei(c);
    printf("us_per_step %.4f us_per_loop %.4f checksum %.17g\n", 1e6 * t_step / (double)(n > 0 ? n : 1),
           1e6 * t0 / (double)(n > 0 ? n : 1), sum);
    return 0;
}

static double *h_read_inputs(const char *path, long n, unsigned nin) {
    FILE *f = fopen(path, "rb");
    double *rows;
    size_t total = (size_t)n * nin, got;
    if (!f) {
        fprintf(stderr, "cannot open inputs file %s\n", path);
        return NULL;
    }
    rows = (double *)malloc(total * sizeof *rows + 1);
    got = rows ? fread(rows, sizeof *rows, total, f) : 0;
    fclose(f);
    if (got != total) {
        fprintf(stderr, "inputs file %s: %lu doubles, expected N_STEPS x N_IN = %lu\n", path, (unsigned long)got,
                (unsigned long)total);
        free(rows);
        return NULL;
    }
    return rows;
}

int main(int argc, char **argv) {
    h_lib lib;
    int rc, version;
    unsigned in0, nin, out0, nout;
    long n;
    double h = 1e-3;
    double *rows = NULL;
    h_plan plan = {NULL, NULL};
    if (argc < 9 || argc == 11) {
        fprintf(stderr, "usage: %s LIB FMI_VERSION TOKEN N_STEPS IN_VR0 N_IN OUT_VR0 N_OUT [H [INPUTS OUTPUTS]]\n",
                argv[0]);
        return 1;
    }
    version = atoi(argv[2]);
    n = atol(argv[4]);
    in0 = (unsigned)atol(argv[5]);
    nin = (unsigned)atol(argv[6]);
    out0 = (unsigned)atol(argv[7]);
    nout = (unsigned)atol(argv[8]);
    if (argc > 9) h = atof(argv[9]);
    if (nin > H_MAX_VARS || nout > H_MAX_VARS || n < 0) return 1;
    if (argc > 11) {
        rows = h_read_inputs(argv[10], n, nin);
        if (!rows) return 1;
        plan.rows = rows;
        plan.out = fopen(argv[11], "wb");
        if (!plan.out) {
            fprintf(stderr, "cannot write outputs file %s\n", argv[11]);
            free(rows);
            return 1;
        }
    }
    lib = h_open(argv[1]);
    if (!lib) {
        fprintf(stderr, "loading %s: %s\n", argv[1], h_open_error());
        rc = 2;
    } else {
        rc = version == 2 ? run2(lib, argv[3], n, in0, nin, out0, nout, h, &plan)
                          : run3(lib, argv[3], n, in0, nin, out0, nout, h, &plan);
        h_close(lib);
    }
    if (plan.out && fclose(plan.out) != 0 && rc == 0) rc = 6;
    free(rows);
    return rc;
}
