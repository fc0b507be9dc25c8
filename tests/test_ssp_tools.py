"""The whole robot in other tools: the SSP of ``stand`` and ``shove`` (``robot3 export-ssp``) run in the
project's own master over the SSD, in ecos, in libcosim and in fmpy.ssp, against ``robot3 run``.

Where the semantics are equal the body trajectory agrees to 1e-9 (m, rad):

* the own master over the SSD in Gauss-Seidel order (the table's order: controller, actuators, plant,
  disturbance) = ``robot3 run`` (the same FMUs, and the plant FMU runs the plant's one solver call);
* ecos (FMI 3) and libcosim (FMI 2), both Jacobi (every output handed over after all components stepped) =
  the own master in Jacobi mode;
* fmpy.ssp (FMI 2), Jacobi with every connector at 0 before the first transfer = the own master in that mode.

Jacobi differs from Gauss-Seidel by one macro step of delay on each FMU-to-FMU hop (duty, torque): a
difference of O(h), checked by halving h (the difference must shrink by at least a third) and bounded in size.
fmpy's zero start feeds the controller q = 0 for one step: a large transient (the difference is above 1 cm),
reproduced exactly by the own master, so its cause is that and nothing else.

Each run is its own process (the Python FMUs, docs/whole-system.md). 0.3 s simulated; the shove starts at 0.1 s.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.run import run_scenario
from cosim.ssp import export_ssp
from cosim.ssp_run import Trajectory

ROOT = Path(__file__).resolve().parents[1]
DURATION = 0.3
SETS = {"stand": {}, "shove": {"scenario": {"settle": 0.1, "shove.duration": 0.1}}}
TOL = 1e-9


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("ssp_tools")


_cache: dict = {}


def _ssp(work: Path, scenario: str, fmi: int, h: float = 1e-3) -> Path:
    key = ("ssp", scenario, fmi, h)
    if key not in _cache:
        sets = {k: dict(v) for k, v in SETS[scenario].items()}
        sets.setdefault("master", {})["h"] = h
        _cache[key] = export_ssp(scenario, work / f"{scenario}-fmi{fmi}-{h:g}.ssp", fmi=fmi, sets=sets,
                                 duration=DURATION).path
    return _cache[key]


def tool_run(work: Path, tool: str, scenario: str, fmi: int, mode: str = "gauss-seidel", h: float = 1e-3) -> Trajectory:
    """One tool's run of the exported SSP, in its own process."""
    key = (tool, scenario, fmi, mode, h)
    if key not in _cache:
        out = work / f"{tool}-{scenario}-{fmi}-{mode}-{h:g}.npz"
        p = subprocess.run([sys.executable, "-m", "cosim.ssp_run", tool, str(_ssp(work, scenario, fmi, h)), str(out),
                            mode], capture_output=True, text=True, timeout=900, cwd=ROOT)
        assert p.returncode == 0, f"{tool} {scenario}: {p.stderr[-3000:]}"
        _cache[key] = Trajectory.load(out)
    return _cache[key]


def native(work: Path, scenario: str) -> Trajectory:
    key = ("native", scenario)
    if key not in _cache:
        res = run_scenario(scenario, out_dir=work / f"native-{scenario}", duration=DURATION, plots=False,
                           sets={k: dict(v) for k, v in SETS[scenario].items()})
        assert res.outcome.error is None
        p = res.run.signal("/plant")
        pose = np.hstack([p["body_pos"], p["body_rpy"]])
        _cache[key] = Trajectory(np.arange(len(pose)) * 1e-3, pose, p["q"], res.outcome.timing.total)
    return _cache[key]


def _diff(a: Trajectory, b: Trajectory) -> float:
    """Largest difference of pose and q at the communication points both have."""
    ta, tb = np.round(a.t / 1e-4).astype(int), np.round(b.t / 1e-4).astype(int)
    common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
    assert len(common) >= 250
    return float(max(np.abs(a.pose[ia] - b.pose[ib]).max(), np.abs(a.q[ia] - b.q[ib]).max()))


@pytest.mark.parametrize("scenario", ["stand", "shove"])
@pytest.mark.parametrize("fmi", [3, 2])
def test_own_master_over_the_ssd_is_robot3_run(work, scenario, fmi):
    own = tool_run(work, "own", scenario, fmi)
    ref = native(work, scenario)
    assert _diff(own, ref) <= TOL
    if scenario == "shove":  # the disturbance reached the plant through the SSP's wrench table
        assert own.pose[-1, 1] - own.pose[100, 1] > 1e-3


@pytest.mark.parametrize("scenario", ["stand", "shove"])
def test_ecos_reads_the_ssp_and_matches_the_jacobi_master(work, scenario):
    ecos = tool_run(work, "ecos", scenario, 3)
    own = tool_run(work, "own", scenario, 3, "jacobi")
    assert _diff(ecos, own) <= TOL


@pytest.mark.parametrize("scenario", ["stand", "shove"])
def test_libcosim_reads_the_ssp_and_matches_the_jacobi_master(work, scenario):
    lc = tool_run(work, "libcosim", scenario, 2)
    own = tool_run(work, "own", scenario, 2, "jacobi")
    assert _diff(lc, own) <= TOL


@pytest.mark.parametrize("scenario", ["stand", "shove"])
def test_fmpy_ssp_matches_the_jacobi_master_with_its_zero_start(work, scenario):
    fm = tool_run(work, "fmpy", scenario, 2)
    assert _diff(fm, tool_run(work, "own", scenario, 2, "jacobi-zero")) <= TOL
    # the zero start is no small effect: the controller's first sample sees q = 0
    assert _diff(fm, tool_run(work, "own", scenario, 2, "jacobi")) > 1e-2


def test_jacobi_differs_from_gauss_seidel_by_o_h(work):
    """The shove at h and h / 2: Jacobi's extra step of delay per hop makes a difference of O(h), below 1 mm
    and 2 mrad in the body pose at h = 1 ms."""
    d = {}
    for h in (1e-3, 5e-4):
        gs = tool_run(work, "own", "shove", 3, "gauss-seidel", h)
        ja = tool_run(work, "own", "shove", 3, "jacobi", h)
        d[h] = (np.abs(gs.pose[:, :3] - ja.pose[:, :3]).max(), np.abs(gs.pose[:, 3:] - ja.pose[:, 3:]).max())
    pos, att = d[1e-3]
    assert 1e-7 < pos < 1e-3 and 1e-7 < att < 2e-3  # the semantics really differ, and by little
    assert d[5e-4][0] < 0.67 * pos and d[5e-4][1] < 0.67 * att
