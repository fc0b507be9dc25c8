"""cosim/host_exit.py: a process that hosted the plant's Python FMU ends without the C exit handlers, but with
its Python exit functions run, its output flushed and its exit code kept."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_exit_after_hosting_runs_the_exit_functions_flushes_and_keeps_the_code(tmp_path):
    marker = tmp_path / "atexit.txt"
    code = f"""
import atexit, sys
sys.path.insert(0, {str(ROOT)!r})
atexit.register(lambda: open({str(marker)!r}, "w").write("ran"))
sys.stdout.write("buffered, no newline")
sys.stderr.write("err text")
from cosim.host_exit import exit_after_hosting
exit_after_hosting(3)
print("not reached")
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 3
    assert p.stdout == "buffered, no newline" and p.stderr == "err text"
    assert marker.read_text() == "ran"
