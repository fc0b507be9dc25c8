"""One preallocated sample of the plant's sensors, rewritten in place at every macro step.

``Robot3Plant.run(..., sensors=buffer)`` hands the exchange the same :class:`~plant_exudyn.config.Sensors`
object at every macro step, its arrays rewritten in place (valid until the next step: a caller that keeps a
sample copies it). Every floating-point field is a view of one contiguous float64 array
(:attr:`SensorBuffer.values`), in the order of :data:`FLOAT_FIELDS`, so a consumer that copies the sensors
every step (the co-simulation's exchange and run log) copies one block instead of one array per field, and
its views into the buffer stay valid for the whole run. The two flag fields (``in_contact``, ``foot_slip``)
are boolean arrays of their own, as in a fresh sample. The values are exactly those of a fresh sample
(``Robot3Plant.sensors``).
"""
from __future__ import annotations

import math

import numpy as np

from .config import Sensors

#: the float fields of a sample, in buffer order, with their shapes in joints (``"j"``) and legs (``"l"``)
FLOAT_FIELDS: tuple[tuple[str, tuple[str | int, ...]], ...] = (
    ("q", ("j",)), ("qd", ("j",)), ("body_pos", (3,)), ("body_rpy", (3,)), ("body_vel", (3,)),
    ("body_omega", (3,)), ("imu_rpy", (3,)), ("imu_omega", (3,)), ("foot_pos", ("l", 3)), ("foot_vel", ("l", 3)),
    ("contact_point", ("l", 3)), ("contact_force", ("l", 3)), ("payload_pos", (3,)), ("payload_vel", (3,)),
    ("body_contact_force", (3,)))
#: the boolean fields (one array each, length: the legs)
FLAG_FIELDS = ("in_contact", "foot_slip")


class SensorBuffer:
    """The preallocated sample of a plant with ``n_joints`` joints and ``n_legs`` legs (module docstring)."""

    def __init__(self, n_joints: int, n_legs: int):
        if n_joints < 1 or n_legs < 1:
            raise ValueError(f"SensorBuffer: n_joints = {n_joints} and n_legs = {n_legs} must be >= 1")
        dims = {"j": int(n_joints), "l": int(n_legs)}
        shapes = {name: tuple(dims.get(d, d) for d in shape) for name, shape in FLOAT_FIELDS}
        self.values = np.zeros(sum(math.prod(s) for s in shapes.values()))
        views, pos = {}, 0
        #: where each float field starts in :attr:`values`
        self.offsets: dict[str, int] = {}
        for name, shape in shapes.items():
            n = math.prod(shape)
            views[name] = self.values[pos:pos + n].reshape(shape)
            self.offsets[name] = pos
            pos += n
        flags = {name: np.zeros(dims["l"], dtype=bool) for name in FLAG_FIELDS}
        #: the sample the plant rewrites: every float field a view of :attr:`values`
        self.sensors = Sensors(t=0.0, **views, **flags)
        self.n_joints, self.n_legs = dims["j"], dims["l"]
