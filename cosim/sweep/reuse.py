"""What a sweep worker keeps between runs: the plant and FMU instances, so a run does not pay their set-up.

A sweep runs many cases in one worker process. Building the Exudyn plant (its system, assembly and the
standing reset) and loading, instantiating and initializing an FMU cost more than a short run simulates, and
none of it depends on the case unless its settings differ. :class:`WorkerReuse` keeps, per process,

* one :class:`plant_exudyn.Robot3Plant` per plant configuration (``PlantConfig`` compared by value); the run
  resets it (``reset(preload=True)``, as a fresh plant) and its timing counters start from zero;
* one :class:`ReusedFmu` per FMU folder and role, instantiated once: the FMU state right after
  initialization is saved per (start time, stop time, parameter values) and restored by later runs with
  the same ones (``fmi2SetFMUstate``/``fmi3SetFMUstate``, the whole instance data of these FMUs), instead of
  initializing again; other values reset the instance (``fmi2Reset``/``fmi3Reset``) and initialize it.

A run with reused instances gives the same results as one on fresh instances, bit for bit
(tests/test_sweep_reuse.py). Both FMUs of a run (the controller and the actuators) are kept this way.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

from cosim.fmu import Fmu, Port


class ReusedFmu(Fmu):
    """An :class:`cosim.fmu.Fmu` that stays instantiated across runs and restores its initialized state.

    The master calls ``instantiate``, ``initialize`` and ``close`` once per run, as on a fresh instance;
    ``close`` only marks the run over (``release`` frees the instance)."""

    def __init__(self, role: str, path: str | Path):
        super().__init__(role, path)
        self._states: dict[tuple, Any] = {}  # (start, stop, parameter values) -> FMU state after initialization
        self._used = False  # initialized at least once (a new initialization resets first)
        self._failed = False  # a call failed in this run: the next run starts on a new instance

    def _error(self, call: str, detail: str):
        self._failed = True
        return super()._error(call, detail)

    def instantiate(self) -> None:
        """Instantiate on the first run (or after a run in which a call failed); later runs keep the instance."""
        if self._failed:
            self.release()
            self._used = self._failed = False
        if self._slave is None:
            super().instantiate()
        self._live = True
        self.messages.clear()

    def initialize(self, start_time: float, stop_time: float, parameters: Sequence[tuple[Port, None]] = ()) -> None:
        """The initialized state for these settings: restored if saved, else reset (if used) and initialized."""
        key = (float(start_time), float(stop_time),
               tuple((p.names, bytes(memoryview(p.values))) for p, _ in parameters))
        saved = self._states.get(key)
        if saved is not None:
            self._call("setFMUstate", lambda: self._slave.setFMUState(saved))
            self.time = start_time
            return
        if self._used:
            self._call("reset", self._slave.reset)
        super().initialize(start_time, stop_time, parameters)
        self._used = True
        self._states[key] = self._call("getFMUstate", self._slave.getFMUState)

    def close(self) -> None:
        """End of a run: the instance stays for the next one."""
        self._live = False

    def release(self) -> None:
        """Free the saved states and the instance."""
        if self._slave is None:
            return
        for state in self._states.values():
            try:
                self._slave.freeFMUState(state)
            except Exception as exc:  # noqa: BLE001 - best effort on shutdown
                self.messages.append(f"freeFMUstate: {exc}")
        self._states.clear()
        self._live = True
        super().close()
        self._slave = None
        self._used = False


class WorkerReuse:
    """The plants and FMU instances one worker process keeps between runs (module docstring)."""

    def __init__(self) -> None:
        self._robot: Any = None
        self._plants: dict[str, Any] = {}
        self._fmus: dict[tuple[str, str], ReusedFmu] = {}

    def robot(self) -> Any:
        """The robot description (``controller.description.load_robot()``), loaded once per process."""
        if self._robot is None:
            from controller.description import load_robot

            self._robot = load_robot()
        return self._robot

    def plant(self, robot: Any, config: Any) -> Any:
        """A plant of ``robot`` for ``config`` (a ``PlantConfig``, compared by value): the kept one with its
        timing counters zeroed, or a new one.  The caller resets it before the run."""
        from plant_exudyn import Robot3Plant

        if robot is not self.robot():
            return Robot3Plant(robot, config)  # another description: not kept
        key = repr(config)  # every field, floats exactly (repr round-trips)
        plant = self._plants.get(key)
        if plant is None:
            plant = self._plants[key] = Robot3Plant(robot, config)
        else:
            plant.timing.update({k: type(v)(0) for k, v in plant.timing.items()})
        return plant

    def fmu(self, role: str, path: str | Path) -> ReusedFmu:
        """The kept instance of the FMU at ``path`` (an .fmu file or its extracted folder) for ``role``."""
        key = (role, str(Path(path).resolve()))
        f = self._fmus.get(key)
        if f is None:
            f = self._fmus[key] = ReusedFmu(role, path)
        return f

    def release(self) -> None:
        """Free every kept FMU instance and drop the plants."""
        for f in self._fmus.values():
            f.release()
        self._fmus.clear()
        self._plants.clear()


_PROCESS: WorkerReuse | None = None


def process_reuse() -> WorkerReuse:
    """This process's :class:`WorkerReuse` (one per sweep worker process)."""
    global _PROCESS
    if _PROCESS is None:
        _PROCESS = WorkerReuse()
    return _PROCESS
