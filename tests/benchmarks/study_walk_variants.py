"""The seven walking scenarios under variants of the settings: failed criteria, unloaded stance starts and falls
per variant (prints a table; not collected by pytest).

Each variant is a name and overrides for every run (``robot3 run <scenario> --set ...``); ``defaults`` (no
override) always runs first. The figures are those of docs/walking-results.md ("the actuators ruled out"):

    python tests/benchmarks/study_walk_variants.py \\
        --variant 'fast valves=actuators.sonic_conductance=1.2e-8,actuators.valve_delay_open=0.0005,actuators.valve_delay_close=0.0005,actuators.substep=5e-5,actuators.substep_averaged=5e-5' \\
        --variant 'stiff swing=controller.swing_Kp=1000,controller.swing_Kd=15' --workers 2

The frictionless-piston row of that table needs the pneumatics exported with other friction data (the cylinder
of controller/description/robot3.urdf, then ``python -m pneumatics_modelica_export.modelica_data`` and
``robot3 build``): piston friction is compiled into the exported model, not a run-time parameter.

Per scenario it prints the failed criteria; per variant the sums over the seven scenarios: failed criteria,
``unloaded_stance_starts`` (stance phases begun in the window with the foot below ``stance_force_min``) and
the runs whose body fell or tipped.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT)]

from cosim.run import ensure_fmus, run_scenario  # noqa: E402

SCENARIOS = ("walk", "walk_wave", "walk_ripple", "walk_turn", "walk_rough", "walk_slope", "walk_shove")


def parse_variant(text: str) -> tuple[str, tuple[str, ...]]:
    """``NAME=SET,SET,...`` -> (name, sets); each SET is a ``robot3 run --set`` override ``part.name=value``
    (a value holding a comma, such as a list, cannot be given this way)."""
    name, sep, rest = text.partition("=")
    if not sep or not name.strip() or not rest.strip():
        raise argparse.ArgumentTypeError(f"--variant {text!r}: expected NAME=part.name=value[,part.name=value...]")
    sets = tuple(s.strip() for s in rest.split(",") if s.strip())
    for s in sets:
        if "=" not in s or "." not in s.split("=", 1)[0]:
            raise argparse.ArgumentTypeError(f"--variant {name!r}: override {s!r} is not part.name=value")
    return name.strip(), sets


def run_one(job: tuple[str, str, tuple[str, ...], str]) -> tuple[str, str, dict]:
    """One scenario of one variant: (variant, scenario, the summary's figures)."""
    variant, scenario, sets, out = job
    res = run_scenario(scenario, fmi=3, out_dir=out, sets=sets, build=False, plots=False)
    s = res.summary
    metrics = {m["name"]: m for m in s["metrics"]}
    outcome = s.get("outcome") or {}
    unloaded = metrics.get("unloaded_stance_starts", {}).get("value")
    return variant, scenario, {
        "failed": [m["name"] for m in s["metrics"] if not m["passed"]],
        "unloaded": float(unloaded) if unloaded is not None else float("nan"),
        "fell": bool(outcome.get("fell") or outcome.get("tipped")),
        "error": s.get("error"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", type=parse_variant, action="append", default=[], metavar="NAME=SET,SET",
                    help="a variant: its name and the overrides of every run (repeatable)")
    ap.add_argument("--workers", type=int, default=2, help="runs in parallel (processes)")
    ap.add_argument("--out", default=None, help="folder for the runs' outputs (default: a temporary folder)")
    args = ap.parse_args()
    if args.workers < 1:
        ap.error(f"--workers {args.workers} must be >= 1")
    variants = [("defaults", ())] + args.variant
    names = [v[0] for v in variants]
    if len(set(names)) != len(names):
        ap.error(f"variant names must differ: {names}")
    ensure_fmus(3)
    out = Path(args.out or tempfile.mkdtemp(prefix="walk_variants_"))
    jobs = [(name, sc, sets, str(out / f"v{i}" / sc)) for i, (name, sets) in enumerate(variants) for sc in SCENARIOS]
    with ProcessPoolExecutor(args.workers) as ex:
        results = list(ex.map(run_one, jobs))
    print(f"seven walking scenarios, FMI 3, h = 1 ms; outputs in {out}")
    for name, sets in variants:
        print(f"\n{name}: {' '.join(sets) if sets else '(no override)'}")
        fails = unloaded = fell = 0
        for v, sc, r in results:
            if v != name:
                continue
            fails += len(r["failed"])
            unloaded += 0 if r["unloaded"] != r["unloaded"] else r["unloaded"]
            fell += r["fell"]
            extra = f"  ERROR {r['error']}" if r["error"] else ""
            print(f"  {sc:<12} {len(r['failed']):2d} failed  unloaded starts {r['unloaded']:4.0f}  "
                  f"{'FELL ' if r['fell'] else ''}{', '.join(r['failed'])}{extra}")
        print(f"  total: {fails} failed criteria, {unloaded:.0f} unloaded stance starts, {fell} runs fell or tipped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
