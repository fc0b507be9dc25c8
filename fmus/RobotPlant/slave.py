"""The RobotPlant FMU's slave, one definition for FMI 3.0 (pythonfmu3) and FMI 2.0 (pythonfmu).

This file is copied into the FMU's ``resources/`` with ``robotplant_table.json`` (the variable table of
:mod:`fmus.RobotPlant`), a copy of ``plant_exudyn`` and of the robot description; it imports nothing of the
project but those copies. The generated script of each FMI version (``RobotPlant.py``, written by
:mod:`fmus.python_fmu`) subclasses its library's slave class and delegates to :class:`PlantSlave`.

Stepping: the plant runs ONE Exudyn solver call (``Robot3Plant.run``) in a worker thread, exactly as under
the project's own master; its pre-step exchange hands the sensors at t_k to the FMU (the outputs) and waits
for the importer's ``doStep(t_k, h)``, which hands over the inputs of the step. So the plant FMU computes
the same numbers as ``robot3 run`` given the same inputs (restarting the solver every step would not: the
generalized-alpha integrator's algorithmic accelerations and the modified Newton's Jacobian would restart).

The interface damping of ``cosim.coupling`` is inside the FMU: the plant integrates -c qd(t) implicitly and
the torque applied over [t_k, t_k + h] is ``tau + c qd_k``, qd_k the plant's own joint rate at t_k, the same
sum the master forms (``InterfaceDampedPlant.set_torques``).
"""
from __future__ import annotations

import importlib.util
import json
import math
import sys
import threading
from pathlib import Path
from typing import Any

TABLE_FILE = "robotplant_table.json"
DESCRIPTION_DIR = "robotplant_description"
DEFAULT_STOP_TIME = 3600.0  # s, the solver run's end when neither stop_time nor the importer gives one


class PlantFmuError(RuntimeError):
    """A call of the plant FMU cannot be served (the message names the variable, call or package and the fix)."""


class _Stop(BaseException):
    """Raised inside the solver's exchange to end the worker's run (terminate / free)."""


def _dependencies(resources: Path) -> tuple[Any, Any, Any]:
    """(numpy, the plant package, the description loader), or a PlantFmuError naming what is missing."""
    missing = []
    for mod in ("numpy", "lxml", "exudyn"):
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            missing.append(f"{mod} ({exc})")
    if missing:
        raise PlantFmuError(
            f"RobotPlant FMU: the Python that loaded it ({sys.executable}, Python {sys.version.split()[0]}) cannot "
            f"import {', '.join(missing)}; install them into that Python: python -m pip install exudyn numpy lxml")
    import numpy as np

    if str(resources) not in sys.path:
        sys.path.insert(0, str(resources))
    import plant_exudyn

    spec = importlib.util.spec_from_file_location("robotplant_description_model",
                                                  resources / DESCRIPTION_DIR / "model.py")
    if spec is None or spec.loader is None:
        raise PlantFmuError(f"RobotPlant FMU: {resources / DESCRIPTION_DIR / 'model.py'} is missing: rebuild the FMU")
    model = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = model
    spec.loader.exec_module(model)
    return np, plant_exudyn, model


class _Runner:
    """The plant's one solver run in a worker thread, advanced one macro step per :meth:`step`."""

    def __init__(self, plant: Any, np: Any, damping: Any, t_end: float, inputs: dict, publish: Any):
        self.plant, self.np, self.t_end = plant, np, t_end
        self.damping = np.asarray(damping, dtype=float)
        self.inputs, self.publish = inputs, publish
        self._qd = np.zeros(plant.n_joints)
        self._tau = np.zeros(plant.n_joints)
        self._wrench = None
        self._go, self._ready = threading.Event(), threading.Event()
        self._stop = False
        self.error: BaseException | None = None
        self.done = False
        self.k = 0
        self._thread = threading.Thread(target=self._work, name="RobotPlant solver", daemon=True)

    def start(self) -> None:
        self._thread.start()
        self._ready.wait()
        self._ready.clear()
        if self.error is not None:
            raise PlantFmuError(f"RobotPlant FMU: the plant failed at t = 0: {self.error}") from self.error

    def _work(self) -> None:
        try:
            self.plant.run(self.t_end, self._exchange)
            if not self._stop:
                self.publish(self.plant.sensors())  # the outputs at t_end (no pre-step after the last step)
        except _Stop:
            pass
        except BaseException as exc:  # the plant's PlantSolverError wraps _Stop when we stopped it
            if not (self._stop or isinstance(getattr(exc, "__cause__", None), _Stop)):
                self.error = exc
        finally:
            self.done = True
            self._ready.set()

    def _exchange(self, t: float, s: Any) -> None:
        np = self.np
        self.publish(s)
        self._ready.set()
        self._go.wait()
        self._go.clear()
        if self._stop:
            raise _Stop()
        # the master's sum (cosim.coupling.InterfaceDampedPlant.set_torques): c qd_k + tau
        out = np.multiply(self.damping, s.qd, out=self._tau)
        out += self.inputs["tau"]
        self.plant.set_torques(out)
        w = (tuple(self.inputs["force"].tolist()), tuple(self.inputs["moment"].tolist()))
        if w != self._wrench:  # the plant holds the wrench until it is changed
            m = self.inputs["moment"]
            self.plant.set_shove(self.inputs["force"].copy(), None, m.copy() if np.any(m) else None)
            self._wrench = w

    def step(self) -> None:
        """Advance one macro step with the current inputs (raises PlantFmuError on a plant failure)."""
        if self.done:
            raise PlantFmuError(f"RobotPlant FMU: doStep after the plant's run ended at {self.t_end} s (set the "
                                f"parameter stop_time, or the importer's stop time, to the run's length)"
                                + (f": {self.error}" if self.error else ""))
        self._go.set()
        self._ready.wait()
        self._ready.clear()
        self.k += 1
        if self.error is not None:
            raise PlantFmuError(f"RobotPlant FMU: the plant failed: {self.error}") from self.error

    def stop(self) -> None:
        if self._thread.is_alive():
            self._stop = True
            self._go.set()
            self._thread.join(timeout=60.0)


