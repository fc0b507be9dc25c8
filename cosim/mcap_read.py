"""Reading a run's MCAP file back: signals as numpy arrays, Foxglove messages as dicts, metadata, attachments.

:func:`read_run` reads the file sequentially with the ``mcap`` package's stream reader, so a file that was
never finished (a killed run) is read up to its last complete record (``run.finished`` is False then): with
the writer's flushes that is everything up to the last flush. A file that is not MCAP at all is a
:class:`RunFileError`.

``run.signal("/plant")["body_pos"]`` is an (N, 3) array: the ``/plant`` group of the combined ``/signals``
message (:class:`cosim.signal_groups.CombinedLayout`, every group decoded in one numpy pass), or in a log
written before the combined message the ``/plant`` topic (:class:`cosim.log_schemas.SignalLayout`); either
decoded with the channel's protobuf schema when its metadata declares no field sizes. ``run.messages("/scene")`` decodes with the schema stored in the file and
returns dicts in the form of Foxglove's JSON schemas (every field present, times as ``{sec, nsec}``,
enums as integers, bytes as base64), the form the official JSON schemas validate. JSON-encoded channels
(files of earlier robot3 versions) read as before.
"""
from __future__ import annotations

import base64
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import orjson
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from cosim.log_schemas import SignalLayout
from cosim.signal_groups import CombinedLayout, group_field

MCAP_MAGIC = b"\x89MCAP0\r\n"


class RunFileError(ValueError):
    """A file is not a readable MCAP run log (the message names the file and what to pass instead)."""


@dataclass
class Run:
    """A run loaded back from its MCAP file."""

    path: Path
    finished: bool
    schemas: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    raw: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic -> [(log_time, data)]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    #: topic -> (message encoding, schema record, channel metadata)
    channels: dict[str, tuple[str, Schema | None, dict[str, str]]] = field(default_factory=dict)
    _cache: dict[str, dict[str, np.ndarray]] = field(default_factory=dict, repr=False)
    _decoders: dict[str, Callable[[bytes], dict]] = field(default_factory=dict, repr=False)

    @property
    def topics(self) -> list[str]:
        """Topics that have a channel in the file."""
        return sorted(self.schemas)

    def count(self, topic: str) -> int:
        """Number of messages on ``topic``, or of a signal group's combined topic (0 if absent)."""
        if topic not in self.raw:
            topic = self.signal_groups().get(topic, topic)
        return len(self.raw.get(topic, []))

    def _decoder(self, topic: str) -> Callable[[bytes], dict]:
        if topic not in self._decoders:
            encoding, schema, _ = self.channels[topic]
            if encoding == "json":
                self._decoders[topic] = orjson.loads
            elif encoding == "protobuf" and schema is not None:
                self._decoders[topic] = protobuf_decoder(schema.name, schema.data)
            else:
                raise RunFileError(f"{self.path}: topic {topic} has message encoding {encoding!r}, which this "
                                   "reader does not decode (json and protobuf are supported)")
        return self._decoders[topic]

    def messages(self, topic: str) -> list[dict]:
        """Decoded messages of a topic, in log order (dicts in the form of the Foxglove JSON schemas)."""
        if topic not in self.raw:
            return []
        dec = self._decoder(topic)
        return [dec(d) for _, d in self.raw[topic]]

    def times(self, topic: str) -> np.ndarray:
        """Log times of a topic's messages (s)."""
        return np.array([t for t, _ in self.raw.get(topic, [])], dtype=np.int64) * 1e-9

    def signal_groups(self) -> dict[str, str]:
        """Signal group -> the combined topic that carries it (:mod:`cosim.signal_groups`), from the channels'
        metadata (``robot3.fields``)."""
        out: dict[str, str] = {}
        for topic, (encoding, schema, meta) in self.channels.items():
            if encoding != "protobuf":
                continue
            lay = CombinedLayout.from_metadata(topic, meta)
            if lay is not None:
                out.update({g: topic for g in lay.groups})
        return out

    def signal(self, topic: str) -> dict[str, np.ndarray]:
        """A signal group or a signal topic as arrays: ``t`` (N,) in s and each field (N, size) (NaN for JSON
        null). ``topic`` names a group of the combined ``/signals`` message (``/plant``, ``/controller``,
        ``/actuators``), or, in a log written before it, the signal topic of that name."""
        if topic in self._cache:
            return self._cache[topic]
        if topic not in self.raw:
            combined = self.signal_groups()
            if topic in combined:
                return self._group(combined[topic], topic)
            raise KeyError(f"signal {topic!r} is not in {self.path}; topics: {self.topics}, signal groups: "
                           f"{sorted(combined)}")
        out: dict[str, np.ndarray] = {"t": self.times(topic)}
        encoding, _, meta = self.channels[topic]
        lay = SignalLayout.from_metadata(topic, meta) if encoding == "protobuf" else None
        fast = lay.decode([d for _, d in self.raw[topic]]) if lay is not None else None
        if fast is not None:
            out.update(fast)
        else:
            msgs = self.messages(topic)
            if msgs:
                for f in msgs[0]:
                    if f != "timestamp":
                        out[f] = np.array([[np.nan if v is None else v for v in m[f]] for m in msgs], dtype=float)
        self._cache[topic] = out
        return out

    def _group(self, topic: str, group: str) -> dict[str, np.ndarray]:
        """Every group of the combined ``topic`` decoded at once (cached per group); returns ``group``'s."""
        _, _, meta = self.channels[topic]
        lay = CombinedLayout.from_metadata(topic, meta)
        payloads = [d for _, d in self.raw[topic]]
        groups = lay.decode(payloads) if lay is not None else None
        if groups is None:  # another layout than the metadata declares: the schema decides
            msgs = self.messages(topic)
            groups = {g: {f: np.array([m[group_field(g)][f] for m in msgs], dtype=float).reshape(len(msgs), n)
                          for f, n in zip(sl.fields, sl.sizes)} for g, sl in lay.groups.items()}
        t = self.times(topic)
        for g, fields in groups.items():
            self._cache[g] = {"t": t, **fields}
        return self._cache[group]

    def meta(self, name: str) -> dict[str, object]:
        """A metadata record with JSON values decoded where they parse."""
        out: dict[str, object] = {}
        for k, v in self.metadata.get(name, {}).items():
            try:
                out[k] = orjson.loads(v)
            except orjson.JSONDecodeError:
                out[k] = v
        return out


