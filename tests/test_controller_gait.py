"""The gait stage (controller/gait.py, docs/walking.md) against closed forms: the gait table, the swing
trajectory and the foothold of the leg kernel, and the leg state machine on the CasADi step in a kinematic
world (tests/_gait_support.py) where a swing foot meets the ground early, late or not at all."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from controller import interface as itf
from controller.gait import (LEG_INPUTS, LEG_OUTPUTS, SHARED_INPUTS, SWING_MARGIN_SAMPLES, TD_CONFIRM, leg_kernel, min_jerk,
                             neutral_points)
from controller.gait_table import GAITS, LEG_ORDER, RIPPLE, TRIPOD, WAVE

from _controller_support import posture_step, robot
from _gait_support import KinematicWorld

P0 = dict(zip([s.name for s in itf.PARAMS], [s.start_vector() for s in itf.PARAMS]))
TS = float(P0["sample_period"][0])
P0_STEP_FREQ = float(itf.defaults(itf.INPUTS)[itf.layout(itf.INPUTS)["step_freq"]][0])  # Hz


@functools.lru_cache(maxsize=None)
def step_fn():
    return posture_step("compact")


# --- the gait table ---------------------------------------------------------------------------------------

def test_duty_factors_and_offsets_follow_the_integer_table():
    assert TRIPOD.duty_factor == 0.5 and RIPPLE.duty_factor == pytest.approx(2 / 3) and WAVE.duty_factor == pytest.approx(5 / 6)
    for g in GAITS:
        for leg, m in enumerate(g.offset_multiplier):
            assert g.offsets[leg] == pytest.approx((m * g.phase_offset % g.period) / g.period)


def _swing_set(g, phase):
    return {LEG_ORDER[l] for l in range(6) if g.in_swing_window(l, phase)}


def test_stance_set_at_every_phase():
    phases = (np.arange(1200) + 0.5) / 1200
    for g in GAITS:
        n_swing = {TRIPOD: 3, RIPPLE: 2, WAVE: 1}[g]
        for ph in phases:
            swing = _swing_set(g, ph)
            assert len(swing) == n_swing, (g.name, ph, swing)
            # the swing window of each leg is [swing_start, swing_start + (1 - beta)) in the global phase
            for l in range(6):
                start = g.swing_start(l)
                inside = (ph - start) % 1.0 < 1 - g.duty_factor
                assert (LEG_ORDER[l] in swing) == inside


def test_tripod_sets_alternate():
    a, b = {"LF", "RM", "LR"}, {"RF", "LM", "RR"}
    for ph in (np.arange(100) + 0.5) / 100:
        assert _swing_set(TRIPOD, ph) == (b if ph < 0.5 else a)


@pytest.mark.parametrize("g", [RIPPLE, WAVE], ids=lambda g: g.name)
def test_metachronal_back_to_front_sides_in_antiphase(g):
    start = {LEG_ORDER[l]: g.swing_start(l) for l in range(6)}
    for side in "LR":
        r, m, f = (start[side + k] for k in "RMF")
        # within a cycle from the rear leg's swing: rear, then middle, then front
        assert 0 < (m - r) % 1.0 < (f - r) % 1.0
    for k in "FMR":
        assert (start["R" + k] - start["L" + k]) % 1.0 == pytest.approx(0.5)


# --- the leg kernel: swing trajectory and foothold ----------------------------------------------------------

def _kernel_eval(leg_vals: dict, shared_vals: dict) -> dict:
    li = np.concatenate([np.atleast_1d(np.asarray(leg_vals.get(k, np.zeros(n)), dtype=float)) for k, n in LEG_INPUTS])
    sh = np.concatenate([np.atleast_1d(np.asarray(shared_vals.get(k, np.zeros(n)), dtype=float))
                         for k, n in SHARED_INPUTS])
    out = leg_kernel(False)(li, sh)
    return {k: np.array(v).ravel() for k, v in zip(LEG_OUTPUTS, out)}


def _swing_case(vel=(0.08, 0.02, 0.3), beta=0.5, freq=1.0, leg=0, p0=(0.15, 0.17, -0.21), plane=(0.02, -0.01, -0.23),
                swing_height=0.03):
    nt = neutral_points(robot())[leg]
    t_sw = (1 - beta) / freq - 2 * P0["gait_transition_time"][0] - SWING_MARGIN_SAMPLES * TS
    shared = dict(vel=np.array(vel), beta=beta, half_stance=beta / (2 * freq), t_sw=t_sw, inv_t_sw=1 / t_sw, plane=np.array(plane),
                  sec=np.sqrt(1 + plane[0] ** 2 + plane[1] ** 2), swing_height=swing_height,
                  swing_press_depth=P0["swing_press_depth"][0], touchdown_sense_height=1.0,  # never senses contact
                  touchdown_descent_rate=P0["touchdown_descent_rate"][0],
                  touchdown_depth_max=P0["touchdown_depth_max"][0], active=1.0, ts=TS, go=1.0, phi0=0.1, phi1=0.1)
    legv = dict(state=2.0, foot=np.array(p0), foot_mem=np.array(p0), neutral=nt[:2], radius=robot().legs[leg].foot_radius,
                avail=5.0)
    return shared, legv, t_sw, nt


def test_foothold_is_the_neutral_point_shifted_by_half_a_stance():
    for vel, beta, freq, leg in (((0.08, 0.02, 0.3), 0.5, 1.0, 0), ((-0.05, 0.04, -0.5), 2 / 3, 0.7, 4),
                                 ((0.0, 0.0, 0.0), 5 / 6, 0.4, 2)):
        shared, legv, t_sw, nt = _swing_case(vel, beta, freq, leg)
        a, b, d = shared["plane"]
        # at the end of the swing time the target is the foothold: closed form (the foot far below its target,
        # so the guarded descent does not hold the target at the foot)
        low = np.asarray(legv["foot"]) - np.r_[0.0, 0.0, 1.0]
        out = _kernel_eval({**legv, "foot": low, "swing_clock": t_sw - TS}, shared)
        v = np.array(vel)
        x_td = nt[:2] + (v[:2] + v[2] * np.array([-nt[1], nt[0]])) * beta / (2 * freq)
        z_td = a * x_td[0] + b * x_td[1] + d + 0.02 * np.sqrt(1 + a * a + b * b) - P0["swing_press_depth"][0]
        np.testing.assert_allclose(out["target"], np.r_[x_td, z_td], atol=1e-12)
        assert out["state"][0] == 2


def test_swing_trajectory_endpoints_apex_and_smoothness():
    shared, legv, t_sw, nt = _swing_case()
    a, b, d = shared["plane"]
    n = int(round(t_sw / TS))
    pts = []
    low = np.asarray(legv["foot"]) - np.r_[0.0, 0.0, 1.0]  # below the whole trajectory: no guarded descent
    for k in range(n + 1):
        out = _kernel_eval({**legv, "foot": low, "swing_clock": k * TS - TS}, shared)
        pts.append(out["target"])
    pts = np.array(pts)
    p0 = np.array(legv["foot"])
    np.testing.assert_allclose(pts[0], p0, atol=1e-12)  # starts at the lift-off point (foot_mem)
    x_td = pts[-1][:2]
    z_ground = a * x_td[0] + b * x_td[1] + d + 0.02 * np.sqrt(1 + a * a + b * b)
    # apex clearance: at least swing_height above the higher of lift-off height and the ground at the foothold
    assert pts[:, 2].max() >= max(p0[2], z_ground) + shared["swing_height"] - 1e-9
    # continuity of position and velocity: the second difference stays at the size of one sample's
    # acceleration (no jump of the velocity), and the velocity vanishes at both ends
    vel = np.diff(pts, axis=0) / TS
    acc = np.diff(vel, axis=0) / TS
    h = max(p0[2], z_ground) + shared["swing_height"] - min(p0[2], z_ground - shared["swing_press_depth"])
    a_bound = 5.78 * max(h, np.abs(x_td - p0[:2]).max()) / (t_sw / 2) ** 2  # max |h''| of min-jerk is 5.77
    assert np.abs(acc).max() <= 1.05 * a_bound
    assert np.abs(vel[0]).max() < 0.02 and np.abs(vel[-1]).max() < 0.02


def test_min_jerk_closed_form():
    import casadi as ca

    s = ca.SX.sym("s")
    f = ca.Function("h", [s], [min_jerk(s), ca.jacobian(min_jerk(s), s), ca.jacobian(ca.jacobian(min_jerk(s), s), s)])
    for x in (0.0, 1.0):
        h, d1, d2 = (float(v) for v in f(x))
        assert (h, d1, d2) == pytest.approx((x, 0.0, 0.0), abs=1e-12)
    assert float(f(0.5)[0]) == pytest.approx(0.5)


def test_late_target_descends_to_the_deepest_depth_then_misses():
    shared, legv, t_sw, nt = _swing_case()
    rate, depth = P0["touchdown_descent_rate"][0], P0["touchdown_depth_max"][0]
    end = _kernel_eval({**legv, "swing_clock": t_sw - TS}, shared)["target"]
    z_ground = end[2] + P0["swing_press_depth"][0]
    for extra in (0.1, 0.3):
        out = _kernel_eval({**legv, "swing_clock": t_sw - TS + extra}, shared)
        assert out["target"][2] == pytest.approx(max(end[2] - rate * extra, z_ground - depth), abs=1e-12)
        assert out["state"][0] == 2 and out["missed"][0] == 0
    out = _kernel_eval({**legv, "swing_clock": t_sw + depth / rate + 0.05}, shared)
    assert out["state"][0] == 3 and out["missed"][0] == 1 and out["sw"][0] == 1
    assert out["target"][2] == pytest.approx(z_ground - depth, abs=1e-12)


PRESS_FORCE, PRESS_TIME = 25.0, 0.06  # N, s: the guarded descent switched on (its defaults switch it off)


def test_guarded_descent_presses_a_lagging_foot_with_the_least_press_force():
    """Once the descending target has come down past the foot, the target is min(trajectory, max(foot - F/Kp,
    deepest target)): the swing spring Kp (target - foot) presses the foot down with at least
    touchdown_press_force; before the apex, or while the target is still above the foot, the trajectory."""
    shared, legv, t_sw, nt = _swing_case()
    kp, force = P0["swing_Kp"][0], PRESS_FORCE
    d = force / kp
    shared = {**shared, "press_depth": d, "press_time": PRESS_TIME}
    low = np.asarray(legv["foot"]) - np.r_[0.0, 0.0, 1.0]  # a foot far below the target: no guard
    end = _kernel_eval({**legv, "foot": low, "swing_clock": t_sw - TS}, shared)["target"]
    z_deep = end[2] + P0["swing_press_depth"][0] - P0["touchdown_depth_max"][0]
    for frac in (0.25, 0.6, 0.9):
        clock = frac * t_sw - TS
        free = _kernel_eval({**legv, "foot": low, "swing_clock": clock}, shared)["target"]
        for above in (0.002, 0.01, 0.05):  # the foot this far above the trajectory's point (and beside it)
            foot = np.r_[free[:2] + np.array([0.01, -0.02]), free[2] + above]
            out = _kernel_eval({**legv, "foot": foot, "swing_clock": clock}, shared)["target"]
            want = min(free[2], max(foot[2] - d, z_deep)) if frac >= 0.5 else free[2]
            assert out[2] == pytest.approx(want, abs=1e-12)
            # under the guard the horizontal target is the foot itself (no lateral pull on a pressed foot)
            np.testing.assert_allclose(out[:2], foot[:2] if frac >= 0.5 else free[:2], atol=1e-12)
            if frac >= 0.5:  # the spring force on the foot is at least the press force (or the target is deepest)
                assert kp * (foot[2] - out[2]) >= force - 1e-9 or out[2] == pytest.approx(z_deep, abs=1e-12)
        below = np.r_[free[:2] + 0.01, free[2] - 0.01]  # a foot below the descending target: the trajectory
        np.testing.assert_allclose(_kernel_eval({**legv, "foot": below, "swing_clock": clock}, shared)["target"], free,
                                   atol=1e-12)


def test_guarded_descent_does_not_count_as_a_missed_contact():
    """A late foot at the ground under the guard: its target is the deepest one (the press), but the late search
    has not reached that depth, so the leg is not loaded as TOUCHDOWN_MISSED; it keeps swinging until the
    evidence confirms the contact."""
    shared, legv, t_sw, nt = _swing_case()
    shared = {**shared, "press_depth": PRESS_FORCE / P0["swing_Kp"][0], "press_time": PRESS_TIME}
    low = np.asarray(legv["foot"]) - np.r_[0.0, 0.0, 1.0]
    end = _kernel_eval({**legv, "foot": low, "swing_clock": t_sw - TS}, shared)["target"]
    z_deep = end[2] + P0["swing_press_depth"][0] - P0["touchdown_depth_max"][0]
    foot = np.r_[end[:2], end[2] + P0["swing_press_depth"][0]]  # at the expected ground
    out = _kernel_eval({**legv, "foot": foot, "swing_clock": t_sw + 0.1}, shared)
    assert out["target"][2] == pytest.approx(z_deep, abs=1e-12)  # the guard presses down to the deepest target
    assert out["missed"][0] == 0 and out["state"][0] == 2


def _evidence_run(legv, shared, foot, foot_v, clock):
    """The leg's state after TD_CONFIRM samples of the foot held at ``foot`` with velocity ``foot_v`` (B)."""
    count, state = 0.0, 2.0
    for _ in range(TD_CONFIRM):
        out = _kernel_eval({**legv, "state": state, "foot": foot, "foot_v": foot_v, "swing_clock": clock,
                            "td_count": count, "foot_mem": legv["foot"]}, shared)
        clock, count, state = clock + TS, out["count"][0], out["state"][0]
    return state


