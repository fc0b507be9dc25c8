"""Run an exported SSP (``robot3 export-ssp``) in the project's own master, in ecos and in fmpy.ssp, and record
the body trajectory (the plant's ``body_pose`` and ``q`` at every communication point).

* :func:`run_own`: the project's fixed-step master reading the SSD (components, connections, SSV parameter
  sets); ``mode="gauss-seidel"`` steps the components in the table's order (controller, actuators, plant,
  disturbance), each reading its partners' newest outputs: the semantics of ``robot3 run``, so with the
  plant FMU's one solver run the trajectory is that of ``robot3 run``; ``mode="jacobi"`` hands every output
  over after all components stepped (ecos' and fmpy.ssp's semantics).
* :func:`run_ecos`: ecos (PyPI ecospy, through :mod:`cosim.ecos_runtime`) loads the SSP itself with its
  ``scenario`` parameter set and the OSP step annotation; Jacobi.
* :func:`run_fmpy`: ``fmpy.ssp.simulate_ssp`` (FMI 2 only): Jacobi, every connector starts at 0 (the
  controller's first step sees q = 0 and the plant's first step tau = 0), parameters handed over as a
  prefixed parameter set (fmpy does not apply the SSD's bindings).

Each runner loads the plant, a Python FMU (one per process, pythonfmu): run each in its own process
(``python -m cosim.ssp_run TOOL SSP OUT.npz [MODE]`` writes ``t``, ``pose``, ``q``, ``wall``).
"""
from __future__ import annotations

import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

from controller.interface import N_JOINTS
from cosim.fmu import Fmu
from cosim.connections import COMPONENT_FMUS
from cosim.ssp import NS, PARAMETER_SET
from fmus.variables import element_names

RECORD = element_names("body_pose", 6) + element_names("q", N_JOINTS)
#: "jacobi-zero": Jacobi with every connector at 0 before the first transfer (fmpy.ssp's semantics)
MODES = ("gauss-seidel", "jacobi", "jacobi-zero")


@dataclass
class Trajectory:
    """The plant's body pose (n + 1, 6: x y z roll pitch yaw) and joint angles (n + 1, 24) at t_k = k h, and the
    wall-clock time of the stepping loop (s)."""

    t: np.ndarray
    pose: np.ndarray
    q: np.ndarray
    wall: float

    @property
    def real_time_factor(self) -> float:
        return float(self.t[-1] / self.wall) if self.wall > 0 else 0.0

    def save(self, path: str | Path) -> None:
        np.savez(path, t=self.t, pose=self.pose, q=self.q, wall=self.wall)

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        d = np.load(path)
        return cls(d["t"], d["pose"], d["q"], float(d["wall"]))


@dataclass
class SsdSystem:
    """The parts of an SSD the runners need."""

    components: dict[str, str]  # name -> source (path in the archive)
    parameters: dict[str, dict[str, float]]  # name -> variable -> value (its bound SSV)
    connections: list[tuple[str, str, str, str]]
    h: float
    stop_time: float


def read_system(ssp: str | Path) -> SsdSystem:
    """Components, parameter sets, connections, step and stop time of an exported SSP."""
    with zipfile.ZipFile(ssp) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
        comps, params = {}, {}
        for c in root.iterfind(".//ssd:Component", NS):
            name = c.get("name")
            comps[name] = c.get("source")
            params[name] = {}
            for b in c.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                ssv = etree.fromstring(z.read(b.get("source")))
                for p in ssv.iterfind(".//ssv:Parameter", NS):
                    v = p[0]
                    params[name][p.get("name")] = float(v.get("value"))
        conns = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                 for c in root.iterfind(".//ssd:Connection", NS)]
        algo = root.find(".//osp:FixedStepAlgorithm", NS)
        exp = root.find("ssd:DefaultExperiment", NS)
    return SsdSystem(comps, params, conns, float(algo.get("baseStepSize")), float(exp.get("stopTime")))


