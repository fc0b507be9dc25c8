"""Foxglove messages of the run log: /tf (foxglove.FrameTransforms), /scene (foxglove.SceneUpdate), /log
(foxglove.Log), built as foxglove-sdk's typed messages (``foxglove.messages``) and encoded by the SDK with
the official protobuf schemas (docs/logging.md).

Poses use the robot description's frames: ``world`` (inertial N, z up), ``body`` and every URDF link, so
Foxglove's URDF layer and 3D panel show the robot from ``robot3.urdf``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields as dataclass_fields
from typing import Sequence

import numpy as np
from foxglove.messages import (ArrowPrimitive, Color, Duration, FrameTransform, FrameTransforms, LinePrimitive,
                               LinePrimitiveLineType, Log, LogLevel, Point3, Pose, Quaternion, SceneEntity,
                               SceneUpdate, SpherePrimitive, Timestamp, Vector3)

from controller.description import RobotDescription
from cosim.log_schemas import timestamp_body, varint

WORLD_FRAME = "world"

#: our level names -> foxglove.LogLevel
LOG_LEVEL = {"DEBUG": LogLevel.Debug, "INFO": LogLevel.Info, "WARNING": LogLevel.Warning,
             "ERROR": LogLevel.Error, "FATAL": LogLevel.Fatal}
_IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_ORIGIN = Vector3(x=0.0, y=0.0, z=0.0)


def stamp(t_ns: int) -> Timestamp:
    """Foxglove time from integer nanoseconds (>= 0)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


