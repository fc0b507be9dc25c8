"""The co-simulation master's settings and their defaults, defined once (the ``[master]`` section of a
scenario, ``--set master.NAME=VALUE``, the master's and the run logger's keyword defaults).

- ``h`` (s): the macro step (communication step of every FMU and of the plant);
- ``tf_rate``, ``scene_rate`` (Hz): how often ``/tf`` and ``/scene`` (with the /log events) are written;
- ``flush_period`` (s of simulated time): the longest span of the log a killed run may lose;
- ``log_process`` (1): who writes the run's MCAP file: 0 the run's own process; 1 (auto) a writer process
  (:mod:`cosim.log_process`) for a run of at least ``LOG_PROCESS_MIN_STEPS`` macro steps on a machine with two
  or more CPUs, unless the run is live (the live server shares the writer) or a sweep worker's (every core
  runs a simulation there); 2 a writer process for every run that is not live;
- ``interface_damping`` (1): the scale of the implicit interface damper of :mod:`cosim.coupling` relative to
  the actuators' torque-velocity slope at stick (0 couples the actuators fully explicitly, unstable at
  h = 1 ms; docs/cosimulation.md).
"""
from __future__ import annotations

MASTER_DEFAULTS: dict[str, float] = {"h": 1e-3, "tf_rate": 100.0, "scene_rate": 50.0, "flush_period": 0.5,
                                     "interface_damping": 1.0, "log_process": 1.0}
#: the values of ``log_process``
LOG_PROCESS_MODES = (0.0, 1.0, 2.0)
#: the shortest run (macro steps) that ``log_process = 1`` writes in a writer process: its start (a fork of the
#: forkserver, about 10-30 ms, the forkserver itself once per process) is then below 1 % of the run
LOG_PROCESS_MIN_STEPS = 2000
#: the settings that must be > 0
POSITIVE = ("h", "tf_rate", "scene_rate", "flush_period")
