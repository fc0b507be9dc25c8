"""The win64 DLLs run for real: the C importer (fmus/harness/r3fmu_harness.c) cross-compiled with mingw-w64
loads each FMU's Windows binary under wine (win64, no 32-bit part), instantiates, initialises and steps it
on the same input sequence as the Linux binary in the native build of the same importer; the outputs of
every step agree within 1e-12 (relative and absolute) for both FMUs and both FMI versions.

Inputs and outputs go through binary files of doubles, so no C library converts a number to text on either
side. The wine prefix lives in the user's cache folder (``$XDG_CACHE_HOME`` or ~/.cache, robot3-posture/wine:
created once, about 10 s; later runs start in about 1 s), outside the repository: a prefix maps drive Z: to
``/``, and tools that walk the source tree would follow it. On CI (``CI`` set, as .ci/run does) a missing
wine or mingw-w64 is a failure.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from controller import cgen_toolchain as tc
from controller.build_lock import build_lock

from _fmu_harness import harness_args, harness_binary
from _fmu_support import FMU_NAMES, VERSIONS, Instance, controller_inputs, pneumatic_inputs

N_STEPS = 300  # three FMU-state snapshot/serialise/restore cycles inside the harness
WINE = shutil.which("wine") or shutil.which("wine64")
WINE_PREFIX = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "robot3-posture" / "wine" / "prefix"


def _require_tools() -> None:
    missing = [name for name, ok in (("wine (apt: wine)", WINE), ("x86_64-w64-mingw32-gcc (apt: gcc-mingw-w64-x86-64)",
                                                                   tc.have_tool(tc.MINGW_CC))) if not ok]
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"missing on CI: {', '.join(missing)}; .ci/run installs them")
        pytest.skip(f"not installed here: {', '.join(missing)} (CI installs them)")


def _wine_env() -> dict[str, str]:
    env = dict(os.environ, WINEPREFIX=str(WINE_PREFIX), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    with build_lock(WINE_PREFIX.parent):  # one worker creates the prefix, the others wait for it
        if not (WINE_PREFIX / "system.reg").exists():
            subprocess.run([WINE, "wineboot", "--init"], env=env, capture_output=True, timeout=300)
    return env


def _windows_path(p: Path) -> str:
    """The path as a Windows program under wine sees it (wine maps / to drive Z:)."""
    return "Z:" + str(p.resolve()).replace("/", "\\")


def _inputs(name: str, version: int) -> np.ndarray:
    """(N_STEPS, n_inputs) varied, valid inputs in value-reference order."""
    if name == "PostureController":
        return np.array(controller_inputs(N_STEPS, seed=7)[0])
    inst = Instance(name, version)
    q0 = np.array([float(inst.var[n].start) for n in inst.names("q")])  # the FMU's start: the standing pose
    inst.free()
    return pneumatic_inputs(q0, N_STEPS).reshape(N_STEPS, -1)  # duty, q, qd per step


def _run(cmd: list[str], env: dict[str, str] | None = None) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, f"{' '.join(cmd)} -> {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "us_per_step" in r.stdout


#: the harness drives inputs and keeps the start parameters: the WrenchSchedule (no inputs, an empty table at its
#: start values) would give zeros on both platforms, which compares nothing
DRIVEN = tuple(n for n in FMU_NAMES if n != "WrenchSchedule")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", DRIVEN)
def test_win64_dll_under_wine_equals_linux_binary(name, version, tmp_path):
    _require_tools()
    env = _wine_env()
    u = _inputs(name, version)
    inputs = tmp_path / "inputs.bin"
    u.astype("<f8").tofile(inputs)
    lin_exe, win_exe = harness_binary(tmp_path, "linux"), harness_binary(tmp_path, "windows")
    lin = harness_args(name, version, tmp_path, "linux")
    win = harness_args(name, version, tmp_path, "windows")
    assert int(lin[4]) == u.shape[1]
    n_out = int(lin[6])
    common = [str(N_STEPS), *lin[3:], "1e-3"]
    _run([str(lin_exe), lin[0], *lin[1:3], *common, str(inputs), str(tmp_path / "linux.bin")])
    _run([WINE, str(win_exe), _windows_path(Path(win[0])), *win[1:3], *common, _windows_path(inputs),
          _windows_path(tmp_path / "windows.bin")], env)
    y_lin = np.fromfile(tmp_path / "linux.bin", dtype="<f8").reshape(N_STEPS, n_out)
    y_win = np.fromfile(tmp_path / "windows.bin", dtype="<f8").reshape(N_STEPS, n_out)
    assert np.all(np.isfinite(y_lin)) and np.ptp(y_lin, axis=0).max() > 0  # real, moving outputs
    np.testing.assert_allclose(y_win, y_lin, rtol=1e-12, atol=1e-12)
