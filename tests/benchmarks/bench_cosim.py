"""Benchmark of the co-simulation: the full `shove` scenario (paper Figs. 4/5), printed figures.

    python tests/benchmarks/bench_cosim.py [--scenario shove] [--fmi 3] [--duration S] [--set NAME=VALUE ...]

Prints the real-time factor and the wall time split into plant (Exudyn solver and its sensors), controller
FMU, actuator FMU, master (buffer copies, NaN checks) and logging (MCAP), the overhead (all but the plant)
relative to the plant, the scenario's metrics, and the targets: overhead <= 15 % of plant time, RTF >= 1
at h = 1 ms. Not collected by pytest; no timing assertions.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from cosim.run import format_summary, run_scenario  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="shove")
    ap.add_argument("--fmi", default="3", choices=("2", "3"))
    ap.add_argument("--duration", type=float)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--out")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_cosim_"))
    res = run_scenario(a.scenario, fmi=a.fmi, out_dir=out, duration=a.duration, sets=a.set, plots=True)
    s = res.summary
    t = s["timing"]
    steps = max(t["steps"], 1)
    overhead = t["controller"] + t["actuators"] + t["master"] + t["logging"]
    print(format_summary(s))
    print()
    print(f"benchmark: scenario {a.scenario}, FMI {a.fmi}, h = {s['h'] * 1e3:.3g} ms, {steps} steps, "
          f"{s['sim_time']:.3f} s simulated")
    print(f"  wall time of the solver run      {t['total']:8.3f} s   real-time factor {s['real_time_factor']:.3f}")
    for k in ("plant", "controller", "actuators", "master", "logging"):
        print(f"  {k:<12} {t[k]:8.3f} s  {t[k] / steps * 1e6:8.1f} us/step  {100 * t[k] / t['total']:5.1f} %")
    print(f"  overhead (all but the plant)     {overhead:8.3f} s = {100 * overhead / max(t['plant'], 1e-12):.1f} % of "
          f"plant time (target <= 15 %)")
    print(f"  overhead without the actuator FMU {overhead - t['actuators']:7.3f} s = "
          f"{100 * (overhead - t['actuators']) / max(t['plant'], 1e-12):.1f} % of plant time")
    print(f"  RTF target >= 1: {'met' if s['real_time_factor'] >= 1 else 'NOT met'}; "
          f"overhead target: {'met' if overhead <= 0.15 * t['plant'] else 'NOT met'}")
    pt = s.get("plant_timing", {})
    if pt.get("steps"):
        print(f"  plant solver sub-steps per macro step {pt['steps'] / steps:.2f} (1.00 = no step cut by the "
              f"plant's adaptive Newton fallback)")
    print(f"  MCAP {res.mcap} ({res.mcap.stat().st_size / 1e6:.1f} MB), end-to-end wall {s['wall_time']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
