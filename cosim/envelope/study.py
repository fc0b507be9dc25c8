"""The shove envelope: for each of N horizontal directions, the largest 0.25 s shove the robot withstands, found by
bisection on Dask, beside the physical limits (docs/cosimulation.md, "Shove envelope").

``run_envelope(EnvelopeSpec(), "results/envelope/x", fmus=default_fmus(3))`` runs one
:class:`cosim.envelope.bisection.Bisection` per direction, all directions in parallel: each direction has at
most one run in flight, and its next force follows from its last outcome. The runs go through the sweep
machinery (:func:`cosim.sweep.execute.run_cases`: a LocalCluster of single-threaded workers or an existing
scheduler, the FMU cache per worker, the per-run timeout, a killed worker recorded as an error) and every
outcome is journaled at once (``runs.jsonl``), so an interrupted study started again replays the journal and
continues where it stopped. A run withstands the shove when it completed and the envelope criteria hold
(:data:`cosim.envelope.runner.ENVELOPE_CRITERIA`, with the limits ``EnvelopeSpec.criteria``); a run that
errored counts as not withstood, with its reason.

Outputs in the folder: ``envelope.csv`` and ``envelope.json`` (one row per direction: the largest force
withstood, the first failing force, the criteria that failed there and what limited it, the physical limits,
every probe), ``envelope.png`` (polar plot), ``envelope_spec.json``, and the sweep journal and table.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import orjson

from cosim.envelope.bisection import Bisection
from cosim.envelope.limits import Limits, LimitsError, nominal_stance, physical_limits
from cosim.sweep.results import RunRecord
from cosim.sweep.spec import Case, case_id

RUN_FUNCTION = "cosim.envelope.runner:run_case"
SPEC_FILE = "envelope_spec.json"
TABLE_CSV = "envelope.csv"
TABLE_JSON = "envelope.json"
PLOT = "envelope.png"

#: the envelope's criteria: slip <= 2 mm, back within 5 mm along d in 2 s, no foot below 1 N for more than 50 ms
DEFAULT_CRITERIA = {"slip_max": 0.002, "return_tolerance": 0.005, "return_time": 2.0, "unloaded_force": 1.0,
                    "unloaded_time_max": 0.05}
#: overrides the study sets itself; --set may not change them
_OWNED = ("scenario.shove.force", "scenario.shove.direction", "scenario.shove.count", "scenario.shove.duration")


class EnvelopeError(ValueError):
    """Invalid envelope settings (the message names the setting and the fix)."""


@dataclass(frozen=True)
class EnvelopeSpec:
    """What the study runs: scenario, directions, shove length, bisection settings, criteria, fixed overrides."""

    scenario: str = "shove"
    directions: int = 8  # evenly spaced from 0 deg (+x, the robot's front), counter-clockwise (90 deg: +y, left)
    shove_duration: float = 0.25  # s
    resolution: float = 2.0  # N: the bisection stops when hi - lo <= resolution ...
    max_runs: int = 10  # ... or after this many runs of a direction
    criteria: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_CRITERIA))
    sets: Mapping[str, Any] = field(default_factory=dict)  # fixed overrides of every run (plant.mu, controller.*, ...)

    def __post_init__(self) -> None:
        if int(self.directions) != self.directions or self.directions < 1:
            raise EnvelopeError(f"directions = {self.directions}: give a positive integer (8: every 45 deg)")
        if not (self.shove_duration > 0 and math.isfinite(self.shove_duration)):
            raise EnvelopeError(f"shove duration {self.shove_duration} s: must be > 0")
        if not self.resolution > 0:
            raise EnvelopeError(f"force resolution {self.resolution} N: must be > 0")
        if int(self.max_runs) != self.max_runs or self.max_runs < 1:
            raise EnvelopeError(f"max_runs = {self.max_runs}: must be a positive integer")
        unknown = sorted(set(self.criteria) - set(DEFAULT_CRITERIA))
        if unknown:
            raise EnvelopeError(f"envelope criteria {unknown} unknown; the criteria are {sorted(DEFAULT_CRITERIA)}")
        for k, v in self.criteria.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise EnvelopeError(f"envelope criterion {k} = {v!r}: give a finite number > 0 (SI units)")
        owned = sorted(set(self.sets) & set(_OWNED))
        if owned:
            raise EnvelopeError(f"--set {owned}: the envelope sets these itself (use --directions, --shove-duration)")

    def angles(self) -> list[float]:
        """The directions (deg)."""
        return [360.0 * k / self.directions for k in range(self.directions)]

    def fixed(self) -> dict[str, Any]:
        """The overrides every run of the study shares."""
        crit = {**DEFAULT_CRITERIA, **self.criteria}
        out: dict[str, Any] = {"scenario.shove.count": 1, "scenario.shove.duration": float(self.shove_duration)}
        out.update({f"scenario.criteria.{k}": float(v) for k, v in crit.items()})
        out.update(self.sets)
        return out

    def params(self, angle_deg: float, force: float) -> dict[str, Any]:
        """The overrides of the run at ``force`` (N) along ``angle_deg``."""
        a = math.radians(angle_deg)
        d = [_round(math.cos(a)), _round(math.sin(a)), 0.0]
        return {**self.fixed(), "scenario.shove.direction": d, "scenario.shove.force": float(force)}

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "criteria": dict(self.criteria), "sets": dict(self.sets)}


def _round(x: float) -> float:
    v = round(x, 12)
    return 0.0 if v == 0 else v  # no -0.0 in the ids


def default_out_dir(spec: EnvelopeSpec, fmi: str) -> Path:
    """``results/envelope/<scenario>-<12 hex of the study's settings>``: the same study, the same folder."""
    h = hashlib.sha256(orjson.dumps({**spec.to_dict(), "fmi": fmi}, option=orjson.OPT_SORT_KEYS)).hexdigest()[:12]
    return Path("results") / "envelope" / f"{spec.scenario}-{h}"