def _ground_velocity(shared, foot):
    """The velocity in B of the ground point under ``foot``: the loaded feet's mean velocity stance_v minus
    omega x (foot - stance_p), omega the commanded yaw rate (zero vertical velocity)."""
    st_v = np.asarray(shared.get("stance_v", np.zeros(2)))
    r = np.asarray(foot[:2]) - np.asarray(shared.get("stance_p", np.zeros(2)))
    om = shared["vel"][2]
    return np.r_[st_v - om * np.array([-r[1], r[0]]), 0.0]


def test_touchdown_evidence_waits_for_the_press_time_after_the_apex():
    """A foot held still above its target right after the apex (it lags, the press is not built yet) is not a
    contact; the same foot once touchdown_press_time has passed is, after TD_CONFIRM samples."""
    shared, legv, t_sw, nt = _swing_case()
    press_time = PRESS_TIME
    shared = {**shared, "press_depth": PRESS_FORCE / P0["swing_Kp"][0], "press_time": press_time,
              "touchdown_sense_height": P0["touchdown_sense_height"][0]}
    for start, expect in ((0.5 * t_sw, False), (0.5 * t_sw + press_time, True)):
        low = np.asarray(legv["foot"]) - np.r_[0.0, 0.0, 1.0]
        free = _kernel_eval({**legv, "foot": low, "swing_clock": start - TS}, shared)["target"]
        foot = np.r_[free[:2], free[2] + 0.02]  # held still on the ground
        assert (_evidence_run(legv, shared, foot, _ground_velocity(shared, foot), start - TS) == 3) == expect


