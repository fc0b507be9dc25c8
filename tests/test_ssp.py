"""``robot3 export-ssp``: the archive's layout, the SSD against the SSP 1.0 schema (the XSDs fmpy ships), the
connections against the connection table, the parameter sets against the scenario, the step annotations the
tools read, and clear refusals."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest
from lxml import etree

from cosim.cli import main as robot3
from cosim.connections import CONNECTIONS
from cosim.connections import COMPONENT_FMUS as COMPONENTS
from cosim.ssp import NS, SspExportError, export_ssp, validate_ssd
from cosim.ssp_run import read_system

SHOVE = {"scenario": {"settle": 0.1, "shove.duration": 0.1, "shove.force": 30.0}, "plant": {"mu": 0.7},
         "controller": {"Kp[3]": 5000.0}, "master": {"interface_damping": 0.8}}


@pytest.fixture(scope="module")
def shove_ssp(tmp_path_factory):
    return export_ssp("shove", tmp_path_factory.mktemp("ssp") / "shove.ssp", fmi=3, sets=SHOVE, duration=0.5)


def test_archive_layout_and_schema(shove_ssp):
    with zipfile.ZipFile(shove_ssp.path) as z:
        names = set(z.namelist())
    assert {"SystemStructure.ssd"} | {f"resources/{f}.fmu" for f in COMPONENTS.values()} \
        | {f"parameters/{c}.ssv" for c in COMPONENTS} == names
    assert validate_ssd(shove_ssp.path) == []
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(shove_ssp.path))  # fmpy's reader (validating) sees the four components
    assert [e.name for e in ssd.system.elements] == list(COMPONENTS)


def test_schema_check_finds_an_invalid_ssd(shove_ssp, tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(shove_ssp.path) as src, zipfile.ZipFile(bad, "w") as dst:
        for n in src.namelist():
            data = src.read(n)
            if n == "SystemStructure.ssd":
                data = data.replace(b'kind="input"', b'kind="sideways"', 1)
            dst.writestr(n, data)
    assert any("sideways" in p for p in validate_ssd(bad))


def test_connections_are_the_table(shove_ssp):
    sysd = read_system(shove_ssp.path)
    expected = set()
    for c in CONNECTIONS:
        if c.source in COMPONENTS and c.target in COMPONENTS:
            for i in range(1, c.size + 1):
                expected.add((c.source, f"{c.output}[{i}]", c.target, f"{c.input}[{i}]"))
    assert set(sysd.connections) == expected and len(sysd.connections) == len(expected)
    assert ("disturbance", "force[2]", "plant", "force[2]") in expected
    # every connector's FMU variable exists with the right causality (the modelDescriptions in the archive)
    root = etree.fromstring(zipfile.ZipFile(shove_ssp.path).read("SystemStructure.ssd"))
    from fmpy import read_model_description

    with zipfile.ZipFile(shove_ssp.path) as z:
        for comp in root.iterfind(".//ssd:Component", NS):
            tmp = z.open(comp.get("source"))
            md = read_model_description(tmp)
            var = {v.name: v.causality for v in md.modelVariables}
            for con in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
                assert var[con.get("name")] == con.get("kind"), (comp.get("name"), con.get("name"))


def test_step_and_master_annotations(shove_ssp):
    root = etree.fromstring(zipfile.ZipFile(shove_ssp.path).read("SystemStructure.ssd"))
    assert float(root.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize")) == 1e-3
    fsm = root.find("ssd:System/ssd:Annotations/ssc:Annotation/oms:Annotations/oms:SimulationInformation/"
                    "oms:FixedStepMaster", NS)
    assert float(fsm.get("stepSize")) == 1e-3
    assert float(root.find("ssd:DefaultExperiment", NS).get("stopTime")) == pytest.approx(0.5, abs=1e-12)


def test_parameter_sets_are_the_scenario(shove_ssp):
    from controller.description import load_robot
    from cosim.scenario import load_scenario
    from pneumatics_modelica_export.coupling import torque_velocity_slope

    p = read_system(shove_ssp.path).parameters
    assert p["controller"]["Kp[3]"] == 5000.0
    assert p["plant"]["mu"] == 0.7 and p["plant"]["step_size"] == 1e-3 and p["plant"]["stop_time"] == 0.5
    slope = torque_velocity_slope(robot=load_robot())
    np.testing.assert_allclose([p["plant"][f"interface_damping[{i + 1}]"] for i in range(24)], 0.8 * slope,
                               rtol=1e-15)
    # the wrench table plays the schedule: zero before 0.1 s, 30 N along +y for 0.1 s, zero after
    sch = load_scenario("shove", {"settle": 0.1, "shove.duration": 0.1, "shove.force": 30.0}).schedule(
        load_robot(), 1e-3, 0.5)
    d = p["disturbance"]
    times = [d[f"row_time[{i + 1}]"] for i in range(int(d["n_rows"]))]
    ys = [d[f"row_force[{3 * i + 2}]"] for i in range(int(d["n_rows"]))]
    on = np.flatnonzero(sch.shove[:, 1])
    assert times == pytest.approx([on[0] * 1e-3, (on[-1] + 1) * 1e-3], abs=1e-15) and ys == [30.0, 0.0]
    # constant commands: the controller's input start values
    nominal = sch.swing_target[0]
    np.testing.assert_array_equal([p["controller"][f"swing_target[{i + 1}]"] for i in range(18)], nominal)


def test_time_varying_commands_are_refused(tmp_path):
    with pytest.raises(SspExportError, match="changes over time"):
        export_ssp("leg_lift", tmp_path / "x.ssp", fmi=3, build=False)


def test_cli_writes_a_valid_ssp_and_reports_errors(tmp_path, capsys):
    out = tmp_path / "stand.ssp"
    assert robot3(["export-ssp", "stand", str(out), "--duration", "0.2", "--fmi", "2", "--no-build"]) == 0
    assert "SSP 1.0, FMI 2" in capsys.readouterr().out and validate_ssd(out) == []
    assert robot3(["export-ssp", "stand", str(tmp_path / "y.ssp"), "--set", "plant.mu=-1", "--no-build"]) == 2
    assert "mu" in capsys.readouterr().err
