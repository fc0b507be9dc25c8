/*
 * r3fmu_glue.h: the FMI-version-independent core shared by every robot3 FMU (FMI 2.0 and 3.0
 * Co-Simulation). Written once; each FMU supplies
 *   r3fmu_vars.h / r3fmu_vars.c  (generated from its variable table: value slots, variable table, token)
 *   r3fmu_model.h / model C file (struct r3fmu_model and the three hooks below)
 * and r3fmu_fmi2.c or r3fmu_fmi3.c maps the standard's functions onto this core.
 *
 * Design: every scalar variable lives in the instance's value array v[] (Integers stored exactly as
 * doubles), indexed by slot = value reference - 1 (value reference 0 is time). The FMU state that
 * get/setFMUstate and serialisation copy is the plain-data struct r3fmu_data (time, mode, v[], the
 * model's memory: no pointers inside), so a state snapshot is a memcpy. No global mutable state: the
 * only file-scope objects are const tables.
 */
#ifndef R3FMU_GLUE_H
#define R3FMU_GLUE_H

#include <stddef.h>
#include <stdint.h>

#include "r3fmu_vars.h"

/* Same numbering as fmi2Status / fmi3Status. */
typedef enum { R3FMU_OK = 0, R3FMU_WARNING = 1, R3FMU_DISCARD = 2, R3FMU_ERROR = 3, R3FMU_FATAL = 4 } r3fmu_status;

#include "r3fmu_model.h" /* the model's struct r3fmu_model (plain data) */

/* The three hooks every model implements (declared once here, defined in the model's C file). msg[n]
 * receives a message for the logger when a hook does not return R3FMU_OK.
 * init: parameters and start inputs are in v[], t0 is the start time: initialise the model and write the
 *       outputs of the start into v[] (exitInitializationMode).
 * params_changed: a tunable parameter was set in Step Mode: hand the parameters in v[] to the model.
 * step: one communication step from t to t + h with the inputs in v[]; outputs written into v[]. */
r3fmu_status r3fmu_model_init(r3fmu_model *m, double *v, double t0, char *msg, size_t n);
r3fmu_status r3fmu_model_params_changed(r3fmu_model *m, const double *v, char *msg, size_t n);
r3fmu_status r3fmu_model_step(r3fmu_model *m, double *v, double t, double h, char *msg, size_t n);

enum { R3FMU_PARAMETER = 0, R3FMU_INPUT = 1, R3FMU_OUTPUT = 2 };
enum { R3FMU_FIXED = 0, R3FMU_TUNABLE = 1, R3FMU_DISCRETE = 2, R3FMU_CONTINUOUS = 3 };
enum { R3FMU_REAL = 0, R3FMU_INTEGER = 1 };

typedef struct {
    const char *name;
    int causality;
    int variability;
    int type;
    int has_min;
    int has_max;
    double start;
    double min;
    double max;
} r3fmu_var;

/* Generated (r3fmu_vars.c): one entry per scalar, entry k has value reference k + 1. */
extern const r3fmu_var r3fmu_vars[R3FMU_NV];
extern const char r3fmu_token[];

/* Interface states (bit mask so that a call lists the states it is allowed in). */
enum {
    R3FMU_S_INSTANTIATED = 1,
    R3FMU_S_INIT = 2,
    R3FMU_S_STEP = 4,
    R3FMU_S_TERMINATED = 8,
    R3FMU_S_ERROR = 16,
    R3FMU_S_ANY = 31
};

/* Everything an FMU state snapshot holds (plain data). */
typedef struct {
    double time;
    double stop_time;
    int stop_defined;
    int mode;
    int params_dirty;
    double v[R3FMU_NV];
    r3fmu_model model;
} r3fmu_data;

struct r3fmu_instance;
typedef void (*r3fmu_log_adapter)(const struct r3fmu_instance *inst, int status, const char *category,
                                  const char *message);
typedef void *(*r3fmu_alloc_fn)(size_t n, size_t size);
typedef void (*r3fmu_free_fn)(void *p);
typedef void (*r3fmu_any_fn)(void);