class TableSlave:
    """The variables of a Python FMU from its JSON table, registered with the FMI library's classes (held by
    the library's slave object); subclasses add the behaviour."""

    table_file = TABLE_FILE

    def __init__(self, owner: Any, resources: str | None, variable_kinds: dict[str, Any], fmi: int):
        self.owner, self.fmi = owner, fmi
        self.resources = Path(resources) if resources else Path(__file__).resolve().parent
        rows = json.loads((self.resources / self.table_file).read_text())
        self.rows = rows
        self.values: dict[str, list[float]] = {}
        for r in rows:
            self.values.setdefault(r["base"], [0.0] * r["size"])[r["element"]] = r["start"]
        self.runner: _Runner | None = None
        self.stop_time: float | None = None
        self.h = 0.0
        self.initialized = False  # exitInitializationMode done: fixed parameters are frozen
        # value reference 0: the independent variable (FMI 3, as in the project's C FMUs), then the table's scalars
        if variable_kinds["independent"] is not None:
            owner.register_variable(variable_kinds["Real"]("time", causality=variable_kinds["independent"],
                                                           variability=variable_kinds["variability"]["continuous"],
                                                           description="simulation time", getter=self._time),
                                    nested=False)
        for r in rows:
            self._register(r, variable_kinds)

    # ------------------------------------------------------------------ variables
    def _register(self, r: dict, kinds: dict[str, Any]) -> None:
        base, i = r["base"], r["element"]
        vals = self.values

        def get() -> float:
            v = vals[base][i]
            return int(v) if r["type"] == "Integer" else float(v)

        fixed = r["causality"] == "parameter"

        def put(v: float) -> None:
            if fixed and self.initialized:
                raise PlantFmuError(f"{r['name']} is a fixed parameter: it cannot change after initialisation "
                                    "(set it before exitInitializationMode)")
            vals[base][i] = v

        cls = kinds["Integer" if r["type"] == "Integer" else "Real"]
        kw: dict[str, Any] = {"causality": kinds["causality"][r["causality"]],
                              "variability": kinds["variability"][r["variability"]],
                              "description": r["description"], "getter": get,
                              "setter": None if r["causality"] == "output" else put}
        if r["causality"] == "output":
            kw["initial"] = kinds["initial"]["calculated"]
        else:
            kw["start"] = int(r["start"]) if r["type"] == "Integer" else float(r["start"])
        if self.fmi == 3 and r["unit"] not in ("", "1") and r["type"] == "Real":
            kw["unit"] = r["unit"]
        self.owner.register_variable(cls(r["name"], **kw), nested=False)

    def _time(self) -> float:
        return 0.0

    def fmi2_initial_unknowns(self, root: Any) -> Any:
        """FMI 2: ModelStructure/InitialUnknowns lists every output (initial="calculated"); pythonfmu omits it."""
        from xml.etree.ElementTree import SubElement

        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            unknowns = SubElement(structure, "InitialUnknowns")
            for u in outputs.findall("Unknown"):
                SubElement(unknowns, "Unknown", attrib={"index": u.get("index")})
        return root

    def units(self) -> list[str]:
        return sorted({r["unit"] for r in self.rows if r["unit"] not in ("", "1") and r["type"] == "Real"})

    def setup(self, stop_time: float | None) -> None:
        self.stop_time = stop_time

    def stop(self) -> None:
        pass


