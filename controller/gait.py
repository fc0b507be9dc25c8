"""The gait stage of the step (docs/walking.md): gait phase, per-leg state machine, footholds, swing
trajectories and the walking velocity command, as CasADi SX expressions evaluated once per sample.

The gaits are the rows of :mod:`controller.gait_table`; the stage selects a row's constants (duty factor,
phase offsets) by the ``gait`` input. While ``walk_state != 0`` the stage owns every leg's stance weight
and swing target; the step's load ramps (``w_ramp``) then run with ``gait_transition_time`` and the
touch-down by kinematics is replaced by the stage's own contact decision.

Leg states: 0 STANCE, 1 LIFTOFF, 2 SWING, 3 TOUCHDOWN. Touch-down is sensed from the controller's own
inputs only: the foot position and velocity from the kinematics (q, qd) against the target the stage
commands and against the loaded feet's velocity. The gait phase waits while a leg is late (still off the
ground with its phase back in its stance window), so that a late touch-down delays the whole schedule
instead of breaking its order.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .description import RobotDescription
from .gait_table import GAITS, LEG_ORDER

STANCE, LIFTOFF, SWING, TOUCHDOWN = 0, 1, 2, 3
MIN_LOADED = 3  # legs: a leg lifts only if at least this many stay in stance
SWING_MARGIN_SAMPLES = 2  # samples of slack left in the swing window (the next lift waits for the touch-down)
TD_CONFIRM = 3  # samples in a row of touch-down evidence before a contact counts
TD_VZ = 0.02  # m/s: a foot whose centre descends slower than this "is no longer descending"
TD_VXY = 0.20  # m/s: a foot whose centre moves slower than this over the ground (B's x-y, relative to the
#                loaded feet) "has stopped"; a landed foot moves below 0.03 m/s (99 % of samples in `walk`)
PHASE_TOL = 1e-6  # 1: phase comparisons at the walk's start (see leg_kernel)
W_EPS = 1e-9  # 1: a ramp within this of its end counts as done
STRIDE_TINY = 1e-12  # m: floor of the stride in the clamp's division


def min_jerk(s):
    """Minimum-jerk (quintic) blend h(s) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]: h(0) = 0, h(1) = 1 with zero
    first and second derivatives at both ends."""
    s3 = s * s * s
    return s3 * (10 + s * (-15 + 6 * s))


def neutral_points(robot: RobotDescription) -> np.ndarray:
    """Per leg (6 x 3) the neutral foot position: the foot-sphere centre of the standing pose in B."""
    return np.asarray(robot.foot_positions(robot.nominal_q), dtype=float)


def foothold_xy(neutral_xy, vel, half_stance):
    """The touch-down point (x, y) in B: the neutral point shifted by half a stance's travel,
    x_td = neutral + (v + omega x neutral) beta / (2 f), so that the stance foot then moves symmetrically
    about the neutral point. ``vel`` = (v_x, v_y, omega), ``half_stance`` = beta / (2 f)."""
    u = ca.vertcat(vel[0] - vel[2] * neutral_xy[1], vel[1] + vel[2] * neutral_xy[0])
    return neutral_xy + u * half_stance


def swing_point(p0, p1, z_apex, z_end, s):
    """The swing trajectory at normalised time ``s`` in [0, 1]: horizontal min-jerk from ``p0`` (the
    lift-off point) to ``p1`` (the foothold's x, y); vertical min-jerk from p0_z up to ``z_apex`` over
    the first half and down to ``z_end`` over the second (position, velocity and acceleration continuous
    at the apex)."""
    h = min_jerk(s)
    xy = p0[:2] + (p1[:2] - p0[:2]) * h
    first = s < 0.5
    hv = min_jerk(2 * s - (1 - first))
    z = _sel(first, p0[2] + (z_apex - p0[2]) * hv, z_apex + (z_end - z_apex) * hv)
    return ca.vertcat(xy, z)


def _frac(x):
    """frac(x) for x in [0, 2) (phases and offsets are in [0, 1), a sample's advance is below 1): x - 1 where
    x >= 1, exactly x - floor(x) there, without the floor (a library call on the Cortex-M4F)."""
    return x - (x >= 1)


def _or(a, b):
    """OR of 0/1 numbers."""
    return a + b - a * b


def _sel(c, x, y):
    """x where the 0/1 number c is 1, else y (exact for finite x, y)."""
    return c * x + (1 - c) * y


def _select(onehot, values):
    return sum(o * v for o, v in zip(onehot, values))


#: the per-leg inputs of :func:`leg_kernel`, in order, with their sizes
LEG_INPUTS = (("state", 1), ("td_done", 1), ("avail", 1), ("w_prev", 1), ("foot", 3), ("foot_v", 3),
              ("foot_mem", 3), ("swing_clock", 1), ("td_count", 1), ("stop_step", 1), ("stop_done", 1),
              ("td_missed", 1), ("lift_pending", 1), ("offset", 1), ("neutral", 2), ("radius", 1),
              ("swing_target", 3), ("stance_weight", 1))
#: the shared inputs of :func:`leg_kernel`, in order, with their sizes
SHARED_INPUTS = (("vel", 3), ("beta", 1), ("half_stance", 1), ("t_sw", 1), ("inv_t_sw", 1), ("plane", 3), ("sec", 1), ("swing_height", 1),
                 ("swing_press_depth", 1), ("touchdown_sense_height", 1), ("touchdown_descent_rate", 1),
                 ("touchdown_depth_max", 1), ("press_depth", 1), ("press_time", 1), ("restart", 1), ("stopping", 1), ("v_zero", 1), ("active", 1),
                 ("ts", 1), ("rate", 1), ("phi0", 1), ("phi1", 1), ("start", 1), ("go", 1), ("stance_v", 2),
                 ("stance_p", 2))
#: the outputs of :func:`leg_kernel`, in order
LEG_OUTPUTS = ("state", "clock", "mem", "count", "pending", "stop_step", "stop_done", "missed", "target", "sw",
               "lift")
_CACHE: dict[bool, ca.Function] = {}


def _unpack(vec, table):
    out, k = {}, 0
    for name, n in table:
        out[name] = vec[k] if n == 1 else vec[k:k + n]
        k += n
    return out


def leg_kernel(call: bool = False) -> ca.Function:
    """``gait_leg(leg_in, shared) -> LEG_OUTPUTS``: one leg's sample of the gait (the same arithmetic for
    every leg; ``call``: never inlined, one body in the generated C). Inputs as in LEG_INPUTS and
    SHARED_INPUTS: ``td_done`` says the leg's touch-down ramp ends now, ``avail`` how many legs stay loaded
    besides this one if it lifts (the legs before it in LEG_ORDER already decided).

    The swing window begins (``lift_pending``) when the leg's phase frac(Phi + offset) enters
    [beta, 1); a pending leg in stance lifts if at least MIN_LOADED legs stay loaded (and, while stopping,
    if it has not made its last step yet). Lift-off ramp -> swing (the lift-off point captured) -> swing
    trajectory to the foothold -> contact (early) or deepest target (late, missed) -> touch-down ramp ->
    stance. Contact evidence: in the descent, after the press had its time, the foot held above its target,
    not descending, and stopped over the ground (its velocity in B's x-y within TD_VXY of a point fixed to the
    ground, given by the loaded feet's mean velocity ``stance_v`` at their mean position ``stance_p`` and the
    commanded yaw rate)."""
    if call in _CACHE:
        return _CACHE[call]
    li = ca.SX.sym("leg_in", sum(n for _, n in LEG_INPUTS))
    sh = ca.SX.sym("shared", sum(n for _, n in SHARED_INPUTS))
    L, G = _unpack(li, LEG_INPUTS), _unpack(sh, SHARED_INPUTS)
    # flags are 0/1 numbers (memory flags, shared flags, comparisons): AND is a product, NOT 1 - x, and a
    # selection c x + (1 - c) y (exact for finite values): a few FPU operations instead of branches
    st, td_done, w_prev, foot, foot_mem = L["state"], L["td_done"], L["w_prev"], L["foot"], L["foot_mem"]
    active, rate, stopping, restart, start = G["active"], G["rate"], G["stopping"], G["restart"], G["start"]
    is_st, is_td = st < 0.5, st > 2.5
    is_lo = (st > 0.5) * (st < 1.5)
    is_sw = (st > 1.5) * (1 - is_td)
    # swing window edge -> pending; lift if pending, allowed and enough legs stay loaded
    beta = G["beta"]
    ph_prev = _frac(G["phi0"] + L["offset"])
    ph_now = _frac(G["phi1"] + L["offset"])
    # at the start a window beginning exactly now is not yet entered: phases and duty factors are multiples of
    # 1 / period apart, PHASE_TOL is far below that and above the float rounding of a phase (the target's C)
    in_prev = ph_prev >= beta + start * PHASE_TOL
    edge = active * (ph_now >= beta) * (1 - in_prev)
    pending = active * _or(L["lift_pending"] * (1 - start), edge)
    stop_done_prev = L["stop_done"] * (1 - restart)
    may_step = _or(G["go"], stopping * (1 - stop_done_prev))
    lift = is_st * pending * may_step * active * (L["avail"] >= MIN_LOADED)
    # lift-off ramp finished this sample -> swing, capturing the lift-off point
    to_swing = is_lo * (w_prev - rate <= W_EPS)
    p0 = _sel(to_swing, foot, foot_mem)
    t = (1 - to_swing) * (L["swing_clock"] + G["ts"])
    t_sw = G["t_sw"]
    s = t * G["inv_t_sw"]
    # foothold: neutral point shifted by the velocity, on the expected ground (sphere centre)
    pl = G["plane"]
    p1 = foothold_xy(L["neutral"], G["vel"], G["half_stance"])
    z_ground = pl[0] * p1[0] + pl[1] * p1[1] + pl[2] + L["radius"] * G["sec"]
    z_end = z_ground - G["swing_press_depth"]
    z_apex = ca.fmax(p0[2], z_ground) + G["swing_height"]
    z_deep = ca.fmin(z_ground - G["touchdown_depth_max"], z_end)
    late = s > 1
    nominal = swing_point(p0, p1, z_apex, z_end, ca.fmin(s, 1))
    late_z = ca.fmax(z_end - G["touchdown_descent_rate"] * (t - t_sw), z_deep)
    traj_z = _sel(late, late_z, nominal[2])
    # guarded descent: once the descending target has come down past the foot (the foot lags), the target
    # stays at least press_depth (touchdown_press_force over the swing spring) below the foot, never below the
    # deepest target: the foot is pressed down by more than the pistons' friction holds, so a foot that stops
    # is held by the ground, not by friction. Meanwhile the horizontal target is the foot itself: the lateral
    # spring does not swing the pressed foot about (the joints deliver its pull 20-40 ms late) nor drag a
    # landed one, so that a landed foot comes to rest and its contact is sensed
    z_guard = ca.fmax(foot[2] - G["press_depth"], z_deep)
    guard = (s >= 0.5) * (traj_z < foot[2])
    traj = ca.vertcat(_sel(guard, foot[:2], nominal[:2]), _sel(guard, ca.fmin(traj_z, z_guard), traj_z))
    # contact: in the descent, once the press had press_time to build and turn the foot down (the actuators'
    # lag), the foot held above its target, no longer descending and stopped over the ground, TD_CONFIRM
    # samples. A point fixed to the ground moves through B as the loaded feet do: their mean velocity v_st
    # at their mean point p_st, minus omega x (foot - p_st) with the commanded yaw rate omega
    swinging = is_sw + to_swing  # exclusive
    st_v, st_p, om = G["stance_v"], G["stance_p"], G["vel"][2]
    vg = ca.vertcat(L["foot_v"][0] - st_v[0] - om * (foot[1] - st_p[1]),
                    L["foot_v"][1] - st_v[1] + om * (foot[0] - st_p[0]))
    stopped = (L["foot_v"][2] > -TD_VZ) * (vg[0] ** 2 + vg[1] ** 2 < TD_VXY ** 2)
    evidence = (swinging * (t >= 0.5 * t_sw + G["press_time"]) * (foot[2] - traj[2] > G["touchdown_sense_height"])
                * stopped)
    count = (L["td_count"] + 1) * evidence
    contact = count >= TD_CONFIRM
    missed = late * (late_z <= z_deep + 1e-12) * (1 - contact)  # the search's own depth, not the guard's
    touch = swinging * _or(contact, missed)
    frozen = _sel(contact, foot - ca.vertcat(0, 0, G["swing_press_depth"]), ca.vertcat(traj[:2], traj_z))
    nxt = _sel(lift, LIFTOFF, _sel(td_done, STANCE, _sel(touch, TOUCHDOWN, _sel(to_swing, SWING, st))))
    nxt = active * nxt  # STANCE (0) when the gait does not own the legs
    in_sw = swinging * (1 - touch)
    mem = _sel(touch, frozen, _sel(in_sw, p0, foot_mem))
    held = _or(touch, is_td * (1 - td_done))
    target = _sel(active, _sel(in_sw, traj, _sel(held, mem, foot)), L["swing_target"])
    sw = _sel(active, _or(nxt < 0.5, nxt > 2.5), L["stance_weight"])  # stance, touch-down: 1
    stop_step = _sel(lift, stopping * G["v_zero"], L["stop_step"] * (1 - restart))
    outs = [nxt, in_sw * t, mem, count * in_sw, pending * (1 - lift), stop_step * (1 - td_done) * active,
            _or(stop_done_prev, td_done * stop_step) * stopping,
            _or(L["td_missed"] * (1 - td_done), touch * missed) * active, target, sw, lift]
    opts = {"never_inline": True} if call else {}
    _CACHE[call] = ca.Function("gait_leg", [li, sh], ca.cse(outs), ["leg_in", "shared"], list(LEG_OUTPUTS), opts)
    return _CACHE[call]


def gait_stage(robot: RobotDescription, U: dict, P: dict, M: dict, feet_b, foot_vel_b, w_prev, ts,
               calls: bool = False) -> dict:
    """One sample of the gait (docs/walking.md). ``U``, ``P``, ``M``: the step's inputs, parameters and
    memory by name; ``feet_b``, ``foot_vel_b``: 3 x 6 foot-sphere centres and their velocities J qd in B;
    ``w_prev``: the ramped stance weights before this sample; ``ts``: the sample period.

    Returns the commanded stance weights ``sw`` (6), the swing targets ``target`` (3 x 6), ``active``
    (the gait owns the legs), the ramp ``rate`` per sample, the walking velocity ``vel`` (3, body frame),
    the travel ``travel`` (3) and its rate in the odometry frame ``travel_rate`` (3), the flags
    ``limited``, ``missed`` and ``start`` (the walk starts this sample: the odometry re-anchors its feet) and
    the next gait memory ``mem`` by MEMORY name. ``calls``: the per-leg
    arithmetic stays a call of :func:`leg_kernel` (one body in the generated C)."""
    assert tuple(leg.name for leg in robot.legs) == LEG_ORDER, "the gait table's leg order is LEG_ORDER"
    n_legs = len(robot.legs)
    g = U["gait"]
    onehot = [(g >= k - 0.5) * (g < k + 0.5) if k < len(GAITS) - 1 else (g >= k - 0.5) for k in range(len(GAITS))]
    beta = _select(onehot, [gt.duty_factor for gt in GAITS])
    offs = [_select(onehot, [gt.offsets[l] for gt in GAITS]) for l in range(n_legs)]
    gtt = P["gait_transition_time"]
    # --- step frequency: the swing window must hold both load ramps, the shortest swing and the margin
    window = 1 - beta
    margin = SWING_MARGIN_SAMPLES * ts
    f_req = U["step_freq"]
    f_lim = window / (2 * gtt + P["swing_time_min"] + margin)
    f_limited = f_req > f_lim
    freq = ca.fmin(f_req, f_lim)
    t_sw = window / freq - 2 * gtt - margin
    # --- walk state
    walk_in = U["walk"] > 0.5
    ws_prev = M["walk_state"]
    # (0/1 numbers for the flags, as in leg_kernel)
    stopped, stopping = ws_prev < 0.5, ws_prev > 1.5
    walking = (1 - stopped) * (1 - stopping)
    all_loaded = ca.mmin(w_prev) >= 1 - 1e-6
    all_stance = ca.mmax(M["leg_state"]) < 0.5
    stop_over = stopping * ca.mmin(M["stop_done"]) * all_stance * all_loaded
    start = stopped * walk_in * all_loaded
    ws_next = _sel(start, 1, _sel(walking * (1 - walk_in), 2, _sel(stopping * walk_in, 1, (1 - stop_over) * ws_prev)))
    active = ws_next > 0.5
    go = active * (ws_next < 1.5)  # walking (not stopping)
    restart = stopping * walk_in  # a stop given up: the legs step on normally
    rate = ts / ca.fmax(_sel(active, gtt, P["transition_time"]), ts)
    # --- phase
    phi0 = (1 - start) * M["gait_Phi"]
    # a leg still off the ground (lift-off, swing, touch-down) whose phase is back in its stance window is
    # late: the phase waits for it (the other legs' windows with it), so a late touch-down delays the
    # schedule instead of letting the next legs lift one by one as the late ones load
    ls_p = M["leg_state"]
    late = ca.mmax(ca.vertcat(*[(ls_p[l] > 0.5) * (_frac(phi0 + offs[l]) < beta) for l in range(n_legs)]))
    phi1 = _sel(active, _frac(phi0 + freq * ts * (1 - late)), phi0)
    # --- velocity command: clamped to the stride limit, acceleration limited
    neutral = neutral_points(robot)
    vc = U["vel_cmd"]
    stride2 = [(vc[0] - vc[2] * neutral[l, 1]) ** 2 + (vc[1] + vc[2] * neutral[l, 0]) ** 2 for l in range(n_legs)]
    stride = ca.sqrt(ca.mmax(ca.vertcat(*stride2))) * beta / freq
    v_limited = stride > P["max_stride"] * (1 + 1e-9)
    v_lim = vc * _sel(v_limited, P["max_stride"] / ca.fmax(stride, STRIDE_TINY), 1)
    v_target = go * v_lim
    acc = ca.vertcat(P["walk_accel"][0], P["walk_accel"][0], P["walk_accel"][1]) * ts
    v_prev = M["vel_filt"]
    vel = active * (v_prev + ca.fmin(ca.fmax(v_target - v_prev, -acc), acc))
    v_zero = ca.mmax(ca.fabs(vel)) < 1e-12
    # --- travel (odometry frame)
    psi = M["travel"][2]
    cp, sp = ca.cos(psi), ca.sin(psi)
    travel_rate = ca.vertcat(cp * vel[0] - sp * vel[1], sp * vel[0] + cp * vel[1], vel[2])
    travel = M["travel"] + travel_rate * ts
    # --- expected ground: the previous support plane of the contact points in B, z = a x + b y + d
    pl = M["plane_prev"]
    centre_lift = np.array([leg.foot_radius for leg in robot.legs])
    sec = ca.sqrt(1 + pl[0] ** 2 + pl[1] ** 2)  # the sphere centre lies r |(-a, -b, 1)| above the plane in z
    # --- per-leg state machine (legs in LEG_ORDER; a leg lifts only if MIN_LOADED others stay loaded)
    ls_prev = M["leg_state"]
    td_done = [(ls_prev[l] > 2.5) * (w_prev[l] + rate >= 1 - W_EPS) for l in range(n_legs)]
    loaded = sum((ls_prev[l] < 0.5) + td_done[l] for l in range(n_legs))  # exclusive
    kern = leg_kernel(calls)
    # the loaded feet's mean velocity and position in B, weighted by their stance weights (none: zeros)
    w_inv = 1 / ca.fmax(ca.sum1(w_prev), 1e-9)
    shared = ca.vertcat(vel, beta, beta / (2 * freq), t_sw, 1 / t_sw, pl, sec, U["swing_height"], P["swing_press_depth"],
                        P["touchdown_sense_height"], P["touchdown_descent_rate"], P["touchdown_depth_max"],
                        P["touchdown_press_force"] / ca.fmax(P["swing_Kp"], 1e-9), P["touchdown_press_time"],
                        restart, ws_next > 1.5, v_zero, active, ts, rate, phi0, phi1, start, go,
                        ca.mtimes(foot_vel_b[:2, :], w_prev) * w_inv, ca.mtimes(feet_b[:2, :], w_prev) * w_inv)
    out = {k: [] for k in LEG_OUTPUTS}
    lifted = 0
    for l in range(n_legs):
        leg_in = ca.vertcat(ls_prev[l], td_done[l], loaded - lifted - 1, w_prev[l], feet_b[:, l], foot_vel_b[:, l],
                            M["foot_mem"][3 * l:3 * l + 3], M["swing_clock"][l], M["td_count"][l], M["stop_step"][l],
                            M["stop_done"][l], M["td_missed"][l], M["lift_pending"][l], offs[l],
                            ca.DM(neutral[l, :2]), centre_lift[l], U["swing_target"][3 * l:3 * l + 3],
                            U["stance_weight"][l])
        res = dict(zip(LEG_OUTPUTS, kern(leg_in, shared)))
        lifted = lifted + res["lift"]
        for key in LEG_OUTPUTS:
            out[key].append(res[key])
    states = ca.vertcat(*out["state"])
    sw = ca.vertcat(*out["sw"])
    target = ca.horzcat(*out["target"])
    missed_any = ca.mmax(ca.vertcat(*out["missed"]))
    mem = {
        "gait_Phi": active * phi1,
        "walk_state": ws_next,
        "leg_state": states,
        "swing_clock": ca.vertcat(*out["clock"]),
        "foot_mem": ca.vertcat(*out["mem"]),
        "td_count": ca.vertcat(*out["count"]),
        "lift_pending": ca.vertcat(*out["pending"]),
        "stop_step": ca.vertcat(*out["stop_step"]),
        "stop_done": ca.vertcat(*out["stop_done"]),
        "td_missed": ca.vertcat(*out["missed"]),
        "vel_filt": vel,
        "travel": travel,
    }
    return dict(sw=sw, target=target, active=active, rate=rate, vel=vel, travel=travel, start=start,
                travel_rate=travel_rate * active, limited=active * _or(f_limited, v_limited),
                missed=missed_any, phase=mem["gait_Phi"], walk_state=ws_next, mem=mem)
