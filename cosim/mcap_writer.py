"""A chunked MCAP writer with a cheap per-message path (the run log writes ~6 messages per macro step).

``mcap.writer.Writer`` builds a ``Message`` record object and writes it field by field through a ``BytesIO``
(about 15 us per message in Python). :class:`ChunkedWriter` keeps the same file layout and the same records,
but appends each message as one ``struct.pack`` header plus the payload to a list that is joined when the
chunk is finished; every other record (header, schemas, channels, chunks, message indexes, metadata,
attachments, the summary section and the footer) is written by the ``mcap`` package's own record classes.
With the same compression level the output is byte-identical to ``mcap.writer.Writer``'s
(tests/test_cosim_log.py checks it), so every MCAP reader (Foxglove, the ``mcap`` package) reads it.

Compression: ``"zstd"`` at ``zstd_level`` (mcap's Writer uses level 3; level 1 compresses about 1.6x faster
at a similar ratio on the run log's JSON), ``"lz4"`` or ``""`` (none). ``flush()`` finishes the chunk in
progress and flushes the stream, so a killed process loses at most the chunk in progress.
"""
from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from typing import IO, Dict

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

_MSG_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_MSG_HEADER_SIZE = _MSG_HEADER.size
_MSG_FIXED = _MSG_HEADER_SIZE - 9  # 22: the message record's fields before the payload
_FOOTER_CRC = struct.Struct("<BQQQ")
COMPRESSIONS = ("zstd", "lz4", "")


class McapWriteError(RuntimeError):
    """Misuse of the writer (unknown compression, write after finish)."""


def _record_bytes(record) -> bytes:
    """One mcap record serialised by its own ``write`` method."""
    rb = RecordBuilder()
    record.write(rb)
    return rb.end()


