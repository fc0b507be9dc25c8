"""The run log written by a second process: the co-simulation's own process only fills rows.

:class:`ProcessRunLogger` stands in for :class:`cosim.mcap_log.RunLogger` in a run. It starts a writer
process that owns the real ``RunLogger`` (the foxglove-sdk MCAP writer) and a
:class:`cosim.batch_writer.BatchWriter`. The run's :class:`cosim.step_log.StepLogger` writes its rows into
row buffers that both processes map (a file in ``/dev/shm``, unlinked as soon as the writer has mapped it).
It hands each full buffer over with a short message on a socket and goes on with the next buffer. Encoding,
``/tf``, ``/scene``, the events and the SDK's writing run on another core, in parallel with the plant. The
logged messages are the same as those of the in-process writer.

Everything else a run writes goes through the same socket, in order: attachments, metadata, ``/log``
entries and the finish. The socket keeps the order, so a FATAL entry follows the batches before it.

- **Errors.** An error in the writer process reaches the run as a :class:`cosim.mcap_log.LogError` at its
  next call (a batch handed over, a /log entry, the finish), with the writer's message.
- **A killed run.** If the run's process dies, the writer sees the socket close. It then finishes the file
  with every batch it received, so the file is indexed; the batch in progress is lost, as in-process.
- **CPU.** ``cpu_time`` (after :meth:`ProcessRunLogger.finish`) is the writer's CPU time for the run: the
  logging still costs that much CPU, on the other core.
- **The writer process** is a fresh interpreter (``python -c``, with this process's ``sys.path``) started on
  first use and reused by the process's later runs (one run at a time each; a second concurrent run starts a
  second writer). It is not a multiprocessing child: those re-import the caller's main script, which a script
  without a ``__main__`` guard would run again.

A live run keeps the in-process writer, because its WebSocket server shares the writer's foxglove-sdk
context. A sweep's workers keep it too, because there every core runs a simulation. See
``master.log_process`` (:mod:`cosim.master_defaults`) and docs/logging.md.
"""
from __future__ import annotations

import atexit
import mmap
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from cosim.batch_writer import BatchSpec, BatchWriter
from cosim.master_defaults import MASTER_DEFAULTS
from cosim.mcap_log import LogError, RunLogger

#: row buffers per sink: the run fills one while the writer works on the others
SLOTS = 4
#: how long the run waits for the writer process to answer at the finish (s); the writer has by then at
#: most SLOTS batches left to write
FINISH_TIMEOUT = 120.0
_SHM_DIR = "/dev/shm"


class _Writer:
    """One writer process and this side of its socket."""

    def __init__(self):
        ours, theirs = socket.socketpair()
        code = (f"import sys; sys.path[:0] = {sys.path!r}; "
                f"from cosim.log_process import serve; serve({theirs.fileno()})")
        self.proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(theirs.fileno(),),
                                     stdin=subprocess.DEVNULL)
        theirs.close()
        self.conn = Connection(ours.detach())

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        self.conn.close()
        try:
            self.proc.wait(timeout=FINISH_TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.kill()


#: idle writer processes of this process, reused by its next runs (a cache of helper processes; each serves
#: one run at a time)
_IDLE: list[_Writer] = []
_IDLE_LOCK = threading.Lock()


def _take_writer() -> _Writer:
    with _IDLE_LOCK:
        while _IDLE:
            w = _IDLE.pop()
            if w.alive():
                return w
    return _Writer()


def prestart() -> None:
    """Start a writer process now if none is idle, so that its start (about 0.3 s) overlaps the run's set-up
    (the build check, the FMUs, the plant) instead of the first batches."""
    with _IDLE_LOCK:
        if any(w.alive() for w in _IDLE):
            return
    _give_back(_Writer())


def _give_back(w: _Writer) -> None:
    with _IDLE_LOCK:
        _IDLE.append(w)


def _forget_idle() -> None:
    """In a forked child: the parent's idle writers are the parent's (their sockets are shared with it), so
    the child starts without any (it closes only its copies of their sockets)."""
    _IDLE.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_idle)


@atexit.register
def _close_idle() -> None:
    with _IDLE_LOCK:
        idle = list(_IDLE)
        _IDLE.clear()
    for w in idle:
        w.close()


