"""Scenarios: the paper's experiments as data (``cosim/scenarios/*.toml``) turned into per-step command arrays.

A scenario file holds its ``kind`` (which command builder and which metrics apply), timing, parameter
overrides for the parts (``[controller]``, ``[actuators]``, ``[plant]`` tables) and its pass ``[criteria]``.
:func:`load_scenario` applies ``--set scenario.KEY=VALUE`` overrides, then :meth:`Scenario.schedule` turns it into
arrays sampled at the macro step: pose command (6), stance weights (6), swing targets (18, body frame), shove
force (3, world frame), the walking commands (walk, gait, vel_cmd (3), step_freq, swing_height; the
controller's input start values unless a ``walk`` scenario commands a walk) and event lists (shove onsets,
posture steps, leg-lift phases, the walk's start and stop) for the metrics.
"""
from __future__ import annotations

import copy
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller.description import LEG_NAMES, RobotDescription

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENARIO_DIR = Path(__file__).with_name("scenarios")
KINDS = ("stand", "shove", "payload", "posture", "leg_lift", "terrain", "walk")
#: the controller's walking command inputs the schedule provides (controller/interface.py INPUTS)
WALK_COMMANDS = ("walk", "gait", "vel_cmd", "step_freq", "swing_height")
AXES = ("x", "y", "z", "roll", "pitch", "yaw")


class ScenarioError(ValueError):
    """A scenario file or override is invalid (the message names the key and the fix)."""


def list_scenarios() -> dict[str, str]:
    """Names and descriptions of the bundled scenarios."""
    out = {}
    for p in sorted(SCENARIO_DIR.glob("*.toml")):
        out[p.stem] = tomllib.loads(p.read_text()).get("description", "")
    return out


def command_start(name: str) -> np.ndarray:
    """Start value of the controller input ``name`` (controller/interface.py), the value a command holds when
    the scenario does not command it."""
    from controller.interface import INPUTS

    for sig in INPUTS:
        if sig.name == name:
            return np.asarray(sig.start_vector(), dtype=float)
    raise ScenarioError(f"the controller has no input {name!r} (controller/interface.py INPUTS); the walking "
                        "commands need the controller's walking interface")


def gait_index(name: str) -> int:
    """Index of the gait ``name`` in the controller's gait table (controller/gait_table.py)."""
    from controller.gait_table import GAITS

    names = [g.name for g in GAITS]
    if name not in names:
        raise ScenarioError(f"scenario.walk.gait = {name!r}: the controller's gaits are {', '.join(names)}")
    return names.index(name)


def set_nested(data: dict, dotted: str, value: Any) -> None:
    """Set ``data[a][b]... = value`` for the dotted key ``a.b...`` (tables are created as needed)."""
    keys = dotted.split(".")
    d = data
    for k in keys[:-1]:
        d = d.setdefault(k, {})
        if not isinstance(d, dict):
            raise ScenarioError(f"--set scenario.{dotted}: {k!r} is not a table in the scenario file")
    d[keys[-1]] = value


@dataclass
class Schedule:
    """Per-step commands of a scenario at macro step ``h`` (row k holds the values for t = k h)."""

    h: float
    n_steps: int
    pose_cmd: np.ndarray  # (n, 6) m | rad, offset from nominal
    stance_weight: np.ndarray  # (n, 6)
    swing_target: np.ndarray  # (n, 18) m, body frame
    shove: np.ndarray  # (n, 3) N, world frame
    events: dict[str, Any] = field(default_factory=dict)
    walk: np.ndarray = field(default=None)  # type: ignore[assignment]  # (n, 1) 1 walk, 0 stop
    gait: np.ndarray = field(default=None)  # type: ignore[assignment]  # (n, 1) gait index
    vel_cmd: np.ndarray = field(default=None)  # type: ignore[assignment]  # (n, 3) m/s, m/s, rad/s (body frame)
    step_freq: np.ndarray = field(default=None)  # type: ignore[assignment]  # (n, 1) Hz
    swing_height: np.ndarray = field(default=None)  # type: ignore[assignment]  # (n, 1) m

    def __post_init__(self) -> None:
        """Walking commands not given hold the controller's input start values (no walk) at every step."""
        for name in WALK_COMMANDS:
            if getattr(self, name) is None:
                setattr(self, name, np.tile(command_start(name), (self.n_steps, 1)))

    @property
    def t(self) -> np.ndarray:
        """Sample times (s)."""
        return np.arange(self.n_steps) * self.h

    def disturbance(self, name: str) -> np.ndarray:
        """The external wrench on the body per step, as the ``disturbance`` source of the connection table:
        ``force`` (n, 3) N (the shove) and ``moment`` (n, 3) N m (none in the scenarios: zeros), world frame."""
        if name == "force":
            return self.shove
        if name == "moment":
            return np.zeros((self.n_steps, 3))
        raise KeyError(f"the disturbance has outputs force and moment, not {name!r}")


