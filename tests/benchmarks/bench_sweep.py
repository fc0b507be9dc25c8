"""Benchmark: runs per minute of a 40-run sweep of shortened shoves, serial versus 2 local workers, and the
set-up each run costs.

Both sweeps run the same 40 cases (shove force swept over 40 values, duration shortened) in this one call,
each into its own fresh output folder: first serially in this process, then on the Dask LocalClusters of one
and of two single-threaded worker processes that ``run_sweep`` starts. Prints the serial rate, the workers'
rates with their start-up, the start-up split into the cluster's start and the workers' warm-up (imports, FMU
extraction, a short run of the first case: ``SweepReport.cluster_start_s``, ``warm_up_s``), and the
steady-state rate without it, with the ratio of 2 workers to the serial rate, and to one worker (the same
dispatch per run, without the parallelism; the goal: at least 1.8x on 2 workers).

Set-up per run: a third, serial sweep of a quarter of the cases at twice the simulated duration; a run's
wall time is set-up + duration x cost per simulated second, so set-up = 2 t(D) - t(2 D) from the two serial
sweeps' mean run times (goal: at most 0.1 s).  Runs on a worker reuse its plant and controller FMU instance
(cosim.sweep.reuse) unless ``--fresh``.

    python tests/benchmarks/bench_sweep.py [--runs 40] [--duration 0.04] [--workers 2] [--fmi 2] [--fresh]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cosim.sweep.adapter import REUSE_ENV, default_fmus  # noqa: E402
from cosim.sweep.execute import run_sweep  # noqa: E402
from cosim.sweep.spec import build_spec  # noqa: E402


def _line(mode: str, rep, wall: float) -> None:
    print(f"{mode:>10}: {rep.ran} runs in {wall:6.1f} s = {60.0 * rep.ran / wall:6.1f} runs/min "
          f"({rep.passed} passed, {rep.failed} failed, {rep.errors} errors; "
          f"mean run {sum(r.duration_s for r in rep.records) / max(1, rep.ran):.2f} s)", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=0.04, help="simulated seconds per run (one shove at 10 ms)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    ap.add_argument("--fresh", action="store_true", help="no reuse of plant and FMU instances between runs")
    a = ap.parse_args()
    if a.fresh:
        os.environ[REUSE_ENV] = "0"  # read by every run, also on the cluster's workers (they inherit it)

    def shoves(runs: int, duration: float):
        return build_spec(
            "shove",
            grids=[f"scenario.shove.force=20:60:{runs}"],
            sets=[f"scenario.duration={duration}", "scenario.settle=0.01", "scenario.shove.count=1",
                  "scenario.shove.duration=0.01", f"scenario.shove.period={duration - 0.01:.6g}",
                  f"scenario.criteria.return_time={min(0.02, duration - 0.01):.6g}"],
        )

    spec = shoves(a.runs, a.duration)
    fmus = default_fmus(a.fmi)
    print(f"{a.runs} shortened shoves ({a.duration} s simulated each), {spec.size()} cases; machine: "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}", flush=True)
    rates = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        t0 = time.perf_counter()
        rep = run_sweep(spec, Path(tmp) / "serial", fmus=fmus, serial=True, progress=False)
        wall = time.perf_counter() - t0
        rates["serial"] = 60.0 * rep.ran / wall
        _line("serial", rep, wall)
        mean_d = sum(r.duration_s for r in rep.records) / max(1, rep.ran)
        t0 = time.perf_counter()
        rep2 = run_sweep(shoves(max(2, a.runs // 4), 2 * a.duration), Path(tmp) / "serial-2d", fmus=fmus,
                         serial=True, progress=False)
        _line(f"serial {2 * a.duration:g} s", rep2, time.perf_counter() - t0)
        mean_2d = sum(r.duration_s for r in rep2.records) / max(1, rep2.ran)
        print(f"{'':>10}  set-up per run {2 * mean_d - mean_2d:.3f} s (2 x {mean_d:.3f} - {mean_2d:.3f} s; goal <= 0.1 s), "
              f"{(mean_2d - mean_d) / a.duration:.2f} s per simulated second; reuse "
              f"{'off' if a.fresh else 'on'}", flush=True)
        steady = {}
        for n in dict.fromkeys((1, a.workers)):  # one worker (the same dispatch, no parallelism), then N
            last = [0.0]  # when the last record arrived (the cluster's shutdown after it is not counted)
            t0 = time.perf_counter()
            rep = run_sweep(spec, Path(tmp) / f"parallel-{n}", fmus=fmus, n_workers=n, progress=False,
                            on_record=lambda _r: last.__setitem__(0, time.perf_counter()))
            wall = last[0] - t0
            par = f"{n} worker{'s' if n > 1 else ''}"
            rates[par] = 60.0 * rep.ran / wall
            _line(par, rep, wall)
            startup = rep.cluster_start_s + rep.warm_up_s
            steady[n] = 60.0 * rep.ran / (wall - startup)
            print(f"{'':>10}  start-up {startup:.1f} s (cluster start {rep.cluster_start_s:.1f} s, warm-up "
                  f"{rep.warm_up_s:.1f} s), then {steady[n]:.1f} runs/min", flush=True)
    print(f"ratio {par} / serial: {rates[par] / rates['serial']:.2f}x with the start-up, "
          f"{steady[a.workers] / rates['serial']:.2f}x without it (shove, {a.duration} s simulated per run, FMI {a.fmi}; "
          f"load average {os.getloadavg()[0]:.1f})")
    if a.workers > 1:
        print(f"ratio {par} / 1 worker (both without their start-up): {steady[a.workers] / steady[1]:.2f}x (goal >= 1.8x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
