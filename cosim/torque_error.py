"""Torque tracking of the actuators: the delivered joint torque against the controller's command.

For every joint j and logged step k after the scenario's settle time,

    e_j(k) = tau_j(k) - tau_cmd_j(k)

with ``tau`` the torque the actuators hand to the plant (``/plant`` topic, the PneumaticActuators output) and
``tau_cmd`` the controller's commanded torque (``/controller`` topic, step 8 of docs/controller.md, held
between samples). Per leg (its joints pooled) and over all joints: the RMS and the largest |e| in N m, and the
same of e_j / range_j, with range_j the joint's torque range n_cyl (F(1) - F(0)) |r(q_nom)| of the run's
actuator curve (:func:`controller.actuator.nominal_torque_ranges`, the one formula). Informational: no
scenario criterion depends on it.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from controller.description import RobotDescription


def torque_error_stats(err: np.ndarray, ranges: np.ndarray, legs: Mapping[str, slice]) -> dict[str, Any]:
    """Statistics of a torque error ``err`` (N samples, joints) in N m and as a share of ``ranges`` (joints,
    N m): ``{"per_leg": {leg: {...}}, "all": {...}}``, each ``rms_Nm``, ``max_Nm``, ``rms_share``,
    ``max_share`` (RMS over the samples and the group's joints; max of |e|) and ``worst_joint`` (q index of
    the largest share)."""
    err = np.asarray(err, dtype=float)
    share = err / np.asarray(ranges, dtype=float)[None, :]

    def group(cols: slice | np.ndarray) -> dict[str, Any]:
        e, s = err[:, cols], share[:, cols]
        if e.size == 0:
            return {"rms_Nm": float("nan"), "max_Nm": float("nan"), "rms_share": float("nan"),
                    "max_share": float("nan"), "worst_joint": -1}
        idx = np.arange(err.shape[1])[cols]
        return {"rms_Nm": float(np.sqrt(np.mean(e ** 2))), "max_Nm": float(np.max(np.abs(e))),
                "rms_share": float(np.sqrt(np.mean(s ** 2))), "max_share": float(np.max(np.abs(s))),
                "worst_joint": int(idx[int(np.argmax(np.max(np.abs(s), axis=0)))])}

    return {"per_leg": {name: group(sl) for name, sl in legs.items()}, "all": group(slice(None))}


def torque_error(robot: RobotDescription, plant: Mapping[str, np.ndarray], ctl: Mapping[str, np.ndarray],
                 t0: float, ranges: np.ndarray) -> dict[str, Any]:
    """The run's torque tracking (module docstring) over the logged steps at or after ``t0`` (s): the
    ``/plant`` and ``/controller`` signals of one run, logged at the same macro steps."""
    tp, tc = np.asarray(plant["t"]), np.asarray(ctl["t"])
    n = min(len(tp), len(tc))
    if n == 0 or not np.allclose(tp[:n], tc[:n], atol=1e-9):
        raise ValueError("torque_error: the /plant and /controller topics are not logged at the same steps")
    on = tp[:n] >= t0 - 1e-9
    if not on.any():
        on = np.ones(n, dtype=bool)
    err = plant["tau"][:n][on] - ctl["tau_cmd"][:n][on]
    out = torque_error_stats(err, ranges, {leg.name: leg.q_slice for leg in robot.legs})
    out["window"] = [float(tp[:n][on][0]), float(tp[:n][on][-1])]
    out["joint_names"] = [j.name for j in robot.joints]
    out["ranges_Nm"] = [float(r) for r in ranges]
    return out
