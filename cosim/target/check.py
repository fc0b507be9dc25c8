"""``robot3 target check``: the Cortex-M4F program in qemu against the host single-precision build.

Inputs: :func:`controller.sample_inputs.sequences` (every input kind, degraded modes included, default and
random parameters) and the controller inputs recorded in a co-simulation MCAP (``results/shove/run.mcap``, read
with :func:`cosim.mcap_read.read_run`; if absent, the shove scenario's first 2 s are recorded once at
``results/target_check/``). Everything runs in one
qemu process (:func:`cosim.target.qemu.run_batch`) with the instruction-counting plugin; the same inputs go
through ``controller/build/host_f32/libr3pc_f32.so`` (the same C, compiled for the host with gcc).

Agreement: every return code and status equal, every output within the float tolerances of
:data:`controller.numerics.FLOAT_OUTPUT_TOL` / ``FLOAT_TORQUE_TOL`` of the host float build or, where the
host float build is itself that far from the double build (``host/libr3pc.so``, bitwise CasADi), no further
from double than twice the host float build's distance (see :func:`_compare`; the other outputs are
reported); a status may also differ where the target's equals the double build's. With the
float tests' allowance for sequences that ramp to collinear stance feet (``FLOAT_LOOSE_FACTOR``: loosened
tolerances; a FRICTION_SLACK flip where the host's slack is at the threshold, or a different degraded mode
once the support plane is degenerate, ends the comparison of that sequence: the two states part there; at
most 1 % of the steps). Most
steps agree bit for bit: both builds are IEEE single precision with round-to-nearest, no FMA contraction
(``-std=c99`` implies ``-ffp-contract=off``), no flush-to-zero (FPSCR.FZ = 0 at reset) and no excess
precision (x86-64 SSE); what differs is libm (newlib's float sinf, cosf, expf, logf, atan2f, asinf against
glibc's), whose results can differ by an ulp and propagate.

Counts per call (a call that holds its outputs between samples or on invalid input does the same fixed work as
one that computes a new sample: everything is evaluated, then selected): instructions between the program's
marker calls less an empty
measurement (plugin, exact), the same from SysTick ticks (40 instructions per tick under ``-icount shift=0``;
must agree within two ticks), and the cycle bounds of :mod:`cosim.target.cycles`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from controller import interface as itf
from controller.numerics import FLOAT_LOOSE_FACTOR, FLOAT_OUTPUT_TOL, FLOAT_TILT_LIMIT, FLOAT_TORQUE_TOL
from controller.actuator import nominal_torque_ranges
from controller.step import FRICTION_TOL
from controller.target_build import FLASH_BUDGET, RAM_BUDGET
from controller.sample_inputs import Case, sequences
from cosim.target import cycles
from fmus.variables import split_name
from cosim.target.qemu import (CMD, INSNS_PER_TICK, MEASURED, PluginRun, Requests, TargetError, marker_address,
                               run_batch, target_elf)

LAY_OUT = itf.layout(itf.OUTPUTS)
LAY_IN = itf.layout(itf.INPUTS)
DEFAULT_MCAP = Path("results") / "shove" / "run.mcap"
F_CPU = 168e6  # Hz: an STM32F4-class Cortex-M4F
LOOP_N = 1000  # iterations of the known loop in every check (counting calibration)


def params_from_overrides(overrides: Mapping[str, object]) -> np.ndarray:
    """The parameter vector: interface defaults with FMU-style overrides (``mu``, ``n_star[2]``, 1-based)."""
    p = itf.defaults(itf.PARAMS)
    lay = itf.layout(itf.PARAMS)
    for name, value in overrides.items():
        base, idx = split_name(name)
        if base not in lay:
            raise TargetError(f"controller parameter {name!r} of the recorded run is not in interface.PARAMS",
                              "target", "params")
        sl = lay[base]
        if idx is not None:
            i = idx - 1
            if not 0 <= i < sl.stop - sl.start:
                raise TargetError(f"controller parameter {name!r}: index out of 1..{sl.stop - sl.start}",
                                  "target", "params")
            p[sl.start + i] = float(value)
        else:
            p[sl] = np.asarray(value, dtype=float)
    return p


def mcap_case(path: Path, max_steps: int | None = None, connections: tuple | None = None) -> Case:
    """The controller inputs of a co-simulation run, per macro step, with the run's controller parameters:
    every input the connection table feeds the controller, read where the run log records it
    (:func:`cosim.connections.recorded`: q, qd on /plant; the commands and the IMU on /controller), and
    ``dt`` = the macro step (the master's, not a connection)."""
    from cosim.connections import CONNECTIONS, recorded
    from cosim.mcap_read import read_run

    table = CONNECTIONS if connections is None else connections
    run = read_run(path)
    pars = run.meta("parameters")
    h = float(pars["master"]["h"])
    feeds = [c for c in table if c.target == "controller"]
    fed = {c.input for c in feeds} | {"dt"}
    unfed = [s.name for s in itf.INPUTS if s.name not in fed]
    if unfed:
        raise TargetError(f"controller inputs {unfed} are fed by no connection of cosim/connections.py", "target",
                          "mcap")
    topics: dict[str, dict[str, np.ndarray]] = {}
    cols = {}
    for c in feeds:
        r = recorded(c.source, c.output, table)
        sig = topics.setdefault(r.topic, run.signal(r.topic))
        if r.field not in sig:
            raise TargetError(f"{path}: {r.topic} has no field {r.field!r} ({c}); the log predates it: record it "
                              "again with `robot3 run`", "target", "mcap")
        cols[c.input] = sig[r.field]
    n = min(len(v) for v in cols.values())
    if max_steps is not None:
        n = min(n, max_steps)
    u = np.zeros((n, itf.total_size(itf.INPUTS)))
    for name, values in cols.items():
        u[:, LAY_IN[name]] = values[:n]
    u[:, LAY_IN["dt"]] = h
    return Case(f"mcap:{path.parent.name}", params_from_overrides(pars.get("controller", {})), u)


#: where the check records its own shove run when the default log (a full `robot3 run shove`) is absent
OWN_MCAP = Path("results") / "target_check" / "shove" / "run.mcap"


def ensure_mcap(path: Path, duration: float = 2.0) -> Path:
    """``path`` if it exists; for the default path (not yet written by ``robot3 run shove``) a shove
    co-simulation of ``duration`` s recorded once at :data:`OWN_MCAP` (the default results stay untouched)."""
    if path.exists():
        return path
    if path != DEFAULT_MCAP:
        raise TargetError(f"co-simulation log {path} does not exist (give a run.mcap of `robot3 run`, or --no-mcap)",
                          "target", "mcap")
    if OWN_MCAP.exists():
        return OWN_MCAP
    from cosim.run import run_scenario

    print(f"[target check] {path} is missing: recording the shove scenario's first {duration} s at {OWN_MCAP}",
          flush=True)
    res = run_scenario("shove", out_dir=OWN_MCAP.parent, duration=duration, plots=False, mcap_name=OWN_MCAP.name)
    if res.outcome.error is not None:
        raise TargetError(f"the shove co-simulation for the check failed: {res.outcome.error}", "target", "mcap")
    return res.mcap


@dataclass
class StepRecord:
    """Where a step came from."""

    case: int
    index: int


@dataclass
class CheckResult:
    """Outcome of :func:`run_check`."""

    n_steps: int
    n_compute: int  # calls counted (every call that returned >= 0)
    bit_identical: int
    max_diff: dict[str, float]
    worst_ratio: dict[str, float]  # largest difference / tolerance per compared output
    failures: list[str]
    instructions: np.ndarray  # per counted step (plugin)
    systick_instructions: np.ndarray
    cycles_min: np.ndarray
    cycles_max: np.ndarray
    estimates: list[cycles.CycleEstimate]
    where: list[StepRecord]
    cases: list[Case]
    loop: dict[str, float]
    stack_bytes: int
    sizes: dict
    qemu_wall: float
    extra: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failures

    def figures(self, f_hz: float = F_CPU) -> dict:
        """The measured figures as plain numbers (for JSON, the benchmark and the export's README)."""
        k_ins = int(np.argmax(self.instructions)) if self.n_compute else -1
        k_cyc = int(np.argmax(self.cycles_max)) if self.n_compute else -1
        fig = {"steps": self.n_steps, "counted_steps": self.n_compute, "bit_identical_steps": self.bit_identical,
               "agree": self.ok, "failures": self.failures[:20], "max_diff": self.max_diff,
               "worst_ratio_to_tolerance": self.worst_ratio, "loop": self.loop, "sizes": self.sizes,
               "stack_high_water": self.stack_bytes, **self.extra}
        if self.n_compute:
            fig.update({
                "instructions": {"median": float(np.median(self.instructions)), "max": float(self.instructions.max()),
                                 "max_input": self.describe(k_ins)},
                "cycles": {"median_min": float(np.median(self.cycles_min)), "median_max": float(np.median(self.cycles_max)),
                           "max_min": float(self.cycles_min.max()), "max_max": float(self.cycles_max.max()),
                           "max_input": self.describe(k_cyc)},
                "step_ms_at_168MHz": {"median": 1e3 * float(np.median(self.cycles_max)) / f_hz,
                                      "max": 1e3 * float(self.cycles_max.max()) / f_hz},
                "classes_of_max_step": self.estimates[k_cyc].by_class,
                "flash_fetch_bound_cycles_of_max_step": cycles.fetch_bound(self.estimates[k_cyc]),
            })
        return fig

    def to_json(self) -> str:
        return json.dumps(self.figures(), indent=1)

    def describe(self, k: int) -> str:
        """The input of counted step k: its case and step index (and the kind for generated inputs)."""
        w = self.where[k]
        return f"{self.cases[w.case].label} step {w.index}"


def _compare(y_t: np.ndarray, y_h: np.ndarray, y_d: np.ndarray, tau_tol: np.ndarray) -> tuple[dict[str, float],
                                                                                             dict[str, float]]:
    """Largest |target - host float| per output, and per compared output the largest effective error over
    its tolerance: per element min(|t - h|, max(0, |t - d| - 2 |h - d|)) with d the double build, i.e. the
    target either agrees with the host float build or is about as close to double as the host float build
    is (where a step is ill-conditioned at single precision, both float builds are off by more than the
    tolerance, in different directions)."""
    diff = {name: float(np.max(np.abs(y_t[sl] - y_h[sl]), initial=0.0)) for name, sl in LAY_OUT.items()}

    def eff(key: str) -> np.ndarray:
        t, h, d = (y[LAY_OUT[key]] for y in (y_t, y_h, y_d))
        return np.minimum(np.abs(t - h), np.maximum(0.0, np.abs(t - d) - 2 * np.abs(h - d)))

    ratio = {}
    for key, tol in FLOAT_OUTPUT_TOL.items():
        e = eff(key)
        if key == "c":
            e = e / np.maximum(1.0, np.abs(y_h[LAY_OUT["c"]]))
        ratio[key] = float(e.max() / tol)
    scale = np.maximum(tau_tol, FLOAT_TORQUE_TOL * np.abs(y_h[LAY_OUT["tau_cmd"]]))
    ratio["tau_cmd"] = float((eff("tau_cmd") / scale).max())
    return diff, ratio


def run_check(n: int = 2000, seed: int = 1, mcap: Path | None = DEFAULT_MCAP, mcap_steps: int | None = None,
              build_dir: Path | None = None) -> CheckResult:
    """Run the check (see the module docstring); ``mcap`` None: generated inputs only."""
    from controller import codegen
    from controller.clib import CLib
    from cosim.target import plugin

    bd = build_dir or codegen.build()
    elf = target_elf(bd)
    cases = sequences(n, seed) if n > 0 else []
    if mcap is not None:
        cases.append(mcap_case(ensure_mcap(Path(mcap)), mcap_steps))
    if not cases:
        raise TargetError("nothing to check: --n 0 and no MCAP", "target", "check")
    work = bd / "target" / "check"
    work.mkdir(parents=True, exist_ok=True)
    cmap, _ = cycles.class_map_for(elf, elf.with_suffix(".dis"), work)
    pr = PluginRun(plugin.build(), marker_address(elf), cmap)
    req = Requests().empty().loop(LOOP_N)
    for c in cases:
        req.init(c.p)
        for u in c.u:
            req.step(u)
    req.info()
    res = run_batch(elf, req, pr, workdir=work)
    diffs = res.measured()
    meas = [r for r in res.replies if r.cmd in MEASURED]
    overhead = diffs[0].copy()  # the EMPTY measurement: the marker calls themselves
    lib = CLib(bd / "host_f32" / "libr3pc_f32.so")
    lib_d = CLib(bd / "host" / "libr3pc.so")  # the double build: bitwise CasADi, the accuracy reference
    tau_tol = FLOAT_TORQUE_TOL * nominal_torque_ranges()
    failures: list[str] = []
    max_diff = {name: 0.0 for name in LAY_OUT}
    worst = {k: 0.0 for k in (*FLOAT_OUTPUT_TOL, "tau_cmd")}
    it = iter(r for r in res.replies if r.cmd in (CMD["init"], CMD["step"]))
    k_meas = 2  # after EMPTY and LOOP
    n_steps = n_bit = n_flips = n_tilted = 0
    degenerate = int(itf.Status.COLLINEAR_FEET | itf.Status.POSE_ESTIMATE_DEGRADED)
    ins, sys_ins, cmin, cmax, ests, where = [], [], [], [], [], []
    for ci, c in enumerate(cases):
        mem, mem_d = lib.new_memory(), lib_d.new_memory()
        rc_h = lib.init(mem, c.p)
        lib_d.init(mem_d, c.p)
        r = next(it)
        if r.rc != rc_h:
            failures.append(f"{c.label}: r3pc_init returned {r.rc} on the target, {rc_h} on the host")
        loose = FLOAT_LOOSE_FACTOR if c.held == "collinear" else 1.0
        diverged = False
        for k, u in enumerate(c.u):
            r = next(it)
            d = diffs[k_meas] - overhead
            k_meas += 1
            n_steps += 1
            rc_h, y_h = lib.step_flat(mem, u)
            rc_d, y_d = lib_d.step_flat(mem_d, u)
            if r.rc >= 0:  # every call does the step's full, fixed work (held outputs are selected after it)
                e = cycles.estimate(d)
                ins.append(e.instructions)
                sys_ins.append(r.ticks * INSNS_PER_TICK)
                cmin.append(e.cycles_min)
                cmax.append(e.cycles_max)
                ests.append(e)
                where.append(StepRecord(ci, k))
            if diverged:
                continue
            flip = r.rc ^ rc_h
            tilted = max(np.abs(y_h[LAY_OUT["pose_est"]][3:5]).max(), np.abs(r.y[LAY_OUT["pose_est"]][3:5]).max()
                         ) > FLOAT_TILT_LIMIT
            if flip and r.rc >= 0 and rc_h >= 0 and (r.rc == rc_d or (loose > 1 and (
                    (r.rc | rc_h) & degenerate or tilted or (flip == int(itf.Status.FRICTION_SLACK) and abs(
                        y_h[LAY_OUT["friction_slack"]][0] - FRICTION_TOL) <= loose * FLOAT_OUTPUT_TOL["c"])))):
                # the target agrees with the double build, or (collinear ramps) a degenerate or steep support
                # plane or a friction-slack threshold: the float builds take different branches of the same
                # defined modes and their states part from here on
                n_flips += 1
                diverged = True
                continue
            if flip:
                failures.append(f"{c.label} step {k}: status {r.rc:#x} on the target, {rc_h:#x} on the host")
                continue
            if r.rc < 0:
                continue
            if tilted:  # the plane fit is ill-conditioned: status only (as in the float tests)
                n_tilted += 1
                continue
            y_t = r.y
            if np.array_equal(y_t, y_h) or (np.isnan(y_t).any() and np.array_equal(y_t, y_h, equal_nan=True)):
                n_bit += 1
            dd, ratio = _compare(y_t, y_h, y_d, tau_tol)
            for key, v in dd.items():
                max_diff[key] = max(max_diff[key], v)
            for key, v in ratio.items():
                worst[key] = max(worst[key], v / loose)
                if not v <= loose:
                    failures.append(f"{c.label} step {k}: {key} differs by {v:.2f}x its float tolerance"
                                    + (f" (allowed {loose:g}x)" if loose > 1 else ""))
    if n_flips > n_steps // 100:
        failures.append(f"{n_flips} threshold or degraded-mode flips in {n_steps} steps (more than 1 %)")
    if n_tilted > n_steps // 50:
        failures.append(f"{n_tilted} of {n_steps} steps beyond {FLOAT_TILT_LIMIT} rad of estimated tilt (more than 2 %)")
    info = [r for r in res.replies if r.cmd == CMD["info"]][-1]
    loop_d = diffs[1] - overhead
    loop = {"n": LOOP_N, "instructions": float(loop_d[0]), "systick_instructions": meas[1].ticks * INSNS_PER_TICK,
            "empty_systick_instructions": meas[0].ticks * INSNS_PER_TICK}
    sizes = json.loads((bd / "target" / "size.json").read_text())
    ins_a = np.array(ins, dtype=float)
    sys_a = np.array(sys_ins) - meas[0].ticks * INSNS_PER_TICK
    if ins_a.size and np.max(np.abs(sys_a - ins_a)) > 2 * INSNS_PER_TICK:
        k = int(np.argmax(np.abs(sys_a - ins_a)))
        failures.append(f"SysTick ({sys_a[k]:.0f}) and plugin ({ins_a[k]:.0f}) instruction counts of counted step "
                        f"{k} differ by more than two ticks")
    return CheckResult(n_steps, len(ins), n_bit, max_diff, worst, failures, ins_a, sys_a, np.array(cmin),
                       np.array(cmax), ests, where, cases, loop, int(info.values[0]), sizes, res.wall,
                       {"flips": n_flips, "tilted": n_tilted, "memory_bytes": res.hello.values[3]})


def report(r: CheckResult, f_hz: float = F_CPU) -> str:
    """Human-readable summary of a check."""
    lines = [f"target check: {r.n_steps} steps ({r.n_compute} counted) in {len(r.cases)} sequences, "
             f"qemu {r.qemu_wall:.1f} s"]
    lines.append(f"  bit-identical outputs in {r.bit_identical} of {r.n_steps} steps; largest differences: "
                 + ", ".join(f"{k} {v:.3g}" for k, v in r.max_diff.items() if v > 0) if any(r.max_diff.values())
                 else f"  bit-identical outputs in all {r.n_steps} steps")
    lines.append("  largest difference / float tolerance (/ the allowance on collinear ramps): "
                 + ", ".join(f"{k} {v:.3g}" for k, v in r.worst_ratio.items())
                 + f"; {r.extra.get('flips', 0)} threshold or degraded-mode flips, {r.extra.get('tilted', 0)} steps beyond "
                 f"{FLOAT_TILT_LIMIT} rad of tilt (status only)")
    if r.n_compute:
        kmax = int(np.argmax(r.instructions))
        kcyc = int(np.argmax(r.cycles_max))
        lines.append(f"  instructions per step (plugin, exact): median {np.median(r.instructions):.0f}, "
                     f"max {r.instructions.max():.0f} ({r.describe(kmax)}); SysTick x {INSNS_PER_TICK:.0f} agrees within "
                     f"{np.max(np.abs(r.systick_instructions - r.instructions)):.0f}")
        lines.append(f"  cycle model: median {np.median(r.cycles_min):.0f} .. {np.median(r.cycles_max):.0f}, max "
                     f"{r.cycles_min.max():.0f} .. {r.cycles_max.max():.0f} ({r.describe(kcyc)}); at {f_hz / 1e6:.0f} MHz "
                     f"worst case {1e3 * r.cycles_max.max() / f_hz:.3f} ms (upper bound), median "
                     f"{1e3 * np.median(r.cycles_max) / f_hz:.3f} ms")
        fb = cycles.fetch_bound(r.estimates[kcyc])
        lines.append(f"  flash fetch at 5 wait states without cache hits for that step: {fb:.0f} cycles "
                     f"({1e3 * fb / f_hz:.3f} ms)")
    lines.append(f"  known loop ({r.loop['n']} x 4 instructions): plugin {r.loop['instructions']:.0f}, SysTick "
                 f"{r.loop['systick_instructions'] - r.loop['empty_systick_instructions']:.0f}")
    s = r.sizes
    lines.append(f"  program: flash {s['flash']} B, RAM {s['ram_static']} B static + stack high-water {r.stack_bytes} B "
                 f"= {s['ram_static'] + r.stack_bytes} B (budget {FLASH_BUDGET} B / {RAM_BUDGET} B)")
    lines.append("  AGREE" if r.ok else f"  DISAGREE: {len(r.failures)} problems, first: " + "; ".join(r.failures[:5]))
    return "\n".join(lines)


def cost_text(n: int = 400, seed: int = 1) -> str:
    """The Cortex-M4F cost of one step for the export's README, measured now by a short check (no MCAP)."""
    r = run_check(n=n, seed=seed, mcap=None)
    f = r.figures()
    s = r.sizes
    return (f"Measured on the emulated Cortex-M4F (qemu-system-arm, machine mps2-an386; `robot3 target check`, {r.n_compute} "
            f"steps of every input kind) for exactly this code and these flags:\n\n"
            f"- instructions per call of the step (every call does the same fixed work, also one that holds its "
            f"outputs between samples: call it at the sample period): median {f['instructions']['median']:.0f}, max "
            f"{f['instructions']['max']:.0f} (`r3pc_step_real`; the double API `r3pc_step` adds the conversions);\n"
            f"- cycles from a per-class Cortex-M4 timing model (zero-wait-state memory): median "
            f"{f['cycles']['median_min']:.0f} .. {f['cycles']['median_max']:.0f}, max {f['cycles']['max_min']:.0f} .. "
            f"{f['cycles']['max_max']:.0f}, i.e. at most {f['step_ms_at_168MHz']['max']:.3f} ms at 168 MHz "
            f"(flash wait states not included: fetching that step's code from flash at 5 wait states without cache "
            f"hits alone takes {f['flash_fetch_bound_cycles_of_max_step']:.0f} cycles);\n"
            f"- the test program (this library, newlib's libm, startup and semihosting I/O, one static "
            f"`r3pc_memory` of {r.extra.get('memory_bytes', 0)} B): flash {s['flash']} B, RAM {s['ram_static']} B "
            f"static + {r.stack_bytes} B stack (the measured high-water mark over all steps);\n"
            f"- every call runs the same QP iteration counts (no early exit): the worst case is the typical case.\n")
