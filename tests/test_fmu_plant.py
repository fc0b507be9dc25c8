"""The RobotPlant FMU (the Exudyn plant as a Python FMU, FMI 3.0 with pythonfmu3 and FMI 2.0 with pythonfmu):
the modelDescription against the FMI schema, the variable table, the same numbers as the plant object under
the master's interface damping, and clear errors for bad input, bad calls and a missing Python package.

Each FMU instance runs in its own process (tests/_plant_fmu_worker.py): a Python FMU shares the host's
interpreter, and a crash must not take the test process with it (docs/whole-system.md, known problems).
"""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmus.python_fmu import VERSIONS, build_plant_fmu
from fmus.RobotPlant import EXCLUDED, table_rows

WORKER = Path(__file__).with_name("_plant_fmu_worker.py")
ROOT = Path(__file__).resolve().parents[1]


def _fmu(version: int) -> Path:
    return build_plant_fmu(version)


def _worker(case: str, version: int, args: dict | None = None, env: dict | None = None) -> tuple[int, dict, str]:
    """(return code, the JSON result, stderr) of one worker process."""
    p = subprocess.run([sys.executable, str(WORKER), case, str(version), str(_fmu(version)), json.dumps(args or {})],
                       capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    return p.returncode, (json.loads(lines[-1]) if lines else {}), p.stderr


@pytest.mark.parametrize("version", VERSIONS)
def test_model_description_is_valid_against_the_fmi_schema(version):
    assert validate_fmu(str(_fmu(version))) == []  # fmpy checks the XML against the standard's XSD and rules


@pytest.mark.parametrize("version", VERSIONS)
def test_variables_are_the_table(version):
    md = read_model_description(str(_fmu(version)))
    got = {v.name: v for v in md.modelVariables if v.causality != "independent"}
    rows = table_rows()
    assert list(got) == [r["name"] for r in rows]  # order too: value references follow the table
    for r in rows:
        v = got[r["name"]]
        assert (v.causality, v.variability, v.type) == (r["causality"], r["variability"],
                                                         r["type"] if version == 2 else {"Real": "Float64",
                                                                                         "Integer": "Int32"}[r["type"]])
        if r["causality"] != "output":
            assert float(v.start) == pytest.approx(r["start"], rel=1e-15, abs=0), r["name"]
    names = {r["base"] for r in rows}
    assert {"tau", "force", "moment"} == {r["base"] for r in rows if r["causality"] == "input"}
    assert {"q", "qd", "imu_rpy", "imu_omega", "foot_force", "body_pose"} == \
        {r["base"] for r in rows if r["causality"] == "output"}
    from plant_exudyn import PlantConfig

    assert {f.name for f in dataclasses.fields(PlantConfig)} - names == set(EXCLUDED)
    assert "exudyn" in md.description and "Python" in md.description
    assert md.coSimulation.needsExecutionTool and md.coSimulation.canBeInstantiatedOnlyOncePerProcess


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_gives_the_numbers_of_the_plant_object(version):
    """Same torques and wrench into the FMU and into Robot3Plant under cosim.coupling's interface damping: the
    FMU runs the same one solver call, so every output agrees to the last bit."""
    n = 100
    rc, fmu, err = _worker("run", version, {"n": n})
    assert rc == 0, err[-2000:]
    rc, ref, err = _worker("reference", version, {"n": n})
    assert rc == 0, err[-2000:]
    a, b = np.array(fmu["rows"]), np.array(ref["rows"])
    assert a.shape == b.shape == (n + 1, 6 + 24 + 24 + 3 + 3 + 18)
    np.testing.assert_array_equal(a, b)
    assert fmu["errors"] == []
    # the wrench really acted: the body moved towards +y, the couple about z turned it
    assert a[-1, 1] - a[30, 1] > 2e-4
    assert abs(a[-1, 5] - a[60, 5]) > 1e-5


@pytest.mark.parametrize("version", VERSIONS)
def test_bad_input_and_bad_calls_are_errors_naming_the_cause(version):
    rc, out, err = _worker("errors", version, {"kind": "steps"})
    assert rc == 0, err[-2000:]
    expect = {"nan_input": "tau[3] not finite", "wrong_step": "differs from the parameter step_size",
              "wrong_time": "steps forward only", "past_stop_time": "set the parameter stop_time"}
    for label, text in expect.items():
        assert out[label]["raised"], label
        assert any(text in m for m in out[label]["errors"]), (label, out[label])
    assert not out["good_step"]["raised"]  # a rejected call leaves the plant where it was


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind, text", [("bad_parameter", "PlantConfig.mu = -1.0"),
                                        ("file_ground", "ground = 4")])
