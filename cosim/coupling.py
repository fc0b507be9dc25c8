"""Interface damping: a stable coupling of the actuators' steep torque-velocity law to the plant.

The actuator FMU computes the joint torque from the joint velocity of the previous communication point
(Gauss-Seidel, explicit in qd). Its piston friction has a slope s = -dtau/dqd of 8-16 N m s/rad at stick
(``pneumatics_modelica_export.coupling``), and for a joint of inertia I the explicit coupling multiplies
a velocity error by 1 - s h / I per macro step h: unstable (a period-2h chatter that forces the plant's
solver into step halving) for the light leg joints, where s h / I reaches 20-40 at h = 1 ms.

The remedy is the standard linear-implicit interface correction: the plant integrates a joint damper c
implicitly (its implicit joint servo) and the master adds c qd_k to the FMU's torque,

    tau_applied(t) = tau_FMU(qd_k) + c (qd_k - qd(t)),   t in [t_k, t_k + h],

so the applied torque equals the FMU's torque whenever the velocity is constant over the step (the
correction is O(h) and vanishes at rest), while the per-step velocity amplification becomes
1 - s h / (I + c h), stable for every 0 <= s <= 2 (I / h + c). With c = the slope at stick (the largest
slope of the law), every joint is stable whatever its inertia.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np


class InterfaceDampedPlant:
    """Wraps a ``plant_exudyn.Robot3Plant``: the co-simulation master talks to it as to the plant.

    ``damping`` (N m s/rad, one per joint, >= 0) is the implicit interface damper c. ``run`` records each
    macro step's joint velocity qd_k for ``set_torques``; everything else is passed through.
    """

    def __init__(self, plant: Any, damping: np.ndarray):
        c = np.asarray(damping, dtype=float)
        if c.shape != (plant.n_joints,) or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise ValueError(f"interface damping must be {plant.n_joints} finite values >= 0 (N m s/rad), got {c}")
        self._plant = plant
        self.damping = c
        self._qd = np.zeros(plant.n_joints)
        self._tau = np.zeros(plant.n_joints)  # buffer of the applied torque (no allocation per step)
        self._routed = False  # the caller writes c qd_k + tau into the plant itself (torque_route)
        plant.set_joint_servo(0.0, c)  # the implicit half: -c qd(t) inside the plant's step

    def reset(self, *args: Any, **kwargs: Any) -> None:
        """The wrapped plant's ``reset``, then the implicit half again: the plant's reset removes every joint
        servo, and the explicit half alone (+ c qd_k) makes the coupling unstable (the solver gives up within
        a few steps)."""
        self._plant.reset(*args, **kwargs)
        self._plant.set_joint_servo(0.0, self.damping)
        self._qd[:] = 0.0

    def torque_route(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(the wrapped plant's torque buffer, the damping c) for a caller that writes ``c qd_k + tau`` into
        that buffer itself (the compiled exchange, with qd_k the step's sample): what :meth:`set_torques`
        computes, summed in the same order. None if the wrapped plant has no such buffer (its own class
        must define ``torque_route``, and without a correction of its own). Call :meth:`torques_routed` once
        the caller does so."""
        if getattr(type(self._plant), "torque_route", None) is None:
            return None
        route = self._plant.torque_route()
        if route is None or route[1] is not None:
            return None
        return route[0], self.damping

    def torques_routed(self, routed: bool = True) -> None:
        """Whether the caller writes the torques through :meth:`torque_route` (from now on): then :meth:`run`
        does not record each step's velocity for :meth:`set_torques`; ``False`` (a later run that calls
        ``set_torques`` again) records it again."""
        self._routed = bool(routed)

    def run(self, t_end: float, exchange: Callable[[float, Any], None] | None = None, **kw: Any) -> None:
        """``Robot3Plant.run`` with the velocity of each macro step recorded before ``exchange``."""
        if exchange is None or self._routed:
            return self._plant.run(t_end, exchange, **kw)

        def recording_exchange(t: float, sensors: Any) -> None:
            self._qd[:] = sensors.qd
            exchange(t, sensors)

        return self._plant.run(t_end, recording_exchange, **kw)

    def set_torques(self, tau: np.ndarray) -> None:
        """The actuators' torque plus the explicit half of the interface correction, + c qd_k."""
        out = np.multiply(self.damping, self._qd, out=self._tau)
        out += tau  # c qd_k + tau: the same sum as tau + c qd_k
        self._plant.set_torques(out)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)