class PlantSlave(TableSlave):
    """The version-independent state and behaviour of the plant FMU."""

    def _time(self) -> float:
        return 0.0 if self.runner is None else self.runner.k * self.h

    # ------------------------------------------------------------------ life cycle
    def config(self, plant_exudyn: Any) -> Any:
        """The PlantConfig from the parameters (a bad value is a PlantFmuError naming the parameter)."""
        cfg = plant_exudyn.PlantConfig()
        over: dict[str, Any] = {}
        kinds = {r["base"]: r["config"] for r in self.rows if r["config"]}
        choices = {r["base"]: r["choices"] for r in self.rows if r.get("choices")}
        for name, kind in kinds.items():
            v = self.values[name]
            if kind == "bool":
                over[name] = bool(v[0])
            elif kind == "int":
                over[name] = int(v[0])
            elif kind == "enum":
                g, ch = int(v[0]), choices[name]
                if not 0 <= g < len(ch) or ch[g] == "file":
                    ok = ", ".join(f"{i} {c}" for i, c in enumerate(ch) if c != "file")
                    raise PlantFmuError(f"RobotPlant FMU: {name} = {g}: give one of {ok} (a height-field file is not "
                                        "a parameter of the FMU)")
                over[name] = ch[g]
            elif kind == "optional":
                over[name] = None if v[0] < 0 else float(v[0])
            elif kind == "tuple":
                d = getattr(cfg, name)
                if d and isinstance(d[0], tuple):
                    w = len(d[0])
                    over[name] = tuple(tuple(float(x) for x in v[j:j + w]) for j in range(0, len(v), w))
                else:
                    over[name] = tuple(float(x) for x in v)
            else:
                over[name] = float(v[0])
        import dataclasses

        try:
            return dataclasses.replace(cfg, **over).validate()
        except plant_exudyn.PlantConfigError as exc:
            raise PlantFmuError(f"RobotPlant FMU parameters: {exc}") from None

    def start(self) -> None:
        """exitInitializationMode: build the plant, start its solver run, publish the outputs at t = 0."""
        np, plant_exudyn, model = _dependencies(self.resources)
        cfg = self.config(plant_exudyn)
        robot = model.load_robot(self.resources / DESCRIPTION_DIR / "robot3.urdf")
        t_stop = float(self.values["stop_time"][0]) or (self.stop_time or DEFAULT_STOP_TIME)
        n = int(round(t_stop / cfg.step_size))
        if n < 1:
            raise PlantFmuError(f"RobotPlant FMU: stop_time = {t_stop} s is shorter than step_size = {cfg.step_size} s")
        damping = np.asarray(self.values["interface_damping"], dtype=float)
        if not (np.all(np.isfinite(damping)) and np.all(damping >= 0)):
            raise PlantFmuError("RobotPlant FMU: interface_damping[1..24] must be finite and >= 0 (N m s/rad)")
        plant = plant_exudyn.Robot3Plant(robot, cfg)
        plant.reset(preload=True)  # standing: the contacts carry the weight at t = 0 (as robot3 run)
        plant.set_joint_servo(0.0, damping)  # the implicit half of the interface damping
        self.h = cfg.step_size
        inputs = {name: np.zeros(len(self.values[name])) for name in ("tau", "force", "moment")}
        self._inputs = inputs
        self.runner = _Runner(plant, np, damping, n * cfg.step_size, inputs, self._publish)
        self._read_inputs()
        self.runner.start()
        self.initialized = True

    def _read_inputs(self) -> None:
        for name, arr in self._inputs.items():
            vals = self.values[name]
            if not all(math.isfinite(float(x)) for x in vals):
                bad = [f"{name}[{j + 1}]" for j, x in enumerate(vals) if not math.isfinite(float(x))]
                raise PlantFmuError(f"RobotPlant FMU: input {', '.join(bad[:6])} not finite")
            arr[:] = vals

    def _publish(self, s: Any) -> None:
        v = self.values
        v["q"][:] = s.q.tolist()
        v["qd"][:] = s.qd.tolist()
        v["imu_rpy"][:] = s.imu_rpy.tolist()
        v["imu_omega"][:] = s.imu_omega.tolist()
        v["foot_force"][:] = s.contact_force.reshape(-1).tolist()
        v["body_pose"][:] = list(s.body_pos.tolist()) + list(s.body_rpy.tolist())

    def do_step(self, t: float, h: float) -> None:
        r = self.runner
        if r is None:
            raise PlantFmuError("RobotPlant FMU: doStep before exitInitializationMode")
        if abs(h - self.h) > 1e-9 * self.h:
            raise PlantFmuError(f"RobotPlant FMU: communication step {h} s differs from the parameter step_size = "
                                f"{self.h} s: set step_size to the master's step")
        if abs(t - r.k * self.h) > 1e-6 * self.h + 1e-12 * abs(t):
            raise PlantFmuError(f"RobotPlant FMU: doStep at t = {t} s, but the plant is at {r.k * self.h} s "
                                "(the plant steps forward only, one step_size per doStep)")
        self._read_inputs()
        r.step()

    def stop(self) -> None:
        if self.runner is not None:
            self.runner.stop()
            self.runner = None
