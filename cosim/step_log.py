"""What the master logs each macro step: the signal topics, /tf, /scene and /log events, in batches.

:class:`StepLogger` is built once per run from views of the exchanged buffers (FMU outputs, the
actuators' received duty, the applied torque) and the schedule. Per macro step, :meth:`StepLogger.write`
copies the exchanged buffers and the plant's sensors into one row of a preallocated array (one
``np.concatenate`` into that row, while the sensors the plant just computed are still in the caches).
Every ``batch`` steps (:data:`BATCH_STEPS`), and at the end of the run, :meth:`StepLogger.flush` encodes
the batch's messages with numpy (:meth:`cosim.signal_groups.CombinedLayout.encode_rows`: one ``/signals``
message per step with every group, :meth:`cosim.foxglove.TfTree.encoded_batch`) and hands them to the
:class:`RunLogger`. Doing the logging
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
from typing import Any, Mapping, Sequence

import numpy as np

from controller.description import RobotDescription
from controller.description.model import rpy_matrix
from controller.interface import Status
from cosim.foxglove import TfTree, quat_from_rpy, scene_update
from cosim.log_schemas import timestamp_field
from cosim.mcap_log import RunLogger
from cosim.walk_metrics import STANCE, TOUCHDOWN
from cosim.topics import TOPIC_CONTROLLER, TOPIC_PLANT, TOPIC_SCENE, TOPIC_SIGNALS, TOPIC_TF

#: macro steps per batch (0.2 s of simulated time at h = 1 ms): each batch's encoding and writing starts cold
#: (measured in the shove: logging 23 % of the plant's time with batches of 20 steps, 18 % with 50, 11 % with
#: 200, no better with 500 or 1000); a live run uses small batches instead (cosim.run.LIVE_BATCH_STEPS)
BATCH_STEPS = 200
#: a topic's fields: (field, size, source) with source a buffer view copied every step or the name of a
#: ``Sensors`` attribute of the plant (the master derives them from cosim.connections.logged_signals)
Topics = Mapping[str, Sequence[tuple[str, int, "np.ndarray | str"]]]


_QUIET_BITS = int(Status.NEW_SAMPLE)
FOOTHOLDS_PER_LEG = 3  # touch-down points of each leg kept on /scene
FOOTHOLD_SEPARATION = 0.01  # m: a touch-down point this close to the leg's last one is the same foothold
STATUS_LOG_PERIOD = 0.25  # s, shortest interval between two /log entries about the controller status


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

    def __init__(self, log: RunLogger, robot: RobotDescription, schedule: Any, h: float, topics: Topics,
                 tf_rate: float, scene_rate: float, batch: int = BATCH_STEPS):
        if batch < 1:
            raise ValueError(f"batch = {batch} steps must be >= 1")
        self.log, self.schedule = log, schedule
        self.h_ns = int(round(h * 1e9))
        self.tf_every = max(1, int(round(1.0 / (tf_rate * h))))
        self.scene_every = max(1, int(round(1.0 / (scene_rate * h))))
        self._last_k = schedule.n_steps - 1
        self._tf = TfTree.from_robot(robot)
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
        self._rows = np.empty((batch, width))
        self._row0, self._row_bytes = self._rows.ctypes.data, self._rows.strides[0]
        self._no_attrs = not attrs  # every field is a buffer (gather_sources)
        self._ks: list[int] = []
        self._n_legs = len(robot.legs)
        self._state = {"status": 0, "shove_on": False, "status_next": 0}
        #: the last FOOTHOLDS_PER_LEG touch-down points of each leg (world frame), for /scene
        self._footholds: list[list[np.ndarray]] = [[] for _ in range(self._n_legs)]
        self._layout = log.add_signal_groups(TOPIC_SIGNALS, {topic: {name: size for name, size, _ in fields}
                                                             for topic, fields in topics.items()})
        self._leaf_cols = [col[(g, f)] for g, f, _ in self._layout.leaves]

    def gather_sources(self) -> list[tuple[np.ndarray, int]] | None:
        """The row's sources as (buffer, offset in the row) when every field is a buffer (no sensor read by
        name): a compiled exchange then copies them into :meth:`next_row` itself and calls :meth:`commit`."""
        if not self._no_attrs:
            return None
        out, pos = [], 0
        for a in self._owners:
            out.append((a, pos))
            pos += a.size
        return out

    def next_row(self) -> int:
        """The address of the row the next step is written to (:meth:`gather_sources`)."""
        return self._row0 + len(self._ks) * self._row_bytes

    def commit(self, k: int) -> None:
        """Macro step ``k``'s row has been written at :meth:`next_row`: keep it (flush a full batch)."""
        self._ks.append(k)
        if len(self._ks) == len(self._rows) or k == self._last_k:
            self.flush()

    def write(self, k: int, s: Any) -> None:
        """Log macro step ``k`` (time k h) with the plant's sensors ``s``: one copy of the exchanged buffers
        and the sensors (still in the caches: the plant just made them) into the batch's next row."""
        np.concatenate(self._owners + self._sensors(s), axis=None, out=self._rows[len(self._ks)])
        self.commit(k)

    def flush(self) -> None:
        """Encode and write the buffered steps (called every ``batch`` steps, at the last step, and by
        :meth:`close` and :meth:`fatal`)."""
        n = len(self._ks)
        if n == 0 or self.log.finished:
            return
        ks, rows, col, log = np.array(self._ks), self._rows[:n], self._col, self.log
        t_ns = (ks * self.h_ns).tolist()
        stamps = [timestamp_field(t) for t in t_ns]
        log.encoded_batch(TOPIC_SIGNALS, t_ns, self._layout.encode_rows([rows[:, c] for c in self._leaf_cols], stamps))
        tf = np.flatnonzero(ks % self.tf_every == 0)
        if tf.size:  # the TF tree from the plant's body pose and joint angles
            pos, rpy = rows[tf, col[(TOPIC_PLANT, "body_pos")]], rows[tf, col[(TOPIC_PLANT, "body_rpy")]]
            t_tf = [t_ns[i] for i in tf]
            log.encoded_batch(TOPIC_TF, t_tf, self._tf.encoded_batch(t_tf, pos, quat_from_rpy(rpy.T).T,
                                                                  rows[tf, col[(TOPIC_PLANT, "q")]]))
        for i in np.flatnonzero(ks % self.scene_every == 0):
            self._scene(t_ns[i], rows[i])
            self._events(t_ns[i], int(ks[i]), rows[i])
        self._ks.clear()
        log.maybe_flush(t_ns[-1])

    def close(self) -> None:
        """Write what is buffered (the run ended)."""
        self.flush()

    def fatal(self, k: int, message: str, component: str) -> None:
        """The run stopped at step ``k``: the buffered steps, then a FATAL /log entry."""
        self.flush()
        if not self.log.finished:
            self.log.log(k * self.h_ns, "FATAL", message, name=f"robot3.{component or 'cosim'}")

    def _value(self, row: np.ndarray, name: str) -> np.ndarray | None:
        sl = self._col.get((TOPIC_CONTROLLER, name))
        return None if sl is None else row[sl]

    def _scene(self, t_ns: int, row: np.ndarray) -> None:
        col = self._col
        cp = row[col[(TOPIC_PLANT, "contact_point")]].reshape(self._n_legs, 3)
        cf = row[col[(TOPIC_PLANT, "contact_force")]].reshape(self._n_legs, 3)
        inc = row[col[(TOPIC_PLANT, "in_contact")]] > 0.5
        body_pos = row[col[(TOPIC_PLANT, "body_pos")]]
        cop = self._value(row, "cop")
        cop_world = None
        if cop is not None and np.any(inc):
            ground_z = float(np.mean(cp[inc, 2]))
            cop_world = np.array([body_pos[0] + cop[0], body_pos[1] + cop[1], ground_z])
        targets, footholds = self._walk_points(row, cp, inc, body_pos)
        self.log.foxglove(TOPIC_SCENE, t_ns, scene_update(t_ns, cp, cf, inc, cop_world, targets, footholds))

    def _walk_points(self, row: np.ndarray, cp: np.ndarray, inc: np.ndarray, body_pos: np.ndarray
                     ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The swing feet's targets (the controller's foot_target of the legs in lift-off, swing or touch-down,
        body frame, placed in the world with the plant's true body pose) and the recent touch-down points (the
        true contact point of a leg in touch-down once its foot touches), or None without the gait's outputs."""
        state, target = self._value(row, "leg_state"), self._value(row, "foot_target")
        if state is None or target is None:
            return None, None
        s = np.rint(state).astype(int)
        rot = rpy_matrix(row[self._col[(TOPIC_PLANT, "body_rpy")]])
        world = body_pos + target.reshape(self._n_legs, 3) @ rot.T
        swinging = s != STANCE
        for k in np.flatnonzero((s == TOUCHDOWN) & inc):
            held = self._footholds[k]
            if not held or np.linalg.norm(held[-1][:2] - cp[k, :2]) > FOOTHOLD_SEPARATION:
                held.append(cp[k].copy())
                del held[:-FOOTHOLDS_PER_LEG]
        pts = [p for held in self._footholds for p in held]
        return world[swinging], (np.array(pts) if pts else None)

    def _events(self, t_ns: int, k: int, row: np.ndarray) -> None:
        """/log entries for shove onsets/ends and changes of the controller's status bits (degraded modes)."""
        state = self._state
        sh = bool(np.any(self.schedule.shove[k] != 0))
        if sh != state["shove_on"]:
            f = self.schedule.shove[k]
            self.log.log(t_ns, "INFO", f"shove {'start' if sh else 'end'}: force {np.round(f, 3).tolist()} N",
                         "robot3.scenario")
            state["shove_on"] = sh
        st = self._value(row, "status")
        if st is None:
            return
        bits = int(round(float(st[0]))) & ~_QUIET_BITS
        # at most one status entry per STATUS_LOG_PERIOD: flags that chatter (e.g. a residual at its
        # tolerance) would otherwise flood the Log panel; the full status is in /controller every step
        if bits != state["status"] and t_ns >= state["status_next"]:
            state["status_next"] = t_ns + int(STATUS_LOG_PERIOD * 1e9)
            on = Status(bits & ~state["status"])
            off = Status(state["status"] & ~bits)
            parts = []
            if on:
                parts.append("set " + "|".join(b.name for b in Status if b and b in on))
            if off:
                parts.append("cleared " + "|".join(b.name for b in Status if b and b in off))
            level = "WARNING" if on else "INFO"
            self.log.log(t_ns, level, "controller status: " + "; ".join(parts), "robot3.controller")
            state["status"] = bits