def test_touchdown_evidence_needs_the_foot_stopped_over_the_ground():
    """A foot held above its target late in the descent counts as a contact only if it moves with the ground:
    its velocity in B's x-y within TD_VXY of a point fixed to the ground, which moves through B as the loaded
    feet do (their mean velocity stance_v at their mean point stance_p, minus omega x (foot - stance_p) for the
    commanded yaw rate omega), and it is not descending faster than TD_VZ."""
    from controller.gait import TD_VXY, TD_VZ

    shared, legv, t_sw, nt = _swing_case(vel=(0.08, 0.0, 0.4))
    shared = {**shared, "press_depth": PRESS_FORCE / P0["swing_Kp"][0], "press_time": PRESS_TIME,
              "touchdown_sense_height": P0["touchdown_sense_height"][0]}
    clock = 0.5 * t_sw + PRESS_TIME + 0.02 - TS
    low = np.asarray(legv["foot"]) - np.r_[0.0, 0.0, 1.0]
    free = _kernel_eval({**legv, "foot": low, "swing_clock": clock}, shared)["target"]
    foot = np.r_[free[:2], free[2] + 0.02]
    st_v = np.array([-0.09, 0.03])
    shared = {**shared, "stance_v": st_v, "stance_p": np.array([0.02, -0.01])}
    ground_v = _ground_velocity(shared, foot)[:2]  # a point of the ground at the foot, in B
    assert np.hypot(*(ground_v - st_v)) > TD_VXY / 4  # the yaw term matters here
    cases = [(np.r_[ground_v, 0.0], True),  # landed: moves with the ground
             (np.r_[ground_v + np.array([0.0, 0.9 * TD_VXY]), 0.0], True),
             (np.r_[ground_v + np.array([-1.1 * TD_VXY, 0.0]), 0.0], False),  # sliding
             (np.r_[ground_v + np.array([0.8, 0.8]) * TD_VXY, 0.0], False),  # |.| = 1.13 TD_VXY
             (np.r_[st_v, 0.0], np.hypot(*(ground_v - st_v)) < TD_VXY),  # the loaded feet's velocity alone
             (np.r_[ground_v, -2 * TD_VZ], False)]  # still descending
    for foot_v, expect in cases:
        assert (_evidence_run(legv, shared, foot, foot_v, clock) == 3) == expect, foot_v


