"""The posture controller's interface: the single source of its inputs, outputs, parameters and status bits.

Everything that crosses the controller's boundary is declared here once, with size, SI unit, default and
range. The CasADi ``posture_step`` packs/unpacks flat vectors in this order; the generated C structs,
the FMU variable tables (``fmus/PostureController``) and the co-simulation connections are all derived
from these tables. Add signals here (append, keep names stable); never redeclare them elsewhere.

Joint vectors are in the description's q order (LF LM LR RF RM RR, proximal to distal); leg vectors in
LEG_NAMES order; ``c`` is (c_x, c_y) per leg, ``feet`` is (x, y, z) per leg; ``pose`` vectors are
(x, y, z, roll, pitch, yaw) with ZYX angles.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag
from typing import Sequence

import numpy as np

from .actuator_fit import load_curve
from .description import RobotDescription, load_robot
from .gait_table import N_GAITS

# Actuator-curve start values come from controller/data/actuator_curve.json (one source; see actuator_fit);
# the supported mass's start value is the robot's own mass, from the description.
_CURVE = load_curve()
_ROBOT_MASS = load_robot().total_mass


@dataclass(frozen=True)
class Signal:
    """One named, fixed-size block of a flat vector."""

    name: str
    size: int
    unit: str  # SI unit string as in FMI UnitDefinitions ("1" for dimensionless)
    description: str
    start: tuple[float, ...] | float = 0.0  # default value(s)
    min: float | None = None
    max: float | None = None

    def start_vector(self) -> np.ndarray:
        """Default value as a float vector of length ``size``."""
        s = np.broadcast_to(np.asarray(self.start, dtype=float), (self.size,))
        return np.array(s)


class Status(IntFlag):
    """Bits of the controller's ``status`` output (degraded modes and flags)."""

    OK = 0
    FEW_STANCE_LEGS = 1 << 0  # fewer than 3 legs carry load: distribution over the remaining ones, flagged
    COP_CLAMPED = 1 << 1  # requested COP outside what the stance legs can carry: moved to nearest feasible point
    FRICTION_SLACK = 1 << 2  # friction pyramid could not be met: soft constraint active, slack output > 0
    FZ_CLAMPED = 1 << 3  # virtual-model Fz <= minimum: clamped to the minimum
    COLLINEAR_FEET = 1 << 4  # stance feet (nearly) collinear: COP constrained to their line
    ACTUATOR_SATURATED = 1 << 5  # at least one duty command saturated at 0 or 1
    INPUT_INVALID = 1 << 6  # NaN/inf or out-of-range input: previous safe output held / safe values used
    PARAM_INVALID = 1 << 7  # a parameter was out of range: defaults/clamped value used
    NEW_SAMPLE = 1 << 8  # outputs were recomputed in this call (else held: sample-and-hold)
    INTEGRATOR_LIMITED = 1 << 9  # height integral at its anti-windup limit
    WRENCH_RESIDUAL = 1 << 10  # |sum f - F| or |sum p x f - M| above tolerance (uneven feet, bounds active)
    POSE_ESTIMATE_DEGRADED = 1 << 11  # too few stance feet for the plane fit: previous attitude held
    IMU_INVALID = 1 << 12  # attitude sensor selected but its inputs are not finite: the feet's attitude is used
    GAIT_LIMITED = 1 << 13  # step frequency or commanded speed clamped to what the gait and the legs' workspace allow
    TOUCHDOWN_MISSED = 1 << 14  # a swing foot reached its deepest target without sensing contact and was loaded anyway


N_JOINTS = 24
N_LEGS = 6