enum { R3FMU_CAT_WARNING = 0, R3FMU_CAT_DISCARD = 1, R3FMU_CAT_ERROR = 2, R3FMU_CAT_CALLS = 3, R3FMU_NCAT = 4 };

typedef struct r3fmu_instance {
    uint32_t magic;
    int fmi_version;
    char name[128];
    void *env;                 /* componentEnvironment / instanceEnvironment */
    r3fmu_log_adapter log;     /* version adapter calling cb */
    r3fmu_any_fn cb;           /* the importer's logger, cast back by the adapter */
    r3fmu_alloc_fn alloc;      /* FMI 2 allocateMemory, or calloc */
    r3fmu_free_fn dealloc;     /* FMI 2 freeMemory, or free */
    int logging_on;
    int cat_on[R3FMU_NCAT];
    r3fmu_data d;
    char msg[768];
} r3fmu_instance;

#define R3FMU_MAGIC 0x52334655u /* "R3FU" */

/* ---- lifecycle ---- */
r3fmu_instance *r3fmu_new(int fmi_version, const char *fn, const char *name, const char *token, void *env,
                          r3fmu_log_adapter log, r3fmu_any_fn cb, r3fmu_alloc_fn alloc, r3fmu_free_fn dealloc,
                          int logging_on);
void r3fmu_delete(r3fmu_instance *inst);
int r3fmu_valid(const r3fmu_instance *inst);

/* ---- logging ---- */
r3fmu_status r3fmu_log(r3fmu_instance *inst, r3fmu_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
void r3fmu_log_call(r3fmu_instance *inst, const char *fn);
r3fmu_status r3fmu_set_debug_logging(r3fmu_instance *inst, const char *fn, int on, size_t n,
                                     const char *const categories[]);
/* Returns 0 if the current state is in mask, else logs "fn: not allowed in state X" and returns 1. */
int r3fmu_not_allowed(r3fmu_instance *inst, const char *fn, int mask);
r3fmu_status r3fmu_unsupported(r3fmu_instance *inst, const char *fn, const char *why);
const char *r3fmu_mode_name(int mode);

/* ---- state machine ---- */
r3fmu_status r3fmu_setup(r3fmu_instance *inst, const char *fn, double start, int stop_defined, double stop);
r3fmu_status r3fmu_enter_init(r3fmu_instance *inst, const char *fn);
r3fmu_status r3fmu_exit_init(r3fmu_instance *inst, const char *fn);
r3fmu_status r3fmu_do_step(r3fmu_instance *inst, const char *fn, double t, double h);
r3fmu_status r3fmu_terminate(r3fmu_instance *inst, const char *fn);
r3fmu_status r3fmu_reset(r3fmu_instance *inst, const char *fn);

/* ---- values (type = R3FMU_REAL / R3FMU_INTEGER) ---- */
r3fmu_status r3fmu_get(r3fmu_instance *inst, const char *fn, int type, const uint32_t vr[], size_t nvr,
                       double *out_real, int32_t *out_int);
r3fmu_status r3fmu_set(r3fmu_instance *inst, const char *fn, int type, const uint32_t vr[], size_t nvr,
                       const double *in_real, const int32_t *in_int);
/* For types the FMU has no variables of: OK for nvr == 0, else Error naming the first value reference. */
r3fmu_status r3fmu_no_such_type(r3fmu_instance *inst, const char *fn, const uint32_t vr[], size_t nvr);

/* ---- FMU state ---- */
r3fmu_status r3fmu_get_state(r3fmu_instance *inst, const char *fn, void **state);
r3fmu_status r3fmu_set_state(r3fmu_instance *inst, const char *fn, const void *state);
r3fmu_status r3fmu_free_state(r3fmu_instance *inst, const char *fn, void **state);
size_t r3fmu_serialized_size(void);
r3fmu_status r3fmu_serialized_size_of(r3fmu_instance *inst, const char *fn, const void *state, size_t *size);
r3fmu_status r3fmu_serialize(r3fmu_instance *inst, const char *fn, const void *state, char *buf, size_t size);
r3fmu_status r3fmu_deserialize(r3fmu_instance *inst, const char *fn, const char *buf, size_t size, void **state);

#endif
