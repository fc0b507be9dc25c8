/*
 * r3fmu_core.c: instance lifecycle, defensive state machine, logging, value access and FMU state of the
 * robot3 FMUs (FMI-version independent; see r3fmu_glue.h).
 */
#include "r3fmu_glue.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const r3fmu_cat_names[R3FMU_NCAT] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                                         "logCalls"};

/* Serialised FMU state: this header followed by r3fmu_data. */
typedef struct {
    uint32_t magic;
    uint32_t size;
    uint32_t checksum; /* FNV-1a of the r3fmu_data that follows: a corrupted blob is refused */
    char token[48];
} r3fmu_state_header;

#define R3FMU_STATE_MAGIC 0x52335354u /* "R3ST" */

typedef struct {
    r3fmu_state_header h;
    r3fmu_data d;
} r3fmu_state;

const char *r3fmu_mode_name(int mode) {
    switch (mode) {
    case R3FMU_S_INSTANTIATED: return "Instantiated";
    case R3FMU_S_INIT: return "InitializationMode";
    case R3FMU_S_STEP: return "StepMode";
    case R3FMU_S_TERMINATED: return "Terminated";
    case R3FMU_S_ERROR: return "Error";
    default: return "unknown";
    }
}

int r3fmu_valid(const r3fmu_instance *inst) { return inst != NULL && inst->magic == R3FMU_MAGIC; }

static void r3fmu_defaults(r3fmu_instance *inst) {
    size_t k;
    memset(&inst->d, 0, sizeof inst->d);
    for (k = 0; k < R3FMU_NV; k++) inst->d.v[k] = r3fmu_vars[k].start;
    inst->d.mode = R3FMU_S_INSTANTIATED;
}

r3fmu_instance *r3fmu_new(int fmi_version, const char *fn, const char *name, const char *token, void *env,
                          r3fmu_log_adapter log, r3fmu_any_fn cb, r3fmu_alloc_fn alloc, r3fmu_free_fn dealloc,
                          int logging_on) {
    r3fmu_instance tmp;
    r3fmu_instance *inst;
    int k;
    /* a stack instance so that errors before allocation can be logged through the importer's logger */
    memset(&tmp, 0, sizeof tmp);
    tmp.fmi_version = fmi_version;
    tmp.env = env;
    tmp.log = log;
    tmp.cb = cb;
    tmp.magic = R3FMU_MAGIC;
    for (k = 0; k < R3FMU_NCAT; k++) tmp.cat_on[k] = 1;
    if (name != NULL) {
        strncpy(tmp.name, name, sizeof tmp.name - 1);
    }
    if (name == NULL || name[0] == '\0') {
        r3fmu_log(&tmp, R3FMU_ERROR, "%s: instanceName is NULL or empty; pass a non-empty name", fn);
        return NULL;
    }
    if (token == NULL || strcmp(token, r3fmu_token) != 0) {
        r3fmu_log(&tmp, R3FMU_ERROR,
                  "%s: %s '%s' does not match this FMU's '%s' (modelDescription.xml of another build?)", fn,
                  fmi_version == 2 ? "fmuGUID" : "instantiationToken", token ? token : "(null)", r3fmu_token);
        return NULL;
    }
    if (alloc == NULL || dealloc == NULL) {
        r3fmu_log(&tmp, R3FMU_ERROR, "%s: memory callbacks are NULL; pass allocateMemory and freeMemory", fn);
        return NULL;
    }
    inst = (r3fmu_instance *)alloc(1, sizeof *inst);
    if (inst == NULL) {
        r3fmu_log(&tmp, R3FMU_ERROR, "%s: out of memory allocating %lu bytes", fn, (unsigned long)sizeof *inst);
        return NULL;
    }
    memcpy(inst, &tmp, sizeof tmp);
    inst->alloc = alloc;
    inst->dealloc = dealloc;
    inst->logging_on = logging_on != 0;
    r3fmu_defaults(inst);
    r3fmu_log_call(inst, fn);
    return inst;
}

void r3fmu_delete(r3fmu_instance *inst) {
    r3fmu_free_fn dealloc;
    if (!r3fmu_valid(inst)) return;
    r3fmu_log_call(inst, "freeInstance");
    dealloc = inst->dealloc;
    inst->magic = 0u;
    dealloc(inst);
}

