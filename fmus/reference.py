"""Reference trajectories of the FMUs, as Reference-FMUs keeps one per model: a short run from the standing
start with a scripted input, recorded through the FMI interface and committed as test data.

The test (``tests/test_fmu_reference.py``) runs every build of each FMU (FMI 2.0 and 3.0) on the same script
and compares its outputs with the committed file, so a change that alters the Python and the C paths
together, and would pass every equivalence test, is still seen. Regenerating is an explicit command, never a
side effect of a build::

    python -m fmus.reference --write      # rewrite tests/data/reference/*.csv from the FMI 3 builds
    python -m fmus.reference              # compare the builds with the committed files

The scripts are closed-form functions of the step index (no random numbers), so the inputs are the same on
every machine; an FMU without inputs (WrenchSchedule) gets closed-form parameters instead (``PARAMETERS``).
"""
from __future__ import annotations

import argparse
import csv
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from controller.description import LEG_NAMES, load_robot
from controller.interface import INPUTS, layout, standing_input
from fmus.variables import group_by_signal

REPO = Path(__file__).resolve().parents[1]
REFERENCE_DIR = REPO / "tests" / "data" / "reference"
H = 1e-3  # s, communication step
N_STEPS = 300  # 0.3 s
EVERY = 10  # record every 10th step (and the initial outputs)
#: agreement a build must reach with the committed file: Real outputs relative and absolute (a different
#: machine's rounding is below it, a changed formula far above), Integer outputs exactly
RTOL, ATOL = 1e-9, 1e-9


class ReferenceError(RuntimeError):
    """A reference trajectory is missing, malformed or does not match (the message says which and the fix)."""


Script = Callable[[int], dict[str, np.ndarray]]


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def controller_script() -> Script:
    """PostureController: the standing input, joint angles swaying by +-10 mrad (each joint its own phase,
    rates consistent), a 1 cm height command and a 0.03 rad roll oscillation, and leg LM unloaded over
    0.1-0.2 s (the five-legged distribution)."""
    robot = load_robot()
    u0 = standing_input(robot)
    lay = layout(INPUTS)
    q0 = u0[lay["q"]]
    w0 = u0[lay["stance_weight"]]
    lm = LEG_NAMES.index("LM")
    j = np.arange(q0.size)

    def inputs(k: int) -> dict[str, np.ndarray]:
        t = k * H
        ph = 2 * math.pi * 3.0 * t + 0.7 * j
        pose = np.zeros(6)
        pose[2] = 0.01 * _smoothstep(t / 0.1)
        pose[3] = 0.03 * math.sin(2 * math.pi * 2.0 * t)
        w = w0.copy()
        w[lm] = 1.0 - _smoothstep((t - 0.1) / 0.1)
        return {"q": q0 + 0.01 * np.sin(ph), "qd": 0.01 * 2 * math.pi * 3.0 * np.cos(ph),
                "pose_cmd": pose, "stance_weight": w}
    return inputs


def actuators_script() -> Script:
    """PneumaticActuators: every duty swinging 0.5 +- 0.3 at 5 Hz (each joint its own phase), the joints
    moving +-20 mrad at 2 Hz about the standing pose with consistent rates."""
    q0 = np.asarray(load_robot().nominal_q, dtype=float)
    j = np.arange(q0.size)

    def inputs(k: int) -> dict[str, np.ndarray]:
        t = k * H
        pq = 2 * math.pi * 2.0 * t + j
        return {"duty": 0.5 + 0.3 * np.sin(2 * math.pi * 5.0 * t + 0.4 * j), "q": q0 + 0.02 * np.sin(pq),
                "qd": 0.02 * 2 * math.pi * 2.0 * np.cos(pq)}
    return inputs


def wrench_script() -> Script:
    """WrenchSchedule: no inputs; its table (:func:`wrench_parameters`) does the moving."""
    return lambda k: {}


def wrench_parameters() -> dict[str, float]:
    """WrenchSchedule: all 64 rows, row i from 4.5 i ms on (every other row on a communication point), each
    element of the wrench its own sine of the row."""
    from fmus.WrenchSchedule import ROWS, parameters

    i = np.arange(ROWS)
    return parameters(4.5e-3 * (i + 1), 20.0 * np.sin(0.4 * i[:, None] + 0.9 * np.arange(6)))


SCRIPTS: dict[str, Callable[[], Script]] = {"PostureController": controller_script,
                                            "PneumaticActuators": actuators_script,
                                            "WrenchSchedule": wrench_script}
#: parameters set before initialisation (the FMUs not named keep their start values)
PARAMETERS: dict[str, Callable[[], dict[str, float]]] = {"WrenchSchedule": wrench_parameters}


@dataclass
class Trajectory:
    """Recorded outputs: column names (scalar variable names, ``time`` first) and rows."""

    columns: list[str]
    rows: np.ndarray  # (n, len(columns))
    integer: set[str]

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, self.columns.index(name)]


def reference_file(name: str) -> Path:
    return REFERENCE_DIR / f"{name}_ref.csv"


