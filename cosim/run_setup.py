"""A run's settings, resolved and checked before anything starts.

:func:`prepare_run` turns a scenario name and the namespaced overrides (``controller.*``, ``actuators.*``,
``plant.*``, ``scenario.*``, ``master.*``) into everything :func:`cosim.run.run_scenario` needs, and rejects
every value that cannot work with a :class:`cosim.scenario.ScenarioError` whose one-line message names the
file, parameter or value and the fix:

* the scenario file must parse (a TOML syntax error names the file, line and column);
* a ``scenario.*`` override must name a key of the scenario (one its file has, or one of its kind's
  optional keys, :data:`cosim.scenario.OPTIONAL_KEYS`) and have that value's type (an integer count stays
  an integer); the schedule is built here, so its own checks run too;
* ``master.*`` settings are known names with numbers; the macro step must divide the controller's
  ``sample_period`` (else the controller samples late on some steps);
* ``plant.*`` values have the type of the ``PlantConfig`` field and pass ``PlantConfig.validate``;
* ``controller.*``/``actuators.*`` values (the scenario file's tables and the overrides) name parameters of
  the FMU's modelDescription, are numbers (integers for Integer parameters) and lie in the variable's
  [min, max].

``robot3 sweep`` calls :func:`prepare_run` for every case before the first run.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from controller.description import RobotDescription
from controller.interface import PARAMS
from cosim.master_defaults import LOG_PROCESS_MODES, MASTER_DEFAULTS, POSITIVE
from cosim.scenario import OPTIONAL_KEYS, Scenario, ScenarioError, Schedule, load_scenario
from cosim.param_overrides import is_number as _is_number, read_groups, resolve_overrides

NAMESPACES = ("controller", "actuators", "plant", "scenario", "master")


@dataclass
class RunSetup:
    """Everything a run needs, checked: the scenario and its schedule, the settings of every part."""

    scenario: Scenario
    schedule: Schedule
    master: dict[str, float]
    params: dict[str, dict[str, Any]]  # controller / actuators parameter overrides (scenario file, then --set)
    plant_overrides: dict[str, Any]
    plant_config: Any  # plant_exudyn.PlantConfig
    sets: dict[str, dict[str, Any]]

    @property
    def h(self) -> float:
        return self.master["h"]


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, int):
        return "an integer"
    if _is_number(v):
        return "a number"
    if isinstance(v, str):
        return "a name in quotes"
    if isinstance(v, list):
        return "an array"
    return type(v).__name__


def _check_scenario_overrides(sc_name: str, path: Path | None, raw: Mapping[str, Any], kind: str,
                              overrides: Mapping[str, Any]) -> None:
    for key, value in overrides.items():
        d: Any = raw
        for part in key.split(".")[:-1]:
            d = d.get(part, {}) if isinstance(d, Mapping) else {}
        leaf = key.split(".")[-1]
        where = f"scenario {sc_name!r}" + (f" ({path})" if path is not None else "")
        if not isinstance(d, Mapping) or leaf not in d:
            optional = OPTIONAL_KEYS.get(kind, {})
            if key in optional:
                expected = optional[key]
            else:
                known = sorted(_leaf_keys(raw) | set(optional))
                raise ScenarioError(f"--set scenario.{key}: {where} has no key {key!r}; keys are {', '.join(known)}")
        else:
            expected = d[leaf]
        if isinstance(expected, bool):
            ok = isinstance(value, bool)
        elif isinstance(expected, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif _is_number(expected):
            ok = _is_number(value) and math.isfinite(float(value))
        elif isinstance(expected, str):
            ok = isinstance(value, str)
        elif isinstance(expected, list):
            ok = isinstance(value, list) and (not expected or all(_is_number(x) == _is_number(expected[0])
                                                                 for x in value))
        else:
            ok = True
        if not ok:
            raise ScenarioError(f"--set scenario.{key}={value!r}: {where} takes {_kind(expected)} there "
                                f"(the file has {expected!r})")


def _leaf_keys(d: Mapping[str, Any], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping) and k not in ("controller", "actuators", "plant"):
            out |= _leaf_keys(v, name + ".")
        elif not isinstance(v, Mapping):
            out.add(name)
    return out


def _master(settings: Mapping[str, Any]) -> dict[str, float]:
    master = dict(MASTER_DEFAULTS)
    for k, v in settings.items():
        if k not in master:
            raise ScenarioError(f"--set master.{k}: unknown; master settings are {', '.join(sorted(master))}")
        if not _is_number(v) or not math.isfinite(float(v)):
            raise ScenarioError(f"--set master.{k}={v!r}: give a finite number, e.g. master.{k}={MASTER_DEFAULTS[k]}")
        master[k] = float(v)
    for k in POSITIVE:
        if not master[k] > 0:
            raise ScenarioError(f"master.{k} = {master[k]} must be > 0 (default {MASTER_DEFAULTS[k]})")
    if master["log_process"] not in LOG_PROCESS_MODES:
        raise ScenarioError(f"master.log_process = {master['log_process']:g} must be 0 (in the run's process), "
                            f"1 (a writer process where it pays, the default) or 2 (a writer process)")
    if master["interface_damping"] < 0:
        raise ScenarioError(f"master.interface_damping = {master['interface_damping']} must be >= 0 (default 1)")
    return master


def check_step(h: float, controller_params: Mapping[str, Any]) -> None:
    """The macro step must divide the controller's sample period (which the controller counts in steps)."""
    sp_sig = next(s for s in PARAMS if s.name == "sample_period")
    sp = controller_params.get("sample_period", sp_sig.start_vector()[0])
    if not _is_number(sp):
        return  # reported by the FMU parameter check
    sp = float(sp)
    ratio = sp / h
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        ok = [sp / k for k in (5, 2, 1) if sp / k >= 1e-5]
        raise ScenarioError(f"--h {h:g} s does not divide the controller's sample_period {sp:g} s (ratio {ratio:.4g}): "
                            f"the controller would sample late on some steps; use h = sample_period / n, e.g. "
                            f"{', '.join(f'{x:g}' for x in ok)}")