class ProcessRunLogger:
    """A run's MCAP log written by a writer process (context manager; finishes on exit, also after an
    exception). The calls a run makes (:meth:`add_attachment`, :meth:`add_metadata`, :meth:`log`,
    :meth:`batch_sink` for its step logger, :meth:`flush`, :meth:`finish`) are those of
    :class:`cosim.mcap_log.RunLogger`; the messages and the file are the same."""

    def __init__(self, path: str | Path, *, flush_period: float = MASTER_DEFAULTS["flush_period"]):
        if not flush_period > 0:
            raise LogError(f"flush_period = {flush_period} s must be > 0 (the longest span a killed run loses)")
        if os.name != "posix":
            raise LogError("a writer process needs a POSIX system (its socket and shared row buffers); write the "
                           "log in the run's process with --set master.log_process=0")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.context = None  # the SDK context lives in the writer process (no live server here)
        self.counts: dict[str, int] = {}
        self.cpu_time = 0.0
        self.finished = False
        self._error: str | None = None
        self._sinks: list[_ProcessSink] = []
        self._writer = _take_writer()
        self._conn = self._writer.conn
        self._send("open", str(self.path), float(flush_period))

    # -- the socket ----------------------------------------------------------------------------------------
    def _send(self, *msg: Any) -> None:
        if self.finished:
            raise LogError(f"{msg[0]}: the log {self.path} was already finished")
        self._poll()
        try:
            self._conn.send(msg)
        except (BrokenPipeError, EOFError, OSError) as exc:
            raise LogError(self._died(f"sending {msg[0]!r} failed ({exc})")) from None

    def _poll(self) -> None:
        """Take the writer's answers that have arrived (raises its error)."""
        while self._conn.poll():
            self._answer(self._recv())

    def _recv(self) -> tuple:
        try:
            return self._conn.recv()
        except (EOFError, OSError) as exc:
            raise LogError(self._died(f"no answer ({type(exc).__name__})")) from None

    def _answer(self, msg: tuple) -> None:
        if msg[0] == "done":
            self._sinks[msg[1]].done(msg[2])
        elif msg[0] == "error":
            self._error = msg[1]
            raise LogError(f"the log writer process failed: {msg[1]}")
        elif msg[0] == "finished":
            self.counts, self.cpu_time = dict(msg[1]), float(msg[2])

    def _died(self, what: str) -> str:
        try:
            code = self._writer.proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            code = None
        return (f"the log writer process of {self.path} is gone ({what}; exit code {code})"
                + (f": {self._error}" if self._error else ""))

    def wait_for(self, sink: int, slot: int) -> None:
        """Block until the writer has written buffer ``slot`` of sink ``sink``."""
        while self._sinks[sink].busy[slot]:
            self._answer(self._recv())

    # -- the RunLogger calls ---------------------------------------------------------------------------------
    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        """An MCAP attachment (written by the writer process)."""
        self._send("attach", name, bytes(data), media_type)

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """An MCAP metadata record (values as ``RunLogger.add_metadata`` takes them)."""
        self._send("meta", name, dict(data))

    def log(self, t_ns: int, level: str, message: str, name: str = "robot3.cosim") -> None:
        """A /log entry (foxglove.Log), after every batch handed over before it."""
        self._send("log", int(t_ns), level, message, name)

    def flush(self) -> None:
        """Finish the chunk in progress and write it to the file (after the batches handed over)."""
        self._send("flush")

    def batch_sink(self, spec: BatchSpec, batch: int, width: int) -> "_ProcessSink":
        """The row buffers of a step logger and the hand-over of its batches (:class:`cosim.step_log.BatchSink`)."""
        sink = _ProcessSink(self, len(self._sinks), batch, width)
        self._sinks.append(sink)
        try:
            self._send("sink", sink.index, spec, sink.path, batch, width)
        except LogError:
            sink.unlink()
            raise
        return sink

    def finish(self) -> None:
        """Every batch written, the summary section, the file closed (idempotent); the writer process serves
        the process's next run."""
        if self.finished:
            return
        reusable = False
        try:
            try:
                self._conn.send(("finish",))
            except (BrokenPipeError, OSError):
                pass
            deadline = time.monotonic() + FINISH_TIMEOUT
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise LogError(f"the log writer process of {self.path} did not finish within "
                                   f"{FINISH_TIMEOUT:g} s")
                if not self._conn.poll(min(1.0, left)):
                    if not self._writer.alive():
                        raise LogError(self._died("it ended before the finish"))
                    continue
                msg = self._recv()
                self._answer(msg)
                if msg[0] == "finished":
                    reusable = self._error is None
                    break
        finally:
            self.finished = True
            for s in self._sinks:
                s.unlink()
            if reusable:
                _give_back(self._writer)
            else:
                self._writer.close()

    def __enter__(self) -> "ProcessRunLogger":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.finish()
            return
        try:  # an exception is on its way: the file is finished, a second error is not raised over it
            self.finish()
        except LogError:
            pass