def test_gait_phase_waits_for_a_late_leg():
    """LF's foothold lies in a 2 cm hole: its touch-down comes after its swing window has ended. While LF is off
    the ground with its phase back in its stance window, the gait phase does not advance (the other legs'
    windows wait with it); it advances by f ts per sample otherwise."""
    z_nom = KinematicWorld(step_fn()).z_nom
    x0 = KinematicWorld(step_fn()).feet_w[0, 0] + 0.01
    w = KinematicWorld(step_fn(), ground=lambda l, xy: z_nom - (0.02 if l == 0 and xy[0] > x0 else 0.0))
    log = _walk(w, 330, vel_cmd=[0.08, 0.0, 0.0], gait=0.0)
    waited = 0
    for k in range(1, len(log)):
        prev, now = log[k - 1], log[k]
        late = any(prev["leg_state"][l] > 0.5 and (prev["gait_phase"][0] + TRIPOD.offsets[l]) % 1.0 < 0.5
                   for l in range(6))
        dphi = (now["gait_phase"][0] - prev["gait_phase"][0]) % 1.0
        if prev["walk_state"][0] == 1 and now["walk_state"][0] == 1:
            assert dphi == pytest.approx(0.0 if late else TS * P0_STEP_FREQ, abs=1e-12), k
            waited += late
    assert waited >= 5  # the phase waited for LF at least 5 samples


