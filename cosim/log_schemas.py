"""Schemas and wire format of the run log's channels (protobuf, written through foxglove-sdk).

Foxglove topics use the official Foxglove protobuf schemas, taken from foxglove-sdk itself
(``foxglove.messages.<Type>.get_schema()``): ``/tf`` ``foxglove.FrameTransforms``, ``/scene``
``foxglove.SceneUpdate``, ``/log`` ``foxglove.Log``.

A batched signal topic (``/plant``, ``/controller``, ``/actuators``: one message per macro step with every
field of the topic) is a protobuf message ``robot3.<Topic>`` declared here::

    message Plant {
      google.protobuf.Timestamp timestamp = 1;
      repeated double body_pos = 2;   // packed (proto3), one field per signal in declaration order
      repeated double body_rpy = 3;
      ...
    }

Foxglove plots it (``/plant.body_pos[1]``), any protobuf library decodes it with the FileDescriptorSet
stored as the channel's schema. Because every field has a fixed number of doubles, the encoding of a
message is a fixed sequence of field headers (tag, byte length) and the fields' raw little-endian doubles,
with the time stamp last (protobuf accepts fields in any order): :meth:`SignalLayout.encode` joins the
headers and the numpy arrays' buffers in one ``bytes.join``, without a protobuf runtime, and
:meth:`SignalLayout.decode` reads a whole topic back with numpy in one pass. The field sizes are stored in
the channel's metadata (``robot3.fields``) so a reader can use that fast path; otherwise it decodes with
the schema.
"""
from __future__ import annotations

import functools
import re
from typing import Mapping, Sequence

import numpy as np
from cosim.topics import TOPIC_LOG, TOPIC_SCENE, TOPIC_TF

#: Foxglove topic -> official schema name (protobuf, from foxglove-sdk)
FOXGLOVE_TOPICS = {TOPIC_TF: "foxglove.FrameTransforms", TOPIC_SCENE: "foxglove.SceneUpdate", TOPIC_LOG: "foxglove.Log"}
#: channel metadata key holding a signal topic's ``field:size`` list
FIELDS_KEY = "robot3.fields"
_F8 = np.dtype("<f8")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_WIRE_LEN = 2  # protobuf wire type of length-delimited fields (packed repeated, messages)


def _as_f8(value: object) -> np.ndarray:
    """A C-contiguous float64 vector of ``value`` (numbers converted, not reinterpreted)."""
    return np.ascontiguousarray(value, dtype=_F8).reshape(-1)


class SchemaError(ValueError):
    """A signal topic or field cannot be declared (the message names it and the fix)."""


def foxglove_schema(name: str):
    """The official schema ``name`` (e.g. ``foxglove.SceneUpdate``) as a foxglove-sdk ``Schema`` (protobuf)."""
    import foxglove.messages

    short = name.split(".", 1)[1]
    return getattr(foxglove.messages, short).get_schema()


@functools.lru_cache(maxsize=8192)
def varint(n: int) -> bytes:
    """Protobuf base-128 varint of a non-negative integer (cached: time stamps repeat their parts)."""
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


@functools.lru_cache(maxsize=65536)
def _seconds(sec: int) -> bytes:
    return b"\x08" + varint(sec) if sec else b""


@functools.lru_cache(maxsize=65536)
def _nanos(nsec: int) -> bytes:
    return b"\x10" + varint(nsec) if nsec else b""


