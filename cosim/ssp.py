"""``robot3 export-ssp SCENARIO OUT.ssp``: the whole robot as an SSP 1.0 archive for other co-simulation tools.

The archive holds ``SystemStructure.ssd``, the FMUs in ``resources/`` and one SSV parameter set per component
in ``parameters/`` (named ``scenario``, bound to its component). Everything is derived from the connection
table (:mod:`cosim.connections`) and the scenario's resolved run settings (:func:`cosim.run_setup.prepare_run`):

* components ``controller`` (PostureController), ``actuators`` (PneumaticActuators), ``plant`` (RobotPlant,
  the Exudyn plant as a Python FMU) and ``disturbance`` (WrenchSchedule, a C FMU: the scenario's shove as a time table);
* one SSD connection per scalar of every table connection between two of them (all ``ssc:Real``);
* the scenario's commands into the controller (``scenario`` source of the table) are constant in the
  exported scenario kinds and become start values of the controller's inputs in its SSV; a scenario whose
  commands change over time is refused (they would need a time-table FMU of their own);
* parameters: the run's controller and actuator overrides, every plant parameter (the PlantConfig of the
  run, ``step_size``, ``stop_time`` and the interface damping ``master.interface_damping`` x the actuators'
  slope at stick), the wrench table;
* the step and the master: the OSP ``FixedStepAlgorithm baseStepSize`` annotation in ``DefaultExperiment``
  (ecos, libcosim) and OMSimulator's ``oms:SimulationInformation`` / ``FixedStepMaster`` on the system.

:func:`validate_ssd` checks the SSD against the SSP 1.0 schema that fmpy ships (``fmpy/ssp/schema``).
"""
from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from cosim.connections import COMPONENT_FMUS, CONNECTIONS, Connection
from cosim.fmu import element_names
from cosim.param_overrides import ParameterOverrideError, read_groups, resolve_overrides

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
#: the plant outputs written as connectors although nothing in the system reads them (what a tool records)
RECORDED = ("body_pose", "foot_force")
PARAMETER_SET = "scenario"


class SspExportError(ValueError):
    """The scenario cannot be exported as SSP (the message names the reason and what to do)."""


@dataclass
class SspSystem:
    """What :func:`export_ssp` wrote: the archive, its SSD text, the parameter sets and the run settings."""

    path: Path
    ssd: str
    parameters: dict[str, dict[str, float]]  # component -> FMU variable -> value
    connections: list[tuple[str, str, str, str]]  # (start element, connector, end element, connector)
    h: float
    n_steps: int
    fmi: int


def fmu_files(fmi: int, build: bool = True) -> dict[str, Path]:
    """Component -> FMU path (after ``robot3 build`` unless ``build`` is False)."""
    from cosim.run import ensure_fmus
    from fmus.build import fmu_path

    paths = ensure_fmus(fmi, build)
    out = {"controller": paths["controller"], "actuators": paths["actuators"],
           "plant": fmu_path(COMPONENT_FMUS["plant"], fmi), "disturbance": fmu_path(COMPONENT_FMUS["disturbance"], fmi)}
    for comp, step in (("plant", "plant_fmu"), ("disturbance", "fmus")):
        if not out[comp].exists():
            raise SspExportError(f"{out[comp]} is missing: run `robot3 build` (step {step})")
    return out


def _scalar_values(fmu: Path, overrides: Mapping[str, Any], role: str) -> dict[str, float]:
    """``{"Kp": [..], "mu": 0.7, "n_star[2]": 1}`` -> scalar FMU variable values (the run's resolver,
    :func:`cosim.param_overrides.resolve_overrides`)."""
    try:
        scalars = resolve_overrides(role, read_groups(fmu), overrides, fmu.name, prefix="")
    except ParameterOverrideError as exc:
        raise SspExportError(str(exc)) from None
    return {s.name: s.value for s in scalars}


def _groups(path: Path, causality: str) -> dict[str, list[str]]:
    """The scalar names of an FMU's variables of ``causality`` by signal, in element order."""
    return {b: [v.name for v in vs] for b, vs in read_groups(path, causality).items()}


def plant_parameters(cfg: Any, h: float, n_steps: int, damping: np.ndarray) -> dict[str, float]:
    """The plant FMU's parameter values for PlantConfig ``cfg`` (the FMU's table says how each field maps)."""
    from fmus.RobotPlant import table_rows

    out: dict[str, float] = {}
    values: dict[str, list[float]] = {}
    for r in table_rows():
        if r["causality"] != "parameter" or r["config"] is None:
            continue
        base, kind = r["base"], r["config"]
        if base not in values:
            v = getattr(cfg, base)
            if kind == "enum":
                values[base] = [float(r["choices"].index(v))]
            elif kind == "optional":
                values[base] = [-1.0 if v is None else float(v)]
            elif kind == "tuple":
                values[base] = [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]
            else:
                values[base] = [float(v)]
        if r["element"] >= len(values[base]):
            raise SspExportError(f"plant.{base} has {len(values[base])} values; the plant FMU takes {r['size']}")
        out[r["name"]] = values[base][r["element"]]
    out["step_size"] = float(h)
    out["stop_time"] = n_steps * h
    for name, c in zip(element_names("interface_damping", len(damping)), damping):
        out[name] = float(c)
    return out


