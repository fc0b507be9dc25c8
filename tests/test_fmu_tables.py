"""FMU variable tables -> modelDescription.xml and C tables, without building: consistency with
controller/interface.py, the FMI XML schemas shipped with fmpy, unit exponents, and the docs site's
generated variable tables (the mkdocs hook docs/hooks/fmu_tables.py)."""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import SimpleNamespace

import fmpy
import pytest
from lxml import etree
from mkdocs.exceptions import PluginError

from controller import interface as itf
from controller.description import load_robot
from fmus import ccode, doc_tables
from fmus.build import FMU_NAMES, fmu_module
from fmus.model_description import fmi2_model_description, fmi3_build_description, fmi3_model_description
from fmus.units import UnitError, base_exponents
from fmus.variables import FmuVariable, VariableTableError, expand

SCHEMA = Path(fmpy.__file__).parent / "schema"
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("unit, expected", [
    ("N.m", {"kg": 1, "m": 2, "s": -2}),
    ("N.m.s/rad", {"kg": 1, "m": 2, "s": -1, "rad": -1}),
    ("N/(m.s)", {"kg": 1, "s": -3}),  # kg m s^-2 / (m s)
    ("m3/(s.Pa)", {"kg": -1, "m": 4, "s": 1}),  # m^3 / (s kg m^-1 s^-2)
    ("Hz", {"s": -1}),
    ("1", {}),
])
def test_unit_base_exponents(unit, expected):
    assert base_exponents(unit) == expected


def test_unit_errors_name_the_unit():
    with pytest.raises(UnitError, match="furlong"):
        base_exponents("furlong/s")


def test_controller_table_is_the_interface():
    spec = fmu_module("PostureController").SPEC
    sc = expand(spec.table)
    # value references 1..N, slots 0..N-1, in table order
    assert [s.vr for s in sc] == list(range(1, len(sc) + 1))
    assert [s.slot for s in sc] == [s.vr - 1 for s in sc]
    by_name = {s.name: s for s in sc}
    standing = itf.standing_input(load_robot())
    lay_in = itf.layout(itf.INPUTS)
    for sigs, caus in ((tuple(s for s in itf.INPUTS if s.name != "dt"), "input"), (itf.PARAMS, "parameter"), (itf.OUTPUTS, "output")):
        for sig in sigs:
            # inputs start at the standing input (nominal pose), the rest at the interface's defaults
            starts = standing[lay_in[sig.name]] if caus == "input" else sig.start_vector()
            for i in range(sig.size):
                s = by_name[sig.name if sig.size == 1 else f"{sig.name}[{i + 1}]"]
                assert s.var.causality == caus and s.start == starts[i] and s.min == sig.min and s.max == sig.max
    assert "dt" not in by_name  # the step size is the communication step
    assert by_name["pose_cmd[3]"].unit == "m" and by_name["pose_cmd[4]"].unit == "rad"
    assert by_name["wrench_residual[2]"].unit == "N.m" and by_name["status"].var.fmi_type == "Integer"
    n_in = itf.total_size(itf.INPUTS) - 1
    assert len(sc) == n_in + itf.total_size(itf.PARAMS) + itf.total_size(itf.OUTPUTS)


def test_table_rejects_inconsistent_entries():
    sig = itf.PARAMS[0]
    with pytest.raises(VariableTableError, match="Kp"):
        FmuVariable(sig, "parameter", "continuous")
    with pytest.raises(VariableTableError, match="Kp"):
        FmuVariable(sig, "input", "continuous", initial="calculated")
    with pytest.raises(VariableTableError, match="declared twice"):
        expand((FmuVariable(sig, "parameter", "tunable"), FmuVariable(sig, "parameter", "tunable")))


def _schema(version: int, name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA / f"fmi{version}" / name)))