def read_run(path: str | Path) -> Run:
    """Read an MCAP run file (finished or not) sequentially into a :class:`Run`."""
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"{path} does not exist or is not a file; pass the run.mcap a robot3 run wrote")
    data = path.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise RunFileError(f"{path} is not an MCAP file (it does not start with the MCAP magic bytes); pass the "
                           "run.mcap a robot3 run wrote")
    run = Run(path=path, finished=False)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    try:
        for rec in StreamReader(io.BytesIO(data), skip_magic=False).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
                schema = schemas.get(rec.schema_id)
                run.schemas[rec.topic] = schema.name if schema is not None else ""
                run.channels[rec.topic] = (rec.message_encoding, schema, dict(rec.metadata))
                run.raw.setdefault(rec.topic, [])
            elif isinstance(rec, Message):
                run.raw[channels[rec.channel_id].topic].append((rec.log_time, rec.data))
            elif isinstance(rec, Metadata):
                run.metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                run.attachments[rec.name] = bytes(rec.data)
            elif isinstance(rec, Footer):
                run.finished = True
    except (McapError, EOFError, ValueError, KeyError, _struct_error()):
        run.finished = False  # truncated: keep every complete record read so far
    for lst in run.raw.values():  # chunks hold messages in insertion order; sort stably by time per topic
        lst.sort(key=lambda x: x[0])
    return run


def _struct_error() -> type:
    """The struct module's error type (raised by the MCAP parser on a cut record)."""
    import struct

    return struct.error


# ------------------------------------------------------------------------------------------- protobuf
def protobuf_decoder(name: str, file_descriptor_set: bytes) -> Callable[[bytes], dict]:
    """A function decoding messages of type ``name`` (schema: a serialised FileDescriptorSet, as MCAP stores
    protobuf schemas) into dicts in the Foxglove JSON form (see the module docstring)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    while pending:  # add each file after its dependencies
        added = [f for f in pending if all(_has_file(pool, d) for d in f.dependency)]
        if not added:
            raise RunFileError(f"schema {name}: files {[f.name for f in pending]} depend on files the schema "
                               "does not contain")
        for f in added:
            pool.Add(f)
            pending.remove(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))

    def decode(data: bytes) -> dict:
        return message_dict(cls.FromString(data))

    return decode


def _has_file(pool: Any, name: str) -> bool:
    try:
        pool.FindFileByName(name)
        return True
    except KeyError:
        return False


_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def message_dict(msg: Any) -> dict:
    """A protobuf message as a dict in the Foxglove JSON form: every field present (defaults included),
    Timestamp/Duration as ``{sec, nsec}``, enums as integers, bytes as base64 text."""
    out = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        out[f.name] = [_value(f, x) for x in v] if f.is_repeated else _value(f, v)
    return out


def _value(f: Any, v: Any) -> Any:
    if f.message_type is not None:
        if f.message_type.full_name in _TIME_TYPES:
            return {"sec": v.seconds, "nsec": v.nanos}
        return message_dict(v)
    if f.type == f.TYPE_BYTES:
        return base64.b64encode(v).decode()
    return v
