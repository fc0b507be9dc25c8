"""What the master logs each macro step: the signal topics, /tf, /scene and /log events, in batches.

:class:`StepLogger` is built once per run from views of the exchanged buffers (FMU outputs, the
actuators' received duty, the applied torque) and the schedule. Per macro step, :meth:`StepLogger.write`
copies the exchanged buffers and the plant's sensors into one row of a preallocated array (one
``np.concatenate`` into that row, while the sensors the plant just computed are still in the caches).
Every ``batch`` steps (:data:`BATCH_STEPS`), and at the end of the run, :meth:`StepLogger.flush` hands
the batch to its sink: :class:`LocalSink` encodes and writes it at once (:class:`cosim.batch_writer.BatchWriter`:
one ``/signals`` message per step with every group, ``/tf``, ``/scene`` and the /log events), a writer
process's sink (:class:`cosim.log_process.ProcessRunLogger`) passes it to the process that owns the MCAP
writer and goes on with the next row buffer. Doing the logging
work in bursts keeps it out of the plant solver's way: run between two solver steps, the same Python code
runs about four times slower (its caches are cold; measured in docs/logging.md).

Signal groups of the ``/signals`` message (every macro step), as :func:`cosim.connections.logged_signals`
declares them: ``/plant``
(sensors, the actuators' torque, the disturbance's wrench), ``/controller`` (every controller output and
every input it received but q, qd: the commands and the IMU), ``/actuators`` (every actuator output and the
duty it received);
``/tf`` at ``tf_rate``; ``/scene`` and the /log events (shove onsets and ends, controller status changes)
at ``scene_rate``. A killed run loses at most the batch in progress and what came after the logger's last
flush.
"""
from __future__ import annotations

import operator
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

from controller.description import RobotDescription
from cosim.batch_writer import BatchSpec, BatchWriter
from cosim.foxglove import TfTree
from cosim.mcap_log import RunLogger

#: macro steps per batch (0.2 s of simulated time at h = 1 ms): each batch's encoding and writing starts cold
#: (measured in the shove: logging 23 % of the plant's time with batches of 20 steps, 18 % with 50, 11 % with
#: 200, no better with 500 or 1000); a live run uses small batches instead (cosim.run.LIVE_BATCH_STEPS)
BATCH_STEPS = 200
#: a topic's fields: (field, size, source) with source a buffer view copied every step or the name of a
#: ``Sensors`` attribute of the plant (the master derives them from cosim.connections.logged_signals)
Topics = Mapping[str, Sequence[tuple[str, int, "np.ndarray | str"]]]


class BatchSink(Protocol):
    """Where a :class:`StepLogger`'s full batches go: ``rows`` is the (batch, width) buffer the next batch is
    written into; ``submit(ks, n)`` takes the first ``n`` rows of it as the steps ``ks`` and returns the buffer
    for the batch after (the same one, or another while this one is being written)."""

    rows: np.ndarray

    def submit(self, ks: Sequence[int], n: int) -> np.ndarray: ...


class LocalSink:
    """The batch encoded and written at once, in this process, by a :class:`BatchWriter` on ``log``."""

    def __init__(self, log: RunLogger, spec: BatchSpec, batch: int, width: int):
        self.writer = BatchWriter(log, spec)
        self.rows = np.empty((batch, width))

    def submit(self, ks: Sequence[int], n: int) -> np.ndarray:
        self.writer.write(ks, self.rows[:n])
        return self.rows


def open_sink(log: Any, spec: BatchSpec, batch: int, width: int) -> BatchSink:
    """The sink of ``log``: its own (a writer process's logger has ``batch_sink``), else a :class:`LocalSink`."""
    own = getattr(log, "batch_sink", None)
    return own(spec, batch, width) if own is not None else LocalSink(log, spec, batch, width)


def _owner(view: np.ndarray) -> tuple[np.ndarray, int]:
    """The 1-D array whose memory ``view`` is a contiguous slice of, and the slice's start (else the view
    itself): views of one FMU port then cost one copy per step together."""
    a = view
    while isinstance(a.base, np.ndarray):
        a = a.base
    ok = (a is not view and a.ndim == 1 and a.flags.c_contiguous and a.dtype == view.dtype and view.ndim == 1
          and view.strides == (view.itemsize,))
    if ok:
        start = (view.__array_interface__["data"][0] - a.__array_interface__["data"][0]) // view.itemsize
        if 0 <= start and start + view.size <= a.size:
            return a, int(start)
    return view, 0


