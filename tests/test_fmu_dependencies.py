"""ModelStructure dependencies read against the C's behaviour (FMI 2.0 and 3.0, both FMUs).

- Outputs declare no dependencies (no direct feed-through): a master that checks dependencies sees no
  algebraic loop. Checked like such a master would rely on it: inputs changed at a communication point
  leave every output unchanged until the next doStep, which then does change them.
- PneumaticActuators' InitialUnknowns (outputs at exitInitializationMode): every input element and every
  parameter is perturbed alone before initialisation; each output that changes must list that known
  (nothing is declared independent that is not), and the inputs an output is declared to depend on are
  exactly those of its own joint.
"""
from __future__ import annotations

import numpy as np
import pytest

from _fmu_support import FMU_NAMES, Instance


def _md_deps(inst: Instance, kind: str) -> dict[str, set[str] | None]:
    lst = inst.md.outputs if kind == "outputs" else inst.md.initialUnknowns
    return {u.variable.name: None if u.dependencies is None else {v.name for v in u.dependencies} for u in lst}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMU_NAMES)
def test_outputs_have_no_direct_feedthrough(name, version):
    inst = Instance(name, version)
    deps = _md_deps(inst, "outputs")
    outputs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
    assert sorted(deps) == sorted(outputs) and all(d == set() for d in deps.values())
    inputs = sorted({v.name.split("[")[0] for v in inst.md.modelVariables if v.causality == "input"})
    if not inputs:  # the WrenchSchedule: nothing to feed through; its outputs follow the clock (test_fmu_wrench.py)
        assert name == "WrenchSchedule"
        inst.free()
        return
    inst.init()
    inst.step(1e-3)
    before = inst.outputs()
    rng = np.random.default_rng(5)
    for sig in inputs:  # new inputs at the communication point t = 1 ms, within each variable's range
        vals = []
        for n in inst.names(sig):
            var = inst.var[n]
            lo = float(var.min) if var.min is not None else float(var.start) - 0.05
            hi = float(var.max) if var.max is not None else float(var.start) + 0.05
            vals.append(rng.uniform(max(lo, float(var.start) - 0.05), min(hi, float(var.start) + 0.05)))
        inst.set({sig: np.array(vals)})
    after = inst.outputs()
    for k in before:
        np.testing.assert_array_equal(after[k], before[k], err_msg=f"{name}: output {k} followed an input directly")
    inst.step(1e-3)
    stepped = inst.outputs()
    assert any(not np.array_equal(stepped[k], before[k]) for k in before)  # the new inputs do act, one step later
    inst.free()


def _initial_outputs(version: int, start: dict[str, float]) -> dict[str, float]:
    inst = Instance("PneumaticActuators", version)
    inst.init(start)
    out = {n: float(v) for s, arr in inst.outputs().items() for n, v in zip(inst.names(s), arr)}
    inst.free()
    return out


@pytest.mark.parametrize("version", [2, 3])
def test_pneumatics_initial_unknowns_list_every_known_that_changes_them(version):
    ref = Instance("PneumaticActuators", version)
    declared = _md_deps(ref, "initial")
    calculated = [v.name for v in ref.md.modelVariables if v.causality == "output" and v.initial == "calculated"]
    assert sorted(declared) == sorted(calculated) and all(d is not None for d in declared.values())
    knowns = [v for v in ref.md.modelVariables if v.causality in ("input", "parameter")]
    ref.free()
    y0 = _initial_outputs(version, {})
    seen_any = 0
    for k in knowns:
        st = float(k.start)
        if k.type in ("Integer", "Int32"):
            new = 1.0 - st
        else:
            new = st * 1.02 + (0.01 if k.causality == "input" else 0.0)
            if k.max is not None and new > float(k.max):  # a start at its maximum is moved down
                new = st * 0.98 - (0.01 if k.causality == "input" else 0.0)
            if k.min is not None and new < float(k.min):
                new = float(k.min)
        y = _initial_outputs(version, {k.name: new})
        changed = {n for n in y if y[n] != y0[n]}
        seen_any += bool(changed)
        undeclared = sorted(n for n in changed if k.name not in declared[n])
        assert not undeclared, f"{k.name} changes {undeclared[:4]} at initialisation, but they do not list it"
    assert seen_any >= 24 + 24 + 3  # every q and qd element and the main gas parameters really act
    # joint i's outputs read joint i's inputs only; flags aggregates every joint
    for n, d in declared.items():
        if n == "flags":
            continue
        joint = n.split("[")[1]
        assert all(k.endswith(f"[{joint}") or "[" not in k for k in d), (n, sorted(d))
    assert declared["x[4]"] == {"q[4]"}  # the piston position is the linkage geometry alone
