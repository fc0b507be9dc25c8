"""Encoding and writing one batch of logged macro steps: the ``/signals`` messages, ``/tf``, ``/scene`` and the
``/log`` events, from the rows :class:`cosim.step_log.StepLogger` filled.

:class:`BatchWriter` owns everything the writing needs: the signal layout (declared on its
:class:`cosim.mcap_log.RunLogger`), the /tf tree, the footholds shown on /scene and the state of the /log
events. It is built from a :class:`BatchSpec`, plain picklable data, so that it can run in the process that
owns the MCAP writer: the run's own (:class:`cosim.step_log.LocalSink`) or a writer process
(:mod:`cosim.log_process`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from controller.description.model import rpy_matrix
from controller.interface import Status
from cosim.foxglove import TfTree, quat_from_rpy, scene_update
from cosim.log_schemas import timestamp_field
from cosim.mcap_log import RunLogger
from cosim.topics import TOPIC_CONTROLLER, TOPIC_PLANT, TOPIC_SCENE, TOPIC_SIGNALS, TOPIC_TF
from cosim.walk_metrics import STANCE, TOUCHDOWN

_QUIET_BITS = int(Status.NEW_SAMPLE)
FOOTHOLDS_PER_LEG = 3  # touch-down points of each leg kept on /scene
FOOTHOLD_SEPARATION = 0.01  # m: a touch-down point this close to the leg's last one is the same foothold
STATUS_LOG_PERIOD = 0.25  # s, shortest interval between two /log entries about the controller status


@dataclass(frozen=True)
class BatchSpec:
    """What a :class:`BatchWriter` needs, as plain data.

    ``h_ns``: the macro step (ns); ``tf_every``, ``scene_every``: write /tf, /scene and the events every this
    many steps; ``tf``: the URDF's /tf tree; ``shove``: the scenario's disturbance force at every ``scene_every``-th
    step (the steps the /log events look at: row ``k // scene_every`` for step k); ``groups``: the ``/signals`` groups and their fields' sizes, in row order of
    declaration; ``col``: each (group, field)'s columns in a row; ``n_legs``: legs of the robot.
    """

    h_ns: int
    tf_every: int
    scene_every: int
    tf: TfTree
    shove: np.ndarray
    groups: Mapping[str, Mapping[str, int]]
    col: Mapping[tuple[str, str], slice]
    n_legs: int


class BatchWriter:
    """Writes batches of logged rows into ``log`` (:meth:`write`), in the order the steps were logged."""

    def __init__(self, log: RunLogger, spec: BatchSpec):
        self.log, self.spec = log, spec
        self._col = spec.col
        self._n_legs = spec.n_legs
        self._tf = spec.tf
        self._state = {"status": 0, "shove_on": False, "status_next": 0}
        #: the last FOOTHOLDS_PER_LEG touch-down points of each leg (world frame), for /scene
        self._footholds: list[list[np.ndarray]] = [[] for _ in range(self._n_legs)]
        self._layout = log.add_signal_groups(TOPIC_SIGNALS, spec.groups)
        self._leaf_cols = [spec.col[(g, f)] for g, f, _ in self._layout.leaves]

    def write(self, ks: Sequence[int], rows: np.ndarray) -> None:
        """Encode and write the steps ``ks`` (macro step indices, ascending) whose rows are ``rows`` (one per
        step): every step's ``/signals`` message, ``/tf`` every ``tf_every`` steps, ``/scene`` and the events
        every ``scene_every`` steps; then the MCAP chunk is flushed if a flush period has passed."""
        if len(ks) == 0 or self.log.finished:
            return
        ks, col, log, spec = np.asarray(ks), self._col, self.log, self.spec
        t_ns = (ks * spec.h_ns).tolist()
        stamps = [timestamp_field(t) for t in t_ns]
        log.encoded_batch(TOPIC_SIGNALS, t_ns, self._layout.encode_rows([rows[:, c] for c in self._leaf_cols], stamps))
        tf = np.flatnonzero(ks % spec.tf_every == 0)
        if tf.size:  # the TF tree from the plant's body pose and joint angles
            pos, rpy = rows[tf, col[(TOPIC_PLANT, "body_pos")]], rows[tf, col[(TOPIC_PLANT, "body_rpy")]]
            t_tf = [t_ns[i] for i in tf]
            log.encoded_batch(TOPIC_TF, t_tf, self._tf.encoded_batch(t_tf, pos, quat_from_rpy(rpy.T).T,
                                                                  rows[tf, col[(TOPIC_PLANT, "q")]]))
        for i in np.flatnonzero(ks % spec.scene_every == 0):
            self._scene(t_ns[i], rows[i])
            self._events(t_ns[i], int(ks[i]), rows[i])
        log.maybe_flush(t_ns[-1])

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
        f = self.spec.shove[k // self.spec.scene_every]  # events are looked at every scene_every steps
        sh = bool(np.any(f != 0))
        if sh != state["shove_on"]:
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
