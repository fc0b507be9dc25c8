"""A sweep worker's kept plant and FMU instances (cosim.sweep.reuse) give the results of fresh ones, bit for bit
(every logged group: plant, controller and actuators).

Each run is the ``shove`` scenario shortened to 30 ms (one 10 ms shove after 10 ms), FMI 2 and 3.  The
reference runs on fresh instances (``RunContext.reuse=False``); the reused runs come after a run with
another shove force and after one with other controller parameters and another plant configuration, so the
kept instances have been stepped, re-initialized and restored before.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.connections import COMPONENT_FMUS, FMU_ROLES
from cosim.fmu_cache import ExtractedFmus
from cosim.mcap_read import read_run
from cosim.sweep.adapter import WARM_UP_STEPS, run_cosim
from cosim.sweep.reuse import WorkerReuse, process_reuse
from cosim.sweep.runner import FMUCache, RunContext, warm_up
from cosim.sweep.spec import Case
from cosim.topics import TOPIC_ACTUATORS, TOPIC_CONTROLLER, TOPIC_PLANT
from fmus.build import build_fmu

SHORT = {"scenario.settle": 0.01, "scenario.duration": 0.03, "scenario.shove.count": 1,
         "scenario.shove.duration": 0.01, "scenario.shove.period": 0.02, "scenario.criteria.return_time": 0.015}


def _case(i: int, **params) -> Case:
    return Case(case_id=f"c{i}", scenario="shove", index=i, sample=0, params={**SHORT, **params})


def _run(case: Case, fmus: dict, tmp: Path, reuse: bool) -> tuple[dict, dict]:
    mcap = tmp / f"{case.case_id}-{reuse}.mcap"
    work = tmp / f"work-{case.case_id}-{reuse}"
    work.mkdir()
    out = run_cosim(case, RunContext(fmus=fmus, tmpdir=work, mcap_path=mcap, worker="test", reuse=reuse))
    run = read_run(mcap)
    return out, {topic: run.signal(topic) for topic in (TOPIC_PLANT, TOPIC_CONTROLLER, TOPIC_ACTUATORS)}


@pytest.mark.parametrize("version", [2, 3])
def test_reused_instances_equal_fresh(version, tmp_path):
    files = {role: build_fmu(COMPONENT_FMUS[role], version) for role in FMU_ROLES}
    extracted = ExtractedFmus(tmp_path / "fmus")
    fmus = {role: extracted.folder(p.read_bytes(), p.name) for role, p in files.items()}
    target = _case(0, **{"scenario.shove.force": 60.0})
    fresh, fresh_log = _run(target, fmus, tmp_path, reuse=False)
    keep = process_reuse()
    try:
        others = [_case(1, **{"scenario.shove.force": 20.0}),
                  _case(2, **{"scenario.shove.force": 40.0, "controller.Kp[1]": 2500.0, "plant.mu": 0.6})]
        for c in others:
            _run(c, fmus, tmp_path, reuse=True)
        assert len(keep._plants) == 2 and sorted(r for r, _ in keep._fmus) == sorted(FMU_ROLES)  # two plant configurations, one instance per FMU
        reused, reused_log = _run(target, fmus, tmp_path, reuse=True)
    finally:
        keep.release()
    assert reused == fresh
    assert fresh["metrics"]["shove1.peak_displacement"] > 1e-4  # the shove moved the robot
    for topic, sig in fresh_log.items():
        for name, arr in sig.items():
            np.testing.assert_array_equal(reused_log[topic][name], arr, err_msg=f"{topic}.{name}")


def test_restored_state_is_keyed_by_parameters(tmp_path):
    """Other parameter values re-initialize the kept instance (no state restored for them) and their run
    differs; the first values' state is restored afterwards."""
    files = {role: build_fmu(COMPONENT_FMUS[role], 2) for role in FMU_ROLES}
    extracted = ExtractedFmus(tmp_path / "fmus")
    fmus = {role: extracted.folder(p.read_bytes(), p.name) for role, p in files.items()}
    keep = process_reuse()
    try:
        a, _ = _run(_case(0), fmus, tmp_path, reuse=True)
        b, _ = _run(_case(1, **{"controller.Kp[1]": 1500.0}), fmus, tmp_path, reuse=True)
        ctrl = next(f for (role, _), f in keep._fmus.items() if role == "controller")
        assert len(ctrl._states) == 2
        a2, _ = _run(_case(2), fmus, tmp_path, reuse=True)
    finally:
        keep.release()
    assert a2 == a and b != a


def test_warmed_up_process_gives_the_fresh_results(tmp_path):
    """A worker's warm-up (the run function's ``warm_up``: the case run for a few macro steps) leaves a kept
    plant and both FMU instances, initialized for the short run; the full run afterwards equals a fresh one."""
    files = {role: build_fmu(COMPONENT_FMUS[role], 2) for role in FMU_ROLES}
    target = _case(0, **{"scenario.shove.force": 45.0, "plant.mu": 0.7})
    cache = FMUCache.from_files(files)
    keep = process_reuse()
    try:
        warm = warm_up(cache, "cosim.sweep.adapter:run_cosim", target, "test")
        assert warm.error == "" and warm.steps == ["import", "fmus", "run function"], warm
        assert len(keep._plants) == 1 and sorted(r for r, _ in keep._fmus) == sorted(FMU_ROLES)
        ctrl = next(f for (role, _), f in keep._fmus.items() if role == "controller")
        (key,) = ctrl._states  # one initialized state, saved for the warm-up's short run
        assert key[1] == pytest.approx(WARM_UP_STEPS * 1e-3)  # its stop time (h = 1 ms)
        fmus = cache.get()
        reused, reused_log = _run(target, fmus, tmp_path, reuse=True)
    finally:
        keep.release()
        cache.cleanup()
    fresh_dir = tmp_path / "fresh"
    fresh_dir.mkdir()
    cache2 = FMUCache.from_files(files)
    try:
        fresh, fresh_log = _run(target, cache2.get(), fresh_dir, reuse=False)
    finally:
        cache2.cleanup()
    assert reused == fresh
    for topic, sig in fresh_log.items():
        for name, arr in sig.items():
            np.testing.assert_array_equal(reused_log[topic][name], arr, err_msg=f"{topic}.{name}")


def test_failed_warm_up_is_recorded_not_raised():
    """A case the run rejects (a negative friction coefficient) ends the warm-up with its reason."""
    files = {role: build_fmu(COMPONENT_FMUS[role], 2) for role in FMU_ROLES}
    cache = FMUCache.from_files(files)
    try:
        warm = warm_up(cache, "cosim.sweep.adapter:run_cosim", _case(0, **{"plant.mu": -0.5}), "test")
    finally:
        process_reuse().release()
        cache.cleanup()
    assert warm.steps == ["import", "fmus"]
    assert "PlantConfig.mu" in warm.error
    bad = warm_up(FMUCache(), "cosim.sweep.adapter:no_such_function", None, "test")
    assert bad.steps == [] and "no_such_function" in bad.error


def test_release_frees_everything():
    keep = WorkerReuse()
    keep.release()
    assert keep._plants == {} and keep._fmus == {}
