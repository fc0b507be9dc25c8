"""The walking envelope (``robot3 envelope walk``): per gait, the top forward speed that still passes the walking
criteria, found by bisection over the forward velocity command on Dask, with what gives way at the first failing
speed (docs/walking-results.md, "Speed envelope").

Each gait runs its own scenario file (:data:`GAIT_SCENARIOS`: its criteria, e.g. the static stability margin of
the wave and ripple gaits), shortened to a walk of ``walk_time`` seconds from ``start`` with ``after`` seconds
after the stop, and walks straight ahead at the probe's speed. The bisection (:class:`cosim.envelope.bisection.Bisection`,
values rounded to 1 mm/s) starts at ``[0, max_speed]``: the first run at ``max_speed``, then midpoints; a run
that passes every criterion of its scenario raises the bracket's lower end, any other run (a criterion failed, or
the run errored) lowers the upper end; it stops when the bracket is narrower than ``resolution`` or after
``max_runs`` runs. The gaits run in parallel, at most one run of a gait in flight, through the sweep's machinery
(:func:`cosim.sweep.execute.run_cases`: journal, resume, LocalCluster or ``--scheduler``, timeouts).

Outputs: ``walk_envelope.csv`` and ``.json`` (one row per gait: ``top_speed``, ``first_failing_speed``, the
criteria that failed there and :func:`diagnose`'s verdict, the probes), ``walk_envelope.png``,
``walk_envelope_spec.json``, the journal and the sweep table.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import orjson

from cosim.envelope.bisection import Bisection
from cosim.envelope.study import write_tables
from cosim.sweep.results import RunRecord
from cosim.sweep.runner import RunContext, SweepRunError
from cosim.sweep.spec import Case, case_id

RUN_FUNCTION = "cosim.envelope.walk:run_case"
SPEC_FILE = "walk_envelope_spec.json"
TABLE_CSV = "walk_envelope.csv"
TABLE_JSON = "walk_envelope.json"
PLOT = "walk_envelope.png"
#: the scenario file of each gait (its criteria decide)
GAIT_SCENARIOS = {"tripod": "walk", "ripple": "walk_ripple", "wave": "walk_wave"}
#: overrides the study sets itself
_OWNED = ("scenario.walk.velocity", "scenario.walk.gait", "scenario.walk.start", "scenario.walk.stop",
          "scenario.walk.after", "scenario.walk.changes")
#: what gives way, by the first failing criterion (in this order of precedence: the cause before its effects)
VERDICTS = (
    ("joint_limit_margin", "joint range: a leg reaches its joint limits"),
    ("stance_force_min", "stance load: a stance foot unloads"),
    ("stance_slip_max", "stance slip: a stance foot slides"),
    ("swing_clearance_min", "swing clearance: a swing foot stays low"),
    ("stability_margin_min", "static stability: the centre of mass near the support polygon's edge"),
    ("speed_error", "speed: the body does not reach the command"),
    ("yaw_rate_error", "yaw rate: the body does not turn as commanded"),
    ("heading_drift", "heading drift"),
    ("lateral_drift", "lateral drift"),
    ("height_rms_error", "posture: body height"),
    ("attitude_rms_error", "posture: body attitude"),
    ("steps_min", "stepping: a leg does not step"),
    ("stop_time", "the stop takes too long"),
    ("stopped_force_min", "the stop: a foot unloaded after it"),
)


class WalkEnvelopeError(ValueError):
    """Invalid walking-envelope settings (the message names the setting and the fix)."""


@dataclass(frozen=True)
class WalkEnvelopeSpec:
    """What the study runs: the gaits, the speed bracket and resolution, the walk's timing, fixed overrides."""

    gaits: tuple[str, ...] = ("tripod", "ripple", "wave")
    max_speed: float = 0.4  # m/s, the bracket's upper end (the first probe)
    resolution: float = 0.01  # m/s: the bisection stops when hi - lo <= resolution ...
    max_runs: int = 7  # ... or after this many runs of a gait
    start: float = 0.5  # s, walk command on
    walk_time: float = 4.5  # s of walking (the window is the whole gait cycles after the transient)
    after: float = 2.5  # s after the stop command (the stop is evaluated: longer than stop_time_max)
    sets: Mapping[str, Any] = field(default_factory=dict)  # fixed overrides of every run

    def __post_init__(self) -> None:
        unknown = [g for g in self.gaits if g not in GAIT_SCENARIOS]
        if unknown or not self.gaits:
            raise WalkEnvelopeError(f"gaits {list(self.gaits)}: give one or more of {', '.join(GAIT_SCENARIOS)}")
        for name, v in (("max_speed", self.max_speed), ("resolution", self.resolution),
                        ("walk_time", self.walk_time), ("after", self.after)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise WalkEnvelopeError(f"walk envelope {name} = {v!r}: give a finite number > 0 (SI units)")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise WalkEnvelopeError(f"walk envelope start = {self.start!r} s: give a time >= 0")
        if int(self.max_runs) != self.max_runs or self.max_runs < 1:
            raise WalkEnvelopeError(f"max_runs = {self.max_runs}: must be a positive integer")
        owned = sorted(set(self.sets) & set(_OWNED))
        if owned:
            raise WalkEnvelopeError(f"--set {owned}: the walking envelope sets these itself (use --max-speed, "
                                    "--walk-time, --gait)")

    def params(self, gait: str, speed: float) -> dict[str, Any]:
        """The overrides of the run of ``gait`` at forward ``speed`` (m/s)."""
        return {"scenario.walk.gait": gait, "scenario.walk.velocity": [float(speed), 0.0, 0.0],
                "scenario.walk.start": float(self.start), "scenario.walk.stop": float(self.start + self.walk_time),
                "scenario.walk.after": float(self.after), **self.sets}

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "gaits": list(self.gaits), "sets": dict(self.sets)}


