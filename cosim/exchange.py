"""The connection table compiled into copy operations: what one macro step of the master moves where.

:func:`compile_plan` runs once, when the co-simulation is set up. It resolves every
:class:`cosim.connections.Connection` against the FMUs' modelDescriptions (a missing or mistyped variable
is a :class:`ConnectionTableError` before any step) and turns it into one copy between preallocated
buffers: a view of the target FMU's input buffer (one raw ``Set`` per FMU and step) filled from

* a plant sensor field (``Sensors.<output>``, read each step),
* a scenario command (row k of the schedule's array; the scenario's commands that feed one FMU in a
  contiguous block are merged into one (n_steps, width) array, one copy per step) or the disturbance's
  wrench (row k of :meth:`cosim.scenario.Schedule.disturbance`), or
* an earlier FMU's output buffer (a view of its ``Get`` buffer).

Connections into the plant become the plant inputs, handed over after the last FMU has stepped (an FMU
output as its Get buffer, without a copy). The master's
exchange (:class:`cosim.master.CoSimulation`) then only loops over the stages in Gauss-Seidel order:
copy, check the input buffer is finite, Set, DoStep, Get; then the plant inputs.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from cosim.connections import WRENCH, Connection, check_table
from cosim.fmu import ConnectionTableError, Fmu, Port, element_names

#: source kinds of a copy
PLANT, SCENARIO, FMU = "plant", "scenario", "fmu"


@dataclass
class Copy:
    """``dst[:] = source`` for one connection (or several merged scenario connections)."""

    connections: tuple[Connection, ...]
    dst: np.ndarray | None  # view of the target's input buffer (or of the plant's input array)
    kind: str  # PLANT, SCENARIO or FMU
    src: object  # PLANT: Sensors attribute name; SCENARIO: (n_steps, width) rows; FMU: output buffer view

    def describe(self) -> str:
        return ", ".join(str(c) for c in self.connections)


@dataclass
class Stage:
    """One FMU in the Gauss-Seidel sequence: its input copies, its input port and its output ports."""

    role: str
    fmu: Fmu
    copies: list[Copy]
    in_port: Port
    out_ports: list[Port]
    in_slices: dict[str, slice]  # input signal -> slice of in_port.view


@dataclass
class Outputs:
    """Every output of every FMU as views of the Get buffers (filled each step)."""

    ports: dict[str, list[Port]] = field(default_factory=dict)
    slices: dict[str, dict[str, tuple[int, slice]]] = field(default_factory=dict)

    def view(self, role: str, base: str) -> np.ndarray:
        k, sl = self.slices[role][base]
        return self.ports[role][k].view[sl]

    def signals(self, role: str) -> dict[str, np.ndarray]:
        return {b: self.view(role, b) for b in self.slices[role]}


@dataclass
class ExchangePlan:
    """The compiled connection table: FMU stages in Gauss-Seidel order and the plant's inputs."""

    stages: list[Stage]
    plant_inputs: list[tuple[str, Copy]]  # (plant input name, the copy that gives its array), table order
    outputs: Outputs


def _output_ports(fmus: Mapping[str, Fmu]) -> Outputs:
    """Every output of each FMU, one port per type (one Get per type and step)."""
    out = Outputs()
    for role, fmu in fmus.items():
        groups = fmu.signal_names("output")
        reals, ints = [], []
        for base, names in groups.items():
            vs = fmu.resolve(names, "output", f"outputs of {role}")
            (ints if vs[0].type in ("Integer", "Int32") else reals).append((base, names))
        ports, slices = [], {}
        for lst in (reals, ints):
            flat: list[str] = []
            for base, names in lst:
                slices[base] = (len(ports), slice(len(flat), len(flat) + len(names)))
                flat += names
            if flat:
                ports.append(fmu.port(flat, "output", f"outputs of {role}"))
        out.ports[role], out.slices[role] = ports, slices
    return out


def _check_fmu_source(c: Connection, fmus: Mapping[str, Fmu]) -> None:
    outs = fmus[c.source].signal_names("output")
    if c.output not in outs or len(outs[c.output]) != c.size:
        got = len(outs.get(c.output, []))
        raise ConnectionTableError(
            f"connection {c}: {c.source} FMU has {got} scalar output(s) named {c.output!r} (expected {c.size}: "
            f"{', '.join(element_names(c.output, c.size)[:2])}...); outputs are {sorted(outs)}", c.source, "resolve")


