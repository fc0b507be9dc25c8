"""SI unit strings of the variable tables -> FMI ``UnitDefinitions`` base-unit exponents.

Unit strings are products/quotients of symbols with optional integer powers: ``N.m.s/rad``, ``N/(m.s)``,
``rad/s``, ``m3/(s.Pa)``; ``"1"`` is
dimensionless (no unit attribute).  Symbols map to the SI base units kg, m, s, K, A, mol, cd and rad
(FMI's BaseUnit attributes); derived units N and Pa expand to base units.
"""
from __future__ import annotations

import re

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "K": {"K": 1}, "A": {"A": 1}, "mol": {"mol": 1},
    "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Hz": {"s": -1},
}
_TOKEN = re.compile(r"\s*([A-Za-z]+|\d+|[./()^-])")


class UnitError(ValueError):
    """A unit string cannot be parsed (message names the unit and the accepted syntax)."""


def base_exponents(unit: str) -> dict[str, int]:
    """Exponents of the SI base units of ``unit`` (``{}`` for ``"1"``); e.g. ``N.m`` -> kg 1, m 2, s -2."""
    if unit == "1":
        return {}
    tokens = _TOKEN.findall(unit)
    if "".join(tokens) != unit.replace(" ", ""):
        raise UnitError(f"unit {unit!r}: use symbols {sorted(_SYMBOLS)} joined by '.', '/', '(', ')'")
    pos = 0

    def term(sign: int) -> dict[str, int]:
        nonlocal pos
        tok = tokens[pos]
        if tok == "(":
            pos += 1
            r = product(sign)
            if pos >= len(tokens) or tokens[pos] != ")":
                raise UnitError(f"unit {unit!r}: missing ')'")
            pos += 1
            return r
        if tok not in _SYMBOLS:
            raise UnitError(f"unit {unit!r}: unknown symbol {tok!r}; known {sorted(_SYMBOLS)}")
        pos += 1
        power = 1
        if pos < len(tokens) and tokens[pos].isdigit():
            power = int(tokens[pos])
            pos += 1
        return {k: sign * power * e for k, e in _SYMBOLS[tok].items()}

    def product(sign: int) -> dict[str, int]:
        nonlocal pos
        acc = term(sign)
        while pos < len(tokens) and tokens[pos] in "./":
            s = sign if tokens[pos] == "." else -sign
            pos += 1
            for k, e in term(s).items():
                acc[k] = acc.get(k, 0) + e
        return acc

    out = product(1)
    if pos != len(tokens):
        raise UnitError(f"unit {unit!r}: unexpected {tokens[pos]!r}")
    return {k: out[k] for k in BASE if out.get(k)}