def default_out_dir(spec: WalkEnvelopeSpec, fmi: str) -> Path:
    """``results/envelope/walk-<12 hex of the study's settings>``."""
    h = hashlib.sha256(orjson.dumps({**spec.to_dict(), "fmi": fmi}, option=orjson.OPT_SORT_KEYS)).hexdigest()[:12]
    return Path("results") / "envelope" / f"walk-{h}"


def diagnose(metrics: Sequence[Mapping[str, Any]]) -> tuple[list[str], str]:
    """The failed criteria of a run's metrics (summary.json entries) and the verdict: the first of
    :data:`VERDICTS` among them (a joint at its limit or an unloading foot explains a slip, a speed error or a
    posture error, so those come first), or the first failed criterion not listed there."""
    failed = [m["name"] for m in metrics if m.get("evaluated", True) and not m["passed"]]
    for name, verdict in VERDICTS:
        if name in failed:
            return failed, verdict
    return failed, (failed[0] if failed else "")


def run_case(case: Case, ctx: RunContext) -> dict[str, Any]:
    """One walk of the envelope through the co-simulation (a sweep run function): passed when the run completed
    and every criterion of its scenario holds; otherwise the failed criteria and the verdict of :func:`diagnose`.
    The metrics include the window's GAIT_LIMITED fraction (the controller clamped the command)."""
    from controller.description import load_robot
    from cosim.run import run_scenario
    from cosim.sweep.adapter import fmi_version, split_params

    missing = [r for r in ("controller", "actuators") if r not in ctx.fmus]
    if missing:
        raise FileNotFoundError(f"the walking envelope shipped no FMU for {missing}; pass the FMUs to run_walk_envelope")
    res = run_scenario(case.scenario, fmi=fmi_version(ctx.fmus["controller"]), out_dir=ctx.tmpdir,
                       sets=split_params(case.params), fmus=dict(ctx.fmus), build=False, plots=False,
                       robot=load_robot())
    s = res.summary
    if s["kind"] != "walk":
        raise SweepRunError(f"scenario {case.scenario!r} is of kind {s['kind']!r}: the walking envelope walks")
    metrics: dict[str, Any] = {m["name"]: m["value"] for m in s["metrics"]}
    failed, verdict = diagnose(s["metrics"])
    not_eval = [m["name"] for m in s["metrics"] if not m.get("evaluated", True)]
    if s["error"] is None and not_eval:
        raise SweepRunError(f"criteria {not_eval} were not evaluated: the walk must cover the transient and one gait "
                            "cycle (lengthen --walk-time)")
    metrics["failed_criteria"] = ",".join(failed)
    metrics["limiting"] = verdict
    reason = "" if not failed else f"criteria not met: {', '.join(failed)}; {verdict}"
    if ctx.mcap_path is not None and res.mcap.exists():
        ctx.mcap_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(res.mcap), str(ctx.mcap_path))
    return {"passed": s["error"] is None and not failed, "metrics": metrics, "error": s["error"], "reason": reason}