def _merge_scenario(copies: list[tuple[slice, Copy]]) -> list[tuple[slice, Copy]]:
    """Scenario copies into adjacent slices of one buffer become one copy of a combined row array."""
    merged: list[tuple[slice, Copy]] = []
    for sl, cp in copies:
        if merged and cp.kind == SCENARIO and merged[-1][1].kind == SCENARIO and merged[-1][0].stop == sl.start:
            psl, prev = merged[-1]
            merged[-1] = (slice(psl.start, sl.stop),
                          Copy(prev.connections + cp.connections, None, SCENARIO, np.hstack([prev.src, cp.src])))
        else:
            merged.append((sl, cp))
    return merged


def compile_plan(connections: Sequence[Connection], fmus: Mapping[str, Fmu], schedule: object,
                 plant_sizes: Mapping[str, int]) -> ExchangePlan:
    """Resolve and compile ``connections`` (see the module docstring).

    ``schedule`` provides the scenario commands as (n_steps, size) arrays named like the connections'
    outputs; ``plant_sizes`` the size of each plant input (e.g. ``{"tau": 24}``)."""
    check_table(tuple(connections))
    outputs = _output_ports(fmus)
    for c in connections:
        if c.source in fmus:
            _check_fmu_source(c, fmus)
        elif c.source == "scenario" and not hasattr(schedule, c.output):
            raise ConnectionTableError(f"connection {c}: the scenario schedule has no command {c.output!r}",
                                       "scenario", "resolve")
        elif c.source == "disturbance" and c.output not in WRENCH:
            raise ConnectionTableError(f"connection {c}: the disturbance has outputs {', '.join(WRENCH)}",
                                       "disturbance", "resolve")
    stages = []
    for role, fmu in fmus.items():  # insertion order = Gauss-Seidel order (check_table verified the table)
        feeds = [c for c in connections if c.target == role]
        names: list[str] = []
        slices: dict[str, slice] = {}
        for c in feeds:
            slices[c.input] = slice(len(names), len(names) + c.size)
            names += element_names(c.input, c.size)
        port = fmu.port(names, "input", f"inputs of {role}")
        copies = []
        for sl, cp in _merge_scenario([(slices[c.input], _copy(c, fmus, outputs, schedule)) for c in feeds]):
            cp.dst = port.view[sl]
            copies.append(cp)
        stages.append(Stage(role, fmu, copies, port, outputs.ports[role], slices))
    plant_inputs: list[tuple[str, Copy]] = []
    for c in connections:
        if c.target != "plant":
            continue
        if c.input not in plant_sizes or plant_sizes[c.input] != c.size:
            raise ConnectionTableError(f"connection {c}: the plant has no input {c.input!r} of size {c.size}; its "
                                       f"inputs are {dict(plant_sizes)}", "plant", "resolve")
        cp = _copy(c, fmus, outputs, schedule)
        # an FMU output is handed to the plant as its Get buffer itself; other sources through an array
        cp.dst = cp.src if cp.kind == FMU else np.zeros(c.size)
        plant_inputs.append((c.input, cp))
    return ExchangePlan(stages, plant_inputs, outputs)


def _copy(c: Connection, fmus: Mapping[str, Fmu], outputs: Outputs, schedule: object) -> Copy:
    """The copy of one connection (its destination view is set by the caller)."""
    dst = None
    if c.source == "plant":
        return Copy((c,), dst, PLANT, c.output)
    if c.source in ("scenario", "disturbance"):
        arr = getattr(schedule, c.output) if c.source == "scenario" else schedule.disturbance(c.output)
        rows = np.ascontiguousarray(arr, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != c.size:
            raise ConnectionTableError(f"connection {c}: the schedule's {c.output} has shape {rows.shape}, "
                                       f"expected (n_steps, {c.size})", "scenario", "resolve")
        return Copy((c,), dst, SCENARIO, rows)
    if c.source in fmus:
        return Copy((c,), dst, FMU, outputs.view(c.source, c.output))
    raise ConnectionTableError(f"connection {c}: source {c.source!r} is not wired by the master", c.source, "resolve")


#: the call a non-finite value is attributed to, by the kind of its source
SOURCE_CALL = {PLANT: "sensors", SCENARIO: "schedule", FMU: "get outputs"}


def non_finite(copies: Sequence[Copy]) -> tuple[str, str, str]:
    """(component, call, text) naming the connections that carried a non-finite value (slow path only)."""
    bad, first = [], None
    for cp in copies:
        if cp.dst is not None and not np.all(np.isfinite(cp.dst)):
            first = first or cp
            idx = np.flatnonzero(~np.isfinite(cp.dst))
            names = [n for c in cp.connections for n in element_names(c.input, c.size)]
            bad.append(f"{cp.describe()}: {', '.join(names[i] for i in idx[:6])}")
    if first is None:
        return "cosim", "exchange", "the buffer sum overflowed"
    return first.connections[0].source, SOURCE_CALL[first.kind], "; ".join(bad)