def study_limits(spec: EnvelopeSpec) -> list[Limits]:
    """The physical limits of every direction for the study's plant (docs: sliding and tipping)."""
    from controller.description import load_robot
    from plant_exudyn import PlantConfig

    plant = {k.partition(".")[2]: v for k, v in spec.sets.items() if k.startswith("plant.")}
    mu = plant.get("mu", PlantConfig.mu)
    if isinstance(mu, bool) or not isinstance(mu, (int, float)):
        raise LimitsError(f"plant.mu = {mu!r}: give the friction coefficient as a number, e.g. plant.mu=0.8")
    modelled = {k: v for k, v in plant.items() if k in ("mu", "ground", "payload_mass")}
    cfg = dataclasses.replace(PlantConfig(), **modelled)
    if cfg.ground != "flat" or cfg.payload_mass != 0:
        raise LimitsError(f"the physical limits are those of the robot alone on flat ground; this study sets "
                          f"plant.ground = {cfg.ground!r}, plant.payload_mass = {cfg.payload_mass}: "
                          "drop those overrides")
    stance = nominal_stance(load_robot())
    return [physical_limits(stance, float(cfg.mu), a) for a in spec.angles()]


@dataclass
class DirectionResult:
    """One direction of the study: its search, limits and the records of its runs (in order)."""

    angle: float
    limits: Limits
    search: Bisection
    records: list[RunRecord] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        """The table row (units in the column names)."""
        fail = self.search.first_failure
        rec = next((r for r in self.records if fail is not None and _force(r) == fail.force), None)
        m = dict(rec.metrics or {}) if rec is not None else {}
        withstood = self.search.withstood
        out = {"direction_deg": self.angle, "withstood_N": withstood,
               "first_failing_N": fail.force if fail else float("nan"),
               "failed_criteria": m.get("failed_criteria", "") if rec is not None and rec.status == "failed" else "",
               "limiting": (m.get("limiting", "") if rec is not None and rec.status == "failed"
                            else ("run error" if rec is not None else "")),
               "reason": fail.reason if fail else "withstood the physical limit",
               "limit_slide_N": self.limits.slide, "limit_tip_N": self.limits.tip, "limit_N": self.limits.limit,
               "limited_by": self.limits.limited_by, "fraction_of_limit": withstood / self.limits.limit,
               "runs": len(self.search.probes),
               "probes": ";".join(f"{p.force:g}:{'ok' if p.withstood else 'fail'}" for p in self.search.probes)}
        for k in ("event", "event_leg", "event_time", "saturated_fraction", "friction_slack_max", "cop_clamped",
                  "event_normal_force", "event_planned_normal_force", "event_load_shortfall",
                  "event_actuator_shortfall", "event_friction_use"):
            out[f"at_failure.{k}"] = m.get(k, "")
        return out


def _force(rec: RunRecord) -> float:
    return round(float(rec.params["scenario.shove.force"]), 3)


@dataclass
class EnvelopeResult:
    """What the study found: one result per direction, the sweep report and the output files."""

    spec: EnvelopeSpec
    directions: list[DirectionResult]
    report: Any
    files: list[Path] = field(default_factory=list)

    def rows(self) -> list[dict[str, Any]]:
        return [d.row() for d in self.directions]