INPUTS: tuple[Signal, ...] = (
    Signal("q", N_JOINTS, "rad", "joint angles (potentiometers)"),
    Signal("qd", N_JOINTS, "rad/s", "joint angular velocities"),
    Signal("stance_weight", N_LEGS, "1", "commanded stance weight per leg: 1 stance, 0 swing; ramps between",
           1.0, 0.0, 1.0),
    Signal("pose_cmd", 6, "m|rad", "commanded body pose offset from nominal (x y z roll pitch yaw)"),
    Signal("swing_target", 3 * N_LEGS, "m", "swing-foot target position W_l in the body frame, per leg"),
    Signal("imu_rpy", 3, "rad", "optional attitude sensor: body roll, pitch, yaw (ZYX) against gravity; yaw unused "
           "(attitude_source selects whether roll and pitch are used)"),
    Signal("imu_omega", 3, "rad/s", "optional attitude sensor: body angular velocity in the body frame (gyro)"),
    Signal("dt", 1, "s", "time elapsed since the previous call (the sample clock lives in memory)",
           0.001, 0.0, 1.0),
    # walking (docs/walking.md): the gait generator is a stage of the step
    Signal("walk", 1, "1", "1 walk, 0 stop (every leg finishes its step; the stop ends in the standing pose)",
           0.0, 0.0, 1.0),
    Signal("gait", 1, "1", "gait index in the gait table (controller/gait_table.py): 0 tripod, 1 ripple, 2 wave",
           0.0, 0.0, float(N_GAITS - 1)),
    Signal("vel_cmd", 3, "m/s|m/s|rad/s", "body velocity command while walking: forward (body x), sideways "
           "(body y), yaw rate; clamped to the legs' workspace (max_stride)", 0.0, -1.0, 1.0),
    Signal("step_freq", 1, "Hz", "gait cycles per second (reduced, flagged GAIT_LIMITED, where the gait's swing "
           "window cannot hold the load ramps and the shortest swing)", 1.0, 0.001, 3.0),
    Signal("swing_height", 1, "m", "swing clearance above the higher of the lift-off point and the expected "
           "ground at the foothold", 0.03, 0.0, 0.1),
)

OUTPUTS: tuple[Signal, ...] = (
    Signal("duty", N_JOINTS, "1", "valve duty cycle per joint (cap-side valve), in [0, 1]", 0.5, 0.0, 1.0),
    Signal("tau_cmd", N_JOINTS, "N.m", "commanded joint torque"),
    Signal("n", N_LEGS, "1", "vertical load share per leg, eq. (6)"),
    Signal("c", 2 * N_LEGS, "1", "horizontal force direction (c_x, c_y) per leg, eq. (7)"),
    Signal("cop", 2, "m", "centre of pressure (x, y) relative to the body, N orientation, eq. (16)"),
    Signal("F", 3, "N", "virtual-model force on the body, N frame"),
    Signal("M", 3, "N.m", "virtual-model moment on the body, N orientation"),
    Signal("feet", 3 * N_LEGS, "m", "foot positions p_l relative to the body in N orientation, eq. (11)"),
    Signal("pose_est", 6, "m|rad", "estimated body pose (x y z roll pitch yaw) from the feet"),
    Signal("cop_error", 1, "m", "distance the requested COP was moved to be feasible"),
    Signal("friction_slack", 1, "1", "largest friction-pyramid violation of the planned c"),
    Signal("wrench_residual", 2, "N|N.m", "|sum f - F| and |sum p x f - M| of the planned leg forces"),
    Signal("m_est_online", 1, "kg", "online estimate of the supported mass: m_est plus the height integral force "
           "over g (docs/controller.md, step 3)"),
    Signal("status", 1, "1", "bit field of controller.interface.Status"),
    Signal("leg_state", N_LEGS, "1", "per leg: 0 stance, 1 lift-off, 2 swing, 3 touch-down"),
    Signal("gait_phase", 1, "1", "gait cycle phase in [0, 1)"),
    Signal("foot_target", 3 * N_LEGS, "m", "the swing-foot target in use per leg, body frame (the input "
           "swing_target where the gait does not own the leg)"),
    Signal("travel_cmd", 3, "m|m|rad", "commanded travel x, y, yaw in the odometry (world) frame, added to "
           "the posture command"),
    Signal("walk_state", 1, "1", "0 stopped, 1 walking, 2 stopping"),
)

