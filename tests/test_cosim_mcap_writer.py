"""The run log's fast paths give the same bytes as the reference implementations.

- cosim.mcap_writer.ChunkedWriter against mcap.writer.Writer (same records, same compression level):
  byte-identical files, read back by mcap's seeking (summary/index based) reader;
- TfTree.encoded against orjson.dumps of TfTree.messages (the /tf templates), also with non-finite values;
- RunLogger's file (zstd level 1) through mcap's indexed reader: every message, statistics, indexes.
"""
from __future__ import annotations

import io

import numpy as np
import orjson
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from controller.description import load_robot
from cosim.foxglove import TfTree, quat_from_rpy
from cosim.mcap_log import RunLogger, read_run
from cosim.mcap_writer import ChunkedWriter, McapWriteError


def _write_sequence(w) -> None:
    """Schemas and channels before and after metadata/attachments, flushes mid-chunk, out-of-order times."""
    w.start(profile="", library="test")
    s1 = w.register_schema("a", "jsonschema", b"{}")
    c1 = w.register_channel("/a", "json", s1)
    w.add_attachment(create_time=0, log_time=0, name="u.txt", media_type="text/plain", data=b"hello")
    w.add_metadata("m", {"k": "v"})
    s2 = w.register_schema("b", "jsonschema", b'{"type":"object"}')
    c2 = w.register_channel("/b", "json", s2)
    rng = np.random.default_rng(0)
    for k in range(3000):
        data = orjson.dumps(rng.normal(size=40), option=orjson.OPT_SERIALIZE_NUMPY)
        w.add_message(c1, log_time=k * 1000 + 600, data=data, publish_time=k * 1000, sequence=k)
        if k % 3 == 0:
            w.add_message(c2, log_time=k * 1000 + 100, data=b'{"x":1}', publish_time=k, sequence=k // 3)
        if k % 700 == 0:
            w.flush()
    w.add_message(c2, log_time=10, data=b'{"x":2}', publish_time=10, sequence=9999)
    w.finish()


@pytest.mark.parametrize("compression,name", [(CompressionType.ZSTD, "zstd"), (CompressionType.LZ4, "lz4"),
                                              (CompressionType.NONE, "")])
def test_chunked_writer_is_byte_identical_to_mcap_writer(compression, name):
    ref, ours = io.BytesIO(), io.BytesIO()
    _write_sequence(Writer(ref, chunk_size=64 * 1024, compression=compression))
    _write_sequence(ChunkedWriter(ours, chunk_size=64 * 1024, compression=name, zstd_level=3))
    assert ours.getvalue() == ref.getvalue()
    ours.seek(0)
    reader = make_reader(ours)
    summary = reader.get_summary()
    assert summary.statistics.message_count == 3000 + 1000 + 1
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 5
    assert sum(1 for _ in reader.iter_messages()) == 4001


def test_chunked_writer_rejects_unknown_compression():
    with pytest.raises(McapWriteError, match="compression"):
        ChunkedWriter(io.BytesIO(), compression="gzip")


def test_tf_templates_match_orjson_of_the_messages():
    tf = TfTree.from_robot(load_robot())
    rng = np.random.default_rng(4)
    for k in range(50):
        q, pos, quat = rng.normal(size=24), rng.normal(size=3), quat_from_rpy(rng.normal(size=3))
        t_ns = int(rng.integers(0, 10**11))
        if k == 0:
            pos[1], q[3] = np.nan, np.inf  # non-finite numbers: null, as orjson writes them
        with np.errstate(invalid="ignore"):
            ref = [orjson.dumps(m, option=orjson.OPT_SERIALIZE_NUMPY) for m in tf.messages(t_ns, pos, quat, q)]
            assert tf.encoded(t_ns, pos, quat, q) == ref


def test_run_logger_file_reads_through_the_indexed_reader(tmp_path):
    path = tmp_path / "r.mcap"
    tf = TfTree.from_robot(load_robot())
    with RunLogger(path, chunk_size=32 * 1024, flush_period=0.05) as log:
        log.add_signal_topic("/s", {"v": 3})
        log.add_metadata("scenario", {"name": "x"})
        for k in range(400):
            t_ns = k * 1_000_000
            log.signals("/s", t_ns, {"v": np.array([k, 2.0 * k, 0.5])})
            if k % 10 == 0:
                log.foxglove_encoded("/tf", t_ns, tf.encoded(t_ns, np.zeros(3), np.array([0, 0, 0, 1.0]),
                                                             np.zeros(24)))
            log.maybe_flush(t_ns)
        log.log(400_000_000, "INFO", "done")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        stats = reader.get_summary().statistics
        assert stats.message_count == 400 + 31 * 40 + 1
        assert stats.message_start_time == 0 and stats.message_end_time == 400_000_000
        topics = [ch.topic for _, ch, _ in reader.iter_messages()]
    assert topics.count("/s") == 400 and topics.count("/tf") == 1240 and topics.count("/log") == 1
    run = read_run(path)
    assert run.finished
    np.testing.assert_array_equal(run.signal("/s")["v"][:, 1], 2.0 * np.arange(400))
