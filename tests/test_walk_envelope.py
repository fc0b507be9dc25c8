"""The walking envelope (cosim.envelope.walk): the bisection over the forward speed per gait against a deterministic
run function with known thresholds (serial, resumed from its journal), the diagnosis of a failing run's
metrics, and the command line's checks of bad settings."""
from __future__ import annotations

import math

import pytest

from cosim.envelope.walk import (GAIT_SCENARIOS, WalkEnvelopeError, WalkEnvelopeSpec, diagnose, run_walk_envelope)
from cosim.sweep.results import Journal

SUPPORT_FN = "_envelope_support:walk_threshold_run"


def test_bisection_brackets_each_gaits_threshold(tmp_path):
    import _envelope_support as sup

    spec = WalkEnvelopeSpec()
    res = run_walk_envelope(spec, tmp_path, run_fn=SUPPORT_FN, serial=True, progress=False)
    rows = {r["gait"]: r for r in res.rows()}
    assert set(rows) == set(GAIT_SCENARIOS)
    n_runs = 1 + math.ceil(math.log2(spec.max_speed / spec.resolution))  # the top, then halvings
    for gait, r in rows.items():
        thr = sup.WALK_THRESHOLD[gait]
        assert r["top_speed"] <= thr < r["first_failing_speed"]
        assert r["first_failing_speed"] - r["top_speed"] <= spec.resolution
        assert r["runs"] == n_runs and r["failed_criteria"] == "speed_error"
        assert r["limiting"].startswith("speed") and r["scenario"] == GAIT_SCENARIOS[gait]
        assert r["probes"].split(";")[0] == f"{spec.max_speed:g}:fail"
    assert (tmp_path / "walk_envelope.png").stat().st_size > 5_000
    assert (tmp_path / "walk_envelope.csv").is_file()
    # started again: the journal is replayed, nothing runs twice, the table is the same
    again = run_walk_envelope(spec, tmp_path, run_fn=SUPPORT_FN, serial=True, progress=False, plot=False)
    assert again.report.skipped == 3 * n_runs and again.rows() == res.rows()
    ids = [r.case_id for r in Journal(tmp_path)]
    assert len(ids) == len(set(ids)) == 3 * n_runs


def test_diagnosis_puts_the_cause_before_its_effects():
    m = [{"name": "speed_error", "passed": False}, {"name": "stance_slip_max", "passed": False},
         {"name": "joint_limit_margin", "passed": True}, {"name": "mean_speed", "passed": True}]
    failed, verdict = diagnose(m)
    assert failed == ["speed_error", "stance_slip_max"] and verdict.startswith("stance slip")
    assert diagnose([{"name": "x", "passed": False}]) == (["x"], "x")
    assert diagnose([{"name": "x", "passed": True}]) == ([], "")
    assert diagnose([{"name": "stop_time", "passed": False, "evaluated": False}]) == ([], "")


def test_bad_settings_are_refused(capsys, tmp_path):
    with pytest.raises(WalkEnvelopeError, match="gaits"):
        WalkEnvelopeSpec(gaits=("gallop",))
    with pytest.raises(WalkEnvelopeError, match="sets these itself"):
        WalkEnvelopeSpec(sets={"scenario.walk.velocity": [0.1, 0, 0]})
    with pytest.raises(WalkEnvelopeError, match="max_speed"):
        WalkEnvelopeSpec(max_speed=-0.1)
    from cosim.cli import main as robot3

    assert robot3(["envelope", "walk", "--no-build", "--out", str(tmp_path), "--max-speed", "0"]) == 2
    assert "max_speed" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_real_walking_envelope_end_to_end(tmp_path, capsys):
    """`robot3 envelope walk` for the tripod, two bisection runs of short walks (2.5 s, one gait cycle judged): the
    real co-simulation, the table and the plot. At the top of the bracket, 0.4 m/s, the tripod's stride
    v beta / f = 0.2 m exceeds the controller's max_stride (0.09 m): the command is clamped (GAIT_LIMITED) to
    0.18 m/s and the speed criterion fails there."""
    import orjson

    from cosim.cli import main as robot3

    argv = ["envelope", "walk", "--gait", "tripod", "--max-runs", "2", "--walk-time", "2.5", "--serial",
            "--no-build", "--no-progress", "--set", "scenario.criteria.transient=1.0", "--out", str(tmp_path)]
    assert robot3(argv) == 0
    assert "2 cases: 0 already done, 2 run" in capsys.readouterr().out
    (row,) = orjson.loads((tmp_path / "walk_envelope.json").read_bytes())["gaits"]
    assert [p.split(":")[0] for p in row["probes"].split(";")] == ["0.4", "0.2"]
    top = row["runs_detail"][0]
    assert top["status"] == "failed" and "speed_error" in top["metrics"]["failed_criteria"].split(",")
    assert top["metrics"]["gait_limited_fraction"] > 0.5
    assert top["metrics"]["mean_speed"] == pytest.approx(0.4 * 0.09 / 0.2, rel=0.15)
    assert row["first_failing_speed"] <= 0.4 and row["top_speed"] in (0.0, 0.2)
    assert (tmp_path / "walk_envelope.png").stat().st_size > 5_000
