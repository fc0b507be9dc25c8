"""Each fact at the seams between the packages has one owner (docs/architecture.md, "One owner per fact").

These tests read the project's Python sources (not the generated build folders) and fail when a second
definition of a fact comes back: the joint and leg counts, the MCAP topic names, the scalar naming
convention ``base[i]``, the C double literal and the parameter-override resolver. Each also checks that the
owner itself behaves (a closed form or the convention's round trip), so that the owner cannot be a stub.
"""
from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("controller", "cosim", "fmus", "plant_exudyn", "pneumatics_modelica_export")
#: runs inside the plant FMU, where the project's packages are not importable (its own error text)
STANDALONE = {"fmus/RobotPlant/slave.py"}


def _sources() -> list[tuple[str, ast.Module]]:
    out = []
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            rel = p.relative_to(ROOT).as_posix()
            if "/build/" in rel:
                continue
            out.append((rel, ast.parse(p.read_text(), rel)))
    return out


SOURCES = _sources()


def _docstring_nodes(tree: ast.Module) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def _module_assignments(tree: ast.Module, name: str) -> bool:
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            return True
    return False


@pytest.mark.parametrize("name", ["N_JOINTS", "N_LEGS"])
def test_the_joint_and_leg_counts_are_defined_once(name):
    owners = [rel for rel, tree in SOURCES if _module_assignments(tree, name)]
    assert owners == ["controller/interface.py"], owners
    from controller.description import load_robot
    from controller.interface import N_JOINTS, N_LEGS

    robot = load_robot()
    assert (N_JOINTS, N_LEGS) == (robot.n_joints, len(robot.legs))


def test_topic_names_are_defined_once():
    from cosim import topics

    names = {v for k, v in vars(topics).items() if k.startswith("TOPIC_")}
    assert names == {"/signals", "/plant", "/controller", "/actuators", "/tf", "/scene", "/log"}
    found = []
    for rel, tree in SOURCES:
        if rel == "cosim/topics.py":
            continue
        docs = _docstring_nodes(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and node.value in names and id(node) not in docs:
                found.append(f"{rel}:{node.lineno} {node.value!r}")
    assert not found, "topic name literals outside cosim/topics.py: " + ", ".join(found)


def _is_bracket_join(node: ast.JoinedStr) -> bool:
    """An f-string that is a scalar name built by hand: ``f"{base}[{i + 1}]"`` or ``f"name[{i}]"`` (nothing
    else in the string: C array declarations and messages are not names)."""
    parts = node.values
    if len(parts) == 4:
        head, open_, idx, close = parts
        return (isinstance(head, ast.FormattedValue) and isinstance(open_, ast.Constant) and open_.value == "["
                and isinstance(idx, ast.FormattedValue) and isinstance(close, ast.Constant) and close.value == "]")
    if len(parts) == 3:
        open_, idx, close = parts
        return (isinstance(open_, ast.Constant) and isinstance(open_.value, str)
                and re.fullmatch(r"[A-Za-z_]\w*\[", open_.value) is not None
                and isinstance(idx, ast.FormattedValue) and isinstance(close, ast.Constant) and close.value == "]")
    return False


def test_the_scalar_naming_convention_has_one_split_and_one_join():
    joins, splits = [], []
    for rel, tree in SOURCES:
        if rel == "fmus/variables.py" or rel in STANDALONE:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.JoinedStr) and _is_bracket_join(node):
                joins.append(f"{rel}:{node.lineno}")
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ("partition", "split", "rpartition", "rsplit") and node.args
                    and isinstance(node.args[0], ast.Constant) and node.args[0].value == "["):
                splits.append(f"{rel}:{node.lineno}")
    assert not joins, "scalar names built outside fmus.variables.element_names: " + ", ".join(joins)
    assert not splits, "scalar names parsed outside fmus.variables.split_name: " + ", ".join(splits)
    from fmus.variables import VariableTableError, element_names, split_name

    for base, size in (("mu", 1), ("q", 24), ("n_star", 6)):
        names = element_names(base, size)
        assert len(names) == size
        assert [split_name(n) for n in names] == ([(base, None)] if size == 1 else
                                                   [(base, i) for i in range(1, size + 1)])
    for bad in ("q[]", "q[x]", "q[0]", "q[3", "[2]"):
        with pytest.raises(VariableTableError, match=re.escape(repr(bad))):
            split_name(bad)


