"""The connection table compiled into copy operations: what one macro step of the master moves where.

:func:`compile_plan` runs once, when the co-simulation is set up. It resolves every
:class:`cosim.connections.Connection` against the FMUs' modelDescriptions (a missing or mistyped variable
is a :class:`ConnectionTableError` before any step) and turns it into one copy between preallocated
buffers: a view of the target FMU's input buffer (one raw ``Set`` per FMU and step) filled from

* a plant sensor field: a view of the plant's preallocated sample (``plant_exudyn.sensor_buffer``, rewritten
  in place every step) when the plant has one, else the attribute ``Sensors.<output>`` read each step,
* a scenario command (row k of the schedule's array; the scenario's commands that feed one FMU in a
  contiguous block are merged into one (n_steps, width) array, one copy per step) or the disturbance's
  wrench (row k of :meth:`cosim.scenario.Schedule.disturbance`), or
* an earlier FMU's output buffer (a view of its ``Get`` buffer).

Copies from views into adjacent slices of one input buffer whose sources lie side by side in one array
(``q`` then ``qd`` of the sensor sample, ``imu_rpy`` then ``imu_omega``) are merged into one copy as well.
Connections into the plant become the plant inputs, handed over after the last FMU has stepped (an FMU
output as its Get buffer, without a copy; the others share one array). The master's
exchange (:class:`cosim.master.CoSimulation`) then only loops over the stages in Gauss-Seidel order:
copy, check the input buffer is finite, Set, DoStep, Get; then the plant inputs.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from cosim.connections import WRENCH, Connection, check_table
from cosim.fmu import ConnectionTableError, Fmu, Port, element_names

#: source kinds of a copy (VIEW: a plant sensor field as a view of the plant's preallocated sample)
PLANT, SCENARIO, FMU, VIEW = "plant", "scenario", "fmu", "view"


@dataclass
class Copy:
    """``dst[:] = source`` for one connection (or several merged scenario connections)."""

    connections: tuple[Connection, ...]
    dst: np.ndarray | None  # view of the target's input buffer (or of the plant's input array)
    kind: str  # PLANT, SCENARIO, FMU or VIEW
    src: object  # PLANT: Sensors attribute name; SCENARIO: (n_steps, width) rows; FMU, VIEW: a buffer view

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


def _span(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """One 1-D view covering ``a`` then ``b`` if ``b`` starts where ``a`` ends in the same array, else None."""
    root = a
    while isinstance(root.base, np.ndarray):
        root = root.base
    r = b
    while isinstance(r.base, np.ndarray):
        r = r.base
    if (r is not root or root.ndim != 1 or not root.flags.c_contiguous or a.dtype != root.dtype
            or b.dtype != root.dtype or a.ndim != 1 or b.ndim != 1 or a.strides != (a.itemsize,)
            or b.strides != (b.itemsize,)):
        return None
    base = root.__array_interface__["data"][0]
    sa = (a.__array_interface__["data"][0] - base) // a.itemsize
    sb = (b.__array_interface__["data"][0] - base) // b.itemsize
    return root[sa:sb + b.size] if sb == sa + a.size else None


def _merge(copies: list[tuple[slice, Copy]]) -> list[tuple[slice, Copy]]:
    """Copies into adjacent slices of one buffer become one copy: scenario copies of a combined row array,
    view copies whose sources are adjacent in one array of one view spanning both."""
    merged: list[tuple[slice, Copy]] = []
    for sl, cp in copies:
        if merged and merged[-1][0].stop == sl.start and merged[-1][1].kind == cp.kind:
            psl, prev = merged[-1]
            src = None
            if cp.kind == SCENARIO:
                src = np.hstack([prev.src, cp.src])
            elif cp.kind == VIEW:
                src = _span(prev.src, cp.src)
            if src is not None:
                merged[-1] = (slice(psl.start, sl.stop), Copy(prev.connections + cp.connections, None, cp.kind, src))
                continue
        merged.append((sl, cp))
    return merged


def compile_plan(connections: Sequence[Connection], fmus: Mapping[str, Fmu], schedule: object,
                 plant_sizes: Mapping[str, int], sensors: object | None = None) -> ExchangePlan:
    """Resolve and compile ``connections`` (see the module docstring).

    ``schedule`` provides the scenario commands as (n_steps, size) arrays named like the connections'
    outputs; ``plant_sizes`` the size of each plant input (e.g. ``{"tau": 24}``); ``sensors`` the plant's
    preallocated sample (its fields' arrays are rewritten in place every step), or None: the fields are
    read from each step's sample."""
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
        for sl, cp in _merge([(slices[c.input], _copy(c, fmus, outputs, schedule, sensors)) for c in feeds]):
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
        plant_inputs.append((c.input, _copy(c, fmus, outputs, schedule, sensors)))
    # an FMU output is handed to the plant as its Get buffer itself; other sources through one shared array
    shared = np.zeros(sum(cp.connections[0].size for _, cp in plant_inputs if cp.kind != FMU))
    pos = 0
    for _, cp in plant_inputs:
        if cp.kind == FMU:
            cp.dst = cp.src
        else:
            cp.dst = shared[pos:pos + cp.connections[0].size]
            pos += cp.connections[0].size
    return ExchangePlan(stages, plant_inputs, outputs)


def _copy(c: Connection, fmus: Mapping[str, Fmu], outputs: Outputs, schedule: object,
          sensors: object | None = None) -> Copy:
    """The copy of one connection (its destination view is set by the caller)."""
    dst = None
    if c.source == "plant" and sensors is not None:
        view = getattr(sensors, c.output).reshape(-1)
        if not np.shares_memory(view, getattr(sensors, c.output)):
            raise ConnectionTableError(f"connection {c}: the plant's sensor {c.output!r} is not a contiguous array "
                                       "of its preallocated sample", "plant", "resolve")
        return Copy((c,), dst, VIEW, view)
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
SOURCE_CALL = {PLANT: "sensors", VIEW: "sensors", SCENARIO: "schedule", FMU: "get outputs"}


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