def run_envelope(spec: EnvelopeSpec, out_dir: str | Path, *, fmus: Mapping[str, str | Path] | None = None,
                 run_fn: str = RUN_FUNCTION, serial: bool = False, client: Any = None, scheduler: str | None = None,
                 n_workers: int | None = None, timeout_s: float | None = None, mcap: bool = False,
                 retry_errors: bool = False, progress: bool = True, plot: bool = True,
                 on_record: Callable[[RunRecord], None] | None = None,
                 limits: Sequence[Limits] | None = None) -> EnvelopeResult:
    """Run the envelope study ``spec`` into ``out_dir`` (module docstring) and write its table and plot.

    ``run_fn`` ("module:function", a sweep run function) defaults to the co-simulation of
    :mod:`cosim.envelope.runner`; ``limits`` (one per direction) to :func:`study_limits`. The executor
    arguments are those of :func:`cosim.sweep.execute.run_sweep`.
    """
    from cosim.sweep.execute import run_cases

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lims = list(limits) if limits is not None else study_limits(spec)
    if len(lims) != spec.directions:
        raise EnvelopeError(f"{len(lims)} limits for {spec.directions} directions")
    results = [DirectionResult(a, lim, Bisection(0.0, lim.limit, spec.resolution, spec.max_runs))
               for a, lim in zip(spec.angles(), lims)]
    (out / SPEC_FILE).write_bytes(orjson.dumps({**spec.to_dict(), "run_function": run_fn,
                                                "limits": [dataclasses.asdict(x) for x in lims]},
                                               option=orjson.OPT_INDENT_2))
    asked: dict[str, tuple[int, float]] = {}
    counter = [0]

    def next_case(k: int) -> list[Case]:
        force = results[k].search.next_force()
        if force is None:
            return []
        params = spec.params(results[k].angle, force)
        c = Case(case_id(spec.scenario, params), spec.scenario, params, counter[0], 0)
        counter[0] += 1
        asked[c.case_id] = (k, force)
        return [c]

    def follow(rec: RunRecord) -> list[Case]:
        k, force = asked[rec.case_id]
        results[k].search.update(force, rec.status == "passed", "" if rec.status == "passed" else rec.reason)
        results[k].records.append(rec)
        return next_case(k)

    initial = [c for k in range(spec.directions) for c in next_case(k)]
    report = run_cases(initial, out, run_fn=run_fn, fmus=fmus, serial=serial, client=client, scheduler=scheduler,
                       n_workers=n_workers, mcap=mcap, retry_errors=retry_errors, progress=progress,
                       timeout_s=timeout_s, on_record=on_record, follow=follow, desc="envelope")
    res = EnvelopeResult(spec, results, report)
    res.files = write_outputs(res, out, plot=plot)
    return res


def write_tables(rows: Sequence[Mapping[str, Any]], records: Sequence[Sequence[RunRecord]], spec: Any, key: str,
                 csv_path: Path, json_path: Path) -> list[Path]:
    """An envelope study's table: ``csv_path`` (one row per searched item) and ``json_path`` (the spec and, under
    ``key``, each row with every run's record); shared by the shove and the walking envelopes."""
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    detail = [{**row, "runs_detail": [r.to_json() for r in recs]} for row, recs in zip(rows, records)]
    json_path.write_bytes(orjson.dumps({"spec": spec.to_dict(), key: detail},
                                       option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY))
    return [csv_path, json_path]


def write_outputs(res: EnvelopeResult, out: Path, plot: bool = True) -> list[Path]:
    """``envelope.csv``, ``envelope.json`` and (with ``plot``) ``envelope.png`` of ``res`` into ``out``."""
    rows = res.rows()
    files = write_tables(rows, [d.records for d in res.directions], res.spec, "directions", out / TABLE_CSV,
                         out / TABLE_JSON)
    if plot:
        from cosim.envelope.plot import plot_envelope

        title = f"{res.spec.scenario}: {res.spec.shove_duration:g} s shoves"
        files.append(plot_envelope(rows, out / PLOT, title=title))
    return files


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The envelope table for the terminal: one line per direction."""
    lines = [f"{'dir deg':>7} {'withstood N':>11} {'fails at N':>10}  {'failed there':<40} {'what gave way':<24} "
             f"{'physical limit N':>16} {'withstood/limit':>15}"]
    for r in rows:
        ff = r["first_failing_N"]
        lim = f"{r['limit_N']:.1f} ({'slide' if r['limited_by'] == 'sliding' else 'tip'})"
        lines.append(f"{r['direction_deg']:>7.0f} {r['withstood_N']:>11.1f} {('-' if ff != ff else f'{ff:.1f}'):>10}  "
                     f"{r['failed_criteria'] or '-':<40} {r['limiting'] or '-':<24} {lim:>16} "
                     f"{100 * r['fraction_of_limit']:>14.0f}%")
    return "\n".join(lines)
