"""Runs one RobotPlant FMU case in its own process (a Python FMU must be the only one of its process: see
docs/whole-system.md) and prints the result as one JSON line. Used by tests/test_fmu_plant.py:

    python tests/_plant_fmu_worker.py CASE VERSION FMU_PATH [ARGS_JSON]
"""
from __future__ import annotations

import json
import sys

import numpy as np

H = 1e-3


class _Log:
    def __init__(self):
        self.records: list[tuple[int, str]] = []

    def fmi2(self, env, instance_name, status, category, message):
        self.records.append((int(status), (message or b"").decode()))

    def fmi3(self, env, status, category, message):
        self.records.append((int(status), (message or b"").decode()))


def _open(version: int, path: str, name: str = "plant"):
    """(fmu slave, vr by name, log) through fmpy's low-level API."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(path)
    unzip = extract(path)
    log = _Log()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ident = md.coSimulation.modelIdentifier
    if version == 2:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident, instanceName=name)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log.fmi2)
        fmu._keep = cb
        fmu.instantiate(callbacks=cb, loggingOn=True)
    else:
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident, instanceName=name)
        fmu.instantiate(loggingOn=True, logMessage=log.fmi3)
    return fmu, vr, log


def _set(fmu, version, vr, values: dict[str, float]) -> None:
    reals = {k: v for k, v in values.items()}
    if not reals:
        return
    refs = [vr[k] for k in reals]
    if version == 2:
        fmu.setReal(refs, list(reals.values()))
    else:
        fmu.setFloat64(refs, list(reals.values()))


def _set_int(fmu, version, vr, values: dict[str, int]) -> None:
    refs = [vr[k] for k in values]
    if version == 2:
        fmu.setInteger(refs, list(values.values()))
    else:
        fmu.setInt32(refs, list(values.values()))


def _get(fmu, version, vr, names: list[str]) -> list[float]:
    refs = [vr[n] for n in names]
    return list(fmu.getReal(refs) if version == 2 else fmu.getFloat64(refs))


def _init(fmu, version, params: dict[str, float], ints: dict[str, int] | None = None, stop: float = 0.1) -> None:
    if version == 2:
        fmu.setupExperiment(startTime=0.0, stopTime=stop)
    fmu_vr = fmu._vr
    _set(fmu, version, fmu_vr, params)
    if ints:
        _set_int(fmu, version, fmu_vr, ints)
    if version == 2:
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=0.0, stopTime=stop)
    fmu.exitInitializationMode()


def _inputs(k: int) -> dict[str, float]:
    """Torques and a wrench that change over the run (the shove from step 30 on)."""
    tau = 0.3 * np.sin(0.07 * k + np.arange(24))
    d = {f"tau[{i + 1}]": float(tau[i]) for i in range(24)}
    d.update({"force[1]": 0.0, "force[2]": 25.0 if k >= 30 else 0.0, "force[3]": 0.0,
              "moment[1]": 0.0, "moment[2]": 0.0, "moment[3]": 1.5 if k >= 60 else 0.0})
    return d


OUT = [f"body_pose[{i}]" for i in range(1, 7)] + [f"q[{i}]" for i in range(1, 25)] + \
      [f"qd[{i}]" for i in range(1, 25)] + [f"imu_rpy[{i}]" for i in range(1, 4)] + \
      [f"imu_omega[{i}]" for i in range(1, 4)] + [f"foot_force[{i}]" for i in range(1, 19)]


def case_run(version: int, path: str, args: dict) -> dict:
    """Steps the FMU with :func:`_inputs`; returns the outputs after every step (row 0: after init)."""
    n = int(args.get("n", 100))
    fmu, vr, log = _open(version, path)
    fmu._vr = vr
    _init(fmu, version, {"stop_time": n * H, **args.get("params", {})}, args.get("ints"), stop=n * H)
    rows = [_get(fmu, version, vr, OUT)]
    for k in range(n):
        _set(fmu, version, vr, _inputs(k))
        fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        rows.append(_get(fmu, version, vr, OUT))
    fmu.terminate()
    fmu.freeInstance()
    return {"rows": rows, "errors": [m for s, m in log.records if s >= 3]}


def case_reference(version: int, path: str, args: dict) -> dict:
    """The same inputs into the plant object under the master's interface damping (no FMU)."""
    from controller.description import load_robot
    from cosim.coupling import InterfaceDampedPlant
    from plant_exudyn import PlantConfig, Robot3Plant
    from pneumatics_modelica_export.coupling import torque_velocity_slope

    n = int(args.get("n", 100))
    robot = load_robot()
    p = Robot3Plant(robot, PlantConfig(**args.get("config", {})))
    p.reset(preload=True)
    d = InterfaceDampedPlant(p, torque_velocity_slope(robot=robot))
    rows = []

    def row(s):
        return (list(s.body_pos) + list(s.body_rpy) + list(s.q) + list(s.qd) + list(s.imu_rpy) + list(s.imu_omega)
                + list(s.contact_force.reshape(-1)))

    def exchange(t, s):
        k = len(rows)
        rows.append(row(s))
        u = _inputs(k)
        d.set_torques(np.array([u[f"tau[{i + 1}]"] for i in range(24)]))
        m = np.array([u[f"moment[{i}]"] for i in (1, 2, 3)])
        d.set_shove([u[f"force[{i}]"] for i in (1, 2, 3)], None, m if np.any(m) else None)

    d.run(n * H, exchange)
    rows.append(row(p.sensors()))
    return {"rows": [list(map(float, r)) for r in rows]}