@pytest.mark.parametrize("name", FMU_NAMES)
def test_model_descriptions_match_the_fmi_schemas(name):
    spec = fmu_module(name).SPEC
    md2 = etree.fromstring(fmi2_model_description(spec, "{guid}", ["a.c", "b.c"]))
    _schema(2, "fmi2ModelDescription.xsd").assertValid(md2)
    md3 = etree.fromstring(fmi3_model_description(spec, "{token}"))
    _schema(3, "fmi3ModelDescription.xsd").assertValid(md3)
    _schema(3, "fmi3BuildDescription.xsd").assertValid(etree.fromstring(fmi3_build_description(spec, ["a.c"])))

    sc = expand(spec.table)
    outputs = [s for s in sc if s.var.causality == "output"]
    # FMI 2: ModelStructure/Outputs lists exactly the outputs (1-based indices; time is index 1)
    idx = [int(u.get("index")) for u in md2.find("ModelStructure/Outputs")]
    names2 = [v.get("name") for v in md2.find("ModelVariables")]
    assert [names2[i - 1] for i in idx] == [s.name for s in outputs]
    iu2 = md2.find("ModelStructure/InitialUnknowns")
    calc = [s.name for s in outputs if s.var.initial == "calculated"]
    assert ([names2[int(u.get("index")) - 1] for u in iu2] if iu2 is not None else []) == calc
    # FMI 3: Output / InitialUnknown by value reference
    assert [int(o.get("valueReference")) for o in md3.find("ModelStructure").findall("Output")] == \
        [s.vr for s in outputs]
    assert [int(o.get("valueReference")) for o in md3.find("ModelStructure").findall("InitialUnknown")] == \
        [s.vr for s in outputs if s.var.initial == "calculated"]
    # every unit used is defined; every parameter and input has a start value
    units = {u.get("name") for u in md3.find("UnitDefinitions")}
    for v in md3.find("ModelVariables"):
        assert v.get("unit") is None or v.get("unit") in units
        if v.get("causality") in ("parameter", "input"):
            assert v.get("start") is not None, v.get("name")


def test_c_tables_follow_the_scalars():
    spec = fmu_module("PostureController").SPEC
    sc = expand(spec.table)
    h = ccode.vars_header("PostureController", sc)
    assert f"#define R3FMU_NV {len(sc)}" in h
    assert "#define R3FMU_VR_q 1u" in h and "#define R3FMU_SLOT_q 0" in h
    n_in = sum(1 for s in sc if s.var.causality == "input")
    assert f"#define R3FMU_INPUT_COUNT {n_in}" in h and f"#define R3FMU_PARAMETER_SLOT0 {n_in}" in h
    c = ccode.vars_source("PostureController", sc, "{tok}")
    assert c.count("/* vr ") == len(sc) and 'r3fmu_token[] = "{tok}"' in c


def _hook():
    spec = importlib.util.spec_from_file_location("fmu_tables_hook", ROOT / "docs" / "hooks" / "fmu_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _page(src_uri: str):
    return SimpleNamespace(file=SimpleNamespace(src_uri=src_uri))


def _rows(markdown: str, name: str) -> list[list[str]]:
    """Cells of the variable rows of FMU ``name``'s table (escaped pipes stay inside their cell)."""
    part = markdown.split(f"### {name}\n", 1)[1].split("\n### ", 1)[0]
    return [[c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            for line in part.splitlines() if line.startswith("| `")]


@pytest.mark.parametrize("name", FMU_NAMES)
def test_docs_hook_lists_every_variable_with_the_specs_units(name):
    page = (ROOT / "docs" / "fmus.md").read_text()
    out = _hook().on_page_markdown(page, _page("fmus.md"), None, None)
    assert doc_tables.MARKER not in out
    rows = _rows(out, name)
    spec = fmu_module(name).SPEC
    assert len(rows) == len(spec.table)
    scalars = expand(spec.table)
    for row, var in zip(rows, spec.table):
        sc = [s for s in scalars if s.var is var]  # the scalars of this signal, value-reference order
        base = var.signal.name
        assert row[0] == (f"`{base}`" if len(sc) == 1 else f"`{base}[1..{len(sc)}]`")
        assert row[1] == f"{var.causality} / {var.variability}"
        assert row[3] == ", ".join(dict.fromkeys(s.unit for s in sc)), base


def test_docs_hook_leaves_other_pages_and_needs_its_marker():
    hook = _hook()
    assert hook.on_page_markdown("# text\n", _page("index.md"), None, None) == "# text\n"
    with pytest.raises(PluginError, match="fmu-variables"):
        hook.on_page_markdown("# FMUs without the marker\n", _page("fmus.md"), None, None)
