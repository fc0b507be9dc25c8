"""What limits a shove that was not withstood: the QP bounds, the actuators' fill time, friction or tipping,
inferred from the run's log (docs/cosimulation.md, "Shove envelope").

The failure event is the onset of the first envelope criterion that failed: for slip, the first time a foot
whose slip exceeds ``slip_max`` had slipped ``SLIP_ONSET_FRACTION`` of it; for unloading, the start of the
first interval longer than ``unloaded_time_max`` in which a foot's normal force is below ``unloaded_force``;
for the return time alone, the time of peak displacement (no foot). Over the window [onset of the push,
event] and at the event, for the event's foot:

* ``qp_bounds``: the controller's plan itself reached its bounds: COP_CLAMPED (the requested COP is
  outside what the bounded shares carry, eq. 17), a friction slack above ``SLACK_SIGNIFICANT`` (the planned
  direction c of eq. 18 leaves the friction pyramid by more than that), or the foot's share n at its lower
  bound n_min;
* the actuators: the plan is within its bounds but the actuators do not deliver it: the valves saturated
  (ACTUATOR_SATURATED) in at least ``SATURATION_SIGNIFICANT`` of the samples, or the actuators' torque
  error (the actuator torque minus the commanded torque of the foot's leg, mapped to a foot force through
  the leg's Jacobian, f = -R_NB (J^T)^+ (tau - tau_cmd), the inverse of step 8's tau = -J^T R_BN f)
  accounts for at least half of the foot's normal-load shortfall against the plan, both taken relative to
  their values before the push. Which part of the actuators: the torque error of the leg's joints over the
  window is fitted by -s_j qd_j (s_j >= 0 per joint, relative to the pre-push values); when that
  explains at least half of its variance (``actuator_velocity_share``), the error is the actuators'
  torque-velocity slope (``actuator piston friction``, docs/pneumatics.md: 8-16 N m s/rad near stick),
  otherwise a lag in time (``actuator fill time``: the chambers' pressures follow the valves slowly);
* ``ground friction``: the plan is within its bounds and delivered, and a foot slipped first: the ground's
  friction cone at that foot (|f_t| = mu f_n) is what gave way;
* ``tipping``: likewise, but a foot unloaded first: the load left the feet on the far side (the COP at the
  support polygon's edge);
* ``recovery``: only the return time failed, nothing gave way (the virtual model's gains set the recovery).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from controller.description import RobotDescription
from controller.description.model import rpy_matrix
from controller.interface import Status
from cosim.metrics import PRE_WINDOW, foot_normal_forces, slip_history
from cosim.topics import TOPIC_CONTROLLER, TOPIC_PLANT

SLIP_ONSET_FRACTION = 0.1  # a foot's slip has started when it exceeds this fraction of slip_max
SLACK_SIGNIFICANT = 0.01  # friction_slack above this: the plan leaves the friction pyramid
SATURATION_SIGNIFICANT = 0.1  # fraction of samples with ACTUATOR_SATURATED that counts as saturated valves
N_MIN_TOLERANCE = 1e-4  # a share within this of n_min is at its bound

LIMITERS = ("qp_bounds", "actuator fill time", "actuator piston friction", "ground friction", "tipping", "recovery")


def _event(robot: RobotDescription, p: Mapping[str, np.ndarray], fn: np.ndarray, t0: float, t1: float,
           failed: Sequence[str], crit: Mapping[str, float], h: float, t_peak: float) -> tuple[float, str, int | None]:
    """(time, kind, leg) of the earliest failure onset among the failed criteria (module docstring)."""
    t = p["t"]
    events: list[tuple[float, str, int | None]] = []
    if "slip_max" in failed:
        ts, hist = slip_history(robot, p, t0, t1, every=1)
        for leg in np.flatnonzero(hist.max(axis=0) > crit["slip_max"]) if len(hist) else []:
            k = int(np.argmax(hist[:, leg] > SLIP_ONSET_FRACTION * crit["slip_max"]))
            events.append((float(ts[k]), "slip", int(leg)))
    if "unloaded_time_max" in failed:
        win = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        tw, below = t[win], fn[win] < crit["unloaded_force"]
        need = int(np.floor(crit["unloaded_time_max"] / h + 1e-9)) + 1  # samples of a too long interval
        for leg in range(below.shape[1]):
            x = np.r_[0, below[:, leg].astype(np.int8), 0]
            edges = np.flatnonzero(np.diff(x))
            starts, ends = edges[::2], edges[1::2]
            long = starts[(ends - starts) >= need]
            if long.size:
                events.append((float(tw[long[0]]), "unloading", leg))
    if not events:
        return t_peak, "return", None
    return min(events, key=lambda e: e[0])


def actuator_force_error(robot: RobotDescription, leg: int, q: np.ndarray, rpy: np.ndarray,
                         dtau: np.ndarray) -> np.ndarray:
    """The foot force (N, world orientation) that a torque error ``dtau`` (24) of ``leg``'s joints amounts to:
    -R_NB (J^T)^+ dtau_l, the least-squares inverse of step 8's tau_l = -J_l^T R_BN f_l."""
    lg = robot.legs[leg]
    jac = robot.leg_jacobian(lg.name, q)
    return -rpy_matrix(rpy) @ np.linalg.pinv(jac.T) @ np.asarray(dtau)[lg.q_slice]


