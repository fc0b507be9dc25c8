"""The sweep's run function: one case through the co-simulation (``cosim.run.run_scenario``).

A case's parameters are the co-simulation's namespaced override names (``scenario.shove.force``,
``plant.mu``, ``controller.Kp[1]``, ``actuators.<name>``, ``master.h``); they go to ``run_scenario`` as its
``sets`` mapping unchanged. The run uses the FMU folders the worker's cache extracted (no extraction per
run), writes its MCAP into the run's scratch folder in the worker's local directory (moved to the sweep's
``mcap/`` folder when per-run logs are requested, deleted otherwise) and makes no plots. The summary it
returns is small: the verdict, ``{metric name: value}``, the run error if the run did not complete, and
the names of the criteria that failed. ``fault.controller=T`` (or ``fault.actuators=T``) injects a real
FMU error from simulated time T on through the master's fault hook. Unless the context says otherwise
(``RunContext.reuse``, or the environment variable ``ROBOT3_SWEEP_REUSE=0``), the run uses the plant, both
FMU instances and the robot description the worker process keeps between runs (:mod:`cosim.sweep.reuse`),
with the results of fresh ones. Its warm-up (:func:`warm_up_cosim`, ``run_cosim.warm_up``) runs a case for
a few macro steps when a worker process starts, so the first real run on a worker costs what the later ones
cost.
"""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any, Mapping, Sequence

from cosim.sweep.reuse import process_reuse
from cosim.sweep.runner import RunContext
from cosim.sweep.spec import Case

_FMI_VERSION = re.compile(rb'fmiVersion\s*=\s*"(\d)')
#: environment variable: "0" makes every run build fresh plant and FMU instances (benchmarks, comparisons)
REUSE_ENV = "ROBOT3_SWEEP_REUSE"
#: macro steps of the warm-up run (:func:`warm_up_cosim`): enough to step every component and log a batch
WARM_UP_STEPS = 3
#: ``fault.controller=T`` / ``fault.actuators=T``: the master's fault hook (that FMU's DoStep gets a negative
#: step size from simulated time T on, a real FMI error) to check what a sweep does with failing runs
FAULT_PREFIX = "fault."


class SweepParameterError(ValueError):
    """A sweep parameter name is not in one of the co-simulation's namespaces."""


def default_fmus(fmi: int = 2, build: bool = True) -> dict[str, Path]:
    """The FMU files of FMI version ``fmi`` by role (``controller``, ``actuators``), built if missing."""
    from cosim.run import ensure_fmus

    return dict(ensure_fmus(fmi, build))