class StepLogger:
    """Per-step logging of one run into ``log``.

    ``topics``: every signal topic's fields and their sources (:data:`Topics`); /plant must hold the
    sensors the /tf tree and /scene read (body_pos, body_rpy, q, contact_point, contact_force, in_contact);
    ``schedule``: the scenario's shove (for the /log events).
    """

    def __init__(self, log: "RunLogger | Any", robot: RobotDescription, schedule: Any, h: float, topics: Topics,
                 tf_rate: float, scene_rate: float, batch: int = BATCH_STEPS):
        if batch < 1:
            raise ValueError(f"batch = {batch} steps must be >= 1")
        self.log, self.schedule = log, schedule
        self._last_k = schedule.n_steps - 1
        # every buffered source, grouped by the buffer it views (one copy per buffer and step), then the
        # plant's sensors of the step (new arrays every step)
        owners: list[np.ndarray] = []
        col: dict[tuple[str, str], slice] = {}
        width = 0
        starts: dict[int, int] = {}
        sensors: list[tuple[str, str, int]] = []
        self._fields: dict[str, list[str]] = {}
        for topic, fields in topics.items():
            names = self._fields.setdefault(topic, [])
            for name, size, src in fields:
                if name in names:
                    raise ValueError(f"{topic} field {name!r} declared twice (cosim.connections.logged_signals)")
                names.append(name)
                if isinstance(src, str):
                    sensors.append((topic, name, size))
                    continue
                v = np.asarray(src)
                owner, start = _owner(v)
                if id(owner) not in starts:
                    starts[id(owner)] = width
                    owners.append(owner)
                    width += owner.size
                a = starts[id(owner)] + start
                col[(topic, name)] = slice(a, a + v.size)
        for topic, name, size in sensors:
            col[(topic, name)] = slice(width, width + size)
            width += size
        self._owners, self._col = tuple(owners), col
        attrs = [src for fields in topics.values() for _, _, src in fields if isinstance(src, str)]
        if len(attrs) > 1:
            self._sensors = operator.attrgetter(*attrs)
        else:  # one field, or none (the plant's sample is a preallocated buffer: its views are owners above)
            self._sensors = (lambda s: (getattr(s, attrs[0]),)) if attrs else (lambda s: ())
        scene_every = max(1, int(round(1.0 / (scene_rate * h))))
        spec = BatchSpec(h_ns=int(round(h * 1e9)), tf_every=max(1, int(round(1.0 / (tf_rate * h)))),
                         scene_every=scene_every, tf=TfTree.from_robot(robot),
                         shove=np.array(np.asarray(schedule.shove, dtype=float)[::scene_every]),
                         groups={topic: {name: size for name, size, _ in fields} for topic, fields in topics.items()},
                         col=col, n_legs=len(robot.legs))
        self._h_ns = spec.h_ns
        self._sink = open_sink(log, spec, batch, width)
        self._use(self._sink.rows)
        self._no_attrs = not attrs  # every field is a buffer (gather_sources)
        self._ks: list[int] | range = []  # the buffered steps (a range where a compiled exchange wrote them)
        self._k0 = 0  # the step in the buffer's first row (a compiled exchange writes row k - k0)
        self._gathered = False  # a compiled exchange writes the rows (gather_base, written_through)

    def _use(self, rows: np.ndarray) -> None:
        """Write the next batch into ``rows``."""
        self._rows = rows
        self._row0, self._row_bytes = rows.ctypes.data, rows.strides[0]

    def gather_sources(self) -> list[tuple[np.ndarray, int]] | None:
        """The row's sources as (buffer, offset in the row) when every field is a buffer (no sensor read by
        name): a compiled exchange then copies them into the rows itself (:meth:`gather_base`)."""
        if not self._no_attrs:
            return None
        out, pos = [], 0
        for a in self._owners:
            out.append((a, pos))
            pos += a.size
        return out

    def gather_base(self) -> tuple[int, int, int, int]:
        """For a compiled exchange that writes the rows itself (:meth:`gather_sources`): (the address of the
        buffer's first row, the step it holds, the step after which the buffer is full, the row stride in
        bytes). Step k goes to ``address + (k - first) * stride``; once the full step is written, call
        :meth:`written_through`, which hands the batch over and returns the next buffer's tuple."""
        self._gathered = True
        return self._row0, self._k0, min(self._k0 + len(self._rows) - 1, self._last_k), self._row_bytes

    def written_through(self, k: int) -> tuple[int, int, int, int]:
        """Steps ``first`` .. ``k`` of :meth:`gather_base` are in their rows: flush them; the next buffer's
        :meth:`gather_base`."""
        self._ks = range(self._k0, k + 1)
        self.flush()
        return self.gather_base()

    def sync(self, k_next: int) -> None:
        """The steps before ``k_next`` are written (the run ended there): those of a compiled exchange's
        buffer are kept for the :meth:`close` or :meth:`fatal` that follows."""
        if self._gathered and k_next > self._k0:
            self._ks = range(self._k0, min(k_next, self._k0 + len(self._rows)))

    def write(self, k: int, s: Any) -> None:
        """Log macro step ``k`` (time k h) with the plant's sensors ``s``: one copy of the exchanged buffers
        and the sensors (still in the caches: the plant just made them) into the batch's next row (a full
        batch is flushed)."""
        ks = self._ks
        np.concatenate(self._owners + self._sensors(s), axis=None, out=self._rows[len(ks)])
        ks.append(k)
        if len(ks) == len(self._rows) or k == self._last_k:
            self.flush()

    def flush(self) -> None:
        """Hand the buffered steps to the sink (called every ``batch`` steps, at the last step, and by
        :meth:`close` and :meth:`fatal`)."""
        n = len(self._ks)
        if n == 0 or self.log.finished:
            return
        ks, self._ks = self._ks, []
        self._k0 = ks[-1] + 1
        self._use(self._sink.submit(ks, n))

    def close(self) -> None:
        """Write what is buffered (the run ended)."""
        self.flush()

    def fatal(self, k: int, message: str, component: str) -> None:
        """The run stopped at step ``k``: the buffered steps, then a FATAL /log entry."""
        self.flush()
        if not self.log.finished:
            self.log.log(k * self._h_ns, "FATAL", message, name=f"robot3.{component or 'cosim'}")
