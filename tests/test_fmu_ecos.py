"""An independent importer: the two FMUs connected (controller duty -> pneumatics duty) and run in ecos
(PyPI ecospy) give the same numbers as our own fmpy loop with the same fixed step and the same
connection semantics (outputs transferred after every step, i.e. the pneumatics see the duty computed in
the previous step)."""
from __future__ import annotations

import numpy as np
import pytest

from controller.description import load_robot
from cosim.ecos_runtime import import_ecospy

from _fmu_support import Instance, fmu_file

ROBOT = load_robot()
H = 1e-3
N = 150
J = 24


def _start_values() -> dict[str, float]:
    """Values set before initialisation (inputs and parameters), by ecos identifier."""
    v: dict[str, float] = {}
    for i in range(J):
        v[f"ctrl::q[{i + 1}]"] = float(ROBOT.nominal_q[i])
        v[f"pn::q[{i + 1}]"] = float(ROBOT.nominal_q[i])
    v["ctrl::pose_cmd[3]"] = 0.02  # a height command: the prefilter makes the duties move over time
    v["ctrl::pose_cmd[4]"] = 0.05
    v["pn::supply_pressure"] = 7.0e5
    return v


def run_ecos(version: int) -> dict[str, np.ndarray]:
    ecospy = import_ecospy()
    EcosSimulation, EcosSimulationStructure = ecospy.EcosSimulation, ecospy.EcosSimulationStructure

    ss = EcosSimulationStructure()
    ss.add_model("ctrl", str(fmu_file("PostureController", version)))
    ss.add_model("pn", str(fmu_file("PneumaticActuators", version)))
    for i in range(1, J + 1):
        ss.make_real_connection(f"ctrl::duty[{i}]", f"pn::duty[{i}]")
    ss.add_parameter_set("init", _start_values())
    with EcosSimulation(structure=ss, step_size=H) as sim:
        sim.init(parameter_set="init")
        sim.step(N)
        out = {
            "duty": np.array([sim.get_real(f"ctrl::duty[{i}]") for i in range(1, J + 1)]),
            "tau": np.array([sim.get_real(f"pn::tau[{i}]") for i in range(1, J + 1)]),
            "p_a": np.array([sim.get_real(f"pn::p_a[{i}]") for i in range(1, J + 1)]),
            "time": np.array([sim.get_time()]),
        }
        sim.terminate()
    return out


def run_fmpy(version: int) -> dict[str, np.ndarray]:
    ctrl = Instance("PostureController", version, "ctrl")
    pn = Instance("PneumaticActuators", version, "pn")
    sv = _start_values()
    for inst, prefix in ((ctrl, "ctrl::"), (pn, "pn::")):
        inst.init({k[len(prefix):]: val for k, val in sv.items() if k.startswith(prefix)})
    pn.set({"duty": ctrl.get("duty")})  # connections are applied once after initialisation
    for _ in range(N):
        ctrl.step(H)
        pn.step(H)
        pn.set({"duty": ctrl.get("duty")})  # Jacobi transfer after the step
    out = {"duty": ctrl.get("duty"), "tau": pn.get("tau"), "p_a": pn.get("p_a"), "time": np.array([ctrl.time])}
    ctrl.free()
    pn.free()
    return out


@pytest.mark.parametrize("version", [2, 3])
def test_ecos_matches_the_fmpy_loop(version):
    a = run_fmpy(version)
    b = run_ecos(version)
    assert b["time"][0] == pytest.approx(N * H, abs=1e-12)
    for k in ("duty", "tau", "p_a"):
        np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=1e-12, err_msg=k)
    assert np.ptp(a["duty"]) > 0.01 and np.ptp(a["p_a"]) > 1e3  # the coupled run really did something