def split_params(params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """``{"plant.mu": 0.6, "controller.Kp[1]": 3e3}`` -> ``{"plant": {"mu": 0.6}, "controller": {"Kp[1]": 3e3}, ...}``."""
    from cosim.run import NAMESPACES

    out: dict[str, dict[str, Any]] = {ns: {} for ns in NAMESPACES}
    for name, value in params.items():
        ns, _, key = name.partition(".")
        if ns not in out or not key:
            raise SweepParameterError(
                f"sweep parameter {name!r}: the name must start with one of {', '.join(n + '.' for n in NAMESPACES)}"
            )
        out[ns][key] = value
    return out


def split_case(case: Case) -> tuple[dict[str, dict[str, Any]], dict[str, float]]:
    """A case's parameters as ``run_scenario`` overrides and its injected faults (``fault.<role>=T``)."""
    params = dict(case.params)
    fault_items = {k.partition(".")[2]: params.pop(k) for k in list(params) if k.startswith(FAULT_PREFIX)}
    bad = sorted(set(fault_items) - {"controller", "actuators"})
    if bad:
        raise SweepParameterError(f"sweep parameters {[FAULT_PREFIX + b for b in bad]}: faults can be injected "
                                  f"only into {FAULT_PREFIX}controller or {FAULT_PREFIX}actuators")
    fault = {}
    for role, v in fault_items.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SweepParameterError(f"sweep parameter {FAULT_PREFIX}{role}={v!r}: give the simulated time (s) "
                                      "from which the FMU's step fails")
        fault[role] = float(v)
    return split_params(params), fault


def check_cases(cases: Sequence[Case], fmus: Mapping[str, Path]) -> None:
    """Every case's settings as the run would check them (:func:`cosim.run_setup.prepare_run`: names, types,
    ranges, the schedule), before the first run; the first bad one raises, naming the case."""
    from controller.description import load_robot
    from cosim.run_setup import prepare_run
    from cosim.scenario import ScenarioError

    robot = load_robot()
    for case in cases:
        try:
            sets, _ = split_case(case)
            prepare_run(case.scenario, sets, None, fmus, robot)
        except (ScenarioError, SweepParameterError) as exc:
            raise SweepParameterError(f"case {case.case_id} ({', '.join(f'{k}={v!r}' for k, v in case.params.items())})"
                                      f": {exc}") from None


def fmi_version(folder: Path) -> str:
    """FMI major version ("2" or "3") of an extracted FMU folder, from its modelDescription.xml."""
    head = (Path(folder) / "modelDescription.xml").read_bytes()[:4096]
    m = _FMI_VERSION.search(head)
    if not m:
        raise ValueError(f"{folder}: modelDescription.xml has no fmiVersion attribute")
    return m.group(1).decode()


def run_cosim(case: Case, ctx: RunContext) -> dict[str, Any]:
    """Run ``case`` with ``run_scenario`` and return the sweep summary (see the module docstring)."""
    from cosim.run import run_scenario

    missing = [r for r in ("controller", "actuators") if r not in ctx.fmus]
    if missing:
        raise FileNotFoundError(f"the sweep shipped no FMU for {missing}; pass fmus=default_fmus(...) to run_sweep")
    sets, fault = split_case(case)
    fmi = fmi_version(ctx.fmus["controller"])
    reuse = process_reuse() if ctx.reuse and os.environ.get(REUSE_ENV, "1") != "0" else None
    res = run_scenario(case.scenario, fmi=fmi, out_dir=ctx.tmpdir, sets=sets, fmus=dict(ctx.fmus), build=False,
                       plots=False, fault=fault or None, reuse=reuse,
                       robot=None if reuse is None else reuse.robot())
    s = res.summary
    if ctx.mcap_path is not None and res.mcap.exists():
        ctx.mcap_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(res.mcap), str(ctx.mcap_path))
    metrics: dict[str, Any] = {m["name"]: m["value"] for m in s["metrics"]}
    metrics["sim_time"] = s["sim_time"]
    failing = [m["name"] + (f" ({m['error']})" if m.get("error") else "") for m in s["metrics"] if not m["passed"]]
    reason = "criteria not met: " + ", ".join(failing) if failing else ""
    return {"passed": bool(s["passed"]), "metrics": metrics, "error": s["error"], "reason": reason}


def warm_up_cosim(case: Case, ctx: RunContext) -> None:
    """Prepare this worker process for runs like ``case``: run it for :data:`WARM_UP_STEPS` macro steps
    (without its injected faults, without plots), which imports every module a run imports, loads the
    robot description and, with reuse on, leaves the plant of the case's configuration and both FMU
    instances kept (:mod:`cosim.sweep.reuse`). The real runs reset those; their results are unchanged (a
    kept FMU initialized for another stop time is reset and initialized again). Raises what the run raises
    (the caller, :func:`cosim.sweep.runner.warm_up`, records it)."""
    from controller.description import load_robot
    from cosim.run import run_scenario
    from cosim.run_setup import prepare_run

    sets, _ = split_case(case)
    reuse = process_reuse() if ctx.reuse and os.environ.get(REUSE_ENV, "1") != "0" else None
    robot = load_robot() if reuse is None else reuse.robot()
    setup = prepare_run(case.scenario, sets, None, None, robot)
    steps = min(WARM_UP_STEPS, setup.schedule.n_steps)
    run_scenario(case.scenario, fmi=fmi_version(ctx.fmus["controller"]), out_dir=ctx.tmpdir, sets=sets,
                 duration=steps * setup.h, fmus=dict(ctx.fmus), build=False, plots=False, reuse=reuse, robot=robot)


run_cosim.warm_up = warm_up_cosim  # type: ignore[attr-defined]