PARAMS: tuple[Signal, ...] = (
    Signal("Kp", 3, "N/m", "virtual spring on body position (x y z)", (3000.0, 4500.0, 10000.0), 0.0, 1e5),
    Signal("Kd", 3, "N.s/m", "virtual damper on body velocity", (320.0, 380.0, 450.0), 0.0, 1e4),
    Signal("Kr", 3, "N.m/rad", "virtual torsion spring on body attitude (roll pitch yaw)", (300.0, 400.0, 300.0),
           0.0, 1e4),
    Signal("Cr", 3, "N.m.s/rad", "virtual torsion damper on body angular velocity", (20.0, 25.0, 25.0), 0.0, 1e3),
    Signal("Ki_z", 1, "N/(m.s)", "integral gain on body height", 2e4, 0.0, 1e6),
    Signal("Fi_z_max", 1, "N", "anti-windup limit of the height integral force", 200.0, 0.0, 1e4),
    Signal("Ki_xy", 2, "N/(m.s)", "integral gain on body position x, y; 0 = off", 12000.0, 0.0, 1e6),
    Signal("Fi_xy_max", 2, "N", "anti-windup limit of the x, y integral forces", 30.0, 0.0, 1e4),
    Signal("Ki_att", 3, "N.m/(rad.s)", "integral gain on body attitude (roll pitch yaw); 0 = off",
           (400.0, 300.0, 200.0), 0.0, 1e5),
    Signal("Mi_max", 3, "N.m", "anti-windup limit of the attitude integral moments", (15.0, 15.0, 10.0), 0.0, 1e3),
    Signal("int_gate_rate", 2, "m/s|rad/s", "the pose integrators are frozen while a prefiltered command rate "
           "(position, attitude) exceeds this", (0.002, 0.02), 0.0, 1e3),
    Signal("cmd_ff", 1, "1", "feed-forward of the prefiltered command's rate (dampers) and acceleration "
           "(m_est_online): 1 on, 0 = the paper's dampers on absolute velocity", 1.0, 0.0, 1.0),
    Signal("m_est", 1, "kg", "estimated supported mass (gravity feed-forward)", _ROBOT_MASS, 0.0, 200.0),
    Signal("n_min", 1, "1", "lower bound of each stance leg's load share", 0.02, 0.0, 0.15),
    Signal("mu", 1, "1", "friction coefficient used for the friction pyramid", 0.8, 0.05, 2.0),
    Signal("n_star", N_LEGS, "1", "desired load share per leg (normalised over stance legs); corner legs "
           "loaded more than the paper's 1/L (docs/controller.md, the default parameters)",
           (0.185, 0.13, 0.185, 0.185, 0.13, 0.185), 0.0, 1.0),
    Signal("sample_period", 1, "s", "controller sample period (outputs held between samples)", 0.005, 1e-4, 0.1),
    Signal("Fz_min", 1, "N", "minimum total vertical force (Fz is clamped and flagged below it)", 10.0, 0.0, 1e3),
    Signal("cmd_omega", 1, "rad/s", "natural frequency of the critically damped posture-command prefilter",
           8.0, 0.1, 100.0),
    Signal("transition_time", 1, "s", "load ramp time for lift-off and touch-down", 0.3, 0.0, 5.0),
    Signal("touchdown_height", 1, "m", "a touching-down leg's stance weight rises only once its foot centre is "
           "less than this above the stance feet's plane (touch-down by kinematics)", 0.001, 1e-4, 1.0),
    Signal("swing_Kp", 1, "N/m", "swing-foot Cartesian virtual spring", 600.0, 0.0, 1e4),
    Signal("swing_Kd", 1, "N.s/m", "swing-foot Cartesian virtual damper", 4.0, 0.0, 1e3),
    Signal("null_Kp", 1, "N.m/rad", "null-space joint stiffness on redundant legs toward the nominal pose", 1.0,
           0.0, 100.0),
    Signal("null_Kd", 1, "N.m.s/rad", "null-space joint damping on redundant legs", 0.01, 0.0, 10.0),
    Signal("gravity_comp", 1, "1", "leg-gravity compensation and COM moment feed-forward on (1) or off (0)",
           1.0, 0.0, 1.0),
    Signal("attitude_source", 1, "1", "body roll and pitch from: 0 the stance feet (the paper), 1 the attitude "
           "sensor (imu_rpy, imu_omega), 2 both blended with imu_blend", 0.0, 0.0, 2.0),
    Signal("imu_blend", 1, "1", "weight of the attitude sensor when attitude_source = 2 (1 - weight: the feet)",
           0.5, 0.0, 1.0),
    Signal("attitude_reference", 1, "1", "roll and pitch commands relative to: 0 gravity (level the body; needs "
           "the attitude sensor on a slope), 1 the stance feet's support plane (conform to the terrain)",
           0.0, 0.0, 1.0),
    # Actuator curve, mean cylinder force F(d) = F_lo + (F_hi - F_lo) / (1 + exp(-k (d - d0))) over duty d.
    # Start values are read from controller/data/actuator_curve.json (the fit of the exported pneumatic model,
    # rewritten by ``python -m pneumatics_modelica_export.curve --write``).
    Signal("act_F_lo", 1, "N", "actuator curve: lower asymptote of the mean cylinder force", _CURVE["F_lo"], -1e4, 0.0),
    Signal("act_F_hi", 1, "N", "actuator curve: upper asymptote of the mean cylinder force", _CURVE["F_hi"], 0.0, 1e4),
    Signal("act_k", 1, "1", "actuator curve: logistic steepness in duty", _CURVE["k"], 0.1, 100.0),
    Signal("act_d0", 1, "1", "actuator curve: logistic midpoint in duty", _CURVE["d0"], 0.0, 1.0),
    # walking (docs/walking.md, the parameters)
    Signal("gait_transition_time", 1, "s", "load ramp time of lift-off and touch-down while walking "
           "(transition_time applies while stopped)", 0.08, 0.005, 1.0),
    Signal("swing_time_min", 1, "s", "shortest swing; step_freq is reduced (GAIT_LIMITED) so that both load "
           "ramps and this swing fit in the gait's swing window (docs/walking.md: why 0.25 s)", 0.25, 0.02, 2.0),
    Signal("swing_press_depth", 1, "m", "the swing ends this far below the expected ground, and a sensed "
           "contact freezes the target this far below the foot: the swing spring presses the foot down",
           0.005, 0.0, 0.05),
    Signal("touchdown_sense_height", 1, "m", "touch-down is sensed when the descending swing foot is held more "
           "than this above its target and has stopped descending", 0.004, 0.0005, 0.05),
    Signal("touchdown_press_force", 1, "N", "least downward force of the swing spring on a descending swing "
           "foot once its target has come down past it (the descent half of the swing and after): more than the "
           "legs' piston friction holds, so a foot that stops is held by the ground, not by friction; 0 = off "
           "(docs/walking.md: why 25 N)", 25.0, 0.0, 200.0),
    Signal("touchdown_press_time", 1, "s", "touch-down evidence counts only this long after the swing's apex: "
           "the least press must first be built by the actuators (their lag) and have turned the foot down; 0 = from "
           "the apex (docs/walking.md: why 0.06 s)", 0.06, 0.0, 1.0),
    Signal("touchdown_descent_rate", 1, "m/s", "after the swing time without contact the target keeps "
           "descending at this rate (late touch-down)", 0.05, 0.001, 1.0),
    Signal("touchdown_depth_max", 1, "m", "deepest target below the expected ground; reached without contact "
           "the leg is loaded anyway (TOUCHDOWN_MISSED)", 0.04, 0.0, 0.2),
    Signal("walk_accel", 2, "m/s2|rad/s2", "acceleration limits of the walking velocity command (linear, yaw)",
           (0.2, 0.5), 0.001, 100.0),
    Signal("max_stride", 1, "m", "largest stride |v + omega x neutral| beta / f of any foot (the legs' "
           "workspace; docs/walking.md derives the default from the joint limits)", 0.09, 0.0, 0.5),
)


