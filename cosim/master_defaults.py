"""The co-simulation master's settings and their defaults, defined once (the ``[master]`` section of a
scenario, ``--set master.NAME=VALUE``, the master's and the run logger's keyword defaults).

- ``h`` (s): the macro step (communication step of every FMU and of the plant);
- ``tf_rate``, ``scene_rate`` (Hz): how often ``/tf`` and ``/scene`` (with the /log events) are written;
- ``flush_period`` (s of simulated time): the longest span of the log a killed run may lose;
- ``interface_damping`` (1): the scale of the implicit interface damper of :mod:`cosim.coupling` relative to
  the actuators' torque-velocity slope at stick (0 couples the actuators fully explicitly, unstable at
  h = 1 ms; docs/cosimulation.md).
"""
from __future__ import annotations

MASTER_DEFAULTS: dict[str, float] = {"h": 1e-3, "tf_rate": 100.0, "scene_rate": 50.0, "flush_period": 0.5,
                                     "interface_damping": 1.0}
#: the settings that must be > 0
POSITIVE = ("h", "tf_rate", "scene_rate", "flush_period")