@dataclass
class GaitResult:
    """One gait of the study: its search and the records of its runs."""

    gait: str
    search: Bisection
    records: list[RunRecord] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        fail = self.search.first_failure
        rec = next((r for r in self.records if fail is not None and _speed(r) == fail.force), None)
        m = dict(rec.metrics or {}) if rec is not None else {}
        failed = rec is not None and rec.status == "failed"
        out = {"gait": self.gait, "scenario": GAIT_SCENARIOS[self.gait], "top_speed": self.search.withstood,
               "first_failing_speed": fail.force if fail else float("nan"),
               "failed_criteria": m.get("failed_criteria", "") if failed else "",
               "limiting": m.get("limiting", "") if failed else ("run error" if rec is not None else ""),
               "reason": fail.reason if fail else "passed at the bracket's top",
               "runs": len(self.search.probes),
               "probes": ";".join(f"{p.force:g}:{'ok' if p.withstood else 'fail'}" for p in self.search.probes)}
        for k in ("mean_speed", "speed_error", "stance_slip_max", "stance_force_min", "swing_clearance_min",
                  "stability_margin_min", "joint_limit_margin", "height_rms_error", "attitude_rms_error",
                  "gait_limited_fraction"):
            out[f"at_failure.{k}"] = m.get(k, "")
        return out


def _speed(rec: RunRecord) -> float:
    return round(float(rec.params["scenario.walk.velocity"][0]), 3)


@dataclass
class WalkEnvelopeResult:
    spec: WalkEnvelopeSpec
    gaits: list[GaitResult]
    report: Any
    files: list[Path] = field(default_factory=list)

    def rows(self) -> list[dict[str, Any]]:
        return [g.row() for g in self.gaits]


def run_walk_envelope(spec: WalkEnvelopeSpec, out_dir: str | Path, *, fmus: Mapping[str, str | Path] | None = None,
                      run_fn: str = RUN_FUNCTION, serial: bool = False, client: Any = None,
                      scheduler: str | None = None, n_workers: int | None = None, timeout_s: float | None = None,
                      mcap: bool = False, retry_errors: bool = False, progress: bool = True, plot: bool = True,
                      on_record: Callable[[RunRecord], None] | None = None) -> WalkEnvelopeResult:
    """Run the walking envelope ``spec`` into ``out_dir`` (module docstring); the executor arguments are those
    of :func:`cosim.sweep.execute.run_sweep`."""
    from cosim.sweep.execute import run_cases

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = [GaitResult(g, Bisection(0.0, spec.max_speed, spec.resolution, spec.max_runs)) for g in spec.gaits]
    (out / SPEC_FILE).write_bytes(orjson.dumps({**spec.to_dict(), "run_function": run_fn}, option=orjson.OPT_INDENT_2))
    asked: dict[str, tuple[int, float]] = {}
    counter = [0]

    def next_case(k: int) -> list[Case]:
        speed = results[k].search.next_force()
        if speed is None:
            return []
        params = spec.params(results[k].gait, speed)
        scenario = GAIT_SCENARIOS[results[k].gait]
        c = Case(case_id(scenario, params), scenario, params, counter[0], 0)
        counter[0] += 1
        asked[c.case_id] = (k, speed)
        return [c]

    def follow(rec: RunRecord) -> list[Case]:
        k, speed = asked[rec.case_id]
        results[k].search.update(speed, rec.status == "passed", "" if rec.status == "passed" else rec.reason)
        results[k].records.append(rec)
        return next_case(k)

    initial = [c for k in range(len(results)) for c in next_case(k)]
    report = run_cases(initial, out, run_fn=run_fn, fmus=fmus, serial=serial, client=client, scheduler=scheduler,
                       n_workers=n_workers, mcap=mcap, retry_errors=retry_errors, progress=progress,
                       timeout_s=timeout_s, on_record=on_record, follow=follow, desc="walk envelope")
    res = WalkEnvelopeResult(spec, results, report)
    res.files = write_outputs(res, out, plot=plot)
    return res