# The controller's memory (the only state: filters, integrator, ramps, sample clock, held outputs).
# posture_step(u, p, m) -> (y, m_next); initialise m with defaults(MEMORY).
MEMORY: tuple[Signal, ...] = (
    Signal("clock", 1, "s", "time accumulated since the last sample"),
    Signal("started", 1, "1", "0 until the first sample has been computed"),
    Signal("y_held", sum(s.size for s in OUTPUTS), "various", "outputs of the last sample (sample-and-hold)"),
    Signal("cmd_filt", 6, "m|rad", "prefiltered posture command (critically damped)"),
    Signal("cmd_rate", 6, "m/s|rad/s", "rate of the prefiltered posture command"),
    Signal("z_int", 1, "N", "height integral force (anti-windup limited)"),
    Signal("xy_int", 2, "N", "body x, y integral forces (anti-windup limited)"),
    Signal("att_int", 3, "N.m", "attitude integral moments (roll pitch yaw, anti-windup limited)"),
    Signal("w_ramp", N_LEGS, "1", "ramped stance weight per leg (lift-off/touch-down load ramps)", 1.0),
    Signal("att_prev", 2, "rad", "previous roll, pitch estimate (held in degraded mode, rolling-foot normal)"),
    # walking: gait stage (controller/gait.py) and leg odometry (controller/pose.py)
    Signal("gait_Phi", 1, "1", "global gait phase in [0, 1)"),
    Signal("walk_state", 1, "1", "0 stopped, 1 walking, 2 stopping"),
    Signal("leg_state", N_LEGS, "1", "per leg: 0 stance, 1 lift-off, 2 swing, 3 touch-down"),
    Signal("swing_clock", N_LEGS, "s", "time since the leg's swing began"),
    Signal("foot_mem", 3 * N_LEGS, "m", "per leg: the lift-off foot position (swing) or the frozen target "
           "(touch-down), body frame"),
    Signal("td_count", N_LEGS, "1", "samples in a row with touch-down evidence"),
    Signal("lift_pending", N_LEGS, "1", "1: the leg's swing window began and it has not lifted yet"),
    Signal("stop_step", N_LEGS, "1", "1: the leg's current step is its last one of a stop (v = 0)"),
    Signal("stop_done", N_LEGS, "1", "1: the leg has made its last step of a stop"),
    Signal("td_missed", N_LEGS, "1", "1: the leg is touching down after a missed contact"),
    Signal("vel_filt", 3, "m/s|m/s|rad/s", "acceleration-limited walking velocity command"),
    Signal("travel", 3, "m|m|rad", "commanded travel x, y, yaw (odometry frame)"),
    Signal("anchors", 2 * N_LEGS, "m", "per leg the foot's world anchor (x, y) of the leg odometry"),
    Signal("odo_prev", 5, "m|m|rad|1|1", "previous odometry x, y, yaw, cos yaw, sin yaw", (0.0, 0.0, 0.0, 1.0, 0.0)),
    Signal("plane_prev", 3, "1|1|m", "previous support plane z = a x + b y + d of the contact points in B"),
)