static int r3fmu_cat_of(r3fmu_status status) {
    if (status == R3FMU_WARNING) return R3FMU_CAT_WARNING;
    if (status == R3FMU_DISCARD) return R3FMU_CAT_DISCARD;
    if (status >= R3FMU_ERROR) return R3FMU_CAT_ERROR;
    return R3FMU_CAT_CALLS;
}

static void r3fmu_vlog(r3fmu_instance *inst, r3fmu_status status, int cat, const char *fmt, va_list ap) {
    if (inst->log == NULL || inst->cb == NULL) return;
    vsnprintf(inst->msg, sizeof inst->msg, fmt, ap);
    inst->log(inst, (int)status, r3fmu_cat_names[cat], inst->msg);
}

/* Errors, discards and warnings always reach the logger (unless their category was switched off);
   call traces only with logging on. */
r3fmu_status r3fmu_log(r3fmu_instance *inst, r3fmu_status status, const char *fmt, ...) {
    va_list ap;
    int cat = r3fmu_cat_of(status);
    if (cat == R3FMU_CAT_CALLS && !inst->logging_on) return status;
    if (!inst->cat_on[cat]) return status;
    va_start(ap, fmt);
    r3fmu_vlog(inst, status, cat, fmt, ap);
    va_end(ap);
    return status;
}

void r3fmu_log_call(r3fmu_instance *inst, const char *fn) {
    if (inst->logging_on && inst->cat_on[R3FMU_CAT_CALLS])
        r3fmu_log(inst, R3FMU_OK, "%s (state %s, time %.17g)", fn, r3fmu_mode_name(inst->d.mode), inst->d.time);
}

r3fmu_status r3fmu_set_debug_logging(r3fmu_instance *inst, const char *fn, int on, size_t n,
                                     const char *const categories[]) {
    size_t i;
    int k, found;
    if (n > 0 && categories == NULL)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: nCategories = %lu but categories is NULL", fn, (unsigned long)n);
    for (i = 0; i < n; i++) {
        found = 0;
        for (k = 0; k < R3FMU_NCAT; k++)
            if (categories[i] != NULL && strcmp(categories[i], r3fmu_cat_names[k]) == 0) found = 1;
        if (!found)
            return r3fmu_log(inst, R3FMU_ERROR, "%s: unknown log category '%s'; use logStatusWarning, "
                             "logStatusDiscard, logStatusError or logCalls", fn, categories[i] ? categories[i] : "(null)");
    }
    inst->logging_on = on != 0;
    for (k = 0; k < R3FMU_NCAT; k++) {
        if (n == 0) {
            inst->cat_on[k] = 1;
        } else {
            inst->cat_on[k] = 0;
            for (i = 0; i < n; i++)
                if (strcmp(categories[i], r3fmu_cat_names[k]) == 0) inst->cat_on[k] = on != 0;
        }
    }
    r3fmu_log_call(inst, fn);
    return R3FMU_OK;
}

int r3fmu_not_allowed(r3fmu_instance *inst, const char *fn, int mask) {
    if (inst->d.mode & mask) {
        r3fmu_log_call(inst, fn);
        return 0;
    }
    r3fmu_log(inst, R3FMU_ERROR, "%s: not allowed in state %s", fn, r3fmu_mode_name(inst->d.mode));
    return 1;
}

r3fmu_status r3fmu_unsupported(r3fmu_instance *inst, const char *fn, const char *why) {
    return r3fmu_log(inst, R3FMU_ERROR, "%s: not supported by this FMU (%s)", fn, why);
}

/* ------------------------------------------------------------------ state machine */
r3fmu_status r3fmu_setup(r3fmu_instance *inst, const char *fn, double start, int stop_defined, double stop) {
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_INSTANTIATED)) return R3FMU_ERROR;
    if (!isfinite(start))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: startTime = %g is not finite", fn, start);
    if (stop_defined && !(isfinite(stop) && stop >= start))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: stopTime = %g must be finite and >= startTime = %g", fn, stop, start);
    inst->d.time = start;
    inst->d.stop_defined = stop_defined != 0;
    inst->d.stop_time = stop_defined ? stop : 0.0;
    return R3FMU_OK;
}

r3fmu_status r3fmu_enter_init(r3fmu_instance *inst, const char *fn) {
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_INSTANTIATED)) return R3FMU_ERROR;
    inst->d.mode = R3FMU_S_INIT;
    return R3FMU_OK;
}

