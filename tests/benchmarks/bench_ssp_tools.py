"""Real-time factor of the whole robot in each tool beside `robot3 run` (prints figures; not collected by pytest).

For each scenario (stand, shove with the shove at 0.5 s) the SSP of `robot3 export-ssp` runs in the project's
own master over the SSD (Gauss-Seidel and Jacobi), ecos (FMI 3), libcosim and fmpy.ssp (FMI 2), each in its
own process; RTF = simulated time / wall-clock time of the stepping loop (initialisation excluded, as in
`robot3 run`'s figure, which is the master's run time with logging).

    python tests/benchmarks/bench_ssp_tools.py [--duration 2.0]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from cosim.run import run_scenario  # noqa: E402
from cosim.ssp import export_ssp  # noqa: E402
from cosim.ssp_run import Trajectory  # noqa: E402

SETS = {"stand": {}, "shove": {"scenario": {"settle": 0.5, "shove.duration": 0.25}}}
TOOLS = (("own", 3, "gauss-seidel"), ("own", 3, "jacobi"), ("ecos", 3, ""), ("libcosim", 2, ""), ("fmpy", 2, ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated time per run (s)")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="robot3-bench-ssp-"))
    print(f"{'scenario':<8} {'tool':<26} {'RTF':>7}")
    for scenario, sets in SETS.items():
        res = run_scenario(scenario, out_dir=work / f"native-{scenario}", duration=args.duration, plots=False,
                           sets=sets)
        print(f"{scenario:<8} {'robot3 run (FMI 3)':<26} {res.summary['real_time_factor']:>7.3g}", flush=True)
        for fmi in (3, 2):
            export_ssp(scenario, work / f"{scenario}-{fmi}.ssp", fmi=fmi, sets=sets, duration=args.duration)
        for tool, fmi, mode in TOOLS:
            out = work / f"{tool}-{scenario}-{mode}.npz"
            cmd = [sys.executable, "-m", "cosim.ssp_run", tool, str(work / f"{scenario}-{fmi}.ssp"), str(out)]
            p = subprocess.run(cmd + ([mode] if mode else []), cwd=ROOT, capture_output=True, text=True)
            label = f"{tool}{' ' + mode if mode else ''} (FMI {fmi})"
            if p.returncode != 0:
                print(f"{scenario:<8} {label:<26} failed: {p.stderr.strip().splitlines()[-1:]}")
                continue
            print(f"{scenario:<8} {label:<26} {Trajectory.load(out).real_time_factor:>7.3g}", flush=True)


if __name__ == "__main__":
    main()