def wrench_parameters(schedule: Any, connections: tuple[Connection, ...]) -> dict[str, float]:
    """The WrenchSchedule parameters that play the disturbance's outputs of ``schedule`` (its change points)."""
    from fmus.WrenchSchedule import parameters

    outs = [c.output for c in connections if c.source == "disturbance"]
    rows = np.hstack([schedule.disturbance(name) for name in dict.fromkeys(outs)])
    if rows.shape[1] != 6:
        raise SspExportError("the disturbance must feed the plant's force and moment (3 + 3) in the table")
    change = np.r_[bool(np.any(rows[0])), np.any(np.diff(rows, axis=0) != 0, axis=1)]
    ks = np.flatnonzero(change)
    try:
        return parameters([k * schedule.h for k in ks], rows[ks])
    except ValueError as exc:
        raise SspExportError(str(exc)) from None


def constant_commands(schedule: Any, connections: tuple[Connection, ...]) -> dict[str, float]:
    """The scenario's commands into the controller as start values (refused when they change over time)."""
    out: dict[str, float] = {}
    for c in connections:
        if c.source != "scenario":
            continue
        rows = np.asarray(getattr(schedule, c.output), dtype=float)
        if np.any(rows != rows[0]):
            raise SspExportError(f"scenario command {c.output} changes over time: the SSP export takes scenarios "
                                 "with constant commands (stand, shove, terrain kinds), not this one")
        for n, v in zip(element_names(c.input, c.size), rows[0]):
            out[n] = float(v)
    return out