@dataclass
class Scenario:
    """A loaded scenario: its name, raw data (after overrides) and derived timing."""

    name: str
    data: dict[str, Any]
    path: Path | None = None

    @property
    def kind(self) -> str:
        return str(self.data["kind"])

    @property
    def settle(self) -> float:
        return float(self.data.get("settle", 1.0))

    @property
    def criteria(self) -> dict[str, float]:
        return dict(self.data.get("criteria", {}))

    def part_overrides(self, part: str) -> dict[str, Any]:
        """Parameter overrides the scenario file declares for ``controller``, ``actuators`` or ``plant``.

        The robot's equipment is part of the experiment: ``[sensors] attitude = true`` (the body carries the
        attitude sensor) makes the controller use it (``attitude_source`` 1) and the plant provide it; the
        sensor's noise and bias are ``[plant]`` settings (``imu_*``)."""
        out = dict(self.data.get(part, {}))
        if part == "controller" and bool(self.data.get("sensors", {}).get("attitude", False)):
            out.setdefault("attitude_source", 1.0)
        return out

    def natural_duration(self) -> float:
        """Length of the scenario as defined by its events (s)."""
        d = self.data
        if "duration" in d:
            return float(d["duration"])
        if self.kind == "shove":
            s = d["shove"]
            return self.settle + int(s["count"]) * float(s["period"])
        if self.kind == "payload":
            p = d["pushup"]
            return self.settle + int(p["cycles"]) / float(p["frequency"])
        if self.kind == "posture":
            p = d["posture"]
            return self.settle + 2.0 * float(p["hold"]) * len(p["axes"])
        if self.kind == "leg_lift":
            return self.settle + 4.0 * float(d["leg_lift"]["phase"])
        if self.kind == "walk":
            return float(d["walk"]["stop"]) + float(d["walk"].get("after", 3.0))
        raise ScenarioError(f"scenario {self.name!r}: set 'duration' (kind {self.kind!r} has no natural length)")

    # ------------------------------------------------------------------------------------------- schedule
    def schedule(self, robot: RobotDescription, h: float, duration: float | None = None) -> Schedule:
        """Per-step command arrays for macro step ``h`` over ``duration`` (default: the natural length)."""
        if h <= 0:
            raise ScenarioError(f"macro step h must be > 0, got {h}")
        dur = self.natural_duration() if duration is None else float(duration)
        n = int(round(dur / h))
        if n < 1:
            raise ScenarioError(f"duration {dur} s is shorter than one macro step {h} s; use --duration > {h}")
        t = np.arange(n) * h
        nominal_feet = robot.foot_positions(robot.nominal_q)  # (6, 3) body frame
        sch = Schedule(h=h, n_steps=n, pose_cmd=np.zeros((n, 6)), stance_weight=np.ones((n, 6)),
                       swing_target=np.tile(nominal_feet.reshape(-1), (n, 1)), shove=np.zeros((n, 3)))
        builder = {"stand": self._stand, "shove": self._shove, "payload": self._payload,
                   "posture": self._posture, "leg_lift": self._leg_lift, "terrain": self._stand,
                   "walk": self._walk}.get(self.kind)
        if builder is None:
            raise ScenarioError(f"scenario {self.name!r}: kind {self.kind!r} is not one of {KINDS}")
        builder(sch, t, dur)
        return sch

    def _stand(self, sch: Schedule, t: np.ndarray, dur: float) -> None:
        sch.events["settle"] = [self.settle]

    def _shove(self, sch: Schedule, t: np.ndarray, dur: float) -> None:
        s = self.data["shove"]
        direction = np.asarray(s.get("direction", [0.0, 1.0, 0.0]), dtype=float)
        if direction.shape != (3,) or np.linalg.norm(direction) == 0:
            raise ScenarioError("scenario.shove.direction must be a non-zero 3-vector, e.g. [0.0, 1.0, 0.0]")
        direction = direction / np.linalg.norm(direction)
        onsets = []
        for k in range(int(s["count"])):
            t0 = self.settle + k * float(s["period"])
            if t0 >= dur:
                break
            on = (t >= t0 - 1e-12) & (t < t0 + float(s["duration"]) - 1e-12)
            sch.shove[on] = float(s["force"]) * direction
            onsets.append(t0)
        sch.events["shoves"] = [(t0, float(s["duration"]), (float(s["force"]) * direction).tolist())
                                for t0 in onsets]
        sch.events["shove_direction"] = direction.tolist()
        sch.events["shove_period"] = float(s["period"])

    def _walk(self, sch: Schedule, t: np.ndarray, dur: float) -> None:
        """Walk = 1 from ``walk.start`` to ``walk.stop`` with the gait, velocity command (forward m/s, sideways
        m/s, yaw rate rad/s, body frame), step frequency and swing height of the ``[walk]`` table; the velocity
        command is zero outside the walk and changes at each ``walk.changes`` entry (``{time, velocity}``). A
        ``[shove]`` table adds its shoves (as in the shove scenario) during the walk."""
        w = self.data["walk"]
        t_start, t_stop = float(w["start"]), float(w["stop"])
        if not 0.0 <= t_start < t_stop:
            raise ScenarioError(f"scenario.walk.start {t_start} s and stop {t_stop} s: need 0 <= start < stop")
        vel = _vector3(w["velocity"], "scenario.walk.velocity")
        on = (t >= t_start - 1e-12) & (t < t_stop - 1e-12)
        sch.walk[on, 0] = 1.0
        sch.gait[:, 0] = float(gait_index(str(w.get("gait", "tripod"))))
        if "step_freq" in w:
            sch.step_freq[:, 0] = float(w["step_freq"])
        if "swing_height" in w:
            sch.swing_height[:, 0] = float(w["swing_height"])
        sch.vel_cmd[on] = vel
        changes = []
        for k, ch in enumerate(w.get("changes", [])):
            tc = float(ch["time"])
            if not t_start < tc < t_stop:
                raise ScenarioError(f"scenario.walk.changes[{k}].time {tc} s: must lie inside the walk "
                                    f"({t_start}, {t_stop}) s")
            v = _vector3(ch["velocity"], f"scenario.walk.changes[{k}].velocity")
            sch.vel_cmd[on & (t >= tc - 1e-12)] = v
            changes.append((tc, v.tolist()))
        sch.events["walk"] = {"start": t_start, "stop": t_stop, "step_freq": float(sch.step_freq[0, 0]),
                              "gait": str(w.get("gait", "tripod")), "velocity": vel.tolist(), "changes": changes}
        sch.events["settle"] = [t_start]
        if "shove" in self.data:
            self._shove(sch, t, dur)

    def _payload(self, sch: Schedule, t: np.ndarray, dur: float) -> None:
        p = self.data["pushup"]
        a, f = float(p["amplitude"]), float(p["frequency"])
        on = t >= self.settle
        sch.pose_cmd[on, 2] = a * np.sin(2 * np.pi * f * (t[on] - self.settle))
        sch.events["pushup"] = [self.settle, a, f]

    def _posture(self, sch: Schedule, t: np.ndarray, dur: float) -> None:
        p = self.data["posture"]
        hold = float(p["hold"])
        steps = []
        for k, axis in enumerate(p["axes"]):
            if axis not in AXES:
                raise ScenarioError(f"scenario.posture.axes: {axis!r} is not one of {AXES}")
            i = AXES.index(axis)
            value = float(p["linear_step"]) if i < 3 else np.deg2rad(float(p["angular_step"]))
            t0 = self.settle + 2 * k * hold
            if t0 >= dur:
                break
            on = (t >= t0 - 1e-12) & (t < t0 + hold - 1e-12)
            sch.pose_cmd[on, i] = value
            steps.append((t0, axis, value, hold))
        sch.events["steps"] = steps

    def _leg_lift(self, sch: Schedule, t: np.ndarray, dur: float) -> None:
        p = self.data["leg_lift"]
        phase, ramp, lift = float(p["phase"]), float(p["ramp"]), float(p["lift_height"])
        depth = float(p.get("touchdown_depth", 0.0))
        td_ramp = float(p.get("touchdown_ramp", ramp))
        if not td_ramp >= 0 or ramp + td_ramp > phase:
            raise ScenarioError(f"scenario.leg_lift.touchdown_ramp {td_ramp} s: must be >= 0 and fit in one phase "
                                f"({phase} s) with the load ramp ({ramp} s)")
        if not depth >= 0:
            raise ScenarioError(f"scenario.leg_lift.touchdown_depth {depth} m: must be >= 0")
        order = list(p["order"])
        for leg in order:
            if leg not in LEG_NAMES:
                raise ScenarioError(f"scenario.leg_lift.order: {leg!r} is not one of {LEG_NAMES}")
        if 2 * ramp > phase:
            raise ScenarioError(f"scenario.leg_lift.ramp {ramp} s: two ramps must fit in one phase ({phase} s)")

        def ramp_up(t0: float, length: float = ramp) -> np.ndarray:
            return np.clip((t - t0) / length, 0.0, 1.0) if length > 0 else (t >= t0).astype(float)

        def smooth_up(t0: float, length: float = ramp) -> np.ndarray:
            """Smoothstep 3 x^2 - 2 x^3 of ramp_up: the swing target starts and stops at zero velocity, so a
            foot reaches the ground slowly instead of at the ramp's lift/ramp speed (a hard touch-down)."""
            x = ramp_up(t0, length)
            return x * x * (3.0 - 2.0 * x)

        t_down = self.settle + len(order) * phase
        lifted = []
        for k, leg in enumerate(order):
            i = LEG_NAMES.index(leg)
            t0 = self.settle + k * phase
            # lift: load ramps 1 -> 0 over [t0, t0+ramp], then the swing target rises over [t0+ramp, t0+2 ramp]
            # touch-down at t_down: the target lowers over [t_down, t_down+touchdown_ramp] to touchdown_depth
            # below the nominal foot (the swing spring presses the foot onto the ground), then the load ramps back
            w = 1.0 - ramp_up(t0) + ramp_up(t_down + td_ramp)
            sch.stance_weight[:, i] = np.clip(w, 0.0, 1.0)
            sch.swing_target[:, 3 * i + 2] += (lift * smooth_up(t0 + ramp)
                                               - (lift + depth) * smooth_up(t_down, td_ramp))
            if t0 < dur:
                lifted.append((leg, t0 + 2 * ramp, min(t_down, dur)))  # fully lifted interval
        sch.events["lifted"] = lifted
        sch.events["touchdown"] = [t_down]
        # touch-down complete: target lowered, load ramped back, one more ramp time to settle
        sch.events["touchdown_settled"] = t_down + td_ramp + 2.0 * ramp