def write_outputs(res: WalkEnvelopeResult, out: Path, plot: bool = True) -> list[Path]:
    """The table (CSV, JSON with every run's record) and the plot of ``res`` into ``out``."""
    rows = res.rows()
    files = write_tables(rows, [g.records for g in res.gaits], res.spec, "gaits", out / TABLE_CSV, out / TABLE_JSON)
    if plot:
        files.append(plot_walk_envelope(rows, out / PLOT, res.spec))
    return files


def plot_walk_envelope(rows: Sequence[Mapping[str, Any]], path: str | Path, spec: WalkEnvelopeSpec | None = None
                       ) -> Path:
    """Bars of the top passing speed per gait, the first failing speed as a cross, what gave way as a label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = [r["gait"] for r in rows]
    top = np.array([float(r["top_speed"]) for r in rows])
    bad = np.array([float(r["first_failing_speed"]) for r in rows])
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    x = np.arange(len(rows))
    changed = sorted(k.split("criteria.", 1)[1] + f"={v}" for k, v in (spec.sets if spec is not None else {}).items()
                     if "criteria." in k)
    ax.bar(x, top, color="tab:green", alpha=0.8,
           label="top speed passing every criterion" + (" (changed: " + ", ".join(changed) + ")" if changed else ""))
    has = np.isfinite(bad)
    ax.plot(x[has], bad[has], "x", color="tab:red", ms=10, mew=2, label="first failing speed")
    for i, r in enumerate(rows):
        ax.annotate(f"{top[i]:.3f} m/s", (x[i], top[i]), textcoords="offset points", xytext=(0, 3), ha="center",
                    fontsize=8)
        if r["limiting"]:
            ax.annotate(str(r["limiting"]).split(":")[0], (x[i], bad[i] if has[i] else top[i]),
                        textcoords="offset points", xytext=(0, 8), ha="center", fontsize=8, color="tab:red")
    ax.set_xticks(x, names)
    ax.set_ylabel("forward speed (m/s)")
    ymax = max([float(np.nanmax(bad)) if has.any() else 0.0, float(top.max()), 0.05])
    ax.set_ylim(0, 1.3 * ymax)
    sub = f" ({spec.walk_time:g} s walks, resolution {1e3 * spec.resolution:g} mm/s)" if spec is not None else ""
    ax.set_title("walking speed envelope per gait" + sub, fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The walking envelope for the terminal: one line per gait."""
    lines = [f"{'gait':<8} {'top m/s':>8} {'fails at':>9}  {'failed there':<48} what gave way"]
    for r in rows:
        ff = r["first_failing_speed"]
        lines.append(f"{r['gait']:<8} {r['top_speed']:>8.3f} {('-' if ff != ff else f'{ff:.3f}'):>9}  "
                     f"{r['failed_criteria'] or '-':<48} {r['limiting'] or '-'}")
    return "\n".join(lines)