def layout(signals: Sequence[Signal]) -> dict[str, slice]:
    """Slices of each signal in the flat vector that concatenates ``signals`` in order."""
    out: dict[str, slice] = {}
    k = 0
    for s in signals:
        out[s.name] = slice(k, k + s.size)
        k += s.size
    return out


def total_size(signals: Sequence[Signal]) -> int:
    """Length of the flat vector of ``signals``."""
    return sum(s.size for s in signals)


def defaults(signals: Sequence[Signal]) -> np.ndarray:
    """Flat vector of default (start) values."""
    return np.concatenate([s.start_vector() for s in signals])


def standing_input(robot: RobotDescription) -> np.ndarray:
    """The input vector of standing still in ``robot``'s nominal pose: the INPUTS defaults (every leg in
    stance, no pose command, zero joint rates) with the joint angles at the description's nominal pose and
    each leg's swing target at its nominal foot position (a leg switched to swing then holds its foot).

    The one definition of the standing input: the Python wrapper's default inputs, the sanitiser's safe
    values, the generated C's ``r3pc_input_standing`` and the PostureController FMU's start values."""
    u = defaults(INPUTS)
    lay = layout(INPUTS)
    q = np.asarray(robot.nominal_q, dtype=float)
    if q.size != lay["q"].stop - lay["q"].start:
        raise ValueError(f"standing_input: the description has {q.size} joints, the interface {N_JOINTS}; "
                         "fix N_JOINTS or the description")
    u[lay["q"]] = q
    u[lay["swing_target"]] = np.asarray(robot.foot_positions(q), dtype=float).reshape(-1)
    return u
