"""Pass criteria of the scenarios, evaluated on a run read back from its MCAP file.

Each check is a :class:`Metric` (name, measured value, limit, comparison, pass). The quantities follow the
paper's experiments: Fig. 4 (body y after lateral shoves and y_cop, eq. 16), Fig. 5 (summed vertical load
shares n of the left legs, eq. 17), Fig. 6 (push-up height with a payload). Ground truth comes from the
plant topic, the controller's internal quantities (n, cop, tau_cmd) from the controller topic.

Contact slip excludes rolling: the slip of foot l is the integral of the velocity of the foot's material
point at the contact, v_c + omega x (p_contact - c), with the foot-sphere centre c and the foot (tibia)
rotation from the body attitude and the joint angles (forward kinematics of the robot description).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from controller.actuator import nominal_torque_ranges
from controller.description import RobotDescription
from controller.interface import PARAMS
from cosim.mcap_read import Run
from cosim.scenario import Scenario, ScenarioError, Schedule
from cosim.topics import TOPIC_ACTUATORS, TOPIC_CONTROLLER, TOPIC_PLANT

PRE_WINDOW = 0.2  # s, baseline window before an event


@dataclass
class Metric:
    """One pass criterion: ``value op limit``; or, when the run is too short for the criterion's window,
    not evaluated (``evaluated`` False, ``value`` NaN, ``reason`` saying why and ``needs`` the run length that
    would evaluate it)."""

    name: str
    value: float
    limit: float
    op: str  # "<=", ">=", "<", ">"
    unit: str = ""
    passed: bool = False
    evaluated: bool = True
    reason: str = ""
    needs: float = 0.0  # s of simulated time the criterion needs (not-evaluated metrics)

    def __post_init__(self) -> None:
        v = float(self.value)
        self.value = v
        if not self.evaluated:
            self.value, self.passed = float("nan"), False
            return
        ok = {"<=": v <= self.limit, ">=": v >= self.limit, "<": v < self.limit, ">": v > self.limit}[self.op]
        self.passed = bool(ok) and math.isfinite(v)

    @classmethod
    def not_evaluated(cls, name: str, limit: float, op: str, unit: str, what: str, t_end: float,
                      needs: float) -> "Metric":
        """A criterion the run cannot evaluate: ``what`` the window is; the run ends at ``t_end`` s."""
        return cls(name, float("nan"), limit, op, unit, evaluated=False, needs=float(needs),
                   reason=f"{what}, but the run ends at {t_end:.3f} s")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _param_default(name: str) -> np.ndarray:
    for s in PARAMS:
        if s.name == name:
            return s.start_vector()
    raise KeyError(name)


def param_value(name: str, overrides: Mapping[str, Any]) -> float:
    """Effective scalar controller parameter: the run's override or the interface default."""
    v = overrides.get(name, None)
    return float(np.atleast_1d(v)[0]) if v is not None else float(_param_default(name)[0])


def _window(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0 - 1e-9) & (t < t1 - 1e-9)


def contact_slip(robot: RobotDescription, plant: Mapping[str, np.ndarray], t0: float, t1: float,
                 every: int = 10) -> np.ndarray:
    """Largest horizontal slip (m) of each foot's contact over [t0, t1), rolling excluded (module docstring)."""
    _, acc = slip_history(robot, plant, t0, t1, every)
    return np.max(acc, axis=0) if len(acc) else np.zeros(len(robot.legs))