def timestamp_body(t_ns: int) -> bytes:
    """The encoded ``google.protobuf.Timestamp`` message of ``t_ns`` (ns >= 0), proto3-canonical (zero
    seconds or nanos omitted; the parts are cached: a run's steps repeat their nanoseconds every second)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return _seconds(sec) + _nanos(nsec)


def timestamp_field(t_ns: int, number: int = 1) -> bytes:
    """Field ``number`` holding the ``google.protobuf.Timestamp`` of ``t_ns`` (:func:`timestamp_body`)."""
    body = timestamp_body(t_ns)
    return _field_head(number, len(body)) + body


@functools.lru_cache(maxsize=1024)
def _field_head(number: int, length: int) -> bytes:
    return varint(number << 3 | _WIRE_LEN) + varint(length)


def encode_fixed_rows(size: int, header_pos: np.ndarray, header_bytes: np.ndarray,
                      fields: Sequence[tuple[str, int, int, object]], stamps: Sequence[bytes]) -> list[bytes]:
    """len(stamps) messages of one fixed layout at once: ``size`` bytes of fixed part per message, its header
    bytes ``header_bytes`` at ``header_pos``, and per field (label, values per message, byte offset, column of
    shape (N, values)) the raw little-endian doubles. The fixed parts are one (N, size) byte array (headers
    broadcast, each field one slice assignment), cut apart, each followed by its message's time stamp."""
    n = len(stamps)
    buf = np.empty((n, size), dtype=np.uint8)
    buf[:, header_pos] = header_bytes
    for label, k, off, col in fields:
        c = col if type(col) is np.ndarray and col.dtype == _F8 else np.asarray(col, dtype=_F8)
        if c.size != n * k:
            raise SchemaError(f"{label}: {c.size} values for {n} messages, declared {k} each")
        buf[:, off:off + 8 * k] = c.reshape(n, k).view(np.uint8)
    blob = buf.tobytes()
    return [blob[i * size:(i + 1) * size] + stamps[i] for i in range(n)]


def message_name(topic: str) -> str:
    """``/plant`` -> ``robot3.Plant``, ``/a/b_c`` -> ``robot3.ABC``."""
    parts = [p for p in re.split(r"[/_.\-]", topic) if p]
    if not parts:
        raise SchemaError(f"signal topic {topic!r} has no name; use e.g. '/plant'")
    return "robot3." + "".join(p[:1].upper() + p[1:] for p in parts)


