"""Benchmark of the Exudyn plant alone (prints figures; not collected by pytest).

RTF is wall-clock based, RTFcpu uses this process's CPU time (less sensitive to other jobs on a shared
machine); ms/step and the split are wall-clock (the plant's own perf_counter timers).  Cases at h = 1 ms and
2 ms: standing, standing with the 13.6 kg payload (cables and their linearisation), a 0.1 s lateral 40 N
shove, a 0.25 s 150 N shove (the robot slides) and a 5 cm drop.  The exchange is a feed-forward statics
torque plus a joint PD (the same test-only law as tests/test_plant_statics.py).

Columns: ms/step (wall time of the run per step), plant (the same without the caller's exchange function:
what the plant costs), alone (Exudyn's solver alone in the same run: its own CPU-time statistics, total
minus the time in the plant's Python user functions), ratio = plant / alone (the goal: at most
1.3), contact (the contact model's linearisations and active-set checks), sens+apply (sensors and writing
the inputs), caller (the caller's exchange function).  A reference plant without the solver timer shows
"-" for alone and ratio.

    python tests/benchmarks/bench_plant.py [--t-end 1.0] [--repeat 3] [--reference GITREF] [--cases ...]

``--reference`` (e.g. ``main``) also times the plant package of that git revision, interleaved with this one,
and prints the ratio of their plant times per step.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[2]),
                str(Path(__file__).resolve().parent)]
from _plant_support import holding_torques, robot, static_distribution  # noqa: E402

import plant_exudyn  # noqa: E402

CASES = ("standing", "payload", "payload-lin", "shove40", "shove150", "drop5cm")


def scenario(mod, rb, name: str, h: float, t_end: float) -> dict:
    payload = rb.published["payload_mass"] if name.startswith("payload") else 0.0
    kw = {"step_size": h, "payload_mass": payload, "payload_model": "linear" if name == "payload-lin" else "cables"}
    if name == "drop5cm":
        kw["drop_height"] = 0.05
    plant = mod.Robot3Plant(rb, mod.PlantConfig(**kw))
    plant.reset(preload=True)
    s0 = plant.sensors()
    z0 = s0.body_pos[2] - (0.05 if name == "drop5cm" else 0.0)
    extra = [(np.array([0.0, 0.0, -payload * rb.gravity]), s0.payload_pos)] if payload else []
    f, pts = static_distribution(rb, s0.q, np.array([*s0.body_pos[:2], z0]), rb.gravity, extra)
    tau = holding_torques(rb, s0.q, f, pts - np.array([*s0.body_pos[:2], z0]))
    push = {"shove40": (40.0, 0.1), "shove150": (150.0, 0.25)}.get(name)

    def exchange(t, s):
        plant.set_torques(tau + 20.0 * (s0.q - s.q) - 0.05 * s.qd)
        if push:
            plant.set_shove([0.0, push[0], 0.0] if 0.2 <= t < 0.2 + push[1] else [0.0, 0.0, 0.0])

    t0, c0 = time.perf_counter(), time.process_time()
    plant.run(t_end, exchange)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tm = plant.timing
    n = round(t_end / h)
    plant_s = wall - tm["exchange"]
    alone = tm.get("solver", float("nan"))
    s1 = plant.sensors()
    return {"rtf": t_end / wall, "rtf_cpu": t_end / cpu, "ms_step": wall / n * 1e3,
            "plant_ms": plant_s / n * 1e3, "alone_ms": alone / n * 1e3, "ratio": plant_s / alone if alone else float("nan"),
            "contact_ms": tm.get("contact", 0.0) / n * 1e3, "io_ms": (tm["sensors"] + tm["apply"]) / n * 1e3,
            "caller_ms": tm["exchange"] / n * 1e3, "substeps": tm["steps"] / n,
            "repeats": tm.get("contact_iterations", float("nan")) / n,
            "moved_mm": np.linalg.norm(s1.body_pos[:2] - s0.body_pos[:2]) * 1e3}


def _row(name: str, h: float, r: dict) -> str:
    alone = "      -     -" if r["alone_ms"] != r["alone_ms"] else f"{r['alone_ms']:7.3f} {r['ratio']:5.2f}"
    return (f"{name:11s} {h * 1e3:5.1f} {r['rtf']:6.2f} {r['rtf_cpu']:6.2f} {r['ms_step']:8.3f} "
            f"{r['plant_ms']:7.3f} {alone} {r['contact_ms']:7.3f} {r['io_ms']:10.3f} {r['caller_ms']:6.3f} "
            f"{r['substeps']:7.2f} {r['repeats']:7.3f} {r['moved_mm']:9.3f}")


def _median(runs: list[dict]) -> dict:
    """The run of median plant time per step (a whole run, so its columns belong together)."""
    return sorted(runs, key=lambda r: r["plant_ms"])[len(runs) // 2]


def table(plants: list[tuple[str, object]], rb, cases, t_end: float, repeat: int) -> None:
    """Every case with every plant, the plants interleaved ``repeat`` times (the machine is shared: only
    figures measured side by side compare); the run of median plant time is printed."""
    print(f"{'case':11s} {'h/ms':>5s} {'RTF':>6s} {'RTFcpu':>6s} {'ms/step':>8s} {'plant':>7s} {'alone':>7s} "
          f"{'ratio':>5s} {'contact':>7s} {'sens+apply':>10s} {'caller':>6s} {'steps/h':>7s} {'repeats':>7s} "
          f"{'moved/mm':>9s}")
    for name in cases:
        for h in (1e-3, 2e-3):
            runs: dict[str, list[dict]] = {label: [] for label, _ in plants}
            stopped: dict[str, str] = {}
            for _ in range(repeat):
                for label, mod in plants:
                    if label in stopped:
                        continue
                    try:
                        runs[label].append(scenario(mod, rb, name, h, t_end))
                    except Exception as exc:  # a plant that gives up: report, go on
                        stopped[label] = f"stopped: {type(exc).__name__}: {str(exc)[:90]}"
            for label, _ in plants:
                tag = f"{name}" if len(plants) == 1 else f"{name}/{label}"
                print(f"{tag:11s} {h * 1e3:5.1f}  {stopped[label]}" if label in stopped else _row(tag, h, _median(runs[label])))
            if len(plants) == 2 and all(runs[label] for label, _ in plants):
                (a, _), (b, _) = plants
                print(f"{'':11s} {'':5s} plant time per step {b} / {a}: "
                      f"{_median(runs[b])['plant_ms'] / _median(runs[a])['plant_ms']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated seconds per case")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case and plant (the median is printed)")
    ap.add_argument("--reference", help="git revision whose plant_exudyn to time as well, e.g. main")
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    args = ap.parse_args()
    rb = robot()
    plants: list[tuple[str, object]] = [("this", plant_exudyn)]
    with tempfile.TemporaryDirectory(prefix="plant_ref_") as tmp:
        if args.reference:
            from bench_cosim import load_reference_plant

            plants.append((args.reference, load_reference_plant(args.reference, Path(tmp))))
        print("plants: " + ", ".join(f"{label} ({getattr(mod, '__file__', '')})" for label, mod in plants))
        table(plants, rb, args.cases, args.t_end, args.repeat)


if __name__ == "__main__":
    main()