def test_the_c_double_literal_is_formatted_once():
    """Only controller.cgen_interface.c_double turns a Python float into C (repr round-trips every double);
    any other formatter of C doubles must call it."""
    offenders = []
    for rel, tree in SOURCES:
        if rel == "controller/cgen_interface.py":
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and "c_double" in node.name:
                calls = {n.func.id for n in ast.walk(node) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
                if "c_double" not in calls:
                    offenders.append(f"{rel}:{node.lineno} {node.name}")
    assert not offenders, offenders
    from controller.cgen_interface import InterfaceCodegenError, c_double

    for x in (0.0, 1.0, -2.5, 1e-300, 3e20, math.pi, 5e-324):
        lit = c_double(x)
        assert float(lit) == x and ("." in lit or "e" in lit)
    assert [c_double(x, nonfinite=True) for x in (math.inf, -math.inf, math.nan)] == ["INFINITY", "(-INFINITY)", "NAN"]
    with pytest.raises(InterfaceCodegenError, match="non-finite"):
        c_double(math.inf)


def test_parameter_overrides_have_one_resolver():
    """The set-up check, the master and the SSP export resolve overrides through cosim.param_overrides;
    no other module reads a modelDescription's parameters by signal."""
    users = {rel for rel, tree in SOURCES for node in ast.walk(tree)
             if isinstance(node, ast.ImportFrom) and node.module == "cosim.param_overrides"}
    assert {"cosim/run_setup.py", "cosim/master.py", "cosim/ssp.py"} <= users, users
    from types import SimpleNamespace

    from cosim.param_overrides import ParameterOverrideError, resolve_overrides
    from fmus.variables import group_by_signal

    def var(name, lo=0.0, hi=10.0, typ="Real"):
        return SimpleNamespace(name=name, causality="parameter", type=typ, min=lo, max=hi, start=1.0, unit="",
                               description="")

    groups = group_by_signal([var("Kp[2]"), var("Kp[1]"), var("mu"), var("n", typ="Integer"),
                               SimpleNamespace(name="q[1]", causality="input")], "parameter")
    assert [v.name for v in groups["Kp"]] == ["Kp[1]", "Kp[2]"] and "q" not in groups
    got = resolve_overrides("controller", groups, {"Kp": 3.0, "mu": 0.5, "Kp[2]": 4.0, "n": 2})
    assert [(s.name, s.value) for s in got] == [("Kp[1]", 3.0), ("Kp[2]", 3.0), ("mu", 0.5), ("Kp[2]", 4.0),
                                                 ("n", 2.0)]
    for over, match in (({"Kx": 1.0}, "no parameter 'Kx'"), ({"Kp[3]": 1.0}, r"index must be 1\.\.2"),
                        ({"Kp": [1.0, 2.0, 3.0]}, "2 values or one"), ({"mu": 11.0}, "outside its range"),
                        ({"n": 1.5}, "takes an integer"), ({"mu": math.nan}, "takes a number"),
                        ({"Kp[x]": 1.0}, "1-based")):
        with pytest.raises(ParameterOverrideError, match=match):
            resolve_overrides("controller", groups, over)


def test_the_fmu_model_hooks_are_declared_once():
    """The three model hooks are declared in the shared glue header only; each model header defines just
    its plain-data struct, each model C file defines the hooks."""
    hooks = ("r3fmu_model_init", "r3fmu_model_params_changed", "r3fmu_model_step")
    glue = (ROOT / "fmus" / "c" / "r3fmu_glue.h").read_text()
    for h in hooks:
        assert len(re.findall(rf"\br3fmu_status {h}\(", glue)) == 1, h
    headers = sorted((ROOT / "fmus").glob("*/r3fmu_model.h"))
    assert len(headers) >= 3
    for p in headers:
        text = p.read_text()
        assert "typedef struct r3fmu_model" in text, p
        assert not any(re.search(rf"\b{h}\s*\(", text) for h in hooks), f"{p}: declares a hook again"
        sources = [c.read_text() for c in p.parent.glob("*.c")]
        for h in hooks:
            assert sum(len(re.findall(rf"^r3fmu_status {h}\(", c, re.M)) for c in sources) == 1, (p.parent.name, h)


def test_fmu_paths_and_names_have_one_owner():
    """Where an FMU is built: fmus.build.fmu_path only; which FMU a component is: cosim.connections.COMPONENT_FMUS
    only (no other module spells the build layout ``fmi<v>/<name>.fmu`` or maps a role to an FMU name)."""
    layout, mapping = [], []
    fmu_names = {"PostureController", "PneumaticActuators", "RobotPlant", "WrenchSchedule"}
    for rel, tree in SOURCES:
        for node in ast.walk(tree):
            if isinstance(node, ast.JoinedStr) and rel != "fmus/build.py":
                text = "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
                if text.startswith("fmi{}"):  # the build's version folder (an SSP's resources/ is its own layout)
                    layout.append(f"{rel}:{node.lineno}")
            if isinstance(node, ast.Dict) and rel != "cosim/connections.py":
                vals = {v.value for v in node.values if isinstance(v, ast.Constant) and isinstance(v.value, str)}
                keys = {k.value for k in node.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)}
                if len(vals & fmu_names) >= 2 and keys & {"controller", "actuators", "plant"}:
                    mapping.append(f"{rel}:{node.lineno}")
    assert not layout, "FMU build paths spelled outside fmus.build.fmu_path: " + ", ".join(layout)
    assert not mapping, "role -> FMU maps outside cosim.connections.COMPONENT_FMUS: " + ", ".join(mapping)
    from cosim.connections import COMPONENT_FMUS, FMU_ROLES
    from cosim.run import fmu_paths
    from fmus.build import BUILD_DIR, fmu_path

    assert fmu_paths(2) == {r: BUILD_DIR / "fmi2" / f"{COMPONENT_FMUS[r]}.fmu" for r in FMU_ROLES}
    assert fmu_path("RobotPlant", 3) == BUILD_DIR / "fmi3" / "RobotPlant.fmu"