def _ssv(values: Mapping[str, float], integers: set[str]) -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssv:ParameterSet xmlns:ssv="{NS["ssv"]}" version="1.0" name="{PARAMETER_SET}">', "  <ssv:Parameters>"]
    for name, v in values.items():
        if not math.isfinite(v):
            raise SspExportError(f"parameter {name} = {v} is not finite")
        typ = f'<ssv:Integer value="{int(v)}"/>' if name in integers else f'<ssv:Real value="{v!r}"/>'
        lines.append(f"    <ssv:Parameter name={quoteattr(name)}>{typ}</ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    return "\n".join(lines)


def _ssd(name: str, description: str, connectors: Mapping[str, list[tuple[str, str]]],
         connections: list[tuple[str, str, str, str]], h: float, t_end: float) -> str:
    x = ['<?xml version="1.0" encoding="UTF-8"?>',
         "<ssd:SystemStructureDescription " + " ".join(f'xmlns:{k}="{v}"' for k, v in NS.items())
         + f' name={quoteattr(name)} version="1.0">',
         f'  <ssd:System name="robot3" description={quoteattr(description)}>', "    <ssd:Elements>"]
    for comp, fmu in COMPONENT_FMUS.items():
        x.append(f'      <ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" '
                 f'source="resources/{fmu}.fmu">')
        x.append("        <ssd:Connectors>")
        for cname, kind in connectors[comp]:
            x.append(f'          <ssd:Connector name={quoteattr(cname)} kind="{kind}"><ssc:Real/></ssd:Connector>')
        x.append("        </ssd:Connectors>")
        x.append("        <ssd:ParameterBindings>")
        x.append(f'          <ssd:ParameterBinding type="application/x-ssp-parameter-set" '
                 f'source="parameters/{comp}.ssv"/>')
        x.append("        </ssd:ParameterBindings>")
        x.append("      </ssd:Component>")
    x.append("    </ssd:Elements>")
    x.append("    <ssd:Connections>")
    for a, ac, b, bc in connections:
        x.append(f'      <ssd:Connection startElement="{a}" startConnector={quoteattr(ac)} endElement="{b}" '
                 f'endConnector={quoteattr(bc)}/>')
    x.append("    </ssd:Connections>")
    x += ["    <ssd:Annotations>", '      <ssc:Annotation type="org.openmodelica">', "        <oms:Annotations>",
          "          <oms:SimulationInformation>",
          f'            <oms:FixedStepMaster description="oms-ma" stepSize="{h!r}" absoluteTolerance="1e-4" '
          'relativeTolerance="1e-4"/>',
          "          </oms:SimulationInformation>", "        </oms:Annotations>", "      </ssc:Annotation>",
          "    </ssd:Annotations>", "  </ssd:System>"]
    x += [f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{t_end!r}">', "    <ssd:Annotations>",
          '      <ssc:Annotation type="com.opensimulationplatform">', "        <osp:Algorithm>",
          f'          <osp:FixedStepAlgorithm baseStepSize="{h!r}"/>', "        </osp:Algorithm>",
          "      </ssc:Annotation>", "    </ssd:Annotations>", "  </ssd:DefaultExperiment>",
          "</ssd:SystemStructureDescription>", ""]
    return "\n".join(x)


def system_connections(connections: tuple[Connection, ...]) -> list[tuple[str, str, str, str]]:
    """One SSD connection per scalar of every table connection between two components."""
    out = []
    for c in connections:
        if c.source in COMPONENT_FMUS and c.target in COMPONENT_FMUS:
            for a, b in zip(element_names(c.output, c.size), element_names(c.input, c.size)):
                out.append((c.source, a, c.target, b))
    return out


def export_ssp(scenario: str, out: str | Path, *, fmi: int = 3, sets: Mapping[str, Mapping[str, Any]] | None = None,
               duration: float | None = None, build: bool = True,
               connections: tuple[Connection, ...] = CONNECTIONS) -> SspSystem:
    """Write the SSP of ``scenario`` (with the namespaced overrides ``sets``, as ``robot3 run --set``) to ``out``."""
    from controller.description import load_robot
    from cosim.run_setup import NAMESPACES, prepare_run
    from pneumatics_modelica_export.coupling import torque_velocity_slope

    if int(fmi) not in (2, 3):
        raise SspExportError(f"--fmi must be 2 or 3, got {fmi!r}")
    fmi = int(fmi)
    robot = load_robot()
    sets_d = {ns: dict((sets or {}).get(ns, {})) for ns in NAMESPACES}
    fmus = fmu_files(fmi, build)
    setup = prepare_run(scenario, sets_d, duration, {r: fmus[r] for r in ("controller", "actuators")}, robot)
    sch, h = setup.schedule, setup.h
    n = sch.n_steps
    params: dict[str, dict[str, float]] = {}
    for role in ("controller", "actuators"):
        params[role] = _scalar_values(fmus[role], setup.params[role], role)
    params["controller"].update(constant_commands(sch, connections))
    damping = setup.master["interface_damping"] * np.asarray(torque_velocity_slope(robot=robot), dtype=float)
    params["plant"] = plant_parameters(setup.plant_config, h, n, damping)
    params["disturbance"] = wrench_parameters(sch, connections)
    integers = {comp: _integer_variables(path) for comp, path in fmus.items()}
    conns = system_connections(connections)
    connectors: dict[str, list[tuple[str, str]]] = {comp: [] for comp in COMPONENT_FMUS}
    for a, ac, b, bc in conns:
        if (ac, "output") not in connectors[a]:
            connectors[a].append((ac, "output"))
        connectors[b].append((bc, "input"))
    for base in RECORDED:
        for nm in _groups(fmus["plant"], "output")[base]:
            if (nm, "output") not in connectors["plant"]:
                connectors["plant"].append((nm, "output"))
    desc = f"Robot III, scenario {setup.scenario.name}: {setup.scenario.data.get('description', '')}"
    ssd = _ssd(f"robot3-{setup.scenario.name}", desc, connectors, conns, h, n * h)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for comp, path in fmus.items():
            z.write(path, f"resources/{COMPONENT_FMUS[comp]}.fmu")
            z.writestr(f"parameters/{comp}.ssv", _ssv(params[comp], integers[comp]))
    return SspSystem(out, ssd, params, conns, h, n, fmi)


def _integer_variables(path: Path) -> set[str]:
    from fmpy import read_model_description

    return {v.name for v in read_model_description(str(path)).modelVariables if v.type in ("Integer", "Int32")}


def validate_ssd(path: str | Path) -> list[str]:
    """Problems of the archive's SystemStructure.ssd and SSVs against the SSP 1.0 schemas fmpy ships (empty: valid)."""
    import fmpy.ssp
    from lxml import etree

    schema_dir = Path(fmpy.ssp.__file__).resolve().parent / "schema"
    problems = []
    with zipfile.ZipFile(path) as z:
        checks = [("SystemStructure.ssd", "SystemStructureDescription.xsd")]
        checks += [(n, "SystemStructureParameterValues.xsd") for n in z.namelist() if n.endswith(".ssv")]
        for member, xsd in checks:
            schema = etree.XMLSchema(etree.parse(str(schema_dir / xsd)))
            doc = etree.fromstring(z.read(member))
            if not schema.validate(doc):
                problems += [f"{member}:{e.line}: {e.message}" for e in schema.error_log]
    return problems


__all__ = ["SspExportError", "SspSystem", "export_ssp", "validate_ssd", "escape"]