class SignalLayout:
    """The protobuf message of one batched signal topic: its schema, encoder and fast decoder."""

    def __init__(self, topic: str, fields: Mapping[str, int]):
        if not fields:
            raise SchemaError(f"signal topic {topic!r} declares no fields")
        self.topic = topic
        self.name = message_name(topic)
        self.fields = tuple(fields)
        self.sizes = tuple(int(n) for n in fields.values())
        for f, n in zip(self.fields, self.sizes):
            if not _NAME.match(f) or f == "timestamp":
                raise SchemaError(f"{topic}: field name {f!r} is not a protobuf identifier (or is 'timestamp'); "
                                  "use letters, digits and '_'")
            if n < 1:
                raise SchemaError(f"{topic}.{f}: size {n} must be >= 1")
        headers = [varint((k + 2) << 3 | _WIRE_LEN) + varint(8 * n) for k, n in enumerate(self.sizes)]
        self._parts: list = [x for h in headers for x in (h, None)] + [None]
        # byte offset of each field's data in the fixed part (everything before the time stamp)
        self.offsets: list[int] = []
        pos = 0
        for h, n in zip(headers, self.sizes):
            pos += len(h)
            self.offsets.append(pos)
            pos += 8 * n
        self.fixed_size = pos
        self._header_bytes = np.frombuffer(b"".join(headers), dtype=np.uint8)
        self._header_pos = np.concatenate([np.arange(o - len(h), o) for h, o in zip(headers, self.offsets)])

    @property
    def metadata(self) -> dict[str, str]:
        """Channel metadata that lets a reader use :meth:`decode`."""
        return {FIELDS_KEY: ",".join(f"{f}:{n}" for f, n in zip(self.fields, self.sizes))}

    @classmethod
    def from_metadata(cls, topic: str, metadata: Mapping[str, str]) -> "SignalLayout | None":
        """The layout a channel's metadata declares, or None if it declares none."""
        text = metadata.get(FIELDS_KEY)
        if not text:
            return None
        try:
            return cls(topic, {f: int(n) for f, n in (item.split(":") for item in text.split(","))})
        except (ValueError, SchemaError):
            return None

    def schema_data(self) -> bytes:
        """The serialised ``FileDescriptorSet`` (this message's file and google/protobuf/timestamp.proto)."""
        from google.protobuf import descriptor_pb2, timestamp_pb2

        ts = descriptor_pb2.FileDescriptorProto()
        timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
        package, msg = self.name.split(".")
        fd = descriptor_pb2.FileDescriptorProto(name=f"{package}/{msg}.proto", package=package, syntax="proto3",
                                                dependency=[ts.name])
        m = fd.message_type.add(name=msg)
        m.field.add(name="timestamp", number=1, type=descriptor_pb2.FieldDescriptorProto.TYPE_MESSAGE,
                    label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL, type_name=".google.protobuf.Timestamp")
        for k, f in enumerate(self.fields):
            m.field.add(name=f, number=k + 2, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                        label=descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED)
        return descriptor_pb2.FileDescriptorSet(file=[ts, fd]).SerializeToString()

    # -------------------------------------------------------------------------------------------- encode
    def encode(self, values: Sequence[object], stamp: bytes) -> bytes:
        """One message from the fields' values (in declaration order) and a :func:`timestamp_field`.

        float64 arrays are joined as they are (their buffers, no copy); other values (other dtypes, lists,
        scalars) are converted first, field by field. A wrong size is a SchemaError naming the field."""
        p = self._parts
        p[1:-1:2] = [v if type(v) is np.ndarray and v.dtype == _F8 else _as_f8(v) for v in values]
        p[-1] = stamp
        try:
            out = b"".join(p)
        except (TypeError, ValueError, BufferError):  # a strided view: no contiguous buffer
            out = b""
        if len(out) != self.fixed_size + len(stamp):
            p[1:-1:2] = [self._checked(f, n, v) for f, n, v in zip(self.fields, self.sizes, values)]
            out = b"".join(p)
        return out

    def _checked(self, field: str, size: int, value: object) -> bytes:
        a = _as_f8(value)
        if a.size != size:
            raise SchemaError(f"{self.topic}.{field}: {a.size} values, declared {size}")
        return a.tobytes()

    def encode_rows(self, columns: Sequence[np.ndarray], stamps: Sequence[bytes]) -> list[bytes]:
        """len(stamps) messages at once: ``columns[i]`` holds field i of every message, shape (N, size_i).

        The fixed part of all N messages is filled as one (N, fixed_size) byte array (headers broadcast,
        each field one slice assignment), then cut apart, each part followed by its message's time stamp."""
        fields = [(f"{self.topic}.{f}", size, off, col)
                  for f, size, off, col in zip(self.fields, self.sizes, self.offsets, columns)]
        return encode_fixed_rows(self.fixed_size, self._header_pos, self._header_bytes, fields, stamps)

    # -------------------------------------------------------------------------------------------- decode
    def decode(self, payloads: Sequence[bytes]) -> dict[str, np.ndarray] | None:
        """Every field of ``payloads`` as (N, size) arrays, or None if a payload is not in this layout (then
        decode it with the schema)."""
        n, L = len(payloads), self.fixed_size
        if n == 0:
            return {f: np.zeros((0, s)) for f, s in zip(self.fields, self.sizes)}
        if min(map(len, payloads)) < L:
            return None
        raw = np.frombuffer(b"".join(p[:L] for p in payloads), dtype=np.uint8).reshape(n, L)
        expected = np.broadcast_to(self._header_bytes, (n, len(self._header_pos)))
        if not np.array_equal(raw[:, self._header_pos], expected):
            return None
        return {f: np.ascontiguousarray(raw[:, o:o + 8 * s]).view(_F8).reshape(n, s)
                for f, s, o in zip(self.fields, self.sizes, self.offsets)}
