/*
 * r3fmu_harness.c: a plain C importer for the robot3 FMUs (memcheck harness, and the C-level benchmark).
 *
 *   r3fmu_harness LIB FMI_VERSION TOKEN N_STEPS IN_VR0 N_IN OUT_VR0 N_OUT [H]
 *
 * Loads LIB (the FMU binary) with dlopen, instantiates it with TOKEN, initialises, and runs N_STEPS
 * doSteps of H (default 1e-3 s): each step sets the N_IN Real inputs from value reference IN_VR0 on to
 * their start values minus a small deterministic wiggle in [0, 1e-3] (starts lie at or below their max),
 * calls doStep and reads the N_OUT Real outputs from OUT_VR0 on. Every 100 steps it snapshots,
 * serialises, deserialises and restores the FMU state. It also checks that instantiating with a wrong
 * token fails cleanly, then terminates, frees and dlcloses.
 * Prints the mean wall time of doStep alone and of the whole loop iteration (us) and the last output
 * checksum. Exit 0 on success.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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

static double h_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#define H_SYM(var, type, name)                                                                              \
    type var = (type)(size_t)dlsym(lib, name);                                                              \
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

static int run2(void *lib, const char *token, long n, unsigned in0, unsigned nin, unsigned out0, unsigned nout,
                double h) {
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
        for (i = 0; i < nin; i++) u[i] = start[i] - 5e-4 * (1.0 + sin(0.01 * (double)k + (double)i));
        H_CHECK(setr(c, vin, nin, u));
        t1 = h_now();
        H_CHECK(dostep(c, t, h, fmi2True));
        t_step += h_now() - t1;
        t += h;
        H_CHECK(getr(c, vout, nout, y));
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

static int run3(void *lib, const char *token, long n, unsigned in0, unsigned nin, unsigned out0, unsigned nout,
                double h) {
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
        for (i = 0; i < nin; i++) u[i] = start[i] - 5e-4 * (1.0 + sin(0.01 * (double)k + (double)i));
        H_CHECK(setr(c, vin, nin, u, nin));
        t1 = h_now();
        H_CHECK(dostep(c, t, h, fmi3True, &ev, &ts, &er, &last));
        t_step += h_now() - t1;
        t += h;
        H_CHECK(getr(c, vout, nout, y, nout));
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

int main(int argc, char **argv) {
    void *lib;
    int rc, version;
    unsigned in0, nin, out0, nout;
    long n;
    double h = 1e-3;
    if (argc < 9) {
        fprintf(stderr, "usage: %s LIB FMI_VERSION TOKEN N_STEPS IN_VR0 N_IN OUT_VR0 N_OUT [H]\n", argv[0]);
        return 1;
    }
    version = atoi(argv[2]);
    n = atol(argv[4]);
    in0 = (unsigned)atol(argv[5]);
    nin = (unsigned)atol(argv[6]);
    out0 = (unsigned)atol(argv[7]);
    nout = (unsigned)atol(argv[8]);
    if (argc > 9) h = atof(argv[9]);
    if (nin > H_MAX_VARS || nout > H_MAX_VARS) return 1;
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    rc = version == 2 ? run2(lib, argv[3], n, in0, nin, out0, nout, h) : run3(lib, argv[3], n, in0, nin, out0, nout, h);
    dlclose(lib);
    return rc;
}