def run_own(ssp: str | Path, mode: str = "gauss-seidel", n_steps: int | None = None) -> Trajectory:
    """The project's fixed-step master over the SSD (module docstring)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    sysd = read_system(ssp)
    h = sysd.h
    n = int(round(sysd.stop_time / h)) if n_steps is None else n_steps
    tmp = tempfile.mkdtemp(prefix="robot3-ssp-")
    with zipfile.ZipFile(ssp) as z:
        z.extractall(tmp)
    order = [c for c in COMPONENT_FMUS if c in sysd.components]  # the table's Gauss-Seidel order
    fmus = {c: Fmu(c, Path(tmp) / sysd.components[c]) for c in order}
    inputs: dict[str, list[tuple[str, str, str]]] = {c: [] for c in order}
    for a, ac, b, bc in sysd.connections:
        inputs[b].append((bc, a, ac))
    outs = {c: sorted({ac for a, ac, _, _ in sysd.connections if a == c}) for c in order}
    outs["plant"] = list(dict.fromkeys(outs["plant"] + RECORD))
    in_ports = {c: fmus[c].port([x[0] for x in inputs[c]], "input", f"inputs of {c}") for c in order if inputs[c]}
    out_ports = {c: fmus[c].port(outs[c], "output", f"outputs of {c}") for c in order if outs[c]}
    index = {c: {nm: i for i, nm in enumerate(outs[c])} for c in order}
    src = {c: [(a, index[a][ac]) for _, a, ac in inputs[c]] for c in in_ports}
    rec = [index["plant"][nm] for nm in RECORD]
    rows = []
    try:
        for c in order:
            f = fmus[c]
            f.instantiate()
            ports = []
            for causality in ("parameter", "input"):
                for integer in (False, True):
                    names = [nm for nm in sysd.parameters[c] if f.variables[nm].causality == causality
                             and (f.variables[nm].type in ("Integer", "Int32")) == integer]
                    if names:
                        p = f.port(names, causality, f"{c} parameter set")
                        p.view[:] = [sysd.parameters[c][nm] for nm in names]
                        ports.append((p, None))
            f.initialize(0.0, n * h, ports)
        for c in out_ports:
            fmus[c].get(out_ports[c])
        rows.append(out_ports["plant"].view[rec].copy())
        wall0 = time.perf_counter()
        for k in range(n):
            t = k * h
            if mode == "jacobi-zero" and k == 0:
                for p in in_ports.values():
                    p.view[:] = 0.0
            elif mode.startswith("jacobi"):  # every input from the outputs at t_k, then every component steps
                for c, p in in_ports.items():
                    p.view[:] = [out_ports[a].view[i] for a, i in src[c]]
            for c in order:
                f = fmus[c]
                if c in in_ports:
                    if mode == "gauss-seidel":
                        in_ports[c].view[:] = [out_ports[a].view[i] for a, i in src[c]]
                    f.set(in_ports[c])
                f.do_step(t, h)
                if c in out_ports:
                    f.get(out_ports[c])
            rows.append(out_ports["plant"].view[rec].copy())
        wall = time.perf_counter() - wall0
    finally:
        for f in fmus.values():
            f.close()
    return _trajectory(np.array(rows), h, wall)


def _trajectory(rows: np.ndarray, h: float, wall: float) -> Trajectory:
    return Trajectory(np.arange(len(rows)) * h, rows[:, :6], rows[:, 6:30], wall)


def run_ecos(ssp: str | Path, n_steps: int | None = None) -> Trajectory:
    """ecos loads the SSP (its ``scenario`` parameter set, the OSP step); Jacobi."""
    from cosim.ecos_runtime import import_ecospy

    ecospy = import_ecospy()
    sysd = read_system(ssp)
    h = sysd.h
    n = int(round(sysd.stop_time / h)) if n_steps is None else n_steps
    rows = []
    with ecospy.EcosSimulation(step_size=h, ssp_path=str(ssp)) as sim:
        ok = sim.init(parameter_set=PARAMETER_SET)
        if ok is False:
            raise RuntimeError(f"ecos could not initialise {ssp}")

        def row() -> list[float]:
            return [sim.get_real(f"plant::{nm}") for nm in RECORD]

        rows.append(row())
        wall0 = time.perf_counter()
        for _ in range(n):
            sim.step(1)
            rows.append(row())
        wall = time.perf_counter() - wall0
        sim.terminate()
    return _trajectory(np.array(rows), h, wall)


def run_libcosim(ssp: str | Path, n_steps: int | None = None) -> Trajectory:
    """libcosim (PyPI libcosimpy, FMI 2 only) loads the SSP with its fixed-step algorithm; Jacobi."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    sysd = read_system(ssp)
    h = sysd.h
    n = int(round(sysd.stop_time / h)) if n_steps is None else n_steps
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(h * 1e9)))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    idx = ex.slave_index_from_instance_name("plant")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    vr = [refs[nm] for nm in RECORD]
    rows = []
    wall0 = time.perf_counter()
    for _ in range(n):
        ex.step(1)
        rows.append(obs.last_real_values(idx, vr))
    wall = time.perf_counter() - wall0
    ex.stop()
    # the observer's values after step k are those at t_{k+1} (libcosim initialises on the first step)
    rows = np.array(rows)
    return Trajectory((np.arange(len(rows)) + 1) * h, rows[:, :6], rows[:, 6:30], wall)


def run_fmpy(ssp: str | Path, n_steps: int | None = None) -> Trajectory:
    """``fmpy.ssp.simulate_ssp`` (FMI 2 components only) with the SSVs as one prefixed parameter set."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    sysd = read_system(ssp)
    h = sysd.h
    n = int(round(sysd.stop_time / h)) if n_steps is None else n_steps
    ps = ParameterSet(name=PARAMETER_SET)
    ps.parameters = []
    for comp, values in sysd.parameters.items():
        for name, v in values.items():
            p = Parameter(name=f"{comp}.{name}", type="Real", value=v)
            ps.parameters.append(p)
    wall0 = time.perf_counter()
    res = simulate_ssp(str(ssp), stop_time=n * h - 0.5 * h, step_size=h, parameter_set=ps)
    wall = time.perf_counter() - wall0
    # row k holds the connectors after the step from t_k, i.e. at t_{k+1}; the values at t = 0 are not recorded
    rows = np.column_stack([res[f"plant.{nm}"] for nm in RECORD])
    return Trajectory((np.arange(len(rows)) + 1) * h, rows[:, :6], rows[:, 6:30], wall)


def main(argv: list[str]) -> int:
    tool, ssp, out = argv[0], argv[1], argv[2]
    n = int(argv[4]) if len(argv) > 4 else None
    if tool == "own":
        tr = run_own(ssp, argv[3] if len(argv) > 3 else "gauss-seidel", n)
    elif tool == "ecos":
        tr = run_ecos(ssp, n)
    elif tool == "fmpy":
        tr = run_fmpy(ssp, n)
    elif tool == "libcosim":
        tr = run_libcosim(ssp, n)
    else:
        print(f"tool must be own, ecos, fmpy or libcosim, got {tool!r}", file=sys.stderr)
        return 2
    tr.save(out)
    return 0


if __name__ == "__main__":
    from cosim.host_exit import exit_after_hosting

    # the plant's Python FMU ran in this process: end without the C exit handlers (cosim/host_exit.py)
    exit_after_hosting(main(sys.argv[1:]))