def _quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method, w >= 0)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s])
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = np.array([0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s])
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = np.array([(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = np.array([(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s])
    if q[3] < 0.0:
        q = -q
    return q / np.linalg.norm(q)


def quat_from_rpy(rpy: Sequence[float]) -> np.ndarray:
    """Quaternion (x, y, z, w) of ZYX angles (roll, pitch, yaw): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(rpy[0] / 2), np.sin(rpy[0] / 2)
    cp, sp = np.cos(rpy[1] / 2), np.sin(rpy[1] / 2)
    cy, sy = np.cos(rpy[2] / 2), np.sin(rpy[2] / 2)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of quaternion arrays (..., 4) in (x, y, z, w) order."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _vec(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


@dataclass
class TfTree:
    """Precomputed parent -> child transforms of the URDF tree, evaluated for joint angles q.

    For joint j: T_parent_child(q) = (origin_xyz, origin_rot) * Rot(axis_j, q_j), the same composition as
    :meth:`RobotDescription.link_poses` (the paper's eq. 3) but per edge, vectorised over the 24 joints.
    """

    parents: tuple[str, ...]
    children: tuple[str, ...]
    index: np.ndarray  # q index per joint edge
    origin: np.ndarray  # (24, 3)
    q_origin: np.ndarray  # (24, 4)
    axis: np.ndarray  # (24, 3)
    fixed_parents: tuple[str, ...]  # foot edges (fixed joints)
    fixed_children: tuple[str, ...]
    fixed_offset: np.ndarray  # (6, 3)

    def __post_init__(self) -> None:
        self._edges = [(p, c, _vec(o)) for p, c, o in zip(self.parents, self.children, self.origin)]
        self._fixed = [(p, c, _vec(o)) for p, c, o in zip(self.fixed_parents, self.fixed_children, self.fixed_offset)]
        self.frames = ([(WORLD_FRAME, "body")] + list(zip(self.parents, self.children))
                       + list(zip(self.fixed_parents, self.fixed_children)))
        # constant parts of the /tf template: every translation but the body's, the feet's identity rotations
        self._const_translation = np.concatenate([np.zeros((1, 3)), self.origin, self.fixed_offset])
        self._const_rotation = np.tile([0.0, 0.0, 0.0, 1.0], (len(self.frames), 1))
        # left-multiplication matrices L(a): a (x) b = L(a) b for the joint origins' quaternions (x, y, z, w)
        x, y, z, w = self.q_origin.T
        self._left = np.stack([np.stack([w, -z, y, x], -1), np.stack([z, w, -x, y], -1),
                               np.stack([-y, x, w, z], -1), np.stack([-x, -y, -z, w], -1)], axis=1)
        self._templates: dict[int, _TransformsTemplate] = {}

    def __reduce__(self):
        """Pickled as its fields (the caches built by ``__post_init__`` hold foxglove-sdk objects, which do not
        pickle): a batch writer in another process rebuilds the same tree."""
        return (type(self), tuple(getattr(self, f.name) for f in dataclass_fields(self)))

    @classmethod
    def from_robot(cls, robot: RobotDescription) -> "TfTree":
        joints = robot.joints
        return cls(
            parents=tuple(j.parent for j in joints), children=tuple(j.child for j in joints),
            index=np.array([j.index for j in joints]), origin=np.array([j.origin_xyz for j in joints]),
            q_origin=np.array([_quat_from_matrix(j.origin_rot) for j in joints]),
            axis=np.array([j.axis for j in joints]),
            fixed_parents=tuple(leg.foot_parent for leg in robot.legs),
            fixed_children=tuple(leg.foot_link for leg in robot.legs),
            fixed_offset=np.array([leg.foot_offset for leg in robot.legs]))

    def transforms(self, t_ns: int, body_pos: np.ndarray, body_quat: np.ndarray, q: np.ndarray) -> FrameTransforms:
        """One FrameTransforms: world -> body, then every joint edge and foot edge of the tree, all at t_ns."""
        ts = stamp(t_ns)
        bp, bq = np.asarray(body_pos, dtype=float).tolist(), np.asarray(body_quat, dtype=float).tolist()
        out = [FrameTransform(timestamp=ts, parent_frame_id=WORLD_FRAME, child_frame_id="body",
                              translation=Vector3(x=bp[0], y=bp[1], z=bp[2]),
                              rotation=Quaternion(x=bq[0], y=bq[1], z=bq[2], w=bq[3]))]
        for (par, chi, tr), r in zip(self._edges, self._rotations(q).tolist()):
            out.append(FrameTransform(timestamp=ts, parent_frame_id=par, child_frame_id=chi, translation=tr,
                                      rotation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3])))
        for par, chi, tr in self._fixed:
            out.append(FrameTransform(timestamp=ts, parent_frame_id=par, child_frame_id=chi, translation=tr,
                                      rotation=_IDENTITY))
        return FrameTransforms(transforms=out)

    def _rotations(self, q: np.ndarray) -> np.ndarray:
        """(24, 4) quaternions q_origin (x) q_axis(q) of the joint edges (eq. 3 per edge)."""
        half = 0.5 * np.asarray(q, dtype=float)[self.index]
        p = np.empty((len(half), 4))
        p[:, :3] = self.axis * np.sin(half)[:, None]
        p[:, 3] = np.cos(half)
        return _quat_mul(self.q_origin, p)

    def encoded_batch(self, t_ns: Sequence[int], body_pos: np.ndarray, body_quat: np.ndarray,
                      q: np.ndarray) -> list[bytes]:
        """FrameTransforms payloads of many times at once (rows of ``body_pos`` (T, 3), ``body_quat`` (T, 4),
        ``q`` (T, n_joints)): the same messages as :meth:`transforms` encodes, written as protobuf from a
        byte template per time-stamp length (every number, zeros included, written explicitly; the field
        layout is checked against foxglove-sdk's schema when the template is built). Per message only the
        time stamps, the body's translation and the body's and joints' rotations are filled in."""
        T = len(t_ns)
        if T == 0:
            return []
        half = 0.5 * np.asarray(q, dtype=float)[:, self.index]
        p = np.empty((T, len(self.index), 4))
        p[..., :3] = self.axis * np.sin(half)[..., None]
        p[..., 3] = np.cos(half)
        data = np.empty((T, 3 + 4 * (1 + len(self.index))))  # body translation, body and joint rotations
        data[:, :3] = body_pos
        data[:, 3:7] = body_quat
        data[:, 7:] = np.einsum("nij,tnj->tni", self._left, p).reshape(T, -1)
        data_u8 = data.view(np.uint8)
        stamps = [timestamp_body(t) for t in t_ns]
        out: list[bytes] = [b""] * T
        for n in set(map(len, stamps)):
            idx = [i for i, st in enumerate(stamps) if len(st) == n]
            tpl = self._templates.get(n)
            if tpl is None:
                tpl = self._templates[n] = _TransformsTemplate(self.frames, n, self._const_translation,
                                                               self._const_rotation, 1 + len(self.index))
            buf = np.tile(tpl.row, (len(idx), 1))
            buf[:, tpl.data_pos] = data_u8 if len(idx) == T else data_u8[idx]
            if n:
                ts = np.frombuffer(b"".join(stamps[i] for i in idx), dtype=np.uint8).reshape(len(idx), n)
                buf[:, tpl.stamp_pos] = np.tile(ts, (1, len(self.frames)))
            blob, L = buf.tobytes(), buf.shape[1]
            for j, i in enumerate(idx):
                out[i] = blob[j * L:(j + 1) * L]
        return out


#: protobuf field numbers the template encoder writes, by message (checked against the SDK's schema)
_TF_FIELDS = {"foxglove.FrameTransforms": {"transforms": 1},
              "foxglove.FrameTransform": {"timestamp": 1, "parent_frame_id": 2, "child_frame_id": 3,
                                          "translation": 4, "rotation": 5},
              "foxglove.Vector3": {"x": 1, "y": 2, "z": 3}, "foxglove.Quaternion": {"x": 1, "y": 2, "z": 3, "w": 4},
              "google.protobuf.Timestamp": {"seconds": 1, "nanos": 2}}


def _check_tf_schema() -> None:
    """The field numbers of foxglove-sdk's FrameTransforms schema are those the template writes."""
    from google.protobuf import descriptor_pb2

    fds = descriptor_pb2.FileDescriptorSet.FromString(FrameTransforms.get_schema().data)
    found = {f"{fd.package}.{m.name}": {fl.name: fl.number for fl in m.field}
             for fd in fds.file for m in fd.message_type}
    for name, fields in _TF_FIELDS.items():
        if any(found.get(name, {}).get(k) != v for k, v in fields.items()):
            raise RuntimeError(f"foxglove-sdk's {name} schema has fields {found.get(name)}, not {fields}: the /tf "
                               "template encoder (cosim.foxglove) must follow it")


class _TransformsTemplate:
    """The bytes of one FrameTransforms message over ``frames`` with a time stamp of ``stamp_len`` bytes and
    the constant translations and rotations written in: a row plus the byte positions of the time stamps
    and of the doubles that change (the first frame's translation, the rotations of the first ``n_var_rot``
    frames)."""

    def __init__(self, frames: Sequence[tuple[str, str]], stamp_len: int, translation: np.ndarray,
                 rotation: np.ndarray, n_var_rot: int):
        _check_tf_schema()
        msg, stamp_pos, data_pos = bytearray(), [], []

        def field(tag: int, payload_len: int) -> None:
            msg.extend(varint(tag) + varint(payload_len))

        def doubles(tags: Sequence[int], values: np.ndarray, variable: bool) -> None:
            for tag, v in zip(tags, values):
                msg.append(tag)
                if variable:
                    data_pos.extend(range(len(msg), len(msg) + 8))
                msg.extend(np.float64(v).tobytes())

        for i, (parent, child) in enumerate(frames):
            pb, cb = parent.encode(), child.encode()
            parts = (stamp_len, len(pb), len(cb), 27, 36)  # payload sizes of fields 1..5
            field(0x0A, sum(1 + len(varint(n)) + n for n in parts))  # FrameTransforms.transforms
            field(0x0A, stamp_len)  # timestamp
            stamp_pos.extend(range(len(msg), len(msg) + stamp_len))
            msg.extend(bytes(stamp_len))
            field(0x12, len(pb))
            msg.extend(pb)
            field(0x1A, len(cb))
            msg.extend(cb)
            field(0x22, 27)  # translation: x y z, each tag + 8 bytes
            doubles((0x09, 0x11, 0x19), translation[i], i == 0)
            field(0x2A, 36)  # rotation: x y z w
            doubles((0x09, 0x11, 0x19, 0x21), rotation[i], i < n_var_rot)
        self.row = np.frombuffer(bytes(msg), dtype=np.uint8)
        self.stamp_pos = np.array(stamp_pos, dtype=np.intp)
        self.data_pos = np.array(data_pos, dtype=np.intp)



def _arrow_pose(tail, direction) -> Pose:
    """Pose of an arrow primitive: tail at ``tail``, +x rotated onto ``direction`` (shortest arc)."""
    dx, dy, dz = (float(v) for v in direction)
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n < 1e-12:
        dx, dy, dz, n = 1.0, 0.0, 0.0, 1.0
    dx, dy, dz = dx / n, dy / n, dz / n
    # quaternion of the rotation e_x -> d: (e_x x d, 1 + e_x.d), normalised
    w = 1.0 + dx
    x, y, z = 0.0, -dz, dy
    if w < 1e-9:  # d = -e_x: half turn about z
        x, y, z, w = 0.0, 0.0, 1.0, 0.0
    m = math.sqrt(x * x + y * y + z * z + w * w)
    return Pose(position=Vector3(x=float(tail[0]), y=float(tail[1]), z=float(tail[2])),
                orientation=Quaternion(x=x / m, y=y / m, z=z / m, w=w / m))


def _convex_hull_xy(points: np.ndarray) -> np.ndarray:
    """Indices of the 2-D convex hull (counter-clockwise, Andrew's monotone chain)."""
    pts = np.asarray(points).tolist()
    idx = sorted(range(len(pts)), key=lambda i: (pts[i][0], pts[i][1]))
    if len(idx) <= 2:
        return np.array(idx, dtype=int)

    def cross(o, a, b):
        return (pts[a][0] - pts[o][0]) * (pts[b][1] - pts[o][1]) - (pts[a][1] - pts[o][1]) * (pts[b][0] - pts[o][0])

    lower: list[int] = []
    for i in idx:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(idx):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return np.array(lower[:-1] + upper[:-1], dtype=int)


FORCE_SCALE = 0.004  # m of arrow per N of foot force (a 22 N stance load draws as ~9 cm)


_ARROW_COLOR = Color(r=1.0, g=0.45, b=0.0, a=1.0)
_POLYGON_COLOR = Color(r=0.1, g=0.6, b=1.0, a=1.0)
_COP_COLOR = Color(r=0.9, g=0.0, b=0.3, a=1.0)
_COP_SIZE = Vector3(x=0.025, y=0.025, z=0.025)
_WORLD_POSE = Pose(position=_ORIGIN, orientation=_IDENTITY)
_FOREVER = Duration(sec=0, nsec=0)


_TARGET_COLOR = Color(r=0.2, g=0.4, b=1.0, a=0.9)
_FOOTHOLD_COLOR = Color(r=0.1, g=0.75, b=0.2, a=0.9)
_TARGET_SIZE = Vector3(x=0.018, y=0.018, z=0.018)
_FOOTHOLD_SIZE = Vector3(x=0.014, y=0.014, z=0.014)


def scene_update(t_ns: int, contact_point: np.ndarray, contact_force: np.ndarray, in_contact: np.ndarray,
                 cop_world: np.ndarray | None, targets: np.ndarray | None = None,
                 footholds: np.ndarray | None = None) -> SceneUpdate:
    """SceneUpdate: one arrow per loaded foot (ground force on the foot), the COP sphere, the support polygon;
    when walking also the swing feet's targets (blue spheres) and the recent touch-down points (green), both
    world-frame points (k, 3)."""
    cp = np.asarray(contact_point, dtype=float).tolist()
    cf = np.asarray(contact_force, dtype=float).tolist()
    loaded = [bool(c) for c in in_contact]
    arrows = []
    for k in range(len(cp)):
        fx, fy, fz = cf[k]
        mag = math.sqrt(fx * fx + fy * fy + fz * fz)
        if loaded[k] and mag > 1e-6:
            length = FORCE_SCALE * mag
            arrows.append(ArrowPrimitive(pose=_arrow_pose(cp[k], cf[k]), shaft_length=0.8 * length,
                                         shaft_diameter=0.006, head_length=0.2 * length, head_diameter=0.014,
                                         color=_ARROW_COLOR))
    stance = [k for k in range(len(cp)) if loaded[k]]
    lines = []
    if len(stance) >= 2:
        hull = _convex_hull_xy(np.array([cp[k] for k in stance]))
        lines.append(LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=_WORLD_POSE, thickness=0.004,
                                   scale_invariant=False, color=_POLYGON_COLOR,
                                   points=[Point3(x=cp[stance[i]][0], y=cp[stance[i]][1], z=cp[stance[i]][2] + 0.001)
                                           for i in hull]))
    spheres = []
    if cop_world is not None and all(math.isfinite(float(v)) for v in cop_world):
        spheres.append(SpherePrimitive(pose=Pose(position=_vec(cop_world), orientation=_IDENTITY), size=_COP_SIZE,
                                       color=_COP_COLOR))
    for pts, size, colour in ((targets, _TARGET_SIZE, _TARGET_COLOR), (footholds, _FOOTHOLD_SIZE, _FOOTHOLD_COLOR)):
        for pt in ([] if pts is None else np.asarray(pts, dtype=float).tolist()):
            if all(math.isfinite(v) for v in pt):
                spheres.append(SpherePrimitive(pose=Pose(position=_vec(pt), orientation=_IDENTITY), size=size,
                                               color=colour))
    entity = SceneEntity(timestamp=stamp(t_ns), frame_id=WORLD_FRAME, id="support", lifetime=_FOREVER,
                         frame_locked=False, arrows=arrows, spheres=spheres, lines=lines)
    return SceneUpdate(entities=[entity])


def log_message(t_ns: int, level: str, message: str, name: str = "robot3.cosim") -> Log:
    """A foxglove.Log message; ``level`` one of DEBUG INFO WARNING ERROR FATAL."""
    if level not in LOG_LEVEL:
        raise ValueError(f"log level {level!r} is not one of {sorted(LOG_LEVEL)}")
    return Log(timestamp=stamp(t_ns), level=LOG_LEVEL[level], message=message, name=name, file="", line=0)
