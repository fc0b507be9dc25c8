"""The co-simulation's connection table: every signal that crosses a part boundary, declared once.

Gauss-Seidel order per macro step (docs/architecture.md, data flow): plant sensors -> PostureController ->
PneumaticActuators -> plant. Sources ``plant`` (its Sensors fields), ``scenario`` (the schedule's command
arrays) and ``disturbance`` (the schedule's external wrench on the body, :meth:`cosim.scenario.Schedule.disturbance`)
are Python (the controller's ``dt`` input of controller/interface.py is not an FMU variable: the
FMU takes it from the communication step size of each DoStep); ``controller`` and ``actuators`` are FMUs whose
variables are checked against their modelDescriptions at start-up (name, causality, type, one scalar per
element: ``q[1]`` .. ``q[24]``). Sizes come from controller/interface.py (the single source of the
controller's signals) and the robot description (24 joints).

The table is the whole system: the native master (:mod:`cosim.exchange`), the run log (:func:`logged_signals`:
what each MCAP topic records) and the SSP export (:mod:`cosim.ssp`) all derive from it.
"""
from __future__ import annotations

from dataclasses import dataclass

from controller.interface import INPUTS, N_JOINTS, N_LEGS, OUTPUTS
from cosim.scenario import WALK_COMMANDS
from cosim.topics import TOPIC_ACTUATORS, TOPIC_CONTROLLER, TOPIC_PLANT

FMU_ROLES = ("controller", "actuators")
PY_SOURCES = ("plant", "scenario", "disturbance", "master")
#: the FMU of each component of the whole system (the SSP export's components; the native master runs the
#: first two as FMUs and the plant and the disturbance as Python objects); paths: fmus.build.fmu_path
COMPONENT_FMUS = {"controller": "PostureController", "actuators": "PneumaticActuators", "plant": "RobotPlant",
                  "disturbance": "WrenchSchedule"}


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
    Connection("disturbance", "force", "plant", "force", 3),
    Connection("disturbance", "moment", "plant", "moment", 3),
)


#: the plant's inputs and their sizes (the plant's side of the table, as an FMU's modelDescription is the
#: FMU's): the joint torques and the external wrench on the body (world frame, force at the body reference point)
PLANT_INPUTS: dict[str, int] = {"tau": N_JOINTS, "force": 3, "moment": 3}
#: the plant inputs that form the external wrench (held by the plant until they change), and the disturbance's
#: outputs of the same names
WRENCH = tuple(name for name in PLANT_INPUTS if name != "tau")


@dataclass(frozen=True)
class Logged:
    """Field ``field`` of MCAP topic ``topic`` records ``source.signal`` (``size`` scalars) every macro step."""

    topic: str
    field: str
    source: str
    signal: str
    size: int


#: the plant's recorded sensors (``plant_exudyn.Sensors`` attributes) and their sizes, on /plant
PLANT_SENSORS: tuple[tuple[str, int], ...] = (
    ("body_pos", 3), ("body_rpy", 3), ("body_vel", 3), ("body_omega", 3), ("q", N_JOINTS), ("qd", N_JOINTS),
    ("foot_pos", 3 * N_LEGS), ("contact_point", 3 * N_LEGS), ("contact_force", 3 * N_LEGS), ("in_contact", N_LEGS),
    ("payload_pos", 3))
#: the topic of each part (an FMU's topic also records every output of the FMU)
TOPIC_OF = {"plant": TOPIC_PLANT, "controller": TOPIC_CONTROLLER, "actuators": TOPIC_ACTUATORS}
#: inputs recorded under another field name than the input's
LOG_FIELD = {("plant", "force"): "shove"}


def logged_signals(connections: tuple[Connection, ...] = CONNECTIONS) -> tuple[Logged, ...]:
    """What the run log records besides the FMUs' outputs: the plant's sensors (:data:`PLANT_SENSORS`), then
    every connection's value as its target received it, on the target's topic, unless the same source signal
    is recorded already (``q``, ``qd``: on /plant). A replay reads a part's inputs from here."""
    rows = [Logged(TOPIC_PLANT, f, "plant", f, n) for f, n in PLANT_SENSORS]
    seen = {(r.source, r.signal) for r in rows}
    for c in connections:
        if c.source == "plant" and (c.source, c.output) in seen:
            continue
        rows.append(Logged(TOPIC_OF[c.target], LOG_FIELD.get((c.target, c.input), c.input), c.source, c.output,
                           c.size))
        seen.add((c.source, c.output))
    return tuple(rows)


def recorded(source: str, signal: str, connections: tuple[Connection, ...] = CONNECTIONS) -> Logged:
    """The log field that records ``source.signal`` (KeyError naming it when nothing does)."""
    for r in logged_signals(connections):
        if (r.source, r.signal) == (source, signal):
            return r
    raise KeyError(f"{source}.{signal} is not recorded in the run log (cosim.connections.logged_signals)")


def check_table(connections: tuple[Connection, ...] = CONNECTIONS) -> None:
    """Static checks: known parts, Gauss-Seidel order (an FMU input is fed by an earlier part), no input fed twice."""
    order = {"plant": 0, "scenario": 0, "disturbance": 0, "master": 0, "controller": 1, "actuators": 2}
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