def test_bad_parameters_fail_initialisation_with_the_reason(version, kind, text):
    rc, out, err = _worker("errors", version, {"kind": kind})
    assert rc == 0, err[-2000:]
    assert out["init"]["raised"] and any(text in m for m in out["init"]["errors"]), out


@pytest.mark.parametrize("version", VERSIONS)
def test_missing_exudyn_is_a_clear_error_not_a_crash(version, tmp_path):
    (tmp_path / "exudyn.py").write_text("raise ImportError('exudyn is not installed here')\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    rc, out, err = _worker("errors", version, {"kind": "missing_dependency"}, env=env)
    assert rc == 0, err[-2000:]
    assert out["init"]["raised"]
    msg = " ".join(out["init"]["errors"])
    assert "cannot import exudyn" in msg and "pip install exudyn" in msg, msg


@pytest.mark.parametrize("version", VERSIONS)
def test_fixed_parameters_cannot_change_after_initialisation(version):
    rc, out, err = _worker("errors", version, {"kind": "fixed_parameter"})
    assert rc == 0, err[-2000:]
    assert out["set_mu"]["raised"] and any("mu is a fixed parameter" in m for m in out["set_mu"]["errors"]), out


@pytest.mark.parametrize("version", VERSIONS)
def test_reload_and_two_instances_in_a_python_host(version):
    """In a Python host (fmpy, ecospy) the FMU uses the host's interpreter: freeing and loading it again, and
    two instances at once, work (the crashes of the known problem are those of hosts where the FMU starts and
    finalises its own interpreter; see docs/whole-system.md). Each case in a fresh process."""
    rc, out, err = _worker("reload", version, {"times": 2})
    assert rc == 0, err[-2000:]
    assert out["z"][0] == out["z"][1]  # the reloaded FMU starts from the same state and computes the same
    rc, two, err = _worker("two", version, {"n": 40})
    assert rc == 0, err[-2000:]
    rc, alone, err = _worker("run", version, {"n": 40})
    assert rc == 0, err[-2000:]
    np.testing.assert_array_equal(two["rows"], alone["rows"])  # the other instance does not disturb it
    assert two["zb"] != alone["rows"][-1][2]  # and is a plant of its own (no shove, another friction)


@pytest.mark.parametrize("version", VERSIONS)
def test_binary_exports_every_fmi_function(version):
    import re
    import zipfile

    import fmpy

    text = (Path(fmpy.__file__).parent / "c-code" / f"fmi{version}Functions.h").read_text()
    declared = set(re.findall(rf"#define (fmi{version}\w+) +fmi{version}FullName", text))
    lib = {2: "binaries/linux64/RobotPlant.so", 3: "binaries/x86_64-linux/RobotPlant.so"}[version]
    with zipfile.ZipFile(_fmu(version)) as z:
        names = set(z.namelist())
        assert {"modelDescription.xml", lib, "resources/RobotPlant.py", "resources/robotplant_slave.py",
                "resources/robotplant_table.json", "resources/plant_exudyn/plant.py",
                "resources/robotplant_description/robot3.urdf"} <= names
        data = z.read(lib)
    import ctypes
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".so") as f:
        f.write(data)
        f.flush()
        so = ctypes.CDLL(f.name)  # the export library resolves the Python C API from this (Python) process
        missing = sorted(fn for fn in declared if not hasattr(so, fn))
    # a Co-Simulation-only FMU 2.0 needs no Model Exchange function (FMI 2.0, 2.1: the ME interface)
    me_only = {"fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
               "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives",
               "fmi2GetEventIndicators", "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"}
    assert declared and missing == (sorted(me_only) if version == 2 else [])


def test_the_fmu_carries_the_plant_kernels(tmp_path):
    """The FMU's copy of plant_exudyn carries its compiled C kernels for this platform (fmus/python_fmu.py,
    _prebuild_kernels): a Python without any C compiler loads them from the unpacked FMU instead of falling back
    to the numpy reference."""
    import zipfile

    with zipfile.ZipFile(_fmu(3)) as z:
        names = z.namelist()
        z.extractall(tmp_path)
    assert any(n.startswith("resources/plant_exudyn/build/r3pk-") and n.endswith("/libr3pk.so") for n in names), names
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from plant_exudyn import kernels; "
            "lib, why = kernels.available(); print(why, kernels.SOURCES[0])")
    env = dict(os.environ, CC="/nonexistent/cc", PATH="/nonexistent")
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "resources")], env=env, capture_output=True,
                       text=True, timeout=120)
    why, src = p.stdout.split()
    assert why == "c", p.stderr
    assert src.startswith(str(tmp_path))  # the FMU's copy, not the project's