# --- the state machine on the step in a kinematic world ---------------------------------------------------

def _walk(world: KinematicWorld, n: int, **cmd):
    world.set(walk=1.0, **cmd)
    return world.run(n)


def _events(log, leg):
    """(sample index, new state) of every state change of ``leg`` (from stance before the log)."""
    st = [int(o["leg_state"][leg]) for o in log]
    return [(k, st[k]) for k in range(len(st)) if st[k] != (st[k - 1] if k else 0)]


def test_tripod_lifts_at_the_table_phase_and_stops_in_the_standing_pose():
    w = KinematicWorld(step_fn())
    w.run(2)
    log = _walk(w, 420, vel_cmd=[0.08, 0.0, 0.0], gait=0.0)
    # every lift-off happens at the leg's swing start of the table (within one sample of phase)
    f = 1.0
    for l in range(6):
        for k, s in _events(log, l):
            if s == 1:
                phase = log[k]["gait_phase"][0]
                d = (phase - TRIPOD.swing_start(l)) % 1.0
                assert min(d, 1 - d) <= 1.5 * f * TS + 1e-9, (LEG_ORDER[l], phase)
        # one full step per half cycle: lift-off, swing, touch-down, stance in order
        seq = [s for _, s in _events(log, l)]
        assert seq[:4] == [1, 2, 3, 0] and len(seq) >= 8
    assert all((o["status"][0].astype(int) & itf.Status.TOUCHDOWN_MISSED) == 0 for o in log)
    # at least three legs loaded at every sample
    assert min(np.sum(o["leg_state"] == 0) for o in log) >= 3
    w.set(walk=0.0)
    log2 = w.run(600)
    k_end = next(k for k, o in enumerate(log2) if o["walk_state"][0] == 0)
    assert all(o["walk_state"][0] == 2 for o in log2[:k_end])
    end = log2[k_end]
    assert np.all(end["leg_state"] == 0)
    feet = robot().foot_positions(w.q)
    np.testing.assert_allclose(feet, neutral_points(robot()), atol=2e-3)  # every foot at its neutral point
    # the stop ends standing: every leg loaded, the travel still
    mem = dict(zip([s.name for s in itf.MEMORY], np.split(w.m, np.cumsum([s.size for s in itf.MEMORY])[:-1])))
    np.testing.assert_allclose(mem["w_ramp"], 1.0)
    np.testing.assert_allclose(log2[-1]["travel_cmd"], end["travel_cmd"])