static r3fmu_status r3fmu_check_outputs(r3fmu_instance *inst, const char *fn) {
    size_t k;
    for (k = 0; k < R3FMU_NV; k++)
        if (r3fmu_vars[k].causality == R3FMU_OUTPUT && !isfinite(inst->d.v[k])) {
            inst->d.mode = R3FMU_S_ERROR;
            return r3fmu_log(inst, R3FMU_ERROR, "%s: output %s = %g is not finite at time %.17g", fn,
                             r3fmu_vars[k].name, inst->d.v[k], inst->d.time);
        }
    return R3FMU_OK;
}

static r3fmu_status r3fmu_hook_result(r3fmu_instance *inst, const char *fn, r3fmu_status st, char *msg) {
    if (st == R3FMU_OK) return st;
    if (st >= R3FMU_ERROR) inst->d.mode = R3FMU_S_ERROR;
    return r3fmu_log(inst, st, "%s: %s", fn, msg[0] ? msg : "model reported a failure");
}

r3fmu_status r3fmu_exit_init(r3fmu_instance *inst, const char *fn) {
    char msg[256];
    r3fmu_status st;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_INIT)) return R3FMU_ERROR;
    msg[0] = '\0';
    st = r3fmu_model_init(&inst->d.model, inst->d.v, inst->d.time, msg, sizeof msg);
    if (st != R3FMU_OK) {
        st = r3fmu_hook_result(inst, fn, st, msg);
        if (st >= R3FMU_ERROR) return st;
    }
    inst->d.params_dirty = 0;
    inst->d.mode = R3FMU_S_STEP;
    if (r3fmu_check_outputs(inst, fn) != R3FMU_OK) return R3FMU_ERROR;
    return st;
}

r3fmu_status r3fmu_do_step(r3fmu_instance *inst, const char *fn, double t, double h) {
    char msg[256];
    r3fmu_status st = R3FMU_OK, st2;
    double tol;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_STEP)) return R3FMU_ERROR;
    if (!(isfinite(h) && h > 0.0))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: communicationStepSize = %g must be finite and > 0", fn, h);
    tol = 1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0);
    if (!isfinite(t) || fabs(t - inst->d.time) > tol)
        return r3fmu_log(inst, R3FMU_ERROR,
                         "%s: currentCommunicationPoint = %.17g differs from the FMU time %.17g "
                         "(use setFMUstate to go back in time)", fn, t, inst->d.time);
    if (inst->d.stop_defined && t + h > inst->d.stop_time + 1e-9 * (fabs(inst->d.stop_time) > 1.0 ? fabs(inst->d.stop_time) : 1.0))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: step to %.17g would pass stopTime = %.17g", fn, t + h,
                         inst->d.stop_time);
    msg[0] = '\0';
    if (inst->d.params_dirty) {
        st = r3fmu_model_params_changed(&inst->d.model, inst->d.v, msg, sizeof msg);
        inst->d.params_dirty = 0;
        if (st != R3FMU_OK) {
            st = r3fmu_hook_result(inst, fn, st, msg);
            if (st >= R3FMU_DISCARD) return st;
        }
    }
    msg[0] = '\0';
    st2 = r3fmu_model_step(&inst->d.model, inst->d.v, t, h, msg, sizeof msg);
    if (st2 != R3FMU_OK) {
        st2 = r3fmu_hook_result(inst, fn, st2, msg);
        if (st2 >= R3FMU_DISCARD) return st2;
    }
    inst->d.time = t + h;
    if (r3fmu_check_outputs(inst, fn) != R3FMU_OK) return R3FMU_ERROR;
    return st2 > st ? st2 : st;
}

r3fmu_status r3fmu_terminate(r3fmu_instance *inst, const char *fn) {
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_STEP | R3FMU_S_INIT)) return R3FMU_ERROR;
    inst->d.mode = R3FMU_S_TERMINATED;
    return R3FMU_OK;
}

r3fmu_status r3fmu_reset(r3fmu_instance *inst, const char *fn) {
    r3fmu_log_call(inst, fn);
    r3fmu_defaults(inst);
    return R3FMU_OK;
}

/* ------------------------------------------------------------------ values */
static const char *r3fmu_type_name(int type) { return type == R3FMU_REAL ? "Real/Float64" : "Integer/Int32"; }

