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

#define R3PN_N_JOINTS 24          /* joints, q order */
#define R3PN_NX_JOINT 6           /* states per joint: p_a, m_a, p_b, m_b, s_a, s_b */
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

/* Status flags (r3pn_output.flags, OR of the events of the last step) */
#define R3PN_FLAG_DUTY_CLAMPED 0x1u   /* some duty was outside [0, 1] and was clamped */
#define R3PN_FLAG_NAN_INPUT 0x2u      /* some input was NaN/Inf and was replaced */
#define R3PN_FLAG_STATE_RESET 0x4u    /* the step produced a non-finite state; it was rolled back */
#define R3PN_FLAG_END_STOP 0x8u       /* some piston is beyond its stroke (end-stop force active) */

/* Drive modes */
#define R3PN_MODE_AVERAGED 0      /* cycle-averaged duty: valve spool follows the duty */
#define R3PN_MODE_SWITCHING 1     /* true PWM at pwm_frequency, spool follows the on/off signal */

/* Run-time parameters. r3pn_params_default() fills them from the robot description (robot3.urdf),
 * as baked in at export. Geometry, areas, friction, gas constant and valve b are fixed at export. */
typedef struct {
    double supply_pressure;     /* Pa, absolute, > atmosphere */
    double atmosphere;          /* Pa, > 0 */
    double temperature;         /* K, > 0 */
    double heat_capacity_ratio; /* 1, in [1, 1.67] (1 = isothermal) */
    double sonic_conductance;   /* m^3/(s Pa), >= 0 (0 = valves closed) */
    double valve_delay_open;    /* s, >= substep: time constant of the spool moving to supply */
    double valve_delay_close;   /* s, >= substep: time constant of the spool moving to exhaust */
    double pwm_frequency;       /* Hz, > 0 */
    double dead_volume;         /* m^3 per chamber, > 0 */
    double substep;             /* s, internal fixed RK4 sub-step, in (0, 1e-3]; also bounded by RK4 stability:
                                   substep * |lambda|max <= 2, |lambda|max ~ 6.4e3 1/s at the defaults, scaling
                                   with sonic_conductance * heat_capacity_ratio * sqrt(temperature) / dead_volume */
    int drive_mode;             /* R3PN_MODE_AVERAGED or R3PN_MODE_SWITCHING */
} r3pn_params;

typedef struct {
    double duty[R3PN_N_JOINTS]; /* 1, cap-side valve duty in [0, 1]; the rod-side valve is complementary */
    double q[R3PN_N_JOINTS];    /* rad, joint angles at the start of the step */
    double qd[R3PN_N_JOINTS];   /* rad/s, joint velocities */
} r3pn_input;

typedef struct {
    double tau[R3PN_N_JOINTS];   /* N m, joint torque of all cylinders of the joint */
    double p_a[R3PN_N_JOINTS];   /* Pa, cap-chamber pressure */
    double p_b[R3PN_N_JOINTS];   /* Pa, rod-chamber pressure */
    double force[R3PN_N_JOINTS]; /* N, piston force of one cylinder (positive extending) */
    double x[R3PN_N_JOINTS];     /* m, piston position (0 retracted .. stroke) */
    unsigned int flags;          /* R3PN_FLAG_* of the last call */
} r3pn_output;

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

/* Fill p with the defaults of the robot description (averaged mode, 0.2 ms sub-step). */
void r3pn_params_default(r3pn_params *p);

/* Check p; returns R3PN_OK or R3PN_ERR_PARAM. If msg is not NULL, a message naming the bad field
 * and its valid range is written to it (at most len bytes, NUL-terminated). */
int r3pn_param_error(const r3pn_params *p, char *msg, unsigned long len);

/* Validate p and initialise s: t = 0, valve spools at 0.5 and both chambers of every joint at the
 * steady pressure of duty 0.5 (cycle-averaged equilibrium), net inflow masses 0. */
int r3pn_init(r3pn_state *s, const r3pn_params *p);

/* Set chamber pressures (Pa) of all joints (e.g. from measurements); keeps the rest of the state.
 * Returns R3PN_ERR_ARG if a pressure is not finite or <= 0. */
int r3pn_set_pressures(r3pn_state *s, const double p_a[R3PN_N_JOINTS], const double p_b[R3PN_N_JOINTS]);

/* Advance by the macro step h (s, > 0) with internal fixed sub-steps of at most par.substep, and
 * write the outputs at the end of the step. */
int r3pn_step(r3pn_state *s, const r3pn_input *in, double h, r3pn_output *out);

/* Outputs for the current state and input, without advancing (e.g. at FMU initialisation). */
int r3pn_outputs(r3pn_state *s, const r3pn_input *in, r3pn_output *out);

/* Model time of the state (s). */
double r3pn_time(const r3pn_state *s);

#ifdef __cplusplus
}
#endif
#endif /* R3PN_PNEUMATIC_ACTUATORS_H */