def velocity_share(dtau: np.ndarray, qd: np.ndarray, win: np.ndarray, pre: np.ndarray, joints: slice) -> float:
    """The fraction of the variance of the torque error ``dtau`` (N, 24) of ``joints`` over the samples ``win``,
    relative to its mean over ``pre``, that -s_j qd_j explains (s_j >= 0 fitted per joint; 0 without data)."""
    y = dtau[win][:, joints] - (dtau[pre][:, joints].mean(axis=0) if pre.any() else 0.0)
    x = qd[win][:, joints] - (qd[pre][:, joints].mean(axis=0) if pre.any() else 0.0)
    total = float(np.sum(y * y))
    if not total > 0:
        return 0.0
    xx = np.sum(x * x, axis=0)
    s = np.where(xx > 0, np.maximum(0.0, -np.sum(x * y, axis=0) / np.where(xx > 0, xx, 1.0)), 0.0)
    return float(1.0 - np.sum((y + s * x) ** 2) / total)


def diagnose(robot: RobotDescription, run: Any, t0: float, t1: float, failed: Sequence[str],
             crit: Mapping[str, float], mu: float, n_min: float, h: float, t_peak: float) -> dict[str, Any]:
    """What limits the shove that started at ``t0`` (window [t0, t1)) and failed the criteria ``failed``
    (names without the shove prefix: ``slip_max``, ``unloaded_time_max``, ``return_time``); module docstring.

    Returns the verdict (``limiting``, one of ``LIMITERS``), the event (``event``, ``event_time``,
    ``event_leg``) and the indicators it rests on, all plain numbers and strings."""
    p, c = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    t = p["t"]
    fn = foot_normal_forces(p, len(robot.legs))
    te, kind, leg = _event(robot, p, fn, t0, t1, failed, crit, h, t_peak)
    win = (t >= t0 - 1e-9) & (t <= te + 1e-9)
    pre = (t >= t0 - PRE_WINDOW - 1e-9) & (t < t0 - 1e-9)
    status = c["status"][win, 0].astype(np.int64)
    sat = float(np.mean((status & int(Status.ACTUATOR_SATURATED)) != 0)) if status.size else 0.0
    clamped = bool(np.any((status & int(Status.COP_CLAMPED)) != 0))
    slack = float(np.max(c["friction_slack"][win])) if win.any() else 0.0
    out: dict[str, Any] = {"event": kind, "event_time": te, "event_leg": "" if leg is None else robot.legs[leg].name,
                           "saturated_fraction": sat, "cop_clamped": clamped,
                           "cop_error_max": float(np.max(c["cop_error"][win])) if win.any() else 0.0,
                           "friction_slack_max": slack}
    at_n_min = False
    gap = act = share = 0.0
    if leg is not None:
        i = int(np.searchsorted(t, te - 1e-9))
        plan = c["F"][:, 2] * c["n"][:, leg]

        def act_z(k: int) -> float:
            return float(actuator_force_error(robot, leg, p["q"][k], p["body_rpy"][k],
                                              p["tau"][k] - c["tau_cmd"][k])[2])

        pre_idx = np.flatnonzero(pre)
        gap_pre = float(np.mean(plan[pre_idx] - fn[pre_idx, leg])) if pre_idx.size else 0.0
        act_pre = float(np.mean([act_z(k) for k in pre_idx[:: max(1, len(pre_idx) // 20)]])) if pre_idx.size else 0.0
        gap = float(plan[i] - fn[i, leg]) - gap_pre  # the foot's load shortfall against the plan, grown since the push
        act = -(act_z(i) - act_pre)  # the part of it the actuators' torque error accounts for
        f = p["contact_force"][i].reshape(-1, 3)[leg]
        at_n_min = bool(np.any(c["n"][win, leg] <= n_min + N_MIN_TOLERANCE))
        share = velocity_share(p["tau"] - c["tau_cmd"], p["qd"], win, pre, robot.legs[leg].q_slice)
        out.update({"event_normal_force": float(fn[i, leg]), "event_planned_normal_force": float(plan[i]),
                    "event_load_shortfall": gap, "event_actuator_shortfall": act,
                    "event_friction_use": float(np.hypot(f[0], f[1]) / max(mu * fn[i, leg], 1e-9)),
                    "event_n_at_n_min": at_n_min, "actuator_velocity_share": share})
    if clamped or slack > SLACK_SIGNIFICANT or at_n_min:
        verdict = "qp_bounds"
    elif sat >= SATURATION_SIGNIFICANT or (gap > 0 and act >= 0.5 * gap):
        verdict = "actuator piston friction" if share >= 0.5 and sat < SATURATION_SIGNIFICANT else "actuator fill time"
    elif kind == "slip":
        verdict = "ground friction"
    elif kind == "unloading":
        verdict = "tipping"
    else:
        verdict = "recovery"
    out["limiting"] = verdict
    return out