static r3fmu_status r3fmu_lookup(r3fmu_instance *inst, const char *fn, int type, uint32_t vr, int allow_time) {
    if (vr == 0u) {
        if (allow_time && type == R3FMU_REAL) return R3FMU_OK;
        return r3fmu_log(inst, R3FMU_ERROR, "%s: value reference 0 (time) %s", fn,
                         allow_time ? "is a Real/Float64" : "cannot be set");
    }
    if (vr > R3FMU_NV)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: unknown value reference %lu (this FMU has 0..%d)", fn,
                         (unsigned long)vr, R3FMU_NV);
    if (r3fmu_vars[vr - 1u].type != type)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: value reference %lu (%s) is not of type %s", fn, (unsigned long)vr,
                         r3fmu_vars[vr - 1u].name, r3fmu_type_name(type));
    return R3FMU_OK;
}

r3fmu_status r3fmu_get(r3fmu_instance *inst, const char *fn, int type, const uint32_t vr[], size_t nvr,
                       double *out_real, int32_t *out_int) {
    size_t i;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_INIT | R3FMU_S_STEP | R3FMU_S_TERMINATED | R3FMU_S_ERROR))
        return R3FMU_ERROR;
    if (nvr == 0) return R3FMU_OK;
    if (vr == NULL || (type == R3FMU_REAL ? (void *)out_real : (void *)out_int) == NULL)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: vr or value array is NULL with nvr = %lu", fn, (unsigned long)nvr);
    for (i = 0; i < nvr; i++)
        if (r3fmu_lookup(inst, fn, type, vr[i], 1) != R3FMU_OK) return R3FMU_ERROR;
    for (i = 0; i < nvr; i++) {
        if (type == R3FMU_REAL)
            out_real[i] = vr[i] == 0u ? inst->d.time : inst->d.v[vr[i] - 1u];
        else
            out_int[i] = (int32_t)inst->d.v[vr[i] - 1u];
    }
    return R3FMU_OK;
}

/* An input set just outside its range (by at most R3FMU_INPUT_TOL of the range's span, or of max(1, |bound|)
 * with one bound) is accepted with a Warning and passed on unchanged: the model clamps it and raises its own
 * flag (PneumaticActuators: flags bit "duty clamped"; PostureController: its sanitiser clamps ranged inputs).
 * A master that extrapolates, or a round-off in a connector, then gets a warning, not an error. Further out
 * it is an Error (a unit or wiring mistake that a clamp would hide). A non-finite input is accepted with a
 * Warning into the model's documented degraded mode (PneumaticActuators: last valid value, flag "input
 * NaN/Inf, replaced"; PostureController: status INPUT_INVALID, last safe output held). Parameters are
 * always strict: non-finite or out of range is an Error. */
#define R3FMU_INPUT_TOL 0.01

static double r3fmu_input_tol(const r3fmu_var *var) {
    if (var->has_min && var->has_max) return R3FMU_INPUT_TOL * (var->max - var->min);
    return R3FMU_INPUT_TOL * fmax(1.0, fabs(var->has_min ? var->min : var->max));
}

static r3fmu_status r3fmu_check_value(r3fmu_instance *inst, const char *fn, const r3fmu_var *var, double x,
                                      int report) {
    double lo = var->has_min ? var->min : -HUGE_VAL, hi = var->has_max ? var->max : HUGE_VAL;
    if (var->causality == R3FMU_OUTPUT)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: %s is an output and cannot be set", fn, var->name);
    if (inst->d.mode == R3FMU_S_STEP && var->causality == R3FMU_PARAMETER && var->variability != R3FMU_TUNABLE)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: %s is a fixed parameter: set it before exitInitializationMode",
                         fn, var->name);
    if (var->causality == R3FMU_INPUT) {
        double tol = r3fmu_input_tol(var);
        if (!isfinite(x))
            return report ? r3fmu_log(inst, R3FMU_WARNING, "%s: input %s = %g is not finite: the model's degraded "
                                      "mode replaces it and flags it", fn, var->name, x) : R3FMU_WARNING;
        if (x >= lo && x <= hi) return R3FMU_OK;
        if (x >= lo - tol && x <= hi + tol)
            return report ? r3fmu_log(inst, R3FMU_WARNING, "%s: input %s = %.17g just outside its range [%g, %g] "
                                      "(within %g): clamped by the model and flagged", fn, var->name, x, lo, hi, tol)
                          : R3FMU_WARNING;
        return r3fmu_log(inst, R3FMU_ERROR, "%s: input %s = %.17g outside its range [%g, %g] by more than %g; "
                         "value rejected", fn, var->name, x, lo, hi, tol);
    }
    if (!isfinite(x))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: %s = %g is not finite; value rejected", fn, var->name, x);
    if (x < lo || x > hi)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: %s = %.17g outside its range [%g, %g]; value rejected", fn,
                         var->name, x, lo, hi);
    return R3FMU_OK;
}