def _first_touchdown(log, leg):
    k_sw = next(k for k, s in _events(log, leg) if s == 2)
    k_td = next(k for k, s in _events(log, leg) if s == 3 and k > k_sw)
    return k_sw, k_td


def _t_sw(gait=TRIPOD, f=1.0):
    return (1 - gait.duty_factor) / f - 2 * P0["gait_transition_time"][0] - SWING_MARGIN_SAMPLES * TS


def test_early_touchdown_on_raised_ground():
    """LF's foothold lies on a 2 cm step: the foot stops on it while its target descends, and the leg
    touches down before the swing time is over, with the target frozen just below the contact point."""
    w0 = KinematicWorld(step_fn())
    x_step = w0.feet_w[0, 0] + 0.01
    z_nom = w0.z_nom
    w = KinematicWorld(step_fn(), ground=lambda l, xy: z_nom + (0.02 if l == 0 and xy[0] > x_step else 0.0))
    log = _walk(w, 200, vel_cmd=[0.08, 0.0, 0.0], gait=0.0)
    k_sw, k_td = _first_touchdown(log, 0)
    assert (k_td - k_sw) * TS < _t_sw() - 0.02
    tgt = log[k_td]["foot_target"][:3]
    assert tgt[2] == pytest.approx(z_nom + 0.02 - P0["swing_press_depth"][0], abs=1e-3)
    assert (int(log[k_td]["status"][0]) & itf.Status.TOUCHDOWN_MISSED) == 0


def test_late_touchdown_in_a_hole_and_missed_in_a_deep_one():
    z_nom = KinematicWorld(step_fn()).z_nom
    x0 = KinematicWorld(step_fn()).feet_w[0, 0] + 0.01
    for depth, missed in ((0.02, False), (0.2, True)):
        w = KinematicWorld(step_fn(), ground=lambda l, xy, d=depth: z_nom - (d if l == 0 and xy[0] > x0 else 0.0))
        log = _walk(w, 330 if not missed else 390, vel_cmd=[0.08, 0.0, 0.0], gait=0.0)
        k_sw, k_td = _first_touchdown(log, 0)
        assert (k_td - k_sw) * TS > _t_sw()  # the swing went on past its time
        tgt = log[k_td]["foot_target"][:3]
        st = int(log[k_td]["status"][0])
        if missed:
            assert st & itf.Status.TOUCHDOWN_MISSED
            assert tgt[2] == pytest.approx(z_nom - P0["touchdown_depth_max"][0], abs=1.5e-3)
        else:
            assert not st & itf.Status.TOUCHDOWN_MISSED
            assert tgt[2] == pytest.approx(z_nom - depth - P0["swing_press_depth"][0], abs=1.5e-3)
        assert int(log[k_td + 1]["leg_state"][0]) == 3  # the load ramp follows


def test_step_frequency_and_speed_are_limited():
    w = KinematicWorld(step_fn())
    log = _walk(w, 60, vel_cmd=[1.0, 0.0, 0.0], gait=2.0, step_freq=1.0)
    f_lim = (1 - WAVE.duty_factor) / (2 * P0["gait_transition_time"][0] + P0["swing_time_min"][0]
                                      + SWING_MARGIN_SAMPLES * TS)
    dphi = np.diff([o["gait_phase"][0] for o in log[5:50]])
    np.testing.assert_allclose(dphi, f_lim * TS, rtol=1e-9)
    assert all(int(o["status"][0]) & itf.Status.GAIT_LIMITED for o in log[1:])
    # the speed limit: the stride |v + omega x n| beta / f of the neutral points at most max_stride
    w.run(400)
    mem = dict(zip([s.name for s in itf.MEMORY], np.split(w.m, np.cumsum([s.size for s in itf.MEMORY])[:-1])))
    assert mem["vel_filt"][0] == pytest.approx(P0["max_stride"][0] * f_lim / WAVE.duty_factor, rel=1e-9)