class ChunkedWriter:
    """Writes a chunked, indexed MCAP file to ``stream`` (which it does not close)."""

    def __init__(self, stream: IO[bytes], *, chunk_size: int = 512 * 1024, compression: str = "zstd",
                 zstd_level: int = 3):
        if compression not in COMPRESSIONS:
            raise McapWriteError(f"compression {compression!r} is not one of {COMPRESSIONS}")
        self._stream = stream
        self._chunk_size = int(chunk_size)
        self.compression = compression
        if compression == "zstd":
            import zstandard

            self._compress = zstandard.ZstdCompressor(level=zstd_level).compress
        elif compression == "lz4":
            import lz4.frame

            self._compress = lz4.frame.compress
        else:
            self._compress = None
        self._schemas: Dict[int, Schema] = {}
        self._channels: Dict[int, Channel] = {}
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._channel_counts: Dict[int, int] = defaultdict(int)
        self._n_messages = 0
        self._t_start = 0
        self._t_end = 0
        self._n_chunks = 0
        self._n_attachments = 0
        self._n_metadata = 0
        self._finished = False
        self._reset_chunk()

    # ------------------------------------------------------------------ chunk in progress
    def _reset_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._count = 0  # uncompressed bytes in the chunk
        self._index: Dict[int, list[int]] = {}  # channel id -> flat [log_time, offset, ...]
        self._chunk_t0 = 0
        self._chunk_t1 = 0

    def _append_record(self, data: bytes) -> None:
        self._parts.append(data)
        self._count += len(data)

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        """One message record into the chunk in progress (finishes the chunk when it is full)."""
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        idx.append(log_time)
        idx.append(self._count)
        n = len(data)
        parts = self._parts
        parts.append(_MSG_HEADER.pack(Opcode.MESSAGE, _MSG_FIXED + n, channel_id, sequence, log_time, publish_time))
        parts.append(data)
        self._count += _MSG_HEADER_SIZE + n
        if self._count > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._index:  # no message in the chunk (schema/channel records stay for the next one)
            return
        # message counts and time ranges from the index (cheaper than per message); the statistics
        # follow mcap's Writer: the first message's time starts the ranges
        t0 = t1 = None
        for cid, flat in self._index.items():
            times = flat[0::2]
            self._channel_counts[cid] += len(times)
            lo, hi = min(times), max(times)
            t0 = lo if t0 is None or lo < t0 else t0
            t1 = hi if t1 is None or hi > t1 else t1
        self._chunk_t0, self._chunk_t1 = t0, t1
        if self._n_messages == 0:
            self._t_start, self._t_end = t0, t1
        else:
            self._t_start, self._t_end = min(self._t_start, t0), max(self._t_end, t1)
        self._n_messages = sum(self._channel_counts.values())
        self._n_chunks += 1
        raw = b"".join(self._parts)
        data = raw if self._compress is None else self._compress(raw)
        chunk = Chunk(compression=self.compression, data=data, message_start_time=self._chunk_t0,
                      message_end_time=self._chunk_t1, uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw))
        start = self._stream.tell()
        chunk_bytes = _record_bytes(chunk)
        self._stream.write(chunk_bytes)
        index_start = start + len(chunk_bytes)
        offsets: Dict[int, int] = {}
        out = []
        pos = index_start
        for cid, flat in self._index.items():
            offsets[cid] = pos
            n = len(flat) // 2
            rec = struct.pack(f"<BQHI{2 * n}Q", Opcode.MESSAGE_INDEX, 6 + 16 * n, cid, 16 * n, *flat)
            out.append(rec)
            pos += len(rec)
        index_bytes = b"".join(out)
        self._stream.write(index_bytes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_t0, message_end_time=self._chunk_t1, chunk_start_offset=start,
            chunk_length=len(chunk_bytes), message_index_offsets=offsets, message_index_length=len(index_bytes),
            compression=self.compression, compressed_size=len(data), uncompressed_size=len(raw)))
        self._reset_chunk()

    # ------------------------------------------------------------------ other records
    def start(self, profile: str = "", library: str = "") -> None:
        """The magic and the header record."""
        self._stream.write(MCAP0_MAGIC)
        self._stream.write(_record_bytes(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema record (into the chunk in progress, as mcap's Writer does); returns its id."""
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._schemas[sid] = schema
        self._append_record(_record_bytes(schema))
        if self._count > self._chunk_size:
            self._finish_chunk()
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Dict[str, str] | None = None) -> int:
        """A channel record (into the chunk in progress); returns its id."""
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata or {}))
        self._channels[cid] = channel
        self._append_record(_record_bytes(channel))
        if self._count > self._chunk_size:
            self._finish_chunk()
        return cid

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """A metadata record (outside chunks) and its index."""
        offset = self._stream.tell()
        rec = _record_bytes(Metadata(name=name, metadata=data))
        self._n_metadata += 1
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))
        self._stream.write(rec)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        """An attachment record (outside chunks) and its index."""
        offset = self._stream.tell()
        rec = _record_bytes(Attachment(create_time=create_time, log_time=log_time, name=name,
                                       media_type=media_type, data=data))
        self._n_attachments += 1
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=len(rec), create_time=create_time, log_time=log_time, data_size=len(data),
            name=name, media_type=media_type))
        self._stream.write(rec)

    def flush(self) -> None:
        """Finish the chunk in progress (if it holds a message) and flush the stream."""
        self._finish_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """The last chunk, the data end, the summary section (schemas, channels, statistics, indexes, offsets),
        the footer and the closing magic. Does not close the stream."""
        if self._finished:
            return
        self._finished = True
        self._finish_chunk()
        self._stream.write(_record_bytes(DataEnd(0)))
        summary_start = self._stream.tell()
        sb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records) -> None:
            g0 = sb.count
            for r in records:
                r.write(sb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                         group_length=sb.count - g0))

        stats = Statistics(attachment_count=self._n_attachments, channel_count=len(self._channels),
                           channel_message_counts=self._channel_counts, chunk_count=self._n_chunks,
                           message_count=self._n_messages, metadata_count=self._n_metadata,
                           message_start_time=self._t_start, message_end_time=self._t_end,
                           schema_count=len(self._schemas))
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + sb.count
        for o in offsets:
            o.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(_FOOTER_CRC.pack(Opcode.FOOTER, 20, summary_start if summary else 0, offset_start), crc)
        self._stream.write(summary)
        self._stream.write(_record_bytes(Footer(summary_start=summary_start if summary else 0,
                                                summary_offset_start=offset_start, summary_crc=crc)))
        self._stream.write(MCAP0_MAGIC)