r3fmu_status r3fmu_set(r3fmu_instance *inst, const char *fn, int type, const uint32_t vr[], size_t nvr,
                       const double *in_real, const int32_t *in_int) {
    size_t i;
    r3fmu_status worst = R3FMU_OK;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_INSTANTIATED | R3FMU_S_INIT | R3FMU_S_STEP)) return R3FMU_ERROR;
    if (nvr == 0) return R3FMU_OK;
    if (vr == NULL || (type == R3FMU_REAL ? (const void *)in_real : (const void *)in_int) == NULL)
        return r3fmu_log(inst, R3FMU_ERROR, "%s: vr or value array is NULL with nvr = %lu", fn, (unsigned long)nvr);
    /* validate everything first: a rejected call changes nothing (warnings are reported after that) */
    for (i = 0; i < nvr; i++) {
        r3fmu_status st;
        if (r3fmu_lookup(inst, fn, type, vr[i], 0) != R3FMU_OK) return R3FMU_ERROR;
        st = r3fmu_check_value(inst, fn, &r3fmu_vars[vr[i] - 1u],
                               type == R3FMU_REAL ? in_real[i] : (double)in_int[i], 0);
        if (st == R3FMU_ERROR) return R3FMU_ERROR;
        if (st > worst) worst = st;
    }
    for (i = 0; i < nvr; i++) {
        const r3fmu_var *var = &r3fmu_vars[vr[i] - 1u];
        double x = type == R3FMU_REAL ? in_real[i] : (double)in_int[i];
        if (worst != R3FMU_OK) (void)r3fmu_check_value(inst, fn, var, x, 1);
        inst->d.v[vr[i] - 1u] = x;
        if (var->causality == R3FMU_PARAMETER && inst->d.mode == R3FMU_S_STEP) inst->d.params_dirty = 1;
    }
    return worst;
}

r3fmu_status r3fmu_no_such_type(r3fmu_instance *inst, const char *fn, const uint32_t vr[], size_t nvr) {
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (nvr == 0) return R3FMU_OK;
    return r3fmu_log(inst, R3FMU_ERROR, "%s: this FMU has no variables of this type (value reference %lu)", fn,
                     vr ? (unsigned long)vr[0] : 0ul);
}

/* ------------------------------------------------------------------ FMU state */
/* FNV-1a (32 bit) of the state's data: the serialised bytes are checked before they are taken. */
static uint32_t r3fmu_checksum(const void *data) {
    const unsigned char *p = (const unsigned char *)data;
    uint32_t h = 2166136261u;
    size_t k;
    for (k = 0; k < sizeof(r3fmu_data); k++) h = (h ^ p[k]) * 16777619u;
    return h;
}

static void r3fmu_fill_header(r3fmu_state_header *h, const r3fmu_data *d) {
    memset(h, 0, sizeof *h);
    h->magic = R3FMU_STATE_MAGIC;
    h->size = (uint32_t)sizeof(r3fmu_state);
    h->checksum = d != NULL ? r3fmu_checksum(d) : 0u;
    strncpy(h->token, r3fmu_token, sizeof h->token - 1);
}

static int r3fmu_header_ok(const r3fmu_state_header *h) {
    r3fmu_state_header ref;
    r3fmu_fill_header(&ref, NULL);
    return h->magic == ref.magic && h->size == ref.size && memcmp(h->token, ref.token, sizeof ref.token) == 0;
}

static int r3fmu_data_ok(const r3fmu_state *s) { return s->h.checksum == r3fmu_checksum(&s->d); }