def _vector3(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ScenarioError(f"{what} = {v!r}: give [forward m/s, sideways m/s, yaw rate rad/s], e.g. [0.1, 0.0, 0.0]")
    return a


#: keys a scenario of each kind may set without its file having them (the builders default them), each with
#: an example value that gives only its type (the defaults are the builders'); every other override must name a
#: key the file has
OPTIONAL_KEYS: dict[str, dict[str, Any]] = {
    kind: {"duration": 1.0, "settle": 1.0, "description": "",
           **({"shove.direction": [0.0, 1.0, 0.0], "shove.height": 0.0} if kind == "shove" else {}),
           **({"leg_lift.touchdown_depth": 0.0, "leg_lift.touchdown_ramp": 0.1} if kind == "leg_lift" else {}),
           **({"walk.gait": "", "walk.step_freq": 1.0, "walk.swing_height": 0.0, "walk.after": 1.0, "walk.changes": [],
               "criteria.stability_margin_min": 0.0, "criteria.yaw_rate_error_max": 0.0}
              if kind == "walk" else {})}
    for kind in KINDS}


def load_scenario(name: str, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load a bundled scenario by name (or a TOML file by path) and apply ``scenario.*`` overrides."""
    path = Path(name)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name}.toml"
    if not path.exists():
        raise ScenarioError(f"scenario {name!r} not found; available: {', '.join(list_scenarios())}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}; fix the file (cosim/scenarios/*.toml are "
                            "examples)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc})") from None
    data = copy.deepcopy(data)
    for k, v in (overrides or {}).items():
        set_nested(data, k, v)
    if data.get("kind") not in KINDS:
        raise ScenarioError(f"{path}: 'kind' must be one of {KINDS}, got {data.get('kind')!r}")
    return Scenario(name=path.stem, data=data, path=path)