def _check_plant(overrides: Mapping[str, Any]) -> Any:
    from plant_exudyn import PlantConfig, PlantConfigError

    base = PlantConfig()
    fields = {f.name: f for f in dataclasses.fields(base)}
    for k, v in overrides.items():
        if k not in fields:
            raise ScenarioError(f"--set plant.{k}: PlantConfig has no field {k!r}; fields are "
                                f"{', '.join(sorted(fields))}")
        default = getattr(base, k)
        if isinstance(default, bool):
            ok = isinstance(v, bool)
        elif isinstance(default, int):
            ok = isinstance(v, int) and not isinstance(v, bool)
        elif isinstance(default, float) or (default is None and k == "joint_damping"):
            ok = (_is_number(v) and math.isfinite(float(v))) or (default is None and v is None)
        elif isinstance(default, str):
            ok = isinstance(v, str)
        elif isinstance(default, tuple):
            ok = isinstance(v, (list, tuple))
        else:
            ok = True
        if not ok:
            raise ScenarioError(f"--set plant.{k}={v!r}: PlantConfig.{k} takes {_kind(default)} (default {default!r})")
    def as_tuple(v: Any) -> tuple:  # a list of points (payload_attach) or of numbers (imu biases)
        return tuple(tuple(x) if isinstance(x, (list, tuple)) else x for x in v)

    cfg = dataclasses.replace(base, **{k: as_tuple(v) if isinstance(getattr(base, k), tuple) else v
                                       for k, v in overrides.items()})
    try:
        return cfg.validate()
    except PlantConfigError as exc:
        raise ScenarioError(f"plant settings: {exc}") from None


def check_fmu_parameters(role: str, fmu: Path, params: Mapping[str, Any]) -> None:
    """Each override names a parameter of ``fmu`` and its values have the variable's type and range (the one
    resolver, :func:`cosim.param_overrides.resolve_overrides`, that the master applies them with)."""
    resolve_overrides(role, read_groups(fmu), params, fmu.name)


def prepare_run(name: str, sets: Mapping[str, Mapping[str, Any]], duration: float | None,
                fmus: Mapping[str, Path] | None, robot: RobotDescription) -> RunSetup:
    """Resolve and check a run's settings (module docstring); ``fmus`` None skips the FMU parameter check."""
    sets_d = {ns: dict(sets.get(ns, {})) for ns in NAMESPACES}
    unknown = sorted(set(sets) - set(NAMESPACES))
    if unknown:
        raise ScenarioError(f"overrides {unknown}: names start with one of {', '.join(n + '.' for n in NAMESPACES)}")
    raw = load_scenario(name)  # the file as written, to type-check the overrides against
    _check_scenario_overrides(raw.name, raw.path, raw.data, raw.kind, sets_d["scenario"])
    sc = load_scenario(name, sets_d["scenario"])
    master = _master(sets_d["master"])
    params = {role: {**sc.part_overrides(role), **sets_d[role]} for role in ("controller", "actuators")}
    plant_over = {**sc.part_overrides("plant"), **sets_d["plant"]}
    cfg = _check_plant({**plant_over, "step_size": master["h"]})
    if fmus is not None:
        for role in ("controller", "actuators"):
            check_fmu_parameters(role, Path(fmus[role]), params[role])
    check_step(master["h"], params["controller"])
    if duration is not None and not (_is_number(duration) and duration > 0):
        raise ScenarioError(f"--duration {duration!r}: give a simulated time > 0 s")
    try:
        schedule = sc.schedule(robot, master["h"], duration)
    except ScenarioError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        where = f"{sc.path}" if sc.path is not None else f"scenario {sc.name!r}"
        raise ScenarioError(f"{where}: cannot build the schedule ({type(exc).__name__}: {exc}); check the "
                            f"scenario's {sc.kind} table and the scenario.* overrides") from None
    return RunSetup(sc, schedule, master, params, plant_over, cfg, sets_d)
