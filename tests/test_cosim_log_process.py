"""The run log written by a writer process (cosim/log_process.py): the same messages as the in-process writer,
one writer reused by a process's runs, the writer's errors reaching the run, a killed run's file finished by
the writer, and the choice of the writer (``master.log_process``)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

import cosim.log_process as lp
from controller.description import load_robot
import cosim.run as run_mod
from cosim.log_process import ProcessRunLogger
from cosim.master_defaults import LOG_PROCESS_MIN_STEPS
from cosim.mcap_log import LogError
from cosim.mcap_read import read_run
from cosim.run import ensure_fmus, log_writer, run_scenario
from cosim.run_setup import prepare_run
from cosim.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmus3():
    return ensure_fmus(3)


def _records(path: Path) -> tuple[dict, dict, dict]:
    """Every message (log time, bytes) per topic, every attachment and every metadata record of an MCAP."""
    msgs: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, ch, m in reader.iter_messages():
            msgs.setdefault(ch.topic, []).append((m.log_time, m.data))
    with open(path, "rb") as f:
        atts = {a.name: a.data for a in make_reader(f).iter_attachments()}
    with open(path, "rb") as f:
        meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    return msgs, atts, meta


def test_the_writer_process_writes_the_in_process_messages(fmus3, tmp_path):
    """A shove with a lift-off-free stance, its status events and its /scene: every message of every topic,
    byte for byte and at the same log time, every attachment and every metadata record but the master's
    setting itself are those of the in-process writer; so are the summary's message counts."""
    res = {}
    for mode in (0, 2):
        res[mode] = run_scenario("shove", out_dir=tmp_path / f"m{mode}", fmus=fmus3, plots=False,
                                 sets=["scenario.duration=1.4", "scenario.settle=0.5", f"master.log_process={mode}"])
    assert res[0].summary["log_writer"]["where"] == "in-process"
    assert res[2].summary["log_writer"]["where"] == "process"
    assert res[2].summary["log_writer"]["cpu_time"] > 0
    (m0, a0, d0), (m2, a2, d2) = _records(res[0].mcap), _records(res[2].mcap)
    assert set(m0) == set(m2) == {"/signals", "/tf", "/scene", "/log"}
    for topic in m0:
        assert len(m0[topic]) == len(m2[topic]) > 0, topic
        assert m0[topic] == m2[topic], topic
    assert a0 == a2 and set(a0) >= {"robot3.urdf", "shove.toml"}
    assert set(d0) == set(d2)
    for name in d0:
        if name != "parameters":
            assert d0[name] == d2[name], name
    p0, p2 = ({k: json.loads(v) if v[:1] in "{[" else v for k, v in d["parameters"].items()} for d in (d0, d2))
    assert p0["master"].pop("log_process") == 0 and p2["master"].pop("log_process") == 2
    assert p0 == p2
    assert res[0].summary["message_counts"] == res[2].summary["message_counts"]
    assert res[2].summary["message_counts"]["/signals"] == res[2].summary["steps"] == 1400
    assert read_run(res[2].mcap).finished


def test_one_writer_serves_the_process_runs_one_after_the_other(fmus3, tmp_path, monkeypatch):
    """Two runs in a row start one writer process; each log is whole and finished."""
    lp._close_idle()
    started = []
    original = lp._Writer.__init__

    def counting(self):
        started.append(1)
        original(self)

    monkeypatch.setattr(lp._Writer, "__init__", counting)
    for i in range(2):
        res = run_scenario("stand", out_dir=tmp_path / f"r{i}", fmus=fmus3, plots=False,
                           sets=["scenario.duration=0.6", "master.log_process=2"])
        run = read_run(res.mcap)
        assert run.finished and run.count("/plant") == res.summary["steps"] == 600
    assert len(started) == 1
    assert len(lp._IDLE) == 1 and lp._IDLE[0].alive()


def test_an_error_in_the_writer_reaches_the_run(tmp_path):
    """A /log entry the writer refuses (an unknown level, which RunLogger.log raises for): the run gets a
    LogError with the writer's message; the file is still finished; that writer is not reused."""
    lp._close_idle()
    log = ProcessRunLogger(tmp_path / "e.mcap")
    writer = log._writer
    with pytest.raises(LogError, match="log writer process failed: ValueError: log level 'BOGUS'"):
        log.log(0, "BOGUS", "a level that does not exist")
        log.finish()
    log.finish()  # idempotent after the failure
    assert log.finished and not lp._IDLE
    writer.proc.wait(timeout=30)
    assert writer.proc.returncode == 0
    assert read_run(tmp_path / "e.mcap").finished


def test_calls_after_the_finish_are_refused(tmp_path):
    with ProcessRunLogger(tmp_path / "f.mcap") as log:
        log.add_metadata("x", {"a": 1})
    with pytest.raises(LogError, match="already finished"):
        log.log(0, "INFO", "late")
    assert read_run(tmp_path / "f.mcap").finished


