"""RobotPlant FMU: the Exudyn plant of Robot III (plant_exudyn) as an FMI 3.0 / 2.0 Co-Simulation FMU in Python.

Built with PyPI ``pythonfmu3`` (FMI 3.0) and ``pythonfmu`` (FMI 2.0) from one slave definition
(:mod:`fmus.RobotPlant.slave`) whose variables come from :data:`TABLE` (written into the FMU as
``robotplant_table.json``). The FMU runs the plant's Python code: the process that loads it needs Python
(shared libpython) with Exudyn, numpy and lxml importable (the FMU carries its own copy of ``plant_exudyn``
and of the robot description).

Variables (world frame N, SI units):

* inputs ``tau[24]`` (the actuators' joint torques), ``force[3]`` and ``moment[3]``: an external wrench on
  the body, force at the body reference point (the origin of the body frame B) and a couple;
* outputs ``q[24]``, ``qd[24]``, ``imu_rpy[3]``, ``imu_omega[3]`` (the sensors the controller reads),
  ``foot_force[18]`` (force of the ground on each foot, leg by leg, x y z), ``body_pose[6]`` (x, y, z of the
  body reference point; roll, pitch, yaw ZYX);
* parameters: ``interface_damping[24]`` (the implicit interface damper c of :mod:`cosim.coupling`, applied
  inside the FMU: the plant integrates -c qd(t) implicitly and adds c qd_k, qd_k its own joint rate at the
  step's start), ``stop_time`` (the end of the plant's one solver run; 0: the importer's stop time) and
  every field of ``plant_exudyn.PlantConfig`` but ``heightfield_file`` (:func:`config_fields`; booleans
  and the text-valued ``ground`` and ``payload_model`` as Integer codes, tuples element by element, ``joint_damping`` < 0 meaning "the description's").

``PlantConfig.heightfield_file`` (a path) is not a parameter: SSP 1.0 parameter sets and the variable
tables here carry numbers only; ``ground`` = 4 ("file") is therefore rejected at initialisation.
"""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

from controller.description import load_robot
from controller.interface import N_JOINTS, N_LEGS, Signal
from fmus.variables import FmuVariable, expand

HERE = Path(__file__).resolve().parent
MODEL_IDENTIFIER = "RobotPlant"
DESCRIPTION = ("Robot III Exudyn plant (24-DOF kinematic tree on a floating base, friction contact, payload, "
               "terrain) as a Python FMU: needs Python 3 (shared libpython) with exudyn, numpy and lxml in the "
               "process that loads it; where they are missing instantiation fails with a message naming them")
#: PlantConfig fields that are not FMU parameters, and why
EXCLUDED = {"heightfield_file": "a path: not a number"}


def enum_choices() -> dict[str, tuple[str, ...]]:
    """The text-valued PlantConfig fields and their values, in the order of their Integer codes."""
    from plant_exudyn import GROUND_KINDS

    return {"ground": GROUND_KINDS, "payload_model": ("cables", "linear")}


def _config_kind(name: str, default: object) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, str):
        return "enum"
    if name == "joint_damping":
        return "optional"
    if isinstance(default, tuple):
        return "tuple"
    return "float"


@functools.cache
def config_fields() -> tuple[tuple[str, str, int], ...]:
    """(field, kind, size) of every PlantConfig field that is an FMU parameter (kind: float, int, bool, ground,
    optional, tuple)."""
    from plant_exudyn import PlantConfig

    out = []
    for f in dataclasses.fields(PlantConfig):
        if f.name in EXCLUDED:
            continue
        default = getattr(PlantConfig(), f.name)
        kind = _config_kind(f.name, default)
        size = len(_flat(default)) if kind == "tuple" else 1
        out.append((f.name, kind, size))
    return tuple(out)


def _flat(v: object) -> list[float]:
    if isinstance(v, (tuple, list)):
        return [x for e in v for x in _flat(e)]
    return [float(v)]  # type: ignore[arg-type]


