"""One MCAP file per run, written through foxglove-sdk: Foxglove topics, batched signal topics, metadata,
the URDF attachment (the reader is :mod:`cosim.mcap_read`).

Layout (docs/logging.md): ``/tf`` (``foxglove.FrameTransforms``, every frame of the
robot in one message, at ``tf_rate``), ``/scene`` (``foxglove.SceneUpdate``, at ``scene_rate``), ``/log``
(``foxglove.Log``), all protobuf with the official schemas; the combined signal topic ``/signals``
(:mod:`cosim.signal_groups`) carries one protobuf message per macro step with every signal; single signal
topics (:mod:`cosim.log_schemas`, one message per step with all its fields) can be declared too. Metadata records and attachments go
through the SDK's ``MCAPWriter`` too.

A :class:`RunLogger` owns one foxglove-sdk ``Context``: its channels log to the MCAP file and to any other
sink attached to the same context (the live WebSocket server of ``robot3 run --live``, :mod:`cosim.live`).
``flush()`` (every ``flush_period`` of simulated time via :meth:`RunLogger.maybe_flush`) finishes the chunk
in progress and writes it to the file, so a killed run loses at most what came after the last flush;
:meth:`RunLogger.finish` is idempotent and called from ``__exit__`` so the file is always finished.
Compression: lz4 by default (or zstd, or none), single-threaded (``compression_threads=0``: the run's logging
cost stays on the thread that pays for it), at the compressor's default level unless ``level`` is given.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import foxglove
import numpy as np
import orjson
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from cosim.master_defaults import MASTER_DEFAULTS
from cosim.foxglove import log_message
from cosim.log_schemas import FOXGLOVE_TOPICS, SchemaError, SignalLayout, foxglove_schema, timestamp_field
from cosim.mcap_read import Run, RunFileError, read_run
from cosim.signal_groups import CombinedLayout
from cosim.topics import TOPIC_LOG

#: the writer, and the reader (cosim.mcap_read) importable from here too
__all__ = ["COMPRESSIONS", "LogError", "RunLogger", "Run", "RunFileError", "read_run"]

_OPTS = orjson.OPT_SERIALIZE_NUMPY
COMPRESSIONS = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "": None}


class LogError(RuntimeError):
    """Misuse of the run log (unknown topic, wrong field size, write after finish)."""


class RunLogger:
    """Writer of one run's MCAP file (context manager; finishes on exit, also after an exception)."""

    def __init__(self, path: str | Path, *, flush_period: float = MASTER_DEFAULTS["flush_period"],
                 chunk_size: int = 512 * 1024,
                 compression: str = "lz4", level: int = 0, crcs: bool = False,
                 context: foxglove.Context | None = None):
        if compression not in COMPRESSIONS:
            raise LogError(f"compression {compression!r} is not one of {sorted(COMPRESSIONS)}")
        if not flush_period > 0:
            raise LogError(f"flush_period = {flush_period} s must be > 0 (the longest span a killed run loses)")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.context = context if context is not None else foxglove.Context()
        opts = MCAPWriteOptions(compression=COMPRESSIONS[compression], compression_level=int(level),
                                compression_threads=0, chunk_size=int(chunk_size), profile="",
                                calculate_chunk_crcs=crcs, calculate_data_section_crc=crcs)
        self._w = foxglove.open_mcap(self.path, allow_overwrite=True, context=self.context, writer_options=opts)
        self._channels: dict[str, object] = {}
        self._layouts: dict[str, SignalLayout] = {}
        self.counts: dict[str, int] = {}
        self._stamp: tuple[int, bytes] = (-1, b"")
        self.flush_period_ns = int(round(flush_period * 1e9))
        self._next_flush_ns = self.flush_period_ns
        self.finished = False
        for topic, schema in FOXGLOVE_TOPICS.items():
            self._add_channel(topic, foxglove_schema(schema))

    def _add_channel(self, topic: str, schema: foxglove.Schema, metadata: Mapping[str, str] | None = None) -> None:
        ch = foxglove.Channel(topic, schema=schema, message_encoding="protobuf", context=self.context,
                              metadata=dict(metadata or {}))
        self._channels[topic] = ch.base
        self.counts[topic] = 0

    # -- declarations ---------------------------------------------------------------------------------
    def add_signal_topic(self, topic: str, fields: Mapping[str, int]) -> None:
        """Declare a batched signal topic with its fields and their sizes (one message per macro step)."""
        self._layouts[topic] = self._add_layout(topic, SignalLayout, fields)

    def add_signal_groups(self, topic: str, groups: Mapping[str, Mapping[str, int]]) -> CombinedLayout:
        """Declare the combined signal topic (:mod:`cosim.signal_groups`): one message per macro step with
        every group's fields; returns its layout (its messages go through :meth:`encoded_batch`)."""
        return self._add_layout(topic, CombinedLayout, groups)

    def _add_layout(self, topic: str, kind: type, spec: Mapping) -> "SignalLayout | CombinedLayout":
        """The channel of a signal layout ``kind(topic, spec)``, its schema and metadata from the layout."""
        if topic in self._channels:
            raise LogError(f"topic {topic!r} is already declared")
        try:
            lay = kind(topic, spec)
        except SchemaError as exc:
            raise LogError(str(exc)) from None
        self._add_channel(topic, foxglove.Schema(name=lay.name, encoding="protobuf", data=lay.schema_data()),
                          lay.metadata)
        return lay

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """A metadata record; values are stored as strings (JSON for non-strings)."""
        self._check_open("metadata " + name)
        self._w.write_metadata(name, {str(k): v if isinstance(v, str) else orjson.dumps(v, option=_OPTS).decode()
                                      for k, v in data.items()})

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        """An attachment (e.g. the robot description URDF)."""
        self._check_open("attachment " + name)
        self._w.attach(log_time=0, create_time=0, name=name, media_type=media_type, data=bytes(data))

    # -- messages -------------------------------------------------------------------------------------
    def _check_open(self, what: str) -> None:
        if self.finished:
            raise LogError(f"write of {what!r} after the log was finished")

    def _write(self, topic: str, t_ns: int, payload: bytes) -> None:
        if self.finished:
            raise LogError(f"write to {topic!r} after the log was finished")
        self._channels[topic].log(payload, t_ns)
        self.counts[topic] += 1

    def signals(self, topic: str, t_ns: int, values: Mapping[str, object]) -> None:
        """One batched message on a declared signal topic: every declared field, as arrays."""
        try:
            lay = self._layouts[topic]
        except KeyError:
            raise LogError(f"signal topic {topic!r} was not declared; call add_signal_topic first") from None
        if self._stamp[0] != t_ns:  # the signal topics of one step share their time stamp
            self._stamp = (t_ns, timestamp_field(t_ns))
        try:
            payload = lay.encode([values[f] for f in lay.fields], self._stamp[1])
        except KeyError as exc:
            raise LogError(f"{topic}: no value for field {exc.args[0]!r}; fields are {list(lay.fields)}") from None
        except SchemaError as exc:
            raise LogError(str(exc)) from None
        self._write(topic, t_ns, payload)

    def signal_batch(self, topic: str, t_ns: Sequence[int], columns: Sequence[np.ndarray],
                     stamps: Sequence[bytes] | None = None) -> None:
        """Many messages of a declared signal topic: ``columns[i]`` is field i of every message (N, size_i),
        in declaration order; ``stamps`` the messages' :func:`timestamp_field` (computed when None)."""
        try:
            lay = self._layouts[topic]
        except KeyError:
            raise LogError(f"signal topic {topic!r} was not declared; call add_signal_topic first") from None
        if len(columns) != len(lay.fields):
            raise LogError(f"{topic}: {len(columns)} columns, declared fields are {list(lay.fields)}")
        try:
            payloads = lay.encode_rows(columns, stamps if stamps is not None else [timestamp_field(t) for t in t_ns])
        except SchemaError as exc:
            raise LogError(str(exc)) from None
        self.encoded_batch(topic, t_ns, payloads)

    def encoded_batch(self, topic: str, t_ns: Sequence[int], payloads: Sequence[bytes]) -> None:
        """Messages already encoded with the topic's schema, message i at time ``t_ns[i]``."""
        if topic not in self._channels:
            raise LogError(f"topic {topic!r} is not declared ({sorted(self._channels)})")
        if self.finished:
            raise LogError(f"write to {topic!r} after the log was finished")
        if len(t_ns) != len(payloads):
            raise LogError(f"{topic}: {len(payloads)} payloads for {len(t_ns)} times")
        log = self._channels[topic].log
        for t, p in zip(t_ns, payloads):
            log(p, t)
        self.counts[topic] += len(payloads)

    def foxglove(self, topic: str, t_ns: int, message: object) -> None:
        """One Foxglove message (a ``foxglove.messages`` object, built by :mod:`cosim.foxglove`)."""
        if topic not in FOXGLOVE_TOPICS:
            raise LogError(f"{topic!r} is not a Foxglove topic ({sorted(FOXGLOVE_TOPICS)})")
        if type(message).__name__ != FOXGLOVE_TOPICS[topic].split(".")[1]:
            raise LogError(f"{topic} takes {FOXGLOVE_TOPICS[topic]} messages, got {type(message).__name__}")
        self._write(topic, t_ns, message.encode())

    def log(self, t_ns: int, level: str, message: str, name: str = "robot3.cosim") -> None:
        """A /log entry (foxglove.Log)."""
        self.foxglove(TOPIC_LOG, t_ns, log_message(t_ns, level, message, name))

    def maybe_flush(self, t_ns: int) -> None:
        """Flush the chunk in progress once per ``flush_period`` of simulated time."""
        if t_ns >= self._next_flush_ns:
            self._w.flush()
            self._next_flush_ns = t_ns + self.flush_period_ns

    def flush(self) -> None:
        """Finish the chunk in progress and write it to the file now."""
        self._check_open("flush")
        self._w.flush()

    def finish(self) -> None:
        """Write the summary section and close the file (idempotent); the channels are closed too, so a live
        server attached to the same context stops advertising them."""
        if self.finished:
            return
        self.finished = True
        try:
            self._w.close()
        finally:
            for ch in self._channels.values():
                ch.close()

    def __enter__(self) -> "RunLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.finish()
