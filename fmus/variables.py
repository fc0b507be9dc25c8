"""FMU variable tables: the single source of each FMU's modelDescription.xml and C value references.

A table is a tuple of :class:`FmuVariable`, each wrapping one :class:`controller.interface.Signal` (name,
size, unit, description, start, min, max are taken from the signal, never retyped) and adding what FMI
needs: causality, variability, initial and the FMI type.  :func:`expand` turns the table into scalar
variables with value references.

Both FMI versions use the *same scalar variables with the same value references*: FMI 2.0 has no arrays,
and FMI 3.0 uses scalars too (``q[1]`` .. ``q[24]``, naming convention ``flat`` in FMI 3, ``structured`` in
FMI 2) because several signals mix units per element (``pose_cmd`` is m|m|m|rad|rad|rad), which an FMI 3
array cannot express, and because scalar variables work in every importer.  A signal's unit string
``"a|b"`` splits its elements into equal consecutive groups (``pose_cmd``: elements 1-3 in m, 4-6 in rad).

Value reference 0 is the independent variable ``time``; the scalars follow from 1 in table order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from controller.interface import Signal

CAUSALITIES = ("parameter", "input", "output")
VARIABILITIES = ("fixed", "tunable", "discrete", "continuous")
TYPES = ("Real", "Integer")  # FMI 2 names; FMI 3: Float64, Int32
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32"}


class VariableTableError(ValueError):
    """An FMU variable table is inconsistent (message names the variable and the fix)."""


@dataclass(frozen=True)
class FmuVariable:
    """One signal of an FMU: the interface signal plus its FMI attributes."""

    signal: Signal
    causality: str
    variability: str
    fmi_type: str = "Real"
    initial: str | None = None  # None: the FMI default for the causality (exact for parameters/inputs)
    # Integer output/parameter enumerating meanings (e.g. drive modes, status bits): documentation only
    labels: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        n = self.signal.name
        if self.causality not in CAUSALITIES:
            raise VariableTableError(f"{n}: causality {self.causality!r} not in {CAUSALITIES}")
        if self.variability not in VARIABILITIES:
            raise VariableTableError(f"{n}: variability {self.variability!r} not in {VARIABILITIES}")
        if self.fmi_type not in TYPES:
            raise VariableTableError(f"{n}: fmi_type {self.fmi_type!r} not in {TYPES}")
        if self.causality == "parameter" and self.variability not in ("fixed", "tunable"):
            raise VariableTableError(f"{n}: a parameter must be fixed or tunable, not {self.variability}")
        if self.causality != "parameter" and self.variability in ("fixed", "tunable"):
            raise VariableTableError(f"{n}: only parameters may be {self.variability}; use discrete/continuous")
        if self.fmi_type == "Integer" and self.variability == "continuous":
            raise VariableTableError(f"{n}: an Integer cannot be continuous; use discrete")
        if self.initial not in (None, "exact", "calculated"):
            raise VariableTableError(f"{n}: initial {self.initial!r} must be None, 'exact' or 'calculated'")
        if self.initial == "calculated" and self.causality != "output":
            raise VariableTableError(f"{n}: only outputs may have initial='calculated'")

    @property
    def has_start(self) -> bool:
        """Parameters and inputs always carry a start value; outputs only when initial is exact."""
        return self.causality != "output" or self.initial == "exact"


@dataclass(frozen=True)
class Scalar:
    """One scalar FMI variable (one element of a signal)."""

    name: str
    vr: int
    slot: int  # index into the FMU's value array (C: v[slot])
    var: FmuVariable
    element: int  # 0-based element of the signal
    unit: str
    start: float
    min: float | None
    max: float | None

    @property
    def description(self) -> str:
        s = self.var.signal
        return s.description if s.size == 1 else f"{s.description} (element {self.element + 1} of {s.size})"


def element_unit(signal: Signal, i: int) -> str:
    """Unit of element ``i`` of ``signal`` ("a|b" splits the elements into equal consecutive groups)."""
    parts = signal.unit.split("|")
    if signal.size % len(parts):
        raise VariableTableError(
            f"{signal.name}: unit {signal.unit!r} has {len(parts)} groups, which do not divide size {signal.size}")
    return parts[i * len(parts) // signal.size]


def element_names(base: str, size: int) -> list[str]:
    """The scalar names of a signal (the one join of the naming convention): ``base`` for size 1, else
    ``base[1]`` .. ``base[size]`` (1-based, FMI 2 structured naming)."""
    return [base] if size == 1 else [f"{base}[{i + 1}]" for i in range(size)]


def split_name(name: str) -> tuple[str, int | None]:
    """The one split of the naming convention: ``"q[3]"`` -> ``("q", 3)`` (1-based), ``"mu"`` -> ``("mu", None)``.
    A malformed index (``"q[]"``, ``"q[x]"``, ``"q[0]"``, ``"q[3"``) is a :class:`VariableTableError` naming
    the name."""
    base, bracket, rest = name.partition("[")
    if not bracket:
        return name, None
    if not base or not rest.endswith("]") or not rest[:-1].isdigit() or int(rest[:-1]) < 1:
        raise VariableTableError(f"{name!r}: a scalar name is BASE or BASE[i] with i = 1, 2, ... (1-based)")
    return base, int(rest[:-1])


def group_by_signal(model_variables: Sequence, causality: str | None = None) -> dict[str, list]:
    """Scalar variables (anything with ``name`` and ``causality``, e.g. fmpy's ModelVariable) grouped by the
    signal they belong to (:func:`split_name`), each group in element order; only those of ``causality``
    unless it is None: ``{"Kp": [Kp[1], Kp[2], Kp[3]], "mu": [mu]}``."""
    groups: dict[str, list[tuple[int, object]]] = {}
    for v in model_variables:
        if causality is None or v.causality == causality:
            base, i = split_name(v.name)
            groups.setdefault(base, []).append((i or 0, v))
    return {b: [v for _, v in sorted(lst, key=lambda t: t[0])] for b, lst in groups.items()}


def scalar_name(signal: Signal, i: int) -> str:
    """``name`` for size-1 signals, else ``name[i+1]`` (1-based, FMI 2 structured naming)."""
    return element_names(signal.name, signal.size)[i]


def expand(table: Sequence[FmuVariable]) -> list[Scalar]:
    """Scalar variables of ``table`` with value references 1, 2, ... and value-array slots 0, 1, ..."""
    out: list[Scalar] = []
    names: set[str] = set()
    for var in table:
        sig = var.signal
        if sig.name in names:
            raise VariableTableError(f"{sig.name}: signal declared twice in the FMU table; remove one")
        names.add(sig.name)
        starts = sig.start_vector()
        for i in range(sig.size):
            st = float(starts[i])
            if not math.isfinite(st):
                raise VariableTableError(f"{scalar_name(sig, i)}: start {st} is not finite")
            if (sig.min is not None and st < sig.min) or (sig.max is not None and st > sig.max):
                raise VariableTableError(f"{scalar_name(sig, i)}: start {st} outside [{sig.min}, {sig.max}]")
            if var.fmi_type == "Integer" and st != int(st):
                raise VariableTableError(f"{scalar_name(sig, i)}: Integer start {st} is not an integer")
            out.append(Scalar(scalar_name(sig, i), len(out) + 1, len(out), var, i, element_unit(sig, i), st,
                              sig.min, sig.max))
    return out


def signal(signals: Sequence[Signal], name: str) -> Signal:
    """The signal called ``name`` in ``signals`` (a typed error names the missing signal)."""
    for s in signals:
        if s.name == name:
            return s
    raise VariableTableError(f"signal {name!r} not found; available: {[s.name for s in signals]}")