def _row_file(size: int) -> tuple[str, int]:
    """(path, open fd) of a new file of ``size`` bytes with its blocks allocated: in /dev/shm (memory), else in
    the temporary folder. The blocks are reserved here because writing a page of a mapped file that the file
    system cannot back kills the process (SIGBUS) instead of raising an error."""
    dirs = [d for d in (_SHM_DIR, tempfile.gettempdir()) if os.path.isdir(d) and os.access(d, os.W_OK)]
    errors = []
    for d in dirs:
        fd, path = tempfile.mkstemp(prefix="robot3-log-rows-", suffix=".f64", dir=d)
        try:
            os.posix_fallocate(fd, 0, size)
            return path, fd
        except OSError as exc:
            errors.append(f"{d}: {exc}")
            os.close(fd)
            os.unlink(path)
    where = " or ".join(dirs) or "any writable folder"
    raise LogError(f"no room for the run log's row buffers ({size / 1e6:.1f} MB) in {where} ({'; '.join(errors)}); "
                   "free space there, or write the log in the run's process with --set master.log_process=0")


def _mapped(fd: int, shape: tuple[int, int, int], write: bool) -> np.ndarray:
    """A plain float64 array over the file ``fd`` (of the array's size) mapped shared. Not a ``np.memmap``:
    its Python-level indexing costs several microseconds per row."""
    size = int(np.prod(shape)) * 8
    mm = mmap.mmap(fd, size, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ | (mmap.PROT_WRITE if write else 0))
    arr = np.frombuffer(mm, dtype=np.float64).reshape(shape)
    return arr  # read-only in the writer (a map without PROT_WRITE)


class _ProcessSink:
    """SLOTS row buffers in a file both processes map; :meth:`submit` hands one to the writer and returns the
    next free one (waiting for the writer only if all the others are still being written)."""

    def __init__(self, owner: ProcessRunLogger, index: int, batch: int, width: int):
        self.owner, self.index = owner, index
        shape = (SLOTS, batch, width)
        self.path, fd = _row_file(int(np.prod(shape)) * 8)
        try:
            self._map = _mapped(fd, shape, write=True)
        finally:
            os.close(fd)
        self.busy = [False] * SLOTS
        self._slot = 0
        self.rows = self._map[0]

    def submit(self, ks: Sequence[int], n: int) -> np.ndarray:
        slot = self._slot
        self.owner._send("batch", self.index, slot, list(ks), int(n))
        self.busy[slot] = True
        self._slot = (slot + 1) % SLOTS
        self.owner.wait_for(self.index, self._slot)
        self.rows = self._map[self._slot]
        return self.rows

    def done(self, slot: int) -> None:
        self.busy[slot] = False

    def unlink(self) -> None:
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


def serve(fd: int) -> None:
    """The writer process's main loop on the socket ``fd``: one run after the other (``open`` .. ``finish``),
    until the run's process closes the socket or a run fails."""
    conn = Connection(fd)
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return
            if msg[0] != "open":
                conn.send(("error", f"expected an open request, got {msg[0]!r}"))
                return
            if not _serve_run(conn, msg[1], msg[2]):
                return
    finally:
        conn.close()


def _serve_run(conn: Connection, path: str, flush_period: float) -> bool:
    """One run: a RunLogger on ``path`` and the batch writers of the run's sinks, driven by the messages on
    ``conn`` until the finish (True: ready for the next run) or until the run's process is gone or the run
    failed (False)."""
    cpu0 = time.process_time()
    ok = True
    log = None
    sinks: dict[int, tuple[BatchWriter, np.ndarray]] = {}
    try:
        log = RunLogger(path, flush_period=flush_period)
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                ok = False
                break  # the run's process is gone: finish the file with what it handed over
            op = msg[0]
            if op == "batch":
                _, sid, slot, ks, n = msg
                writer, rows = sinks[sid]
                writer.write(ks, rows[slot, :n])
                conn.send(("done", sid, slot))
            elif op == "sink":
                _, sid, spec, rows_path, batch, width = msg
                fd = os.open(rows_path, os.O_RDONLY)
                try:
                    rows = _mapped(fd, (SLOTS, batch, width), write=False)
                finally:
                    os.close(fd)
                os.unlink(rows_path)  # both processes have it mapped: nothing is left behind if either dies
                sinks[sid] = (BatchWriter(log, spec), rows)
            elif op == "attach":
                log.add_attachment(*msg[1:])
            elif op == "meta":
                log.add_metadata(*msg[1:])
            elif op == "log":
                log.log(*msg[1:])
            elif op == "flush":
                log.flush()
            elif op == "finish":
                break
            else:
                raise LogError(f"unknown request {op!r} to the log writer")
    except BaseException as exc:  # noqa: BLE001 - reported to the run, which raises it as a LogError
        ok = False
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"))
        except OSError:
            pass
    finally:
        counts = {}
        if log is not None:
            log.finish()
            counts = dict(log.counts)
        try:
            conn.send(("finished", counts, time.process_time() - cpu0))
        except OSError:
            ok = False
    return ok
