"""The combined signal message: every signal of one macro step in one protobuf message (docs/logging.md).

The run log's signals (:func:`cosim.connections.logged_signals`) form groups, one per part (``/plant``,
``/controller``, ``/actuators``: :mod:`cosim.topics`). One message on ``/signals`` carries every group of
one step as a sub-message::

    message Signals {
      google.protobuf.Timestamp timestamp = 1;
      robot3.Plant plant = 2;             // each group: the message of cosim.log_schemas.SignalLayout
      robot3.Controller controller = 3;   // (its fields from 2 on; its own timestamp left out)
      robot3.Actuators actuators = 4;
    }

so one SDK log call per step writes every signal (three before), and Foxglove plots
``/signals.plant.body_pos[1]``. Every group has a fixed size, so the message is a fixed sequence of headers
and raw little-endian doubles with the time stamp last: :meth:`CombinedLayout.encode_rows` fills a whole
batch as one byte array with numpy and :meth:`CombinedLayout.decode` reads every group back in one pass.
The channel metadata ``robot3.fields`` lists ``group.field:size`` (``plant.body_pos:3,...``).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from cosim.log_schemas import FIELDS_KEY, SchemaError, SignalLayout, _field_head, encode_fixed_rows, message_name

_F8 = np.dtype("<f8")


def group_field(group: str) -> str:
    """The field name of a group in the combined message: ``/plant`` -> ``plant``."""
    name = group.strip("/").replace("/", "_")
    if not name:
        raise SchemaError(f"signal group {group!r} has no name; use e.g. '/plant'")
    return name


class CombinedLayout:
    """The combined message of ``groups`` (group -> {field: size}, in order) on ``topic``."""

    def __init__(self, topic: str, groups: Mapping[str, Mapping[str, int]]):
        if not groups:
            raise SchemaError(f"signal topic {topic!r} declares no groups")
        self.topic = topic
        self.name = message_name(topic)
        self.groups = {g: SignalLayout(g, fields) for g, fields in groups.items()}
        names = [group_field(g) for g in self.groups]
        if len(set(names)) != len(names) or "timestamp" in names:
            raise SchemaError(f"{topic}: group names {list(self.groups)} must give distinct fields other than "
                              "'timestamp'")
        heads, pos, offsets, hpos, hbytes = [], 0, [], [], []
        for k, lay in enumerate(self.groups.values()):
            head = _field_head(k + 2, lay.fixed_size)
            hpos.append(np.arange(pos, pos + len(head)))
            hbytes.append(np.frombuffer(head, dtype=np.uint8))
            pos += len(head)
            hpos.append(lay._header_pos + pos)  # the group's own field headers
            hbytes.append(lay._header_bytes)
            offsets.append([pos + o for o in lay.offsets])
            pos += lay.fixed_size
            heads.append(head)
        self.fixed_size = pos
        #: byte offset of each group's fields' data, by group, in field order
        self.offsets = offsets
        self._header_pos = np.concatenate(hpos)
        self._header_bytes = np.concatenate(hbytes)

    @property
    def leaves(self) -> list[tuple[str, str, int]]:
        """(group, field, size) of every field, in message order (the order of :meth:`encode_rows`' columns)."""
        return [(g, f, n) for g, lay in self.groups.items() for f, n in zip(lay.fields, lay.sizes)]

    @property
    def metadata(self) -> dict[str, str]:
        """Channel metadata that lets a reader use :meth:`decode`."""
        return {FIELDS_KEY: ",".join(f"{group_field(g)}.{f}:{n}" for g, f, n in self.leaves)}

    @classmethod
    def from_metadata(cls, topic: str, metadata: Mapping[str, str]) -> "CombinedLayout | None":
        """The layout a channel's metadata declares, or None if it declares no groups (``group.field:size``)."""
        text = metadata.get(FIELDS_KEY, "")
        if "." not in text:
            return None
        groups: dict[str, dict[str, int]] = {}
        try:
            for item in text.split(","):
                name, n = item.split(":")
                g, f = name.split(".")
                groups.setdefault("/" + g, {})[f] = int(n)
            return cls(topic, groups)
        except (ValueError, SchemaError):
            return None

    def schema_data(self) -> bytes:
        """The serialised ``FileDescriptorSet``: google/protobuf/timestamp.proto and one file with every
        group's message and the combined one."""
        from google.protobuf import descriptor_pb2, timestamp_pb2

        fdp = descriptor_pb2.FieldDescriptorProto
        ts = descriptor_pb2.FileDescriptorProto()
        timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
        package, msg = self.name.split(".")
        fd = descriptor_pb2.FileDescriptorProto(name=f"{package}/{msg}.proto", package=package, syntax="proto3",
                                                dependency=[ts.name])
        for lay in self.groups.values():
            m = fd.message_type.add(name=lay.name.split(".")[1])
            m.field.add(name="timestamp", number=1, type=fdp.TYPE_MESSAGE, label=fdp.LABEL_OPTIONAL,
                        type_name=".google.protobuf.Timestamp")
            for k, f in enumerate(lay.fields):
                m.field.add(name=f, number=k + 2, type=fdp.TYPE_DOUBLE, label=fdp.LABEL_REPEATED)
        top = fd.message_type.add(name=msg)
        top.field.add(name="timestamp", number=1, type=fdp.TYPE_MESSAGE, label=fdp.LABEL_OPTIONAL,
                      type_name=".google.protobuf.Timestamp")
        for k, (g, lay) in enumerate(self.groups.items()):
            top.field.add(name=group_field(g), number=k + 2, type=fdp.TYPE_MESSAGE, label=fdp.LABEL_OPTIONAL,
                          type_name="." + lay.name)
        return descriptor_pb2.FileDescriptorSet(file=[ts, fd]).SerializeToString()

    def encode_rows(self, columns: Sequence[np.ndarray], stamps: Sequence[bytes]) -> list[bytes]:
        """len(stamps) messages: ``columns[i]`` holds leaf field i (:attr:`leaves`) of every message, (N, size).

        The fixed part of all N messages is one (N, fixed_size) byte array (headers broadcast, each field one
        slice assignment), cut apart, each part followed by its message's time stamp."""
        leaves = self.leaves
        if len(columns) != len(leaves):
            raise SchemaError(f"{self.topic}: {len(columns)} columns, declared fields are "
                              f"{[f'{g}.{f}' for g, f, _ in leaves]}")
        offs = [o for group in self.offsets for o in group]
        fields = [(f"{self.topic}: {g}.{f}", size, off, col) for (g, f, size), off, col in zip(leaves, offs, columns)]
        return encode_fixed_rows(self.fixed_size, self._header_pos, self._header_bytes, fields, stamps)

    def decode(self, payloads: Sequence[bytes]) -> dict[str, dict[str, np.ndarray]] | None:
        """Every group's fields of ``payloads`` as (N, size) arrays, or None if a payload is not in this layout."""
        n, L = len(payloads), self.fixed_size
        if n == 0:
            return {g: {f: np.zeros((0, s)) for f, s in zip(lay.fields, lay.sizes)} for g, lay in self.groups.items()}
        if min(map(len, payloads)) < L:
            return None
        raw = np.frombuffer(b"".join(p[:L] for p in payloads), dtype=np.uint8).reshape(n, L)
        if not np.array_equal(raw[:, self._header_pos], np.broadcast_to(self._header_bytes,
                                                                         (n, len(self._header_pos)))):
            return None
        return {g: {f: np.ascontiguousarray(raw[:, o:o + 8 * s]).view(_F8).reshape(n, s)
                    for f, s, o in zip(lay.fields, lay.sizes, offs)}
                for (g, lay), offs in zip(self.groups.items(), self.offsets)}
