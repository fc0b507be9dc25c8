"""Benchmark of the co-simulation: the full `shove` scenario (paper Figs. 4/5), printed figures.

    python tests/benchmarks/bench_cosim.py [--scenario shove] [--fmi 3] [--duration S] [--set NAME=VALUE ...]
                                           [--reference GITREF] [--pwm]

Prints the real-time factor and the wall time split into plant (Exudyn solver, contact model and sensors),
controller FMU, actuator FMU, master (buffer copies, NaN checks) and logging (MCAP), the overhead (all but
the plant) relative to the plant, the scenario's metrics and outcome, and the targets: overhead <= 15 % of
plant time, RTF >= 1 at h = 1 ms.

``--reference GITREF`` (e.g. ``main``) also runs the same scenario, in the same process right after, against
the plant package ``plant_exudyn`` of that git revision (extracted into a temporary directory and imported
under another name), and prints both plants' time per step and their ratio: the machine is shared, so only
figures of one run compare.  ``--pwm`` runs the scenario a second time with the actuators' true PWM
(``actuators.drive_mode=1``) and prints its real-time factor against the averaged drive's.  Not collected
by pytest; no timing assertions.
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from cosim.run import format_summary, run_scenario  # noqa: E402


def print_timing(label: str, t: dict, sim_time: float) -> None:
    steps = max(t["steps"], 1)
    overhead = t["controller"] + t["actuators"] + t["master"] + t["logging"]
    print(f"{label}: {steps} steps, {sim_time:.3f} s simulated")
    print(f"  wall time of the solver run      {t['total']:8.3f} s   real-time factor {sim_time / t['total']:.3f}")
    for k in ("plant", "controller", "actuators", "master", "logging"):
        print(f"  {k:<12} {t[k]:8.3f} s  {t[k] / steps * 1e6:8.1f} us/step  {100 * t[k] / t['total']:5.1f} %")
    print(f"  overhead (all but the plant)     {overhead:8.3f} s = {100 * overhead / max(t['plant'], 1e-12):.1f} % of "
          f"plant time (target <= 15 %)")


def load_reference_plant(ref: str, tmp: Path):
    """The ``plant_exudyn`` package of git revision ``ref``, imported as ``plant_exudyn_ref``: every tracked file
    of it (its Python modules and, since the compiled kernels, the C sources they build from; without those
    the reference would silently run its numpy fallback)."""
    files = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "-r", "--name-only", f"{ref}:plant_exudyn"],
                           check=True, capture_output=True, text=True).stdout.split()
    pkg = tmp / "plant_exudyn_ref"
    pkg.mkdir()
    for name in files:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{ref}:plant_exudyn/{name}"], check=True,
                             capture_output=True).stdout
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_bytes(src)
    spec = importlib.util.spec_from_file_location("plant_exudyn_ref", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["plant_exudyn_ref"] = mod
    spec.loader.exec_module(mod)
    return mod


def run_with_plant(module, scenario: str, fmi: str, duration: float | None, sets: list[str], out: Path) -> dict:
    """The scenario co-simulated as ``run_scenario`` does, against ``module.Robot3Plant`` (timing only)."""
    from controller.description import load_robot
    from cosim.coupling import InterfaceDampedPlant
    from cosim.master import CoSimulation, plant_config
    from cosim.mcap_log import RunLogger
    from cosim.run import ensure_fmus, parse_sets
    from cosim.scenario import load_scenario
    from pneumatics_modelica_export.coupling import torque_velocity_slope

    sd = parse_sets(sets)
    sc = load_scenario(scenario, sd["scenario"])
    robot = load_robot()
    h = float(sd["master"].get("h", 1e-3))
    schedule = sc.schedule(robot, h, duration)
    params = {role: {**sc.part_overrides(role), **sd[role]} for role in ("controller", "actuators")}
    cfg = plant_config(module.PlantConfig(step_size=h), {**sc.part_overrides("plant"), **sd["plant"]})
    paths = ensure_fmus(fmi, build=False)
    with RunLogger(out / "reference.mcap", flush_period=0.5) as log:
        plant = module.Robot3Plant(robot, cfg)
        plant.reset(preload=True)
        plant = InterfaceDampedPlant(plant, torque_velocity_slope(robot=robot))
        sim = CoSimulation(robot, plant, paths["controller"], paths["actuators"], schedule, parameters=params,
                           logger=log)
        outcome = sim.run()
    return {"timing": outcome.timing.as_dict(), "sim_time": outcome.sim_time,
            "error": None if outcome.error is None else str(outcome.error)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="shove")
    ap.add_argument("--fmi", default="3", choices=("2", "3"))
    ap.add_argument("--duration", type=float)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--out")
    ap.add_argument("--reference", help="git revision whose plant_exudyn to time in the same run, e.g. main")
    ap.add_argument("--pwm", action="store_true", help="also run with the true PWM drive (actuators.drive_mode=1)")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_cosim_"))
    res = run_scenario(a.scenario, fmi=a.fmi, out_dir=out, duration=a.duration, sets=a.set, plots=True)
    s = res.summary
    t = s["timing"]
    print(format_summary(s))
    print()
    print(f"benchmark: scenario {a.scenario}, FMI {a.fmi}, h = {s['h'] * 1e3:.3g} ms")
    print_timing("this plant", t, s["sim_time"])
    pt = s.get("plant_timing", {})
    steps = max(t["steps"], 1)
    if pt.get("steps"):
        print(f"  plant solver steps per macro step {pt['steps'] / steps:.2f}, contact-set repeats per step "
              f"{pt.get('contact_iterations', 0) / steps:.3f}, contact model {pt.get('contact', 0) / steps * 1e6:.1f} "
              f"us/step, sensors {pt.get('sensors', 0) / steps * 1e6:.1f} us/step")
    if pt.get("solver"):  # Exudyn's own CPU time without the plant's Python user functions, same run
        print(f"  Exudyn's solver alone {pt['solver'] / steps * 1e6:8.1f} us/step: plant-to-solver ratio "
              f"{t['plant'] / pt['solver']:.2f} (goal <= 1.3)")
    lw = s.get("log_writer", {})
    where = {"process": "by a writer process", "in-process": "in the run's process"}.get(lw.get("where"), "?")
    where = f"the run log written {where}, its rows copied by {lw.get('rows') or '?'}"
    if lw.get("cpu_time") is not None:  # a writer process: the logging's CPU, spent on another core
        where += (f"; the writer process's CPU {lw['cpu_time'] / steps * 1e6:.1f} us/step = "
                  f"{100 * lw['cpu_time'] / max(t['plant'], 1e-12):.1f} % of plant time (on another core)")
    print(f"  logging target <= 3 % of plant time: {100 * t['logging'] / max(t['plant'], 1e-12):.1f} %; {where}")
    print(f"  RTF target >= 1: {'met' if s['real_time_factor'] >= 1 else 'NOT met'}")
    print(f"  MCAP {res.mcap} ({res.mcap.stat().st_size / 1e6:.1f} MB), end-to-end wall {s['wall_time']:.1f} s")
    if a.reference:
        with tempfile.TemporaryDirectory(prefix="plant_ref_") as tmp:
            mod = load_reference_plant(a.reference, Path(tmp))
            t0 = time.perf_counter()
            ref = run_with_plant(mod, a.scenario, a.fmi, a.duration, a.set, out)
            print()
            print_timing(f"reference plant ({a.reference}), wall {time.perf_counter() - t0:.1f} s", ref["timing"],
                         ref["sim_time"])
            if ref["error"]:
                print(f"  reference run stopped: {ref['error']}")
            rs = max(ref["timing"]["steps"], 1)
            ratio = (ref["timing"]["plant"] / rs) / max(t["plant"] / steps, 1e-12)
            print(f"  plant time per step: this {t['plant'] / steps * 1e6:.1f} us, reference "
                  f"{ref['timing']['plant'] / rs * 1e6:.1f} us: this plant is {ratio:.2f}x as fast")
    if a.pwm:
        pwm = run_scenario(a.scenario, fmi=a.fmi, out_dir=out / "pwm", duration=a.duration,
                           sets=a.set + ["actuators.drive_mode=1"], plots=False)
        ps = pwm.summary
        print()
        print_timing("true PWM drive (actuators.drive_mode=1)", ps["timing"], ps["sim_time"])
        print(f"  {'PASS' if ps['passed'] else 'FAIL'}" + (f", error: {ps['error']}" if ps["error"] else ""))
        for m in ps["metrics"]:
            if not m["passed"]:
                print(f"  FAIL {m['name']} = {m['value']:.4g} ({m['op']} {m['limit']:.4g} {m['unit']})")
        print(f"  real-time factor: PWM {ps['real_time_factor']:.3f}, averaged drive {s['real_time_factor']:.3f} "
              f"(ratio {ps['real_time_factor'] / max(s['real_time_factor'], 1e-12):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
