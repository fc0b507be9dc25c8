"""``robot3 envelope``: the command-line front end of :mod:`cosim.envelope` (parser and command)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable


def add_parser(sub: "argparse._SubParsersAction[argparse.ArgumentParser]") -> argparse.ArgumentParser:
    """Add the ``envelope`` sub-parser to the ``robot3`` sub-parsers ``sub``."""
    e = sub.add_parser(
        "envelope",
        help="the largest shove withstood per direction (shove), or the top walking speed per gait (walk), by "
             "bisection on Dask",
        description=(
            "For each of N horizontal directions, find by bisection the largest shove force the robot withstands "
            "(slip <= 2 mm, back within 5 mm along the push in 2 s, no foot below 1 N for more than 50 ms), "
            "between 0 and the direction's physical limit min(mu m g, tipping). The directions run in parallel "
            "on a local Dask cluster (or --scheduler); rerunning the same command continues an interrupted study. "
            "Writes OUT/envelope.csv, envelope.json, envelope.png. "
            "`robot3 envelope walk`: for each gait, the top forward speed that still passes every criterion of the "
            "gait's walking scenario, by bisection over the forward velocity command between 0 and --max-speed; "
            "writes OUT/walk_envelope.csv, walk_envelope.json, walk_envelope.png."
        ),
    )
    e.add_argument("scenario", choices=("shove", "walk"),
                   help="the experiment (shove: the shove scenario file; walk: the walking scenario of each gait)")
    e.add_argument("--directions", type=int, default=8, help="directions evenly spaced from 0 deg = +x (default 8)")
    e.add_argument("--shove-duration", type=float, default=0.25, help="length of each shove (s, default 0.25)")
    e.add_argument("--resolution", type=float, default=2.0, help="stop when the bracket is this narrow (N, default 2)")
    e.add_argument("--max-runs", type=int, default=None,
                   help="at most this many runs per direction or gait (default 10 for shove, 7 for walk)")
    w = e.add_argument_group("walk", "options of `robot3 envelope walk`")
    w.add_argument("--gait", action="append", choices=("tripod", "ripple", "wave"),
                   help="gait to search (repeatable; default all three)")
    w.add_argument("--max-speed", type=float, default=0.4, help="upper end of the speed bracket (m/s, default 0.4)")
    w.add_argument("--speed-resolution", type=float, default=0.01,
                   help="stop when the speed bracket is this narrow (m/s, default 0.01)")
    w.add_argument("--walk-time", type=float, default=4.5, help="seconds of walking per run (default 4.5)")
    e.add_argument("--mu", metavar="MU,MU,...",
                   help="shove: one envelope per ground friction coefficient (plant.mu), each into OUT/mu-<value>/, "
                        "and their shares of the physical limit compared in OUT/envelope_mu.csv and .png")
    e.add_argument("--criterion", action="append", default=[], metavar="NAME=VALUE",
                   help="an envelope criterion's limit: slip_max (m), return_tolerance (m), return_time (s), "
                        "unloaded_force (N), unloaded_time_max (s)")
    e.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="fixed override of every run (plant.mu, controller.*, scenario.settle, ...)")
    e.add_argument("-o", "--out", help="output folder (default results/envelope/shove-<hash of the study>)")
    e.add_argument("--workers", type=int, help="local cluster size (default: one process per CPU)")
    e.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://HOST:8786")
    e.add_argument("--serial", action="store_true", help="run in this process, one run after another")
    e.add_argument("--fmi", choices=("2", "3"), default="3", help="FMI version of the FMUs (default 3)")
    e.add_argument("--no-build", action="store_true", help="use the FMUs in fmus/build as they are")
    e.add_argument("--timeout", type=float, metavar="SECONDS", help="wall-clock limit per run on Dask")
    e.add_argument("--mcap", action="store_true", help="keep one MCAP log per run in OUT/mcap/")
    e.add_argument("--retry-errors", action="store_true", help="re-run runs journaled as errors")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_envelope)
    return e


def cmd_envelope(args: argparse.Namespace) -> int:
    """Run ``robot3 envelope``; 0 when the study completed (whatever it found), 2 on bad settings."""
    if args.scenario == "walk":
        return cmd_walk_envelope(args)
    from cosim.envelope.limits import LimitsError
    from cosim.envelope.mu_sweep import MuSweepError, parse_mu_list
    from cosim.envelope.study import (DEFAULT_CRITERIA, EnvelopeError, EnvelopeSpec, default_out_dir, format_table,
                                      run_envelope, study_limits)
    from cosim.sweep.adapter import default_fmus
    from cosim.sweep.spec import SweepSpecError, parse_set

    try:
        sets = dict(parse_set(s) for s in args.set)
        crit = {**DEFAULT_CRITERIA, **dict(parse_set(s) for s in args.criterion)}
        mus = parse_mu_list(args.mu) if args.mu else [None]
        if args.mu and "plant.mu" in sets:
            raise MuSweepError("--mu and --set plant.mu both set the friction coefficient; give one of them")
        specs = [EnvelopeSpec(scenario=args.scenario, directions=args.directions, shove_duration=args.shove_duration,
                              resolution=args.resolution, max_runs=10 if args.max_runs is None else args.max_runs,
                              sets=sets if mu is None else {**sets, "plant.mu": mu}, criteria=crit) for mu in mus]
        for spec in specs:
            study_limits(spec)  # bad plant settings are reported before anything is built
    except (EnvelopeError, LimitsError, SweepSpecError, MuSweepError, TypeError) as exc:
        print(f"robot3 envelope: {exc}", file=sys.stderr)
        return 2
    fmus = default_fmus(int(args.fmi), build=not args.no_build)
    for spec in specs:
        if _probe_error(spec, fmus):
            return 2
    if not args.mu:
        spec = specs[0]
        out = Path(args.out) if args.out else default_out_dir(spec, args.fmi)
        print(f"robot3 envelope: {spec.directions} directions of {spec.shove_duration:g} s shoves -> {out}",
              flush=True)
        return _run_and_report(run_envelope, spec, out, fmus, args, format_table)[0]
    return _mu_sweep(specs, mus, fmus, args)


def _probe_error(spec: Any, fmus: Any) -> bool:
    """Check every override as a run checks it, once per direction (at its physical limit), before the first
    run; True (and the reason printed) if one is refused."""
    from cosim.envelope.study import study_limits
    from cosim.sweep.adapter import SweepParameterError, check_cases
    from cosim.sweep.spec import Case, case_id

    try:
        probes = [spec.params(angle, lim.limit) for angle, lim in zip(spec.angles(), study_limits(spec))]
        check_cases([Case(case_id(spec.scenario, p), spec.scenario, p, k, 0) for k, p in enumerate(probes)], fmus)
    except SweepParameterError as exc:
        print(f"robot3 envelope: {exc}", file=sys.stderr)
        return True
    return False


def _mu_sweep(specs: list, mus: list[float], fmus: Any, args: argparse.Namespace) -> int:
    """``--mu``: the envelope study at each coefficient (cosim.envelope.mu_sweep), then the comparison."""
    from cosim.envelope.mu_sweep import mu_dir, write_mu_sweep
    from cosim.envelope.study import default_out_dir, format_table, run_envelope

    first = default_out_dir(specs[0], args.fmi)  # one folder per sweep: the first coefficient's study, + "-mu"
    out = Path(args.out) if args.out else first.with_name(first.name + "-mu")
    tables = {}
    for mu, spec in zip(mus, specs):
        sub = mu_dir(out, mu)
        print(f"robot3 envelope: mu = {mu:g}: {spec.directions} directions of {spec.shove_duration:g} s shoves "
              f"-> {sub}", flush=True)
        code, res = _run_and_report(run_envelope, spec, sub, fmus, args, format_table)
        if code != 0:
            return code
        tables[mu] = res.rows()
    for f in write_mu_sweep(tables, out):
        print(f"wrote {f}")
    return 0


def cmd_walk_envelope(args: argparse.Namespace) -> int:
    """``robot3 envelope walk``: the top forward speed per gait (cosim.envelope.walk)."""
    if args.mu:
        print("robot3 envelope: --mu sweeps the shove envelope; for walking give --set plant.mu=VALUE",
              file=sys.stderr)
        return 2
    from cosim.envelope.walk import (GAIT_SCENARIOS, WalkEnvelopeError, WalkEnvelopeSpec, default_out_dir,
                                     format_table, run_walk_envelope)
    from cosim.sweep.adapter import SweepParameterError, check_cases, default_fmus
    from cosim.sweep.spec import Case, SweepSpecError, case_id, parse_set

    try:
        sets = dict(parse_set(s) for s in args.set)
        sets.update({f"scenario.criteria.{k}": v for k, v in (parse_set(s) for s in args.criterion)})
        max_runs = 7 if args.max_runs is None else args.max_runs
        spec = WalkEnvelopeSpec(gaits=tuple(args.gait or GAIT_SCENARIOS), max_speed=args.max_speed,
                                resolution=args.speed_resolution, max_runs=max_runs, walk_time=args.walk_time,
                                sets=sets)
    except (WalkEnvelopeError, SweepSpecError, TypeError) as exc:
        print(f"robot3 envelope: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else default_out_dir(spec, args.fmi)
    fmus = default_fmus(int(args.fmi), build=not args.no_build)
    try:  # every override as a run checks it, once per gait at the top speed, before the first run
        probes = [(GAIT_SCENARIOS[g], spec.params(g, spec.max_speed)) for g in spec.gaits]
        check_cases([Case(case_id(sc, p), sc, p, k, 0) for k, (sc, p) in enumerate(probes)], fmus)
    except SweepParameterError as exc:
        print(f"robot3 envelope: {exc}", file=sys.stderr)
        return 2
    print(f"robot3 envelope: top walking speed of {', '.join(spec.gaits)} ({spec.walk_time:g} s walks) -> {out}",
          flush=True)
    return _run_and_report(run_walk_envelope, spec, out, fmus, args, format_table)[0]


def _run_and_report(run: Callable[..., Any], spec: Any, out: Path, fmus: Any, args: argparse.Namespace,
                    format_table: Callable[[Any], str]) -> tuple[int, Any]:
    """Run a study (``run_envelope`` or ``run_walk_envelope``) with the command line's execution options and
    print its report, table and files: (0, the result), or (130, None) when interrupted (the finished runs stay
    journaled)."""
    try:
        res = run(spec, out, fmus=fmus, serial=args.serial, scheduler=args.scheduler, n_workers=args.workers,
                  timeout_s=args.timeout, mcap=args.mcap, retry_errors=args.retry_errors,
                  progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"robot3 envelope: interrupted; finished runs are in {out}; run the same command again to continue",
              file=sys.stderr)
        return 130, None
    print(res.report.summary())
    print(format_table(res.rows()))
    for f in res.files:
        print(f"wrote {f}")
    return 0, res