def case_errors(version: int, path: str, args: dict) -> dict:
    """Bad calls: each entry says whether the call raised and what the FMU logged."""
    from fmpy.fmi1 import FMICallException

    out: dict[str, dict] = {}

    def attempt(label, fn, log):
        log.records.clear()
        try:
            fn()
            out[label] = {"raised": False, "errors": [m for s, m in log.records if s >= 2]}
        except (FMICallException, Exception) as exc:  # fmpy raises on an error status
            out[label] = {"raised": True, "status": getattr(exc, "status", None),
                          "errors": [m for s, m in log.records if s >= 2], "text": str(exc)}

    fmu, vr, log = _open(version, path)
    fmu._vr = vr
    kind = args["kind"]
    if kind == "bad_parameter":
        attempt("init", lambda: _init(fmu, version, {"mu": -1.0}), log)
    elif kind == "file_ground":
        attempt("init", lambda: _init(fmu, version, {}, {"ground": 4}), log)
    elif kind == "missing_dependency":
        attempt("init", lambda: _init(fmu, version, {}), log)
    elif kind == "fixed_parameter":
        _init(fmu, version, {"stop_time": 0.01}, stop=0.01)
        attempt("set_mu", lambda: _set(fmu, version, vr, {"mu": 0.5}), log)
        return out  # a fatal status: no further call
    else:
        _init(fmu, version, {"stop_time": 0.01}, stop=0.01)
        attempt("nan_input", lambda: (_set(fmu, version, vr, {"tau[3]": float("nan")}),
                                      fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)), log)
        _set(fmu, version, vr, {"tau[3]": 0.0})
        attempt("wrong_step", lambda: fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * H), log)
        attempt("wrong_time", lambda: fmu.doStep(currentCommunicationPoint=0.5, communicationStepSize=H), log)
        attempt("good_step", lambda: fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H), log)
        for k in range(1, 10):
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        attempt("past_stop_time", lambda: fmu.doStep(currentCommunicationPoint=10 * H, communicationStepSize=H), log)
    if kind not in ("bad_parameter", "file_ground", "missing_dependency"):  # after a fatal status: no further call
        fmu.terminate()
        fmu.freeInstance()
    return out


def case_reload(version: int, path: str, args: dict) -> dict:
    """Load, run and free the FMU, then load it again in the same process (the known problem)."""
    res = []
    for i in range(int(args.get("times", 2))):
        r = case_run(version, path, {"n": 5})
        res.append(r["rows"][-1][2])
        print(json.dumps({"completed": i + 1}), flush=True)
    return {"z": res}


def case_two(version: int, path: str, args: dict) -> dict:
    """Two instances alive at once in one process, stepped in turn: ``a`` with :func:`_inputs`, ``b`` with
    none and another friction; returns a's rows (to compare with a lone instance's)."""
    n = int(args.get("n", 40))
    a, vra, _ = _open(version, path, "a")
    b, vrb, _ = _open(version, path, "b")
    a._vr, b._vr = vra, vrb
    _init(a, version, {"stop_time": n * H}, stop=n * H)
    _init(b, version, {"stop_time": n * H, "mu": 0.3}, stop=n * H)
    rows = [_get(a, version, vra, OUT)]
    for k in range(n):
        _set(a, version, vra, _inputs(k))
        a.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        b.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        rows.append(_get(a, version, vra, OUT))
    zb = _get(b, version, vrb, ["body_pose[3]"])[0]
    for f in (a, b):
        f.terminate()
        f.freeInstance()
    return {"rows": rows, "zb": zb}


CASES = {"run": case_run, "reference": case_reference, "errors": case_errors, "reload": case_reload,
         "two": case_two}

if __name__ == "__main__":
    case, version, path = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    args = json.loads(sys.argv[4]) if len(sys.argv) > 4 else {}
    print(json.dumps(CASES[case](version, path, args)), flush=True)
    from cosim.host_exit import exit_after_hosting

    # PythonFMU's export library reads freed memory in its destructor at process exit and now and then aborts
    # the process after the case is done (cosim/host_exit.py): end without the C exit handlers
    exit_after_hosting(0)
