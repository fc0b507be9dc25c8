"""The co-simulation's connection table: every signal that crosses a part boundary, declared once.

Gauss-Seidel order per macro step (docs/architecture.md, data flow): plant sensors -> PostureController ->
PneumaticActuators -> plant. Sources ``plant`` (its Sensors fields), ``scenario`` (the schedule's command
arrays) are Python (the controller's ``dt`` input of controller/interface.py is not an FMU variable: the
FMU takes it from the communication step size of each DoStep); ``controller`` and ``actuators`` are FMUs whose
variables are checked against their modelDescriptions at start-up (name, causality, type, one scalar per
element: ``q[1]`` .. ``q[24]``). Sizes come from controller/interface.py (the single source of the
controller's signals) and the robot description (24 joints).
"""
from __future__ import annotations

from dataclasses import dataclass

from controller.interface import INPUTS, N_JOINTS, OUTPUTS
from cosim.scenario import WALK_COMMANDS

FMU_ROLES = ("controller", "actuators")
PY_SOURCES = ("plant", "scenario", "master")


@dataclass(frozen=True)
class Connection:
    """``source.output`` feeds ``target.input`` (``size`` scalars)."""

    source: str
    output: str
    target: str
    input: str
    size: int

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input} [{self.size}]"


def _csize(name: str) -> int:
    for s in INPUTS + OUTPUTS:
        if s.name == name:
            return s.size
    raise KeyError(f"{name!r} is not a controller signal in controller/interface.py")


CONNECTIONS: tuple[Connection, ...] = (
    Connection("plant", "q", "controller", "q", _csize("q")),
    Connection("plant", "qd", "controller", "qd", _csize("qd")),
    Connection("scenario", "stance_weight", "controller", "stance_weight", _csize("stance_weight")),
    Connection("scenario", "pose_cmd", "controller", "pose_cmd", _csize("pose_cmd")),
    Connection("scenario", "swing_target", "controller", "swing_target", _csize("swing_target")),
    # the walking commands (the gait inside the controller; their start values when a scenario does not walk)
    *(Connection("scenario", name, "controller", name, _csize(name)) for name in WALK_COMMANDS),
    Connection("plant", "imu_rpy", "controller", "imu_rpy", _csize("imu_rpy")),
    Connection("plant", "imu_omega", "controller", "imu_omega", _csize("imu_omega")),
    Connection("controller", "duty", "actuators", "duty", _csize("duty")),
    Connection("plant", "q", "actuators", "q", N_JOINTS),
    Connection("plant", "qd", "actuators", "qd", N_JOINTS),
    Connection("actuators", "tau", "plant", "tau", N_JOINTS),
)


def check_table(connections: tuple[Connection, ...] = CONNECTIONS) -> None:
    """Static checks: known parts, Gauss-Seidel order (an FMU input is fed by an earlier part), no input fed twice."""
    order = {"plant": 0, "scenario": 0, "master": 0, "controller": 1, "actuators": 2}
    seen: set[tuple[str, str]] = set()
    for c in connections:
        if c.source not in order or c.target not in order:
            raise ValueError(f"connection {c}: parts must be among {sorted(order)}")
        if c.target != "plant" and order[c.source] >= order[c.target]:
            raise ValueError(f"connection {c}: breaks the Gauss-Seidel order plant -> controller -> actuators")
        key = (c.target, c.input)
        if key in seen:
            raise ValueError(f"connection {c}: {c.target}.{c.input} is fed twice")
        seen.add(key)