def _table() -> tuple[FmuVariable, ...]:
    from plant_exudyn import PlantConfig
    from pneumatics_modelica_export.coupling import torque_velocity_slope

    robot = load_robot()
    cfg = PlantConfig()
    slope = tuple(float(x) for x in torque_velocity_slope(robot=robot))
    nq = tuple(float(x) for x in robot.nominal_q)
    J, L = robot.n_joints, len(robot.legs)
    inputs = (
        Signal("tau", J, "N.m", "joint torque of the actuators (description order, + towards + q)", 0.0),
        Signal("force", 3, "N", "external force on the body at the body reference point, world frame", 0.0),
        Signal("moment", 3, "N.m", "external couple on the body, world frame", 0.0),
    )
    outputs = (
        Signal("q", J, "rad", "joint angle", nq),
        Signal("qd", J, "rad/s", "joint rate"),
        Signal("imu_rpy", 3, "rad", "IMU roll, pitch, yaw (ZYX), with the configured bias and noise"),
        Signal("imu_omega", 3, "rad/s", "IMU angular velocity, body frame, with bias and noise"),
        Signal("foot_force", 3 * L, "N", "force of the ground on each foot (leg by leg: x, y, z), world frame"),
        Signal("body_pose", 6, "m|rad", "body reference point x, y, z and roll, pitch, yaw (ZYX), world frame"),
    )
    params = [
        Signal("interface_damping", J, "N.m.s/rad", "implicit interface damper c (cosim.coupling): the plant "
               "integrates -c qd(t) and adds c qd at the step's start; default the actuators' slope at stick",
               slope, 0.0),
        Signal("stop_time", 1, "s", "end time of the plant's solver run (0: the importer's stop time)", 0.0, 0.0),
    ]
    for name, kind, size in config_fields():
        d = getattr(cfg, name)
        if kind == "bool":
            params.append(Signal(name, 1, "1", f"PlantConfig.{name} (0 false, 1 true)", float(d), 0.0, 1.0))
        elif kind == "enum":
            choices = enum_choices()[name]
            text = ", ".join(f"{i} {g}" for i, g in enumerate(choices))
            params.append(Signal(name, 1, "1", f"PlantConfig.{name}: {text}", float(choices.index(d)), 0.0,
                                 float(len(choices) - 1)))
        elif kind == "optional":
            params.append(Signal(name, 1, "N.m.s/rad", f"PlantConfig.{name} (< 0: the description's damping)", -1.0))
        elif kind == "tuple":
            params.append(Signal(name, size, "1", f"PlantConfig.{name}, flattened", tuple(_flat(d))))
        else:
            params.append(Signal(name, 1, "1", f"PlantConfig.{name}", float(d)))
    fixed = [FmuVariable(s, "parameter", "fixed", "Integer" if _is_int(s.name) else "Real") for s in params]
    return (tuple(FmuVariable(s, "input", "continuous") for s in inputs) + tuple(fixed)
            + tuple(FmuVariable(s, "output", "continuous", "Real", "calculated") for s in outputs))


def _is_int(name: str) -> bool:
    return any(n == name and k in ("int", "bool", "enum") for n, k, _ in config_fields())


TABLE = _table()


def table_rows() -> list[dict]:
    """The expanded table as plain rows (the FMU's ``robotplant_table.json``): one per scalar, with the
    PlantConfig field kinds the slave needs to rebuild a PlantConfig."""
    kinds = {n: k for n, k, _ in config_fields()}
    rows = []
    for s in expand(TABLE):
        base = s.var.signal.name
        rows.append({"name": s.name, "base": base, "element": s.element, "size": s.var.signal.size,
                     "causality": s.var.causality, "variability": s.var.variability, "type": s.var.fmi_type,
                     "start": s.start, "unit": s.unit, "description": s.description, "min": s.min, "max": s.max,
                     "config": kinds.get(base), "choices": enum_choices().get(base)})
    return rows


SLAVE_SOURCE = HERE / "slave.py"
