"""Run a scenario end to end: build what is missing, co-simulate, log to MCAP, evaluate, plot, summarise.

``run_scenario("shove", fmi=3, out_dir="results/shove")`` writes ``run.mcap``, ``summary.json`` and the PNGs
into ``out_dir`` and returns a :class:`RunResult`. Parameters are set per run with namespaced names
(``controller.Kp[1]``, ``actuators.<name>``, ``plant.mu``, ``scenario.shove.force``, ``master.h``); the
scenario file's own ``[controller]``/``[actuators]``/``[plant]`` tables apply first, ``--set`` values override.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib.metadata as im
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import orjson

from controller.description import RobotDescription, load_robot
from cosim.connections import COMPONENT_FMUS, CONNECTIONS, FMU_ROLES, Connection
from cosim.coupling import InterfaceDampedPlant
from cosim.cpus import usable_cpus
from cosim.fmu import ConnectionTableError, CosimError
from cosim.master import CoSimulation, RunOutcome
from cosim.log_process import ProcessRunLogger, prestart as prestart_log_writer
from cosim.master_defaults import LOG_PROCESS_MIN_STEPS
from cosim.mcap_log import RunLogger
from cosim.live import LiveOptions
from cosim.mcap_read import Run, read_run
from cosim.step_log import BATCH_STEPS
from cosim.metrics import evaluate, torque_ranges
from cosim.walk_metrics import eval_walk, walk_notes
from cosim.outcome import evaluate_outcome
from cosim.torque_error import torque_error
from cosim.topics import TOPIC_CONTROLLER, TOPIC_PLANT
from cosim.run_setup import NAMESPACES, check_fmu_parameters, prepare_run
from cosim.scenario import Scenario, ScenarioError, Schedule
from cosim.values import ValueSyntaxError, parse_value

REPO = Path(__file__).resolve().parents[1]
EXIT_OK, EXIT_CRITERIA, EXIT_ERROR = 0, 1, 2
#: steps per logging batch in a live run (10 ms: a smooth live view; a run without --live writes BATCH_STEPS)
LIVE_BATCH_STEPS = 10
#: the controller in the loop: the PostureController FMU, or its C as the Cortex-M4F program in qemu
CONTROLLER_KINDS = ("fmu", "target")


def fmu_paths(fmi: int | str = 3) -> dict[str, Path]:
    """Where ``robot3 build`` puts the FMUs of FMI version ``fmi`` (2 or 3)."""
    v = str(fmi)
    if v not in ("2", "3"):
        raise ScenarioError(f"--fmi must be 2 or 3, got {fmi!r}")
    from fmus.build import fmu_path

    return {role: fmu_path(COMPONENT_FMUS[role], int(v)) for role in FMU_ROLES}


def ensure_fmus(fmi: int | str = 3, build: bool = True) -> dict[str, Path]:
    """The FMU paths; with ``build`` first runs ``robot3 build``, which is incremental (every step is keyed
    by a hash of its inputs: a few seconds when nothing changed), so a run never uses FMUs that are stale
    against the sources, the description or the fitted actuator curve."""
    paths = fmu_paths(fmi)
    if build:
        from cosim.build import build_all

        build_all(force=False, only=None)
    missing = [p for p in paths.values() if not p.exists()]
    if missing:
        raise CosimError(f"FMUs not found: {', '.join(str(p) for p in missing)}; `robot3 build` did not produce "
                         f"them (is the fmus build step in cosim/build.py?)", "build", "robot3 build")
    return paths


def parse_sets(items: Iterable[str]) -> dict[str, dict[str, Any]]:
    """``["controller.Kp[1]=3000", "plant.mu=0.6"]`` -> ``{"controller": {"Kp[1]": 3000.0}, "plant": {"mu": 0.6}}``."""
    out: dict[str, dict[str, Any]] = {ns: {} for ns in NAMESPACES}
    for item in items:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected NAME=VALUE, e.g. controller.Kp[1]=3000")
        name, text = item.split("=", 1)
        ns, _, key = name.strip().partition(".")
        if ns not in NAMESPACES or not key:
            raise ScenarioError(f"--set {item!r}: NAME must start with one of {', '.join(n + '.' for n in NAMESPACES)}")
        try:
            out[ns][key] = parse_value(text)
        except ValueSyntaxError as exc:
            raise ScenarioError(f"--set {item!r}: {exc}") from None
    return out


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on (for the run's metadata; read once per process)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=1)
def _package_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("robot3-posture", "numpy", "scipy", "fmpy", "exudyn", "casadi", "mcap", "foxglove-sdk", "protobuf",
                "orjson", "matplotlib"):
        try:
            out[pkg] = im.version(pkg)
        except im.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@dataclass
class RunResult:
    """Result of :func:`run_scenario`."""

    summary: dict[str, Any]
    out_dir: Path
    mcap: Path
    outcome: RunOutcome
    run: Run  # the run's log as read back for the metrics
    scenario: Scenario
    schedule: Schedule
    plots: list[Path] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return bool(self.summary["passed"])

    @property
    def exit_code(self) -> int:
        """0 every criterion passed, 1 a criterion failed, 2 a run error or criteria the run was too short for."""
        if self.outcome.error is not None or self.summary.get("not_evaluated"):
            return EXIT_ERROR
        return EXIT_OK if self.passed else EXIT_CRITERIA

    def problem(self) -> str | None:
        """One line for the terminal when the run did not give a verdict on every criterion, else None."""
        ne = self.summary.get("not_evaluated") or []
        if not ne or self.outcome.error is not None:
            return None
        m = next(m for m in self.summary["metrics"] if m["name"] == ne[0])
        return (f"{len(ne)} criteria not evaluated ({ne[0]}: {m['reason']}); the run is too short for them: run "
                f"--duration {self.summary['duration_needed']:.4g} or longer, or without --duration (the "
                f"scenario's length)")


def run_scenario(name: str, *, fmi: int | str = 3, out_dir: str | Path | None = None, duration: float | None = None,
                 sets: Iterable[str] | Mapping[str, Mapping[str, Any]] = (), fmus: Mapping[str, Path] | None = None,
                 build: bool = True, plots: bool = True,
                 progress: Callable[[int, float, int, float], None] | None = None,
                 plant_wrapper: Callable[[Any], Any] | None = None, fault: Mapping[str, float] | None = None,
                 robot: RobotDescription | None = None, mcap_name: str = "run.mcap",
                 connections: tuple[Connection, ...] = CONNECTIONS, live: LiveOptions | None = None,
                 on_live: Callable[[str], None] | None = None, controller: str = "fmu",
                 reuse: Any = None) -> RunResult:
    """Run scenario ``name`` and write its MCAP log, summary.json and plots into ``out_dir``
    (default ``results/<scenario>`` under the current directory).

    ``progress(k, wall, n, h)`` is called every 100 steps (k of n steps of h s done, wall s elapsed).
    ``live``: serve the run over foxglove-sdk's WebSocket server while it runs (:mod:`cosim.live`), paced
    as the options say; ``on_live`` is called with the server's ``ws://`` address once it listens.

    ``fault`` injects a real FMU error for tests: ``{"controller": t}`` makes the master call the
    controller's DoStep with a negative step size from time ``t`` on (which the FMI standard forbids).
    ``plant_wrapper`` wraps the plant object (fault injection of plant signals in tests).
    ``controller`` "target": the controller runs as the Cortex-M4F program in qemu (processor in the loop,
    :class:`cosim.target.pil.TargetController`, with the PostureController FMU's variables) instead of the FMU.
    ``reuse``: the plant and FMU instances a sweep worker keeps between runs (:class:`cosim.sweep.reuse.WorkerReuse`:
    ``plant(robot, config)`` and ``fmu(role, path)``); the run resets them and its results are those of fresh
    instances.
    """
    from plant_exudyn import Robot3Plant

    sets_d = sets if isinstance(sets, Mapping) else parse_sets(sets)  # prepare_run checks the namespaces
    if controller not in CONTROLLER_KINDS:
        raise ScenarioError(f"--controller must be one of {CONTROLLER_KINDS}, got {controller!r}")
    robot = robot or load_robot()
    setup = prepare_run(name, sets_d, duration, None, robot)  # bad settings fail here, before any build
    writer = log_writer(setup.master["log_process"], live is not None, reuse is not None, setup.schedule.n_steps)
    if writer == "process":
        prestart_log_writer()  # the writer starts while the FMUs are checked and the plant is built
    paths = dict(fmus) if fmus is not None else ensure_fmus(fmi, build)
    for role in ("controller", "actuators"):
        check_fmu_parameters(role, Path(paths[role]), setup.params[role])
    sc, schedule, master, params = setup.scenario, setup.schedule, setup.master, setup.params
    plant_over, cfg, h = setup.plant_overrides, setup.plant_config, setup.h
    out = Path(out_dir) if out_dir is not None else Path.cwd() / "results" / sc.name
    out.mkdir(parents=True, exist_ok=True)
    mcap_path = out / mcap_name
    t_wall = time.perf_counter()
    urdf = robot.urdf_text().encode()
    with contextlib.ExitStack() as stack:
        logger_cls = ProcessRunLogger if writer == "process" else RunLogger
        log = stack.enter_context(logger_cls(mcap_path, flush_period=master["flush_period"]))
        log.add_attachment("robot3.urdf", urdf, "application/xml")
        if sc.path is not None:
            log.add_attachment(sc.path.name, sc.path.read_bytes(), "application/toml")
        log.add_metadata("scenario", {"name": sc.name, "kind": sc.kind, "data": sc.data,
                                      "duration": schedule.n_steps * h})
        log.add_metadata("parameters", {"controller": params["controller"], "actuators": params["actuators"],
                                        "plant": dataclasses.asdict(cfg), "master": master, "fmi": str(fmi),
                                        "controller_kind": controller})
        log.add_metadata("versions", package_versions())
        outcome: RunOutcome
        plant_timing: dict[str, float] = {}
        try:
            plant = Robot3Plant(robot, cfg) if reuse is None else reuse.plant(robot, cfg)
            plant.reset(preload=True)  # start standing: the contacts already carry the weight at t = 0
            if master["interface_damping"] > 0:
                from pneumatics_modelica_export.coupling import torque_velocity_slope

                plant = InterfaceDampedPlant(plant, master["interface_damping"] * torque_velocity_slope(robot=robot))
            if plant_wrapper is not None:
                plant = plant_wrapper(plant)
            ctrl, act = ((paths[role] if reuse is None else reuse.fmu(role, paths[role]))
                         for role in ("controller", "actuators"))
            if controller == "target":
                from cosim.target.pil import TargetController

                ctrl = TargetController("controller", paths["controller"])
            sim = CoSimulation(robot, plant, ctrl, act, schedule,
                               parameters=params, logger=log, tf_rate=master["tf_rate"],
                               scene_rate=master["scene_rate"], connections=connections, fault=fault,
                               log_batch=_log_batch(live is not None, master["flush_period"], h))
            log.add_metadata("fmus", sim.fmu_info())
            if live is not None:  # after the master declared every topic: a client gets them all at once
                from cosim.live import LiveView

                sim.pace = view = LiveView(log.context, live, urdf, name=f"robot3 {sc.name}")
                stack.callback(view.stop)  # when the run is done: every message has been sent by then
                if on_live is not None:
                    on_live(view.url)
            cb = None if progress is None else (lambda k, w: progress(k, w, schedule.n_steps, h))
            outcome = sim.run(cb)
            plant_timing = {k: float(v) for k, v in getattr(plant, "timing", {}).items()}
        except ConnectionTableError as exc:
            log.log(0, "FATAL", f"set-up failed: {exc}", name=f"robot3.{exc.component or 'cosim'}")
            outcome = RunOutcome(steps=0, sim_time=0.0, error=exc, timing=_zero_timing())
        if outcome.error is None:
            log.log(schedule.n_steps * int(round(h * 1e9)), "INFO", f"run finished: {outcome.steps} steps")
    counts = dict(log.counts)  # after the finish: a writer process reports them then
    log_cpu = getattr(log, "cpu_time", None)
    wall = time.perf_counter() - t_wall
    run = read_run(mcap_path)
    metrics: list[dict] = []
    if outcome.steps > 1:
        try:
            evaluator = eval_walk if sc.kind == "walk" else evaluate
            metrics = [m.as_dict() for m in evaluator(sc, robot, run, schedule, params["controller"])]
        except (KeyError, IndexError, ValueError) as exc:
            metrics = [{"name": "evaluation", "value": float("nan"), "limit": 0.0, "op": "==", "unit": "",
                        "passed": False, "error": f"{type(exc).__name__}: {exc}"}]
    unevaluated = [m for m in metrics if not m.get("evaluated", True)]
    physical: dict[str, Any] = {}
    if outcome.steps > 1:  # what happened to the robot (fell, tipped, slip...), for every run
        from plant_exudyn.terrain import make_terrain

        physical = evaluate_outcome(robot, run, make_terrain(cfg))
    tracking: dict[str, Any] = {}
    if outcome.steps > 1:  # the actuators' torque against the command, every run (cosim/torque_error.py)
        try:
            tracking = torque_error(robot, run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER), sc.settle,
                                    torque_ranges(robot, params["controller"]))
        except (KeyError, ValueError) as exc:
            tracking = {"error": f"{type(exc).__name__}: {exc}"}
    passed = outcome.error is None and bool(metrics) and all(m["passed"] for m in metrics)
    tm = outcome.timing
    summary = {
        "scenario": sc.name, "kind": sc.kind, "description": sc.data.get("description", ""),
        "passed": passed, "error": None if outcome.error is None else str(outcome.error),
        "error_component": None if outcome.error is None else outcome.error.component,
        "error_call": None if outcome.error is None else outcome.error.call,
        "error_time": None if outcome.error is None else outcome.error.time,
        "fmi": str(fmi), "controller": controller, "h": h, "steps": outcome.steps, "steps_planned": schedule.n_steps,
        "sim_time": outcome.sim_time, "wall_time": wall,
        "real_time_factor": outcome.sim_time / tm.total if tm.total > 0 else 0.0,
        "timing": tm.as_dict(), "exchange": outcome.exchange, "plant_torques": outcome.torques,
        "plant_timing": plant_timing,
        "log_writer": {"where": writer, "rows": outcome.log_rows, "cpu_time": log_cpu},
        "message_counts": counts, "metrics": metrics,
        "not_evaluated": [m["name"] for m in unevaluated],
        "duration_needed": max((m["needs"] for m in unevaluated), default=None),
        "outcome": physical, "torque_error": tracking,
        "notes": walk_notes(run) if sc.kind == "walk" and outcome.steps > 1 else [],
        "parameters": {"controller": params["controller"], "actuators": params["actuators"], "plant": plant_over,
                       "scenario": setup.sets["scenario"], "master": master},
        "mcap": str(mcap_path),
    }
    pngs: list[Path] = []
    if plots and outcome.steps > 1:
        from cosim.plots import plot_run

        title = f"{sc.name}: {'PASS' if passed else 'FAIL'}" + ("" if outcome.error is None else " (run error)")
        pngs = plot_run(run, robot, sc.kind, out, title, metrics, tracking)
    summary["plots"] = [str(p) for p in pngs]
    (out / "summary.json").write_bytes(orjson.dumps(summary, option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY))
    return RunResult(summary=summary, out_dir=out, mcap=mcap_path, outcome=outcome, run=run, scenario=sc,
                     schedule=schedule, plots=pngs)


def log_writer(mode: float, live: bool, sweep_worker: bool, n_steps: int) -> str:
    """Where the run's MCAP file is written (``master.log_process``, :mod:`cosim.master_defaults`): "process"
    (a writer process, :mod:`cosim.log_process`) or "in-process"."""
    if mode == 0 or live:
        return "in-process"
    if mode == 2:
        return "process"
    if os.name != "posix":  # the writer's socket and shared map are POSIX (ProcessRunLogger refuses others)
        return "in-process"
    return "process" if usable_cpus() >= 2 and not sweep_worker and n_steps >= LOG_PROCESS_MIN_STEPS else "in-process"


def _log_batch(live: bool, flush_period: float, h: float) -> int:
    """Steps per logging batch: small in a live run, else BATCH_STEPS but at most one flush period (what a
    killed run may lose stays about ``master.flush_period``)."""
    return LIVE_BATCH_STEPS if live else max(1, min(BATCH_STEPS, int(round(flush_period / h))))


def _zero_timing():
    from cosim.master import Timing

    return Timing()


def format_summary(summary: Mapping[str, Any]) -> str:
    """Human-readable summary for the terminal."""
    verdict = "PASS" if summary["passed"] else ("NOT EVALUATED" if summary.get("not_evaluated") and all(
        m["passed"] for m in summary["metrics"] if m.get("evaluated", True)) else "FAIL")
    lines = [f"scenario {summary['scenario']} ({summary['kind']}), FMI {summary['fmi']}, h = {summary['h']} s: "
             f"{verdict}",
             f"  simulated {summary['sim_time']:.3f} s of {summary['steps_planned'] * summary['h']:.3f} s, "
             f"real-time factor {summary['real_time_factor']:.3g}"]
    if summary["error"]:
        lines.append(f"  ERROR: {summary['error']}")
    o = summary.get("outcome") or {}
    if o:
        lost = o["time_all_feet_lost"]
        lines.append(f"  outcome: fell {o['fell']}, tipped {o['tipped']} (tilt {o['max_tilt']:.1f} deg), min body height "
                     f"{o['min_body_height']:.4f} m, max foot slip {max(o['max_slip']) * 1e3:.2f} mm"
                     + (f", all feet lost at t = {lost:.3f} s" if lost is not None else ""))
    te = (summary.get("torque_error") or {}).get("all")
    if te:
        lines.append(f"  torque error (delivered - commanded): rms {te['rms_Nm']:.3f} N m "
                     f"({100 * te['rms_share']:.2f} % of the range), worst {te['max_Nm']:.3f} N m "
                     f"({100 * te['max_share']:.2f} %)")
    for m in summary["metrics"]:
        if not m.get("evaluated", True):
            lines.append(f"  n/e   {m['name']:<36} not evaluated: {m['reason']}")
            continue
        lines.append(f"  {'pass' if m['passed'] else 'FAIL'}  {m['name']:<36} {m['value']:>12.5g} {m['op']} "
                     f"{m['limit']:.5g} {m['unit']}")
    for note in summary.get("notes") or []:
        lines.append(f"  note: {note}")
    lines.append(f"  log: {summary['mcap']}")
    return "\n".join(lines)