r3fmu_status r3fmu_get_state(r3fmu_instance *inst, const char *fn, void **state) {
    r3fmu_state *s;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (state == NULL) return r3fmu_log(inst, R3FMU_ERROR, "%s: FMUstate pointer is NULL", fn);
    s = (r3fmu_state *)*state;
    if (s == NULL) {
        s = (r3fmu_state *)inst->alloc(1, sizeof *s);
        if (s == NULL) return r3fmu_log(inst, R3FMU_ERROR, "%s: out of memory for the FMU state", fn);
    } else if (!r3fmu_header_ok(&s->h)) {
        return r3fmu_log(inst, R3FMU_ERROR, "%s: *FMUstate is not a state of this FMU (pass NULL for a new one)", fn);
    }
    memcpy(&s->d, &inst->d, sizeof inst->d);
    r3fmu_fill_header(&s->h, &s->d);
    *state = s;
    return R3FMU_OK;
}

r3fmu_status r3fmu_set_state(r3fmu_instance *inst, const char *fn, const void *state) {
    const r3fmu_state *s = (const r3fmu_state *)state;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (s == NULL || !r3fmu_header_ok(&s->h))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: FMUstate is NULL or not a state of this FMU", fn);
    if (!r3fmu_data_ok(s))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: FMUstate's checksum does not match its data (corrupted); "
                         "state not taken", fn);
    memcpy(&inst->d, &s->d, sizeof inst->d);
    return R3FMU_OK;
}

r3fmu_status r3fmu_free_state(r3fmu_instance *inst, const char *fn, void **state) {
    r3fmu_state *s;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (state == NULL || *state == NULL) return R3FMU_OK;
    s = (r3fmu_state *)*state;
    if (!r3fmu_header_ok(&s->h))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: FMUstate is not a state of this FMU", fn);
    s->h.magic = 0u;
    inst->dealloc(s);
    *state = NULL;
    return R3FMU_OK;
}

size_t r3fmu_serialized_size(void) { return sizeof(r3fmu_state); }

r3fmu_status r3fmu_serialized_size_of(r3fmu_instance *inst, const char *fn, const void *state, size_t *size) {
    const r3fmu_state *s = (const r3fmu_state *)state;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (s == NULL || size == NULL || !r3fmu_header_ok(&s->h))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: FMUstate or size is NULL, or not a state of this FMU", fn);
    *size = sizeof(r3fmu_state);
    return R3FMU_OK;
}

r3fmu_status r3fmu_serialize(r3fmu_instance *inst, const char *fn, const void *state, char *buf, size_t size) {
    const r3fmu_state *s = (const r3fmu_state *)state;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (s == NULL || buf == NULL || !r3fmu_header_ok(&s->h))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: FMUstate or buffer is NULL, or not a state of this FMU", fn);
    if (size != sizeof(r3fmu_state))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: size = %lu, expected %lu (see SerializedFMUstateSize)", fn,
                         (unsigned long)size, (unsigned long)sizeof(r3fmu_state));
    memcpy(buf, s, sizeof *s);
    return R3FMU_OK;
}

r3fmu_status r3fmu_deserialize(r3fmu_instance *inst, const char *fn, const char *buf, size_t size, void **state) {
    r3fmu_state_header h;
    r3fmu_state *s;
    if (r3fmu_not_allowed(inst, fn, R3FMU_S_ANY)) return R3FMU_ERROR;
    if (buf == NULL || state == NULL) return r3fmu_log(inst, R3FMU_ERROR, "%s: buffer or FMUstate is NULL", fn);
    if (size != sizeof(r3fmu_state))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: size = %lu, expected %lu: not a serialised state of this FMU", fn,
                         (unsigned long)size, (unsigned long)sizeof(r3fmu_state));
    memcpy(&h, buf, sizeof h);
    if (!r3fmu_header_ok(&h))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: serialised state is from another FMU or build (token mismatch)", fn);
    if (h.checksum != r3fmu_checksum(buf + offsetof(r3fmu_state, d)))
        return r3fmu_log(inst, R3FMU_ERROR, "%s: serialised state's checksum does not match its data (corrupted "
                         "or truncated bytes); state not taken", fn);
    s = (r3fmu_state *)*state;
    if (s == NULL) {
        s = (r3fmu_state *)inst->alloc(1, sizeof *s);
        if (s == NULL) return r3fmu_log(inst, R3FMU_ERROR, "%s: out of memory for the FMU state", fn);
    } else if (!r3fmu_header_ok(&s->h)) {
        return r3fmu_log(inst, R3FMU_ERROR, "%s: *FMUstate is not a state of this FMU (pass NULL for a new one)", fn);
    }
    memcpy(s, buf, sizeof *s);
    *state = s;
    return R3FMU_OK;
}
