"""The one resolver of FMU parameter overrides (``--set role.P=v``, ``role.P[i]=v``, scenario sections).

An override names a parameter signal (``Kp``: every element, one value for all or one value per element) or
one element (``Kp[2]``, 1-based). :func:`resolve_overrides` checks the name, the index, the number of values,
their type (Real or Integer) and the variable's range against the FMU's modelDescription, and returns the
scalar assignments. The run's set-up (``cosim.run_setup.check_fmu_parameters``, before anything starts), the
master (writing the values in initialization mode) and the SSP export (the parameter sets) all call it, so
the three agree by construction, as fmpy's ``apply_start_values`` is one path.
"""
from __future__ import annotations

import functools

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cosim.scenario import ScenarioError
from fmus.variables import VariableTableError, group_by_signal, split_name

INTEGER_TYPES = ("Integer", "Int32")


class ParameterOverrideError(ScenarioError):
    """An override names no parameter of the FMU, a wrong index, or gives a wrong value (the message says
    which and what the variable takes)."""


@dataclass(frozen=True)
class ScalarOverride:
    """One scalar assignment: the FMU variable's name and the value (float; an integer for Integer)."""

    name: str
    value: float
    variable: Any  # the fmpy ModelVariable


def read_groups(fmu: str | Path, causality: str = "parameter") -> dict[str, list[Any]]:
    """The variables of ``causality`` of an FMU file's modelDescription by signal
    (:func:`fmus.variables.group_by_signal`); the file is parsed once per process while its size and
    modification time stay the same (a sweep checks every case against the same FMUs)."""
    p = Path(fmu)
    st = p.stat()
    groups = _read_groups(str(p.resolve()), st.st_size, st.st_mtime_ns, causality)
    return {k: list(v) for k, v in groups.items()}


@functools.lru_cache(maxsize=32)
def _read_groups(path: str, size: int, mtime_ns: int, causality: str) -> dict[str, list[Any]]:
    from fmpy import read_model_description

    return group_by_signal(read_model_description(path).modelVariables, causality)


def is_number(v: Any) -> bool:
    """A real number (int or float, numpy ones too), not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def resolve_overrides(role: str, groups: Mapping[str, list[Any]], overrides: Mapping[str, Any],
                      fmu_name: str = "", prefix: str = "--set ") -> list[ScalarOverride]:
    """The scalar assignments of ``overrides`` (name -> number or list of numbers) on the parameters
    ``groups`` (:func:`fmus.variables.group_by_signal`, :func:`read_groups`); a :class:`ParameterOverrideError` names the first bad one."""
    where = f" ({fmu_name})" if fmu_name else ""
    out: list[ScalarOverride] = []
    for name, value in overrides.items():
        label = f"{prefix}{role}.{name}"
        try:
            base, idx = split_name(name)
        except VariableTableError as exc:
            raise ParameterOverrideError(f"{label}: {exc}") from None
        if base not in groups:
            raise ParameterOverrideError(f"{label}: the {role} FMU{where} has no parameter {base!r}; parameters "
                                         f"are {', '.join(sorted(groups))}")
        variables = groups[base]
        if idx is not None:
            if not 1 <= idx <= len(variables):
                raise ParameterOverrideError(f"{label}: index must be 1..{len(variables)}, e.g. {base}[1]")
            variables = [variables[idx - 1]]
        vals = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
        if len(vals) not in (1, len(variables)):
            raise ParameterOverrideError(f"{label}: {len(variables)} values or one for all expected, got {len(vals)}")
        for var, v in zip(variables, vals * len(variables) if len(vals) == 1 else vals):
            integer = var.type in INTEGER_TYPES
            if not is_number(v) or not math.isfinite(float(v)) or (integer and float(v) != int(v)):
                kind = "an integer" if integer else "a number"
                raise ParameterOverrideError(f"{label}={value!r}: {var.name} takes {kind} "
                                             f"({var.description or 'see the FMU'}; start {var.start})")
            lo = float(var.min) if var.min is not None else -math.inf
            hi = float(var.max) if var.max is not None else math.inf
            if not lo <= float(v) <= hi:
                raise ParameterOverrideError(f"{label}={value!r}: {var.name} = {v} is outside its range "
                                             f"[{lo:g}, {hi:g}] (start {var.start}{' ' + var.unit if var.unit else ''})")
            out.append(ScalarOverride(var.name, float(v), var))
    return out