def run(fmu_path: Path, name: str) -> Trajectory:
    """Run ``fmu_path`` (FMI 2 or 3, read from its modelDescription) on the script of ``name``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu_path))
    tmp = extract(str(fmu_path), unzipdir=tempfile.mkdtemp(prefix="r3ref_"))
    try:
        version = 2 if md.fmiVersion.startswith("2") else 3
        cls = FMU2Slave if version == 2 else FMU3Slave
        fmu = cls(guid=md.guid, unzipDirectory=tmp, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="reference")
        fmu.instantiate()
        real_t = ("Real", "Float64")
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        vr = {v.name: v.valueReference for v in md.modelVariables}
        script = SCRIPTS[name]()

        by_signal = group_by_signal(md.modelVariables)

        def names(sig: str) -> list[str]:
            return [v.name for v in by_signal.get(sig, [])]

        def set_inputs(k: int) -> None:
            for sig, val in script(k).items():
                ns = names(sig)
                if len(ns) != np.size(val):
                    raise ReferenceError(f"{name}: script input {sig!r} has {np.size(val)} values, the FMU {len(ns)}")
                (fmu.setReal if version == 2 else fmu.setFloat64)([vr[n] for n in ns], [float(x) for x in val])

        def record(t: float) -> list[float]:
            reals = [v.valueReference for v in outputs if v.type in real_t]
            ints = [v.valueReference for v in outputs if v.type not in real_t]
            rv = (fmu.getReal if version == 2 else fmu.getFloat64)(reals)
            iv = (fmu.getInteger if version == 2 else fmu.getInt32)(ints) if ints else []
            by_vr = dict(zip(reals, rv)) | dict(zip(ints, iv))
            return [t] + [float(by_vr[v.valueReference]) for v in outputs]

        def set_parameters() -> None:
            for n, x in (PARAMETERS[name]() if name in PARAMETERS else {}).items():
                if by_name[n].type in real_t:
                    (fmu.setReal if version == 2 else fmu.setFloat64)([vr[n]], [float(x)])
                else:
                    (fmu.setInteger if version == 2 else fmu.setInt32)([vr[n]], [int(x)])

        by_name = {v.name: v for v in md.modelVariables}
        if version == 2:
            fmu.setupExperiment(startTime=0.0)
            set_parameters()
            set_inputs(0)
            fmu.enterInitializationMode()
        else:
            set_parameters()
            set_inputs(0)
            fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        rows = [record(0.0)]
        t = 0.0
        for k in range(N_STEPS):
            set_inputs(k)
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            t = (k + 1) * H
            if (k + 1) % EVERY == 0:
                rows.append(record(t))
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return Trajectory(columns=["time"] + [v.name for v in outputs], rows=np.array(rows),
                      integer={v.name for v in outputs if v.type not in real_t})


def write(traj: Trajectory, path: Path) -> None:
    """The trajectory as CSV (``time`` first, one column per output scalar, shortest round-trip reprs)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(traj.columns)
        for row in traj.rows:
            w.writerow([repr(float(x)) if c not in traj.integer else str(int(x)) for c, x in zip(traj.columns, row)])


def read(path: Path) -> tuple[list[str], np.ndarray]:
    """Columns and rows of a committed reference file."""
    if not path.exists():
        raise ReferenceError(f"{path} is missing: create it with `python -m fmus.reference --write` and commit it")
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise ReferenceError(f"{path}: no data rows; regenerate it with `python -m fmus.reference --write`")
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


def compare(traj: Trajectory, path: Path) -> None:
    """Raise :class:`ReferenceError` unless ``traj`` matches the file: every column of the file present in the
    run, Real columns within RTOL/ATOL, Integer columns exact, the same times."""
    columns, ref = read(path)
    missing = [c for c in columns if c not in traj.columns]
    if missing:
        raise ReferenceError(f"{path}: the FMU no longer has {missing[:5]}; if the interface changed on purpose, "
                             "regenerate with `python -m fmus.reference --write` and review the diff")
    if ref.shape[0] != traj.rows.shape[0]:
        raise ReferenceError(f"{path}: {ref.shape[0]} rows, the run {traj.rows.shape[0]}: the script changed; "
                             "regenerate with `python -m fmus.reference --write`")
    bad = []
    for i, c in enumerate(columns):
        got = traj.column(c)
        if c in traj.integer:
            ok = np.array_equal(got, ref[:, i])
        else:
            ok = bool(np.all(np.abs(got - ref[:, i]) <= ATOL + RTOL * np.abs(ref[:, i])))
        if not ok:
            k = int(np.argmax(np.abs(got - ref[:, i])))
            bad.append(f"{c} at t = {ref[k, 0]:.3f} s: {got[k]!r} vs reference {ref[k, i]!r}")
    if bad:
        raise ReferenceError(f"{path}: {len(bad)} output(s) differ from the reference, first: {bad[:3]}. A change "
                             "of behaviour: if intended, regenerate with `python -m fmus.reference --write` and "
                             "explain the diff in the commit")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fmus.reference [--write]``: compare (or rewrite) the reference trajectories."""
    from fmus.build import build_fmu, fmu_path

    ap = argparse.ArgumentParser(prog="python -m fmus.reference", description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite tests/data/reference/*.csv from the FMI 3 builds")
    a = ap.parse_args(argv)
    status = 0
    for name in SCRIPTS:
        for version in (3, 2):
            build_fmu(name, version)
            traj = run(fmu_path(name, version), name)
            if a.write and version == 3:
                write(traj, reference_file(name))
                print(f"wrote {reference_file(name)} ({traj.rows.shape[0]} rows, {len(traj.columns) - 1} outputs)")
                continue
            try:
                compare(traj, reference_file(name))
                print(f"FMI {version} {name}: matches {reference_file(name).name}")
            except ReferenceError as exc:
                print(f"FMI {version} {name}: {exc}")
                status = 1
    return status


if __name__ == "__main__":
    raise SystemExit(main())
