/*
 * pneumatic_actuators.h - C API of the Robot III pneumatic actuator model (24 joints).
 *
 * The model (two complementary 3-way PWM valves, one or two double-acting cylinders and a linkage
 * per joint) is the Modelica package pneumatics_modelica_export/package.mo, compiled by pymoca to
 * CasADi, made explicit, discretised with fixed-step RK4 and generated as C (prefix r3pn_gen_).
 * This file is the stable, hand-written API around that generated code.
 *
 * CONTRACT (stable; the FMU wraps it):
 *  - C99, no malloc, no global mutable state, reentrant: every call works only on the caller's
 *    r3pn_state. Several instances may run concurrently in different threads.
 *  - r3pn_state is plain data without pointers: copying it with memcpy is a complete snapshot
 *    (use it for FMI get/set FMU state). Its fields are private; read results from r3pn_output.
 *  - Units are SI: Pa (absolute), N, N m, m, rad, rad/s, s, K. Arrays are in joint order q[24]
 *    (LF LM LR RF RM RR, proximal to distal, as in controller/interface.py).
 *  - All functions return R3PN_OK (0) on success and a negative R3PN_ERR_* code on failure.
 *    On failure the state is left unchanged and outputs are not written.
 *  - Inputs are never trusted: duty outside [0, 1] is clamped (R3PN_FLAG_DUTY_CLAMPED); a non-finite
 *    duty, q or qd is replaced by the last valid value (qd by 0) (R3PN_FLAG_NAN_INPUT). The state
 *    always stays finite: if a step produced a non-finite state it is rolled back and
 *    R3PN_FLAG_STATE_RESET is raised.
 *  - Time: the state carries its own model time (starts at 0 in r3pn_init, advances by h in each
 *    r3pn_step); the PWM carrier runs on it.
 *  - Inputs are held over the macro step, except that the joint angle used inside the step is
 *    q + qd * (t - t_step_start) so that chamber volume and dV/dt stay consistent.
 */
#ifndef R3PN_PNEUMATIC_ACTUATORS_H
#define R3PN_PNEUMATIC_ACTUATORS_H

#ifdef __cplusplus
extern "C" {
#endif

/* R3PN_N_JOINTS, R3PN_NX_JOINT, the R3PN_FLAG_* bits and the structs r3pn_params, r3pn_input, r3pn_output
 * are generated from the interface table (pneumatics_modelica_export/interface.py) into the build folder. */
#include <stddef.h>

#include "r3pn_interface.h"

#define R3PN_NX (R3PN_N_JOINTS * R3PN_NX_JOINT)
#define R3PN_WORK_DOUBLES 4096    /* private work space (>= what the generated code needs; checked in init) */
#define R3PN_WORK_INTS 64

/* Return codes */
#define R3PN_OK 0
#define R3PN_ERR_NULL (-1)        /* a pointer argument is NULL */
#define R3PN_ERR_PARAM (-2)       /* r3pn_params invalid (see r3pn_param_error) */
#define R3PN_ERR_ARG (-3)         /* bad call argument (h <= 0 or not finite, ...) */
#define R3PN_ERR_NOT_INIT (-4)    /* r3pn_init has not succeeded on this state */
#define R3PN_ERR_INTERNAL (-5)    /* generated code failed or needs more work space */

/* Drive modes (r3pn_params.drive_mode) */
#define R3PN_MODE_AVERAGED 0      /* cycle-averaged duty: valve spool follows the duty */
#define R3PN_MODE_SWITCHING 1     /* true PWM at pwm_frequency, spool follows the on/off signal */

/* Private; plain data, memcpy-able. */
typedef struct {
    int initialized;
    r3pn_params par;
    double t;                      /* s, model time */
    double x[R3PN_NX];             /* model state */
    double duty_hold[R3PN_N_JOINTS];
    double q_hold[R3PN_N_JOINTS];
    double w[R3PN_WORK_DOUBLES];
    long long iw[R3PN_WORK_INTS];
} r3pn_state;

/* Fill p with the defaults of the robot description (averaged mode; sub-steps 0.2 ms switching, 1 ms
 * averaged). */
void r3pn_params_default(r3pn_params *p);

/* Check p (the interface table's ranges, then in the switching drive for its RK4 sub-step, substep: valve delays
 * >= the sub-step, and the sub-step within RK4 stability of the fastest pressure eigenvalue, |lambda h| <= 2.5;
 * the averaged drive's Rosenbrock step has no such limit);
 * returns R3PN_OK or R3PN_ERR_PARAM. If msg is not NULL, a message
 * naming the bad field and its valid range is written to it (at most len bytes, NUL-terminated). */
int r3pn_param_error(const r3pn_params *p, char *msg, unsigned long len);

/* Validate p and initialise s: t = 0, valve spools at 0.5 and both chambers of every joint at the
 * steady pressure of duty 0.5 (cycle-averaged equilibrium), net inflow masses 0. */
int r3pn_init(r3pn_state *s, const r3pn_params *p);

/* Set chamber pressures (Pa) of all joints (e.g. from measurements); keeps the rest of the state.
 * Returns R3PN_ERR_ARG if a pressure is not finite or <= 0. */
int r3pn_set_pressures(r3pn_state *s, const double p_a[R3PN_N_JOINTS], const double p_b[R3PN_N_JOINTS]);

/* Advance by the macro step h (s, > 0) with internal sub-steps: fixed RK4 sub-steps of at most par.substep
 * (switching drive); Rosenbrock sub-steps of at most par.substep_averaged (cycle-averaged drive), the macro step
 * repeated with twice the sub-steps while their error estimate exceeds R3PN_GEN_AVG_TOL (relative chamber
 * pressure), up to R3PN_GEN_AVG_MAX_SUBSTEPS; then write the outputs at the end of the step. */
int r3pn_step(r3pn_state *s, const r3pn_input *in, double h, r3pn_output *out);

/* Outputs for the current state and input, without advancing (e.g. at FMU initialisation). */
int r3pn_outputs(r3pn_state *s, const r3pn_input *in, r3pn_output *out);

/* Model time of the state (s). */
double r3pn_time(const r3pn_state *s);

/* Sizes of the private state for bindings that allocate or inspect it (any pointer may be NULL):
 * sizeof(r3pn_state) in bytes and the lengths of its work arrays w[] and iw[]. */
void r3pn_sizes(size_t *state_bytes, size_t *work_doubles, size_t *work_ints);

#ifdef __cplusplus
}
#endif
#endif /* R3PN_PNEUMATIC_ACTUATORS_H */