def test_master_settings_have_one_owner():
    """The master's settings and defaults live in cosim.master_defaults: no other module assigns them or gives
    a keyword default that restates one."""
    from cosim.master_defaults import MASTER_DEFAULTS

    restated = []
    for rel, tree in SOURCES:
        if rel == "cosim/master_defaults.py":
            continue
        if _module_assignments(tree, "MASTER_DEFAULTS"):
            restated.append(f"{rel}: MASTER_DEFAULTS")
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                args = node.args.args[len(node.args.args) - len(node.args.defaults):] + node.args.kwonlyargs
                defaults = list(node.args.defaults) + list(node.args.kw_defaults)
                for a, d in zip(args, defaults):
                    if a.arg in MASTER_DEFAULTS and isinstance(d, ast.Constant):
                        restated.append(f"{rel}:{node.lineno} {node.name}({a.arg}={d.value!r})")
    assert not restated, restated
    assert MASTER_DEFAULTS["h"] > 0 and 1 / MASTER_DEFAULTS["tf_rate"] >= MASTER_DEFAULTS["h"]


def test_c_library_sources_have_one_description_and_one_snapshot_helper():
    """Each C library says its sources once (a controller.cgen_toolchain.CSources: the controller's
    cgen_layout.sources, the pneumatics' codegen.sources), its own build compiles from it, and every FMU
    copies them through fmus.snapshot.snapshot_sources (no other module calls snapshot.copy)."""
    copies = [f"{rel}:{n.lineno}" for rel, tree in SOURCES if rel != "fmus/snapshot.py" for n in ast.walk(tree)
              if isinstance(n, ast.Attribute) and n.attr == "copy" and isinstance(n.value, ast.Name)
              and n.value.id == "snapshot"]
    assert not copies, copies
    users = {rel for rel, tree in SOURCES for n in ast.walk(tree)
             if isinstance(n, ast.Attribute) and n.attr == "snapshot_sources"}
    assert {"fmus/PostureController/__init__.py", "fmus/PneumaticActuators/__init__.py"} <= users, users
    from controller.cgen_toolchain import CSources
    from pneumatics_modelica_export import codegen

    src = codegen.sources(Path("/gen"))
    assert isinstance(src, CSources)
    jobs = dict(src.compile_jobs())
    assert set(jobs) == {Path("/gen/r3pn_gen.c"), Path("/gen/r3pn_interface.c"), codegen.C_DIR / "pneumatic_actuators.c"}
    assert jobs[Path("/gen/r3pn_gen.c")] and not jobs[codegen.C_DIR / "pneumatic_actuators.c"]  # relaxed flags only for CasADi's C
