"""The envelope's run function: one shove of the bisection through the co-simulation, judged by the envelope's
criteria, with the diagnosis of what gave way when it was not withstood.

``run_case`` is a sweep run function (``cosim.sweep.runner.execute_case`` calls it on a Dask worker or in
this process): the case's parameters are the co-simulation's override names, as in
:func:`cosim.sweep.adapter.run_cosim`. The run passes when it completed and the envelope criteria
(``ENVELOPE_CRITERIA``, the scenario's metrics of those names) hold; the other shove criteria are recorded
but do not decide. A run that fails them is diagnosed from its log (:mod:`cosim.envelope.diagnose`);
``metrics["limiting"]`` holds the verdict.
"""
from __future__ import annotations

import shutil
from typing import Any

from cosim.sweep.runner import RunContext, SweepRunError
from cosim.sweep.spec import Case
from cosim.topics import TOPIC_PLANT

#: the envelope's criteria: the shove metrics (per shove, without the ``shoveK.`` prefix) that decide
ENVELOPE_CRITERIA = ("slip_max", "return_time", "unloaded_time_max")


def run_case(case: Case, ctx: RunContext) -> dict[str, Any]:
    """Run one shove of the envelope (module docstring) and return its sweep summary."""
    from controller.description import load_robot
    from cosim.envelope.diagnose import diagnose
    from cosim.metrics import SHOVE_CRITERIA_DEFAULTS, param_value, push_direction
    from cosim.run import run_scenario
    from cosim.sweep.adapter import fmi_version, split_params

    missing = [r for r in ("controller", "actuators") if r not in ctx.fmus]
    if missing:
        raise FileNotFoundError(f"the envelope shipped no FMU for {missing}; pass the FMUs to run_envelope")
    sets = split_params(case.params)
    robot = load_robot()
    res = run_scenario(case.scenario, fmi=fmi_version(ctx.fmus["controller"]), out_dir=ctx.tmpdir, sets=sets,
                       fmus=dict(ctx.fmus), build=False, plots=False, robot=robot)
    s = res.summary
    if s["kind"] != "shove":
        raise SweepRunError(f"scenario {case.scenario!r} is of kind {s['kind']!r}: the envelope shoves (kind 'shove')")
    by_name = {m["name"]: m for m in s["metrics"]}
    metrics: dict[str, Any] = {k: v["value"] for k, v in by_name.items()}
    metrics["sim_time"] = s["sim_time"]
    decide = {k.split(".", 1)[1]: m for k, m in by_name.items() if k.startswith("shove1.")
              and k.split(".", 1)[1] in ENVELOPE_CRITERIA}
    failed = [k for k in ENVELOPE_CRITERIA if k in decide and not decide[k]["passed"]]
    outcome = s.get("outcome") or {}
    metrics.update({"fell": bool(outcome.get("fell")), "tipped": bool(outcome.get("tipped"))})
    reason = ""
    if s["error"] is None:
        if len(decide) != len(ENVELOPE_CRITERIA):
            errs = [m.get("error") for m in s["metrics"] if m.get("error")]
            raise SweepRunError(f"the envelope criteria {list(ENVELOPE_CRITERIA)} were not all evaluated (got "
                                f"{sorted(decide)}{'; ' + errs[0] if errs else ''}): the run must cover the shove and "
                                "its return_time window")
        if failed:
            run, sc, sch = res.run, res.scenario, res.schedule  # the log, scenario and schedule of the run
            t0 = float(sch.events["shoves"][0][0])
            t1 = t0 + float(sch.events["shove_period"])
            crit = {**SHOVE_CRITERIA_DEFAULTS, **sc.criteria}
            diag = diagnose(robot, run, t0, t1, failed, crit, mu=_plant_mu(run),
                            n_min=param_value("n_min", sets["controller"]), h=s["h"],
                            t_peak=_peak_time(run, push_direction(sch), t0, t1))
            metrics.update(diag)
            leg = f", {diag['event_leg']}" if diag["event_leg"] else ""
            reason = (f"not withstood: {', '.join(failed)}; limited by {diag['limiting']} "
                      f"({diag['event']} at t = {diag['event_time']:.3f} s{leg})")
    metrics["failed_criteria"] = ",".join(failed)
    if ctx.mcap_path is not None and res.mcap.exists():
        ctx.mcap_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(res.mcap), str(ctx.mcap_path))
    return {"passed": s["error"] is None and not failed, "metrics": metrics, "error": s["error"], "reason": reason}


def _plant_mu(run: Any) -> float:
    """The friction coefficient the run's plant used (its logged PlantConfig)."""
    return float(run.meta("parameters")["plant"]["mu"])


def _peak_time(run: Any, d: Any, t0: float, t1: float) -> float:
    """Time of the largest body displacement along the push direction ``d`` from its position at the push
    onset, in [t0, t1) (the event of a run that failed only its return time)."""
    import numpy as np

    p = run.signal(TOPIC_PLANT)
    t = p["t"]
    win = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    if not win.any():
        return t0
    s = p["body_pos"][win, :2] @ d
    return float(t[win][int(np.argmax(np.abs(s - s[0])))])