def test_travel_integrates_the_rate_limited_command():
    w = KinematicWorld(step_fn())
    cmd = np.array([0.04, 0.01, 0.15])
    # the ripple gait at 0.7 Hz, within its frequency limit, and a stride within max_stride: nothing clamps
    log = _walk(w, 300, vel_cmd=list(cmd), gait=1.0, step_freq=0.7)
    assert not any(int(o["status"][0]) & itf.Status.GAIT_LIMITED for o in log)
    # a second implementation of the recurrences: acceleration-limited velocity, travel in the odometry frame
    acc = np.array([P0["walk_accel"][0], P0["walk_accel"][0], P0["walk_accel"][1]]) * TS
    v, x = np.zeros(3), np.zeros(3)
    for o in log:
        v = v + np.clip(cmd - v, -acc, acc)
        c, s = np.cos(x[2]), np.sin(x[2])
        x = x + np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]) * TS
        np.testing.assert_allclose(o["travel_cmd"], x, atol=1e-12)


def test_standing_is_unchanged_while_stopped():
    """walk = 0: the gait owns no leg, the swing target in use is the input's, the travel stays 0."""
    w = KinematicWorld(step_fn())
    sw = itf.standing_input(robot())[itf.layout(itf.INPUTS)["swing_target"]] + 0.01
    w.set(swing_target=sw)
    for o in w.run(20):
        assert o["walk_state"][0] == 0 and np.all(o["leg_state"] == 0)
        np.testing.assert_array_equal(o["foot_target"], sw)
        np.testing.assert_array_equal(o["travel_cmd"], 0.0)


# --- the stride limit's default ---------------------------------------------------------------------------

JOINT_MARGIN = 0.1  # rad: the joint limits shrunk by this on both ends (docs/walking.md, max_stride)
STRIDE_FACTOR = 0.7  # the default's share of twice the smallest reach


def _reach(rob, l: int, direction: np.ndarray, step: float = 0.004) -> float:
    """How far leg ``l``'s foot can move from its neutral point along the horizontal ``direction`` (at the
    standing height) with every joint at least JOINT_MARGIN inside its limits: continuation in ``step``s,
    damped least squares at each, until the target is missed by more than 0.5 mm."""
    leg = rob.legs[l]
    sl = leg.q_slice
    lo, hi = rob.lower[sl] + JOINT_MARGIN, rob.upper[sl] - JOINT_MARGIN
    q = rob.nominal_q.copy()
    w0 = rob.foot_positions(q)[l]
    s = 0.0
    while s < 0.3:
        tgt = w0 + (s + step) * np.r_[direction, 0.0]
        qq = q.copy()
        for _ in range(20):
            e = tgt - rob.foot_positions(qq)[l]
            jac = rob.leg_jacobian(leg.name, qq)
            qq[sl] = np.clip(qq[sl] + jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(3), e), lo, hi)
        if np.linalg.norm(tgt - rob.foot_positions(qq)[l]) > 5e-4:
            return s
        q, s = qq, s + step
    return s


def test_max_stride_default_is_derived_from_the_joint_limits():
    """max_stride = STRIDE_FACTOR x 2 x (the smallest reach of any foot from its neutral point in any of 8
    horizontal directions, joints JOINT_MARGIN inside their limits): a stance foot travels +-stride/2 about
    its neutral point. The right legs mirror the left ones, so the left legs are searched."""
    rob = robot()
    reach = min(_reach(rob, l, np.array([np.cos(a), np.sin(a)]))
                for l in range(3) for a in np.linspace(0, 2 * np.pi, 8, endpoint=False))
    assert 0.04 < reach < 0.1
    # the default within one search step of the derivation
    assert abs(P0["max_stride"][0] - STRIDE_FACTOR * 2 * reach) <= STRIDE_FACTOR * 2 * 0.004