def test_a_killed_run_leaves_a_finished_log(fmus3, tmp_path):
    """The run's process SIGKILLs itself at 1.2 s of a 3 s stand: the writer sees its socket close and
    finishes the file with the batches it was handed (every whole batch up to the kill)."""
    out = tmp_path / "killed"
    code = f"""
import os, signal, sys
sys.path[:0] = [{str(ROOT)!r}]
from cosim.run import run_scenario
def progress(k, wall, n, h):
    if k >= 1200:
        os.kill(os.getpid(), signal.SIGKILL)
run_scenario("stand", out_dir={str(out)!r}, build=False, plots=False, progress=progress,
             sets=["scenario.duration=3", "master.log_process=2"])
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == -9, r.stderr
    mcap = out / "run.mcap"
    for _ in range(100):  # the writer finishes the file right after the kill
        try:
            run = read_run(mcap)
            if run.finished:
                break
        except Exception:  # noqa: BLE001 - the summary section is being written
            pass
        subprocess.run(["sleep", "0.1"])
    run = read_run(mcap)
    assert run.finished
    n = run.count("/plant")
    assert 1000 <= n <= 1400 and n % 200 == 0, n
    t = run.signal("/plant")["t"]
    assert t[0] == 0.0 and abs(t[-1] - (n - 1) * 1e-3) < 1e-12


@pytest.mark.parametrize("mode, live, worker, steps, cpus, where", [
    (0, False, False, 10 ** 6, 8, "in-process"),
    (2, False, False, 10, 1, "process"),
    (2, True, False, 10 ** 6, 8, "in-process"),      # a live run's server shares the writer's context
    (1, False, False, LOG_PROCESS_MIN_STEPS, 2, "process"),
    (1, False, False, LOG_PROCESS_MIN_STEPS - 1, 2, "in-process"),
    (1, False, True, 10 ** 6, 8, "in-process"),      # a sweep worker: every core runs a simulation
    (1, False, False, 10 ** 6, 1, "in-process"),
])
def test_where_the_log_is_written(monkeypatch, mode, live, worker, steps, cpus, where):
    monkeypatch.setattr(run_mod, "usable_cpus", lambda: cpus)
    assert log_writer(mode, live, worker, steps) == where


def test_the_automatic_choice_keeps_a_non_posix_system_in_process(monkeypatch, tmp_path):
    monkeypatch.setattr(run_mod, "usable_cpus", lambda: 2)
    monkeypatch.setattr(run_mod.os, "name", "nt")
    assert log_writer(1, False, False, 10 ** 6) == "in-process"
    monkeypatch.setattr(lp.os, "name", "nt")
    with pytest.raises(LogError, match="POSIX.*master.log_process=0"):
        ProcessRunLogger(tmp_path / "w.mcap")


@pytest.mark.parametrize("value", ["3", "0.5", "-1"])
def test_a_bad_log_process_setting_is_refused(value):
    with pytest.raises(ScenarioError, match="master.log_process"):
        prepare_run("stand", {"master": {"log_process": float(value)}}, None, None, load_robot())


def test_no_room_for_the_row_buffers_is_a_clear_error(monkeypatch, tmp_path):
    """A file system that cannot back the row buffers (full /dev/shm and temporary folder) is refused up front,
    with the fix, instead of a SIGBUS at the first row written into an unbacked page; nothing is left behind."""
    import errno
    import os

    monkeypatch.setattr(lp.tempfile, "gettempdir", lambda: str(tmp_path))
    monkeypatch.setattr(lp, "_SHM_DIR", str(tmp_path / "shm"))

    def full(fd, offset, size):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(lp.os, "posix_fallocate", full)
    with pytest.raises(LogError, match=r"no room for the run log's row buffers \(1\.0 MB\).*master.log_process=0"):
        lp._row_file(10 ** 6)
    assert list(tmp_path.iterdir()) == []


def test_a_forked_child_does_not_take_the_parent_s_writer(tmp_path):
    """A process that forks after a run: the child must not talk to the parent's idle writer over the shared
    socket; it starts its own, and the parent's writer still serves the parent."""
    import os

    with ProcessRunLogger(tmp_path / "parent1.mcap") as log:
        log.add_metadata("who", {"p": "parent"})
    assert len(lp._IDLE) == 1
    parent_writer = lp._IDLE[0]
    pid = os.fork()
    if pid == 0:  # the child: no inherited idle writer
        code = 0 if not lp._IDLE else 1
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0
    with ProcessRunLogger(tmp_path / "parent2.mcap") as log:  # the parent's writer is intact
        assert log._writer is parent_writer
        log.add_metadata("who", {"p": "parent again"})
    assert read_run(tmp_path / "parent2.mcap").meta("who") == {"p": "parent again"}