def slip_history(robot: RobotDescription, plant: Mapping[str, np.ndarray], t0: float, t1: float,
                 every: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Accumulated horizontal slip (m) of each foot's contact since t0, rolling excluded, sampled every
    ``every`` log samples in [t0, t1): (times (K,), |slip| (K, legs)); a foot's slip accumulates only over the
    intervals in which it is loaded at both ends."""
    t = plant["t"]
    idx = np.flatnonzero(_window(t, t0, t1))[::every]
    n_legs = len(robot.legs)
    if len(idx) < 2:
        return np.zeros(0), np.zeros((0, n_legs))
    rots = np.einsum("nij,nljk->nlik", rpy_matrices(plant["body_rpy"][idx]), foot_rotations(robot, plant["q"][idx]))
    centre = plant["foot_pos"][idx].reshape(len(idx), n_legs, 3)
    contact = plant["contact_point"][idx].reshape(len(idx), n_legs, 3)
    loaded = plant["in_contact"][idx] > 0.5
    # per interval k -> k+1 and leg, all at once: the small rotation phi of dR = R_{k+1} R_k^T (its
    # skew-symmetric part), the mean lever from the foot centre to the contact point, and the contact point's
    # motion d = dc + phi x arm; intervals not loaded at both ends add nothing
    dr = np.einsum("klij,klmj->klim", rots[1:], rots[:-1])
    phi = 0.5 * np.stack([dr[..., 2, 1] - dr[..., 1, 2], dr[..., 0, 2] - dr[..., 2, 0],
                          dr[..., 1, 0] - dr[..., 0, 1]], axis=-1)
    lever = contact - centre
    arm = 0.5 * (lever[:-1] + lever[1:])
    dxy = (centre[1:, :, :2] - centre[:-1, :, :2]
           + np.stack([phi[..., 1] * arm[..., 2] - phi[..., 2] * arm[..., 1],
                       phi[..., 2] * arm[..., 0] - phi[..., 0] * arm[..., 2]], axis=-1))
    both = loaded[:-1] & loaded[1:]
    acc = np.cumsum(np.where(both[:, :, None], dxy, 0.0), axis=0)  # (K-1, legs, 2), summed in time order
    return t[idx[1:]], np.hypot(acc[..., 0], acc[..., 1])


def rpy_matrices(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for an (N, 3) array of ZYX angles, (N, 3, 3)."""
    a = np.asarray(rpy, dtype=float).reshape(-1, 3)
    cr, sr = np.cos(a[:, 0]), np.sin(a[:, 0])
    cp, sp = np.cos(a[:, 1]), np.sin(a[:, 1])
    cy, sy = np.cos(a[:, 2]), np.sin(a[:, 2])
    out = np.empty((len(a), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = -sp, cp * sr, cp * cr
    return out


def _axis_angle_batch(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotations about the unit ``axis`` for an (N,) array of angles, (N, 3, 3)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def foot_rotations(robot: RobotDescription, q: np.ndarray) -> np.ndarray:
    """Orientation of each foot (its tibia frame) in the body frame for (N, 24) joint angles: (N, 6, 3, 3).

    The same chain as ``RobotDescription.link_poses`` (eq. 3), vectorised over samples.
    """
    q = np.atleast_2d(q)
    out = np.empty((q.shape[0], len(robot.legs), 3, 3))
    for li, leg in enumerate(robot.legs):
        r = np.broadcast_to(np.eye(3), (q.shape[0], 3, 3))
        for j in leg.joints:
            r = r @ j.origin_rot @ _axis_angle_batch(j.axis, q[:, j.index])
        out[:, li] = r
    return out


def _prefilter(t: np.ndarray, u: np.ndarray, omega: float) -> np.ndarray:
    """Critically damped second-order prefilter omega^2 / (s + omega)^2 of a command (exact ZOH discretisation)."""
    h = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    a = np.array([[0.0, 1.0], [-omega**2, -2.0 * omega]])
    b = np.array([0.0, omega**2])
    from scipy.linalg import expm

    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2] = a * h, b * h
    e = expm(m)
    ad, bd = e[:2, :2], e[:2, 2]
    x = np.zeros(2)
    y = np.empty_like(u)
    for k, uk in enumerate(u):
        y[k] = x[0]
        x = ad @ x + bd * uk
    return y


# ------------------------------------------------------------------------------------------ per scenario
def _normal_min(plant: Mapping[str, np.ndarray], t0: float) -> float:
    on = plant["t"] >= t0
    fz = plant["contact_force"][on].reshape(-1, 6, 3)[:, :, 2]
    return float(np.min(fz)) if fz.size else float("nan")


def _after_settle(sc: Scenario, sch: Schedule, t_end: float, metrics: list[tuple[str, Any, float, str, str]],
                  on: np.ndarray) -> list[Metric]:
    """Metrics measured after the settle time (``(name, value or callable, limit, op, unit)``), not evaluated
    when the run has no sample after it."""
    if on.any():
        return [Metric(n, v() if callable(v) else v, lim, op, u) for n, v, lim, op, u in metrics]
    what = f"measured after the settle time {sc.settle:g} s"
    return [Metric.not_evaluated(n, lim, op, u, what, t_end, sc.settle + sch.h) for n, _, lim, op, u in metrics]


def eval_stand(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping) -> list[Metric]:
    c = sc.criteria
    p = run.signal(TOPIC_PLANT)
    t = p["t"]
    t_end = t[-1] + sch.h
    on = t >= sc.settle
    last = t >= t[-1] - 0.5
    speed = float(np.max(np.linalg.norm(p["body_vel"][last], axis=1)))
    out = _after_settle(sc, sch, t_end, [
        ("height_error", lambda: np.max(np.abs(p["body_pos"][on, 2] - robot.nominal_body_height)),
         c["height_error_max"], "<=", "m"),
        ("attitude_error", lambda: np.rad2deg(np.max(np.abs(p["body_rpy"][on, :2]))), c["attitude_error_max"], "<=",
         "deg")], on)
    out.append(Metric("final_speed", speed, c["speed_max"], "<=", "m/s"))
    out += _after_settle(sc, sch, t_end, [("normal_force_min", lambda: _normal_min(p, sc.settle),
                                           c["normal_force_min"], ">=", "N")], on)
    return out


#: defaults of the shove criteria that older scenario files do not set (docs/cosimulation.md, "Shove metrics")
SHOVE_CRITERIA_DEFAULTS = {
    "unloaded_force": 1.0,  # N: a foot whose normal force is below this counts as unloaded
    "unloaded_time_max": 0.05,  # s: longest time any one foot may stay unloaded during a shove's window
    "load_transfer_min": 0.0,  # 1: the toward legs' summed n at peak must exceed its pre-shove value by more
}
#: a leg is on the side pushed towards when its nominal foot lies more than this along d (m); the tolerance
#: keeps a foot on the line through the body origin (LM/RM for a frontal push) out when d carries round-off
TOWARD_TOLERANCE = 1e-6
#: |d - (0, +-1)| below this: the push is lateral, and the paper's left_n_at_peak/right_n_at_peak is reported
LATERAL_TOLERANCE = 1e-9


class ShoveDirectionError(ValueError):
    """The shove has no horizontal direction to measure along."""


def push_direction(sch: Schedule) -> np.ndarray:
    """Unit horizontal direction d (world frame) of the schedule's shoves.

    The scenario's ``shove.direction`` is given in the body frame at rest; the schedule applies it as a
    world-frame force, which is the same frame because the plant's reset stands the robot with zero yaw.
    d is the horizontal part of that applied direction, normalised.
    """
    v = np.asarray(sch.events["shove_direction"], dtype=float)
    d = v[:2]
    norm = float(np.hypot(*d))
    if not norm > 1e-9 * max(1.0, float(np.linalg.norm(v))):
        raise ShoveDirectionError(f"scenario.shove.direction {v.tolist()} has no horizontal part: the shove "
                                  "metrics measure along the horizontal push direction; give a non-zero x or y")
    return d / norm


def toward_legs(robot: RobotDescription, d: np.ndarray) -> list[int]:
    """Legs on the side the robot is pushed towards: nominal foot (body frame at rest) more than
    ``TOWARD_TOLERANCE`` along the horizontal unit direction ``d``."""
    feet = robot.foot_positions(robot.nominal_q)[:, :2]
    return [i for i in range(len(robot.legs)) if float(feet[i] @ d) > TOWARD_TOLERANCE]


def foot_normal_forces(plant: Mapping[str, np.ndarray], n_legs: int = 6) -> np.ndarray:
    """Normal force (N) of the ground on each foot, (N, n_legs): the contact force along the terrain normal at
    the contact, the unit vector from the contact point to the foot-sphere centre (flat ground: f_z)."""
    f = plant["contact_force"].reshape(-1, n_legs, 3)
    arm = (plant["foot_pos"] - plant["contact_point"]).reshape(-1, n_legs, 3)
    nrm = np.linalg.norm(arm, axis=2, keepdims=True)
    return np.einsum("nli,nli->nl", f, arm / np.where(nrm > 0, nrm, 1.0))


def longest_run(below: np.ndarray) -> int:
    """Longest number of consecutive True samples in each column of the (N, k) boolean array, (k,)."""
    b = np.asarray(below, dtype=bool)
    if b.ndim == 1:
        b = b[:, None]
    out = np.zeros(b.shape[1], dtype=int)
    for j in range(b.shape[1]):
        x = np.r_[0, b[:, j].astype(np.int8), 0]
        edges = np.flatnonzero(np.diff(x))
        if edges.size:
            out[j] = int(np.max(edges[1::2] - edges[::2]))
    return out


def unloaded_time(fn: np.ndarray, threshold: float, h: float) -> np.ndarray:
    """Longest time (s) each foot's normal force stays below ``threshold``: consecutive samples times ``h``."""
    return longest_run(fn < threshold) * h


def eval_shove(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping) -> list[Metric]:
    """The shove criteria, measured along the horizontal push direction d (docs/cosimulation.md).

    Per shove k, over its window [t0, t0 + period) (a window shorter than ``return_time`` is not evaluated),
    with the body reference point's displacement along d, s(t) = (p(t) - p_pre) . d (p_pre: the mean over the
    0.2 s before onset):

    * ``peak_displacement`` max |s| (informational), and ``peak_cross_displacement`` the largest horizontal
      displacement perpendicular to d (informational);
    * ``return_time``: time from onset after which |s| stays below ``return_tolerance`` (inf: never);
    * ``cop_shift_towards_push``: the controller's COP (eq. 16) at peak displacement minus its pre-shove mean,
      along d, > 0;
    * ``load_transfer``: the summed load share n (eq. 17) of the legs pushed towards (``toward_legs``) at peak
      displacement minus its pre-shove mean, > ``load_transfer_min``; for a lateral push (d = +-y) also the
      paper's ``left_n_at_peak`` / ``right_n_at_peak`` > ``left_n_min``, otherwise ``n_toward_at_peak``
      (informational);
    * ``slip_max``: the largest contact slip of any foot, rolling excluded (``contact_slip``);
    * ``unloaded_time_max``: the longest time one foot's normal force stays below ``unloaded_force``.
    """
    c = {**SHOVE_CRITERIA_DEFAULTS, **sc.criteria}
    p, ctl = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    t = p["t"]
    t_end = t[-1] + sch.h
    d = push_direction(sch)
    perp = np.array([-d[1], d[0]])
    toward = toward_legs(robot, d)
    lateral = min(np.hypot(d[0], d[1] - 1.0), np.hypot(d[0], d[1] + 1.0)) < LATERAL_TOLERANCE
    n_legs = len(robot.legs)
    fn = foot_normal_forces(p, n_legs)
    period = sch.events["shove_period"]
    out: list[Metric] = []
    tag_of = lambda i: f"shove{i + 1}"  # noqa: E731
    for i, (t0, dur, force) in enumerate(sch.events["shoves"]):
        te = min(t0 + period, t_end)
        if te - t0 < c["return_time"] - 1e-9:  # the run was cut before this shove's recovery window ended
            what = f"shove {i + 1} at {t0:g} s is evaluated over its {c['return_time']:g} s return window"
            needs = t0 + c["return_time"]
            out += [Metric.not_evaluated(f"{tag_of(i)}.{n}", lim, op, u, what, t_end, needs)
                    for n, lim, op, u in (("peak_displacement", np.inf, "<", "m"),
                                          ("return_time", c["return_time"], "<=", "s"),
                                          ("cop_shift_towards_push", 0.0, ">", "m"),
                                          ("load_transfer", c["load_transfer_min"], ">", "1"),
                                          ("slip_max", c["slip_max"], "<=", "m"),
                                          ("unloaded_time_max", c["unloaded_time_max"], "<=", "s"))]
            continue
        pre = _window(t, t0 - PRE_WINDOW, t0)
        win = _window(t, t0, te)
        xy = p["body_pos"][:, :2]
        s = xy @ d
        s_pre = float(np.mean(s[pre]))
        dev = np.abs(s[win] - s_pre)
        cross = np.abs(xy[win] @ perp - float(np.mean(xy[pre] @ perp)))
        tw = t[win]
        k_peak = int(np.argmax(dev))
        outside = np.flatnonzero(dev >= c["return_tolerance"])
        if not outside.size:
            t_ret = 0.0
        elif outside[-1] == len(tw) - 1:
            t_ret = np.inf  # still displaced at the end of the window
        else:
            t_ret = float(tw[outside[-1] + 1] - t0)
        i_peak = np.flatnonzero(win)[k_peak]
        cop_pre = np.mean(ctl["cop"][pre], axis=0)
        cop_shift = float(np.dot(ctl["cop"][i_peak] - cop_pre, d))
        n_toward = float(np.sum(ctl["n"][i_peak, toward]))
        n_toward_pre = float(np.mean(np.sum(ctl["n"][pre][:, toward], axis=1)))
        slip = float(np.max(contact_slip(robot, p, t0, te)))
        unloaded = float(np.max(unloaded_time(fn[win], c["unloaded_force"], sch.h)))
        tag = tag_of(i)
        out += [Metric(f"{tag}.peak_displacement", dev[k_peak], np.inf, "<", "m"),
                Metric(f"{tag}.peak_cross_displacement", float(np.max(cross)), np.inf, "<", "m"),
                Metric(f"{tag}.return_time", t_ret, c["return_time"], "<=", "s"),
                Metric(f"{tag}.cop_shift_towards_push", cop_shift, 0.0, ">", "m"),
                Metric(f"{tag}.load_transfer", n_toward - n_toward_pre, c["load_transfer_min"], ">", "1")]
        if lateral:
            side = "left" if d[1] > 0 else "right"
            out.append(Metric(f"{tag}.{side}_n_at_peak", n_toward, c["left_n_min"], ">", "1"))
        else:
            out.append(Metric(f"{tag}.n_toward_at_peak", n_toward, -np.inf, ">", "1"))
        out += [Metric(f"{tag}.slip_max", slip, c["slip_max"], "<=", "m"),
                Metric(f"{tag}.unloaded_time_max", unloaded, c["unloaded_time_max"], "<=", "s")]
    if not sch.events["shoves"]:
        out.append(Metric.not_evaluated("shove1.return_time", c["return_time"], "<=", "s",
                                        f"the first shove starts at the settle time {sc.settle:g} s", t_end,
                                        sc.settle + c["return_time"]))
    out += _after_settle(sc, sch, t_end, [("normal_force_min", lambda: _normal_min(p, sc.settle),
                                           c["normal_force_min"], ">=", "N")], t >= sc.settle)
    return out


def eval_payload(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping) -> list[Metric]:
    c = sc.criteria
    p, act = run.signal(TOPIC_PLANT), run.signal(TOPIC_ACTUATORS)
    t = p["t"]
    omega = param_value("cmd_omega", params)
    ref = robot.nominal_body_height + _prefilter(t, sch.pose_cmd[: len(t), 2], omega)
    t_end = t[-1] + sch.h
    on = t >= sc.settle
    err = p["body_pos"][:, 2] - ref
    pre = _window(t, sc.settle - 0.5, sc.settle)
    sag = Metric("sag_before_pushups", float(-np.mean(err[pre])), np.inf, "<", "m") if pre.any() else \
        Metric.not_evaluated("sag_before_pushups", np.inf, "<", "m", "measured over the 0.5 s before the push-ups",
                             t_end, sc.settle)
    duty = act["duty"][on]
    sat = (duty <= 1e-6) | (duty >= 1.0 - 1e-6)
    out = _after_settle(sc, sch, t_end, [("height_rms_error", lambda: float(np.sqrt(np.mean(err[on] ** 2))),
                                          c["height_rms_max"], "<", "m")], on)
    out.append(sag)
    out += _after_settle(sc, sch, t_end, [("saturation_fraction_max", lambda: float(np.max(np.mean(sat, axis=0))),
                                           c["saturation_fraction_max"], "<=", "1")], on)
    if "mass_estimate_time_max" in c:  # the online supported-mass estimate against the true robot + payload
        ctrl = run.signal(TOPIC_CONTROLLER)
        truth = robot.total_mass + _plant_parameter(run, "payload_mass")
        out.append(Metric("mass_estimate_time", settle_time(ctrl["t"], ctrl["m_est_online"][:, 0], truth,
                                                           c["mass_estimate_band"] * truth),
                          c["mass_estimate_time_max"], "<=", "s"))
    return out


def _plant_parameter(run: Run, name: str) -> float:
    """A PlantConfig value of the run, from its metadata record "parameters" (values stored as JSON text)."""
    import orjson

    plant = run.metadata.get("parameters", {}).get("plant", "{}")
    plant = orjson.loads(plant) if isinstance(plant, (str, bytes)) else plant
    return float(plant[name])


def settle_time(t: np.ndarray, x: np.ndarray, target: float, band: float) -> float:
    """First time from which ``x`` stays within ``band`` of ``target`` to the end (inf if it never does)."""
    outside = np.flatnonzero(np.abs(x - target) > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] + 1 >= len(t):
        return float("inf")
    return float(t[outside[-1] + 1])


_AXES = ("x", "y", "z", "roll", "pitch", "yaw")


def eval_posture(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping) -> list[Metric]:
    c = sc.criteria
    p = run.signal(TOPIC_PLANT)
    t = p["t"]
    t_end = t[-1] + sch.h
    meas = np.concatenate([p["body_pos"], p["body_rpy"]], axis=1)
    out: list[Metric] = []
    for t0, axis, value, hold in sch.events["steps"]:
        if t0 + hold > t_end + 1e-9:  # the run ends before this step's hold
            what = f"the {axis} step at {t0:g} s is evaluated over its {hold:g} s hold"
            out += [Metric.not_evaluated(f"{axis}.{n}", lim, op, u, what, t_end, t0 + hold)
                    for n, lim, op, u in (("settling_time", c["settling_time_max"], "<=", "s"),
                                          ("steady_state_error", c["steady_state_error_max"], "<", "1"),
                                          ("slip_max", c["slip_max"], "<=", "m"))]
            continue
        i = _AXES.index(axis)
        base = float(np.mean(meas[_window(t, t0 - PRE_WINDOW, t0), i]))
        win = _window(t, t0, t0 + hold)
        r = meas[win, i] - base
        tw = t[win]
        band = c["settling_band"] * abs(value)
        outside = np.flatnonzero(np.abs(r - value) > band)
        ts = (tw[outside[-1]] - t0 + sch.h) if outside.size else 0.0
        last = tw >= t0 + hold - 0.25
        sse = float(np.mean(np.abs(r[last] - value)) / abs(value))
        slip = float(np.max(contact_slip(robot, p, t0, min(t0 + 2 * hold, t_end))))
        out += [Metric(f"{axis}.settling_time", ts, c["settling_time_max"], "<=", "s"),
                Metric(f"{axis}.steady_state_error", sse, c["steady_state_error_max"], "<", "1"),
                Metric(f"{axis}.slip_max", slip, c["slip_max"], "<=", "m")]
    if not out:
        axis = sc.data["posture"]["axes"][0]
        out.append(Metric.not_evaluated(f"{axis}.settling_time", c["settling_time_max"], "<=", "s",
                                        f"the first step starts at the settle time {sc.settle:g} s", t_end,
                                        sc.settle + float(sc.data["posture"]["hold"])))
    return out


def torque_ranges(robot: RobotDescription, params: Mapping) -> np.ndarray:
    """Torque range (N m) of each joint at the nominal pose for the run's actuator curve
    (:func:`controller.actuator.nominal_torque_ranges`: n_cyl (F(1) - F(0)) |r(q_nom)|)."""
    curve = {n: param_value(n, params) for n in ("act_F_lo", "act_F_hi", "act_k", "act_d0")}
    return nominal_torque_ranges(robot, curve)


def eval_leg_lift(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping) -> list[Metric]:
    c = sc.criteria
    p, ctl = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    t = p["t"]
    t_end = t[-1] + sch.h
    on = t >= sc.settle
    i0 = int(np.flatnonzero(on)[0]) if on.any() else 0

    def pos_err() -> float:
        pos_ref = np.array([p["body_pos"][i0, 0], p["body_pos"][i0, 1], robot.nominal_body_height])
        return float(np.max(np.linalg.norm(p["body_pos"][on] - pos_ref, axis=1)))

    def att_err() -> float:
        att = p["body_rpy"][on].copy()
        att[:, 2] -= p["body_rpy"][i0, 2]
        return float(np.rad2deg(np.max(np.abs(att))))

    valid = t >= 0.01
    sum_n = float(np.max(np.abs(np.sum(ctl["n"][valid], axis=1) - 1.0))) if valid.any() else np.nan
    out = _after_settle(sc, sch, t_end, [("position_error_max", pos_err, c["position_error_max"], "<", "m"),
                                         ("attitude_error_max", att_err, c["attitude_error_max"], "<", "deg")], on)
    out.append(Metric("sum_n_error", sum_n, c["sum_n_tolerance"], "<=", "1") if valid.any() else
               Metric.not_evaluated("sum_n_error", c["sum_n_tolerance"], "<=", "1", "measured from 0.01 s on",
                                    t_end, 0.01 + sch.h))
    names = [leg.name for leg in robot.legs]
    radius = np.array([leg.foot_radius for leg in robot.legs])
    lifted = {leg: (ta, tb) for leg, ta, tb in sch.events["lifted"]}
    lift = sc.data["leg_lift"]
    for k_leg, leg in enumerate(lift["order"]):
        ta, tb = lifted.get(leg, (sc.settle + k_leg * float(lift["phase"]) + 2 * float(lift["ramp"]), -np.inf))
        k = names.index(leg)
        win = _window(t, ta + 0.5 * (tb - ta), tb) if tb > ta else np.zeros_like(t, dtype=bool)
        if not win.any():
            out.append(Metric.not_evaluated(f"{leg}.clearance_min", c["clearance_min"], ">", "m",
                                            f"leg {leg} is fully lifted from {ta:g} s on", t_end,
                                            sch.events["touchdown"][0]))
            continue
        fp = p["foot_pos"][win].reshape(-1, 6, 3)[:, k, 2]
        gz = p["contact_point"][win].reshape(-1, 6, 3)[:, k, 2]
        out.append(Metric(f"{leg}.clearance_min", float(np.min(fp - radius[k] - gz)), c["clearance_min"], ">", "m"))
    # touch-down completed: every lifted foot carries load again at the end of the run (the return to 6 legs)
    if c.get("touchdown_load_min") is not None:
        done = t[-1] >= sch.events["touchdown_settled"]
        fz_end = p["contact_force"][-1].reshape(6, 3)[:, 2]
        for leg in lift["order"]:
            out.append(Metric(f"{leg}.touchdown_load", float(fz_end[names.index(leg)]), c["touchdown_load_min"],
                              ">=", "N") if done else
                       Metric.not_evaluated(f"{leg}.touchdown_load", c["touchdown_load_min"], ">=", "N",
                                            "the touch-down is complete at "
                                            f"{sch.events['touchdown_settled']:g} s", t_end,
                                            sch.events["touchdown_settled"] + sch.h))
    tau = ctl["tau_cmd"][on]
    if len(tau) > 1:
        rng = torque_ranges(robot, params)
        out.append(Metric("torque_step_max", float(np.max(np.abs(np.diff(tau, axis=0)) / rng)),
                          c["torque_step_max"], "<=", "1"))
    else:
        out.append(Metric.not_evaluated("torque_step_max", c["torque_step_max"], "<=", "1",
                                        f"measured after the settle time {sc.settle:g} s", t_end,
                                        sc.settle + 2 * sch.h))
    return out


def _plane_frames(contacts: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane z = a x + b y + d through each sample's contact points (N, legs, 3), world frame:
    (unit upward normals (N, 3), centroids (N, 3)) -- the support plane the feet estimate of the controller
    fits (docs/controller.md, step 2), here from the plant's true contact points. ``weights`` (N, legs) weigh
    each point (0 leaves a foot out, e.g. a swing foot; each sample needs three non-collinear weighted points)."""
    n = contacts.shape[0]
    w = np.ones(contacts.shape[:2]) if weights is None else np.asarray(weights, dtype=float)
    phi = np.concatenate([contacts[:, :, :2], np.ones(contacts.shape[:2] + (1,))], axis=2)
    abd = np.linalg.solve(np.einsum("nl,nli,nlj->nij", w, phi, phi),
                          np.einsum("nl,nli,nl->ni", w, phi, contacts[:, :, 2])[:, :, None])[:, :, 0]
    normal = np.stack([-abd[:, 0], -abd[:, 1], np.ones(n)], axis=1)
    centroid = np.einsum("nl,nli->ni", w, contacts) / np.sum(w, axis=1, keepdims=True)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True), centroid


def eval_terrain(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping) -> list[Metric]:
    """Standing on uneven terrain (a step, a slope, rough ground): the body's pose against the pose the
    controller holds, from the plant's ground truth after settling.

    With ``criteria.reference = "plane"`` (the default: the feet's attitude estimate) the reference is the
    support plane through the true contact points: the body's z axis must be along its normal (attitude
    error), the body reference point ``nominal_body_height`` above the contacts' centroid along that normal
    and the centroid at its nominal place in x, y of the body frame (position error). With ``"gravity"`` (the
    attitude sensor levelling the body) the body must be level, the height is measured along the vertical.
    Also every foot's normal load and the contact slip (rolling excluded) after settling."""
    c = sc.criteria
    p = run.signal(TOPIC_PLANT)
    t = p["t"]
    t_end = t[-1] + sch.h
    on = t >= sc.settle
    n_legs = len(robot.legs)
    reference = str(c.get("reference", "plane"))
    if reference not in ("plane", "gravity"):
        raise ScenarioError(f"scenario {sc.name!r}: criteria.reference must be 'plane' or 'gravity', got {reference!r}")

    done: list[tuple[float, float]] = []

    def errors() -> tuple[float, float]:
        """(position error, attitude error) after settling, computed once for both criteria."""
        if done:
            return done[0]
        contacts = p["contact_point"][on].reshape(-1, n_legs, 3)
        normal, centroid = _plane_frames(contacts)
        if reference == "gravity":
            normal = np.tile([0.0, 0.0, 1.0], (len(normal), 1))
        r = rpy_matrices(p["body_rpy"][on])
        z_body = r[:, :, 2]
        att = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", z_body, normal), -1.0, 1.0)))
        rel = p["body_pos"][on] - centroid
        height = np.einsum("ni,ni->n", rel, normal)
        nominal = robot.foot_positions(robot.nominal_q) - np.outer([leg.foot_radius for leg in robot.legs], [0, 0, 1])
        xy = np.einsum("nji,nj->ni", r, -rel)[:, :2] - nominal.mean(axis=0)[:2]  # centroid in B vs nominal
        pos = np.sqrt((height - robot.nominal_body_height) ** 2 + np.sum(xy ** 2, axis=1))
        done.append((float(np.max(pos)), float(np.max(att))))
        return done[0]

    def pos_err() -> float:
        return errors()[0]

    def att_err() -> float:
        return errors()[1]

    return _after_settle(sc, sch, t_end, [
        ("position_error", pos_err, c["position_error_max"], "<", "m"),
        ("attitude_error", att_err, c["attitude_error_max"], "<", "deg"),
        ("normal_force_min", lambda: _normal_min(p, sc.settle), c["normal_force_min"], ">=", "N"),
        ("slip_max", lambda: float(np.max(contact_slip(robot, p, sc.settle, t_end))), c["slip_max"], "<=", "m"),
    ], on)


EVALUATORS = {"stand": eval_stand, "shove": eval_shove, "payload": eval_payload, "posture": eval_posture,
              "leg_lift": eval_leg_lift, "terrain": eval_terrain}


def evaluate(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule,
             controller_params: Mapping[str, Any]) -> list[Metric]:
    """All pass criteria of ``sc`` on ``run`` (a run that ended early is evaluated on what it logged; a
    criterion whose window lies beyond the run's end is not evaluated, with the reason)."""
    return EVALUATORS[sc.kind](sc, robot, run, sch, controller_params)
