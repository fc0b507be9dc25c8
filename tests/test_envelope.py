"""The shove envelope (cosim.envelope): the physical limits against hand calculations on the robot description,
the bisection against a deterministic run function with known thresholds (serial, on Dask, interrupted and
resumed, with failing runs), and one short real envelope run through ``robot3 envelope``.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from controller.description import load_robot
from cosim.envelope.bisection import Bisection, BisectionError
from cosim.envelope.limits import convex_hull, nominal_stance, physical_limits
from cosim.envelope.study import EnvelopeError, EnvelopeSpec, run_envelope, study_limits
from cosim.sweep.results import Journal

TESTS = Path(__file__).resolve().parent
SUPPORT_FN = "_envelope_support:threshold_run"


@pytest.fixture(scope="module")
def robot():
    return load_robot()


# ------------------------------------------------------------------------------------------ physical limits
def test_limits_by_hand(robot):
    """mu m g, and m g (distance to the support polygon's edge along d) / (push height) with the edges worked
    out from the description's nominal feet: front LF-RF at x = 0.1729 m, rear LR-RR at x = -0.1958 m, left
    LM (0, 0.2135) - LR (-0.1958, 0.2126); COM at x = -0.0250 m; the push at the body reference point, 0.23 m."""
    assert robot.total_mass == pytest.approx(13.6) and robot.gravity == 9.81
    feet = robot.foot_positions(robot.nominal_q)
    lf, lm, lr = feet[0, :2], feet[1, :2], feet[2, :2]
    com_x = robot.com(robot.nominal_q)[0]
    assert lf == pytest.approx([0.17292, 0.16165], abs=1e-5) and com_x == pytest.approx(-0.02505, abs=1e-5)
    mg, h = 13.6 * 9.81, 0.23
    st = nominal_stance(robot)
    assert st.push_height == h and st.weight == pytest.approx(mg)
    lim = {a: physical_limits(st, 0.8, a) for a in (0.0, 90.0, 180.0, 270.0)}
    for x in lim.values():
        assert x.slide == pytest.approx(0.8 * mg)  # 106.7 N
    assert lim[0.0].tip == pytest.approx(mg * (lf[0] - com_x) / h, rel=1e-12)  # 114.8 N
    assert lim[180.0].tip == pytest.approx(mg * (com_x - lr[0]) / h, rel=1e-12)  # 99.1 N, tipping limits it
    y_edge = lm[1] + (lr[1] - lm[1]) * (com_x - lm[0]) / (lr[0] - lm[0])
    assert lim[90.0].tip == pytest.approx(mg * y_edge / h, rel=1e-12) == lim[270.0].tip  # 123.8 N
    assert lim[180.0].limit == lim[180.0].tip and lim[180.0].limited_by == "tipping"
    assert lim[90.0].limit == lim[90.0].slide and lim[90.0].limited_by == "sliding"
    assert (round(lim[0.0].tip, 1), round(lim[90.0].tip, 1), round(lim[180.0].tip, 1)) == (114.8, 123.8, 99.1)


def test_tipping_is_the_least_force_over_every_support_edge(robot):
    """The ray distance of the implementation equals the moment balance about every support edge: for each
    pair of feet whose line has every foot on one side, F_e = m g s_e / (h d . n_e); the least over the edges
    with d . n_e > 0 (brute force over pairs, no hull)."""
    st = nominal_stance(robot)
    feet = robot.foot_positions(robot.nominal_q)[:, :2]
    c = st.com[:2]
    edges = []
    for i, j in itertools.combinations(range(len(feet)), 2):
        e = feet[j] - feet[i]
        n = np.array([e[1], -e[0]]) / np.hypot(*e)
        side = (feet - feet[i]) @ n
        if np.all(side <= 1e-12) or np.all(side >= -1e-12):
            n = n if np.all(side <= 1e-12) else -n  # outward: every foot behind the line
            edges.append((n, float(n @ (feet[i] - c))))
    assert len(edges) == 6  # the six feet are the polygon's corners
    for a in np.arange(0.0, 360.0, 5.0):
        d = np.array([math.cos(math.radians(a)), math.sin(math.radians(a))])
        brute = min(st.weight * s / (st.push_height * float(n @ d)) for n, s in edges if n @ d > 1e-12)
        assert physical_limits(st, 0.8, a).tip == pytest.approx(brute, rel=1e-12)


def test_convex_hull_drops_inner_and_collinear_points():
    pts = np.array([[0, 0], [2, 0], [1, 0], [2, 2], [0, 2], [1, 1]], dtype=float)
    hull = convex_hull(pts)
    assert {tuple(p) for p in hull} == {(0, 0), (2, 0), (2, 2), (0, 2)}
    area = 0.5 * sum(hull[k, 0] * hull[(k + 1) % 4, 1] - hull[(k + 1) % 4, 0] * hull[k, 1] for k in range(4))
    assert area == pytest.approx(4.0)  # counter-clockwise


def test_study_limits_use_the_plant_mu_and_refuse_what_they_do_not_model():
    lims = study_limits(EnvelopeSpec(directions=4, sets={"plant.mu": 0.5}))
    assert [x.direction_deg for x in lims] == [0.0, 90.0, 180.0, 270.0]
    assert lims[1].slide == pytest.approx(0.5 * 13.6 * 9.81)
    from cosim.envelope.limits import LimitsError

    with pytest.raises(LimitsError, match="payload_mass"):
        study_limits(EnvelopeSpec(sets={"plant.payload_mass": 13.6}))
    with pytest.raises(EnvelopeError, match="sets these itself"):
        EnvelopeSpec(sets={"scenario.shove.force": 30.0})
    with pytest.raises(EnvelopeError, match="finite number > 0"):
        EnvelopeSpec(criteria={"slip_max": -1.0})


def test_cli_refuses_bad_settings_before_running(capsys, tmp_path):
    from cosim.cli import main as robot3

    for args, msg in ((["--directions", "0"], "positive integer"), (["--set", "plant.mu=abc"], "plant.mu"),
                      (["--criterion", "slip_max=-2"], "finite number > 0"),
                      (["--set", "scenario.shove.direction=[1, 0, 0]"], "sets these itself")):
        assert robot3(["envelope", "shove", "--no-build", "--out", str(tmp_path), *args]) == 2
        assert msg in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing was run or written


def test_mu_sweep_refuses_bad_coefficients(capsys, tmp_path):
    from cosim.cli import main as robot3

    for args, msg in ((["--mu", "0.5,abc"], "not a number"), (["--mu", "0.5,-1"], "> 0"),
                      (["--mu", "0.5,0.5"], "twice"), (["--mu", "0.5", "--set", "plant.mu=0.7"], "give one of them")):
        assert robot3(["envelope", "shove", "--no-build", "--out", str(tmp_path), *args]) == 2
        assert msg in capsys.readouterr().err
    assert robot3(["envelope", "walk", "--no-build", "--out", str(tmp_path), "--mu", "0.5"]) == 2
    assert "--mu sweeps the shove envelope" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_mu_sweep_table_and_plot(tmp_path):
    """envelope_mu.csv holds every coefficient's rows with the share withstood / limit as the studies gave it;
    the plot is written."""
    from cosim.envelope.mu_sweep import MU_CSV, MU_PLOT, read_rows, write_mu_sweep

    def table(mu):
        return [{"direction_deg": a, "withstood_N": 40.0 * mu + a / 10, "first_failing_N": 42.0 * mu + a / 10,
                 "limit_N": 133.4 * mu, "limited_by": "sliding", "fraction_of_limit": (40.0 * mu + a / 10) / (133.4 * mu),
                 "limiting": "ground friction"} for a in (0.0, 90.0, 180.0, 270.0)]

    tables = {0.5: table(0.5), 1.0: table(1.0)}
    files = write_mu_sweep(tables, tmp_path)
    assert files == [tmp_path / MU_CSV, tmp_path / MU_PLOT] and (tmp_path / MU_PLOT).stat().st_size > 10_000
    rows = read_rows(tmp_path / MU_CSV)
    assert len(rows) == 8 and {float(r["mu"]) for r in rows} == {0.5, 1.0}
    for r in rows:
        assert r["fraction_of_limit"] == pytest.approx(r["withstood_N"] / r["limit_N"], rel=1e-12)


# ------------------------------------------------------------------------------------------------ diagnosis
def test_actuator_force_error_inverts_step_8(robot):
    """tau_l = -J_l^T R_BN f_l (step 8) for a rear leg (3 joints, J square): the force error is recovered exactly."""
    from controller.description.model import rpy_matrix
    from cosim.envelope.diagnose import actuator_force_error

    leg = 2  # LR, three joints
    rpy = np.array([0.05, -0.03, 0.4])
    f = np.array([3.0, -2.0, 25.0])
    tau = np.zeros(24)
    sl = robot.legs[leg].q_slice
    tau[sl] = -robot.leg_jacobian("LR", robot.nominal_q).T @ rpy_matrix(rpy).T @ f
    np.testing.assert_allclose(actuator_force_error(robot, leg, robot.nominal_q, rpy, tau), f, rtol=1e-10)


def test_velocity_share():
    from cosim.envelope.diagnose import velocity_share

    rng = np.random.default_rng(3)
    qd = rng.normal(size=(200, 24))
    win, pre = np.arange(200) >= 50, np.arange(200) < 50
    sl = slice(3, 7)
    friction = -np.array([9.0] * 24) * qd  # the torque-velocity law alone: all of it
    assert velocity_share(friction, qd, win, pre, sl) == pytest.approx(1.0, abs=1e-12)
    lag = np.zeros((200, 24))
    lag[win] = np.linspace(0.0, 0.5, win.sum())[:, None]  # a ramp in time, uncorrelated with qd: almost none
    assert velocity_share(lag, qd, win, pre, sl) < 0.05
    mixed = friction + 3.0 * lag  # part of it
    assert 0.0 < velocity_share(mixed, qd, win, pre, sl) < 1.0


# ------------------------------------------------------------------------------------------------ bisection
def test_bisection_sequence_by_hand():
    """Threshold 61.3 N in [0, 100] at 2 N: 100 fails, 50 ok, 75 fails, 62.5 fails, 56.25 ok, 59.375 ok,
    60.938 ok; the bracket [60.938, 62.5] is then 1.56 N wide."""
    b = Bisection(0.0, 100.0, 2.0, 20)
    seen = []
    while (f := b.next_force()) is not None:
        seen.append(f)
        b.update(f, f <= 61.3)
    assert seen == [100.0, 50.0, 75.0, 62.5, 56.25, 59.375, 60.938]
    assert b.withstood == 60.938 and b.first_failure.force == 62.5
    with pytest.raises(BisectionError, match="asked for None"):
        b.update(61.0, True)
    with pytest.raises(BisectionError, match="0 <= lo < hi"):
        Bisection(10.0, 5.0, 1.0, 5)
    top = Bisection(0.0, 80.0, 2.0, 20)
    top.update(80.0, True)  # the limit itself is withstood: one run, no failing force
    assert top.next_force() is None and top.withstood == 80.0 and top.first_failure is None
    short = Bisection(0.0, 80.0, 0.001, 3)
    for _ in range(3):
        short.update(short.next_force(), False)
    assert short.next_force() is None and short.withstood == 0.0 and short.first_failure.force == 20.0


def _threshold(deg: float) -> float:
    import _envelope_support

    return _envelope_support.threshold(deg)


def _check_rows(rows, spec, lims):
    for r, lim in zip(rows, lims):
        thr = _threshold(r["direction_deg"])
        n_runs = 1 + math.ceil(math.log2(lim.limit / spec.resolution))  # the limit, then halvings to <= resolution
        if r["direction_deg"] == 90.0:
            # the second probe, half the limit (53.4 N, below the threshold of 74 N), errors: it counts as not
            # withstood, with its reason, and the bracket closes below it
            assert r["first_failing_N"] == pytest.approx(lim.limit / 2, abs=1e-3) and r["first_failing_N"] < thr
            assert r["first_failing_N"] - spec.resolution <= r["withstood_N"] < r["first_failing_N"]
            assert r["limiting"] == "run error" and "synthetic solver failure" in r["reason"]
            continue
        assert r["withstood_N"] <= thr < r["first_failing_N"]
        assert r["first_failing_N"] - r["withstood_N"] <= spec.resolution
        assert r["runs"] == n_runs and r["failed_criteria"] == "slip_max" and r["limiting"] == "friction"
        assert r["fraction_of_limit"] == pytest.approx(r["withstood_N"] / lim.limit)


@pytest.fixture(scope="module")
def synthetic_serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("env-serial")
    spec = EnvelopeSpec(directions=8)
    res = run_envelope(spec, out, run_fn=SUPPORT_FN, serial=True, progress=False, plot=False)
    return spec, out, res


def test_bisection_finds_each_threshold(synthetic_serial):
    spec, out, res = synthetic_serial
    lims = study_limits(spec)
    _check_rows(res.rows(), spec, lims)
    assert (out / "envelope.csv").is_file() and (out / "envelope.json").is_file()
    assert res.report.errors == 1 and res.report.skipped == 0


def test_dask_interrupted_and_resumed_gives_the_serial_table(synthetic_serial, tmp_path):
    """Interrupted after 9 runs (serially), resumed on a 2-worker LocalCluster: the journal is replayed, only the
    missing runs are made, each case once, and the table equals the uninterrupted serial one."""
    from cosim.sweep.execute import local_cluster

    spec, _, ref = synthetic_serial
    seen = []

    def stop_after_nine(rec) -> None:
        seen.append(rec.case_id)
        if len(seen) == 9:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_envelope(spec, tmp_path, run_fn=SUPPORT_FN, serial=True, progress=False, plot=False,
                     on_record=stop_after_nine)
    assert [r.case_id for r in Journal(tmp_path)] == seen
    from distributed import Client

    root = TESTS.parent
    with local_cluster(2, env={"PYTHONPATH": f"{root}:{TESTS}"}) as cluster, Client(cluster) as client:
        res = run_envelope(spec, tmp_path, run_fn=SUPPORT_FN, client=client, progress=False)
        workers = {r.worker for d in res.directions for r in d.records if r.case_id not in seen}
    assert res.report.skipped == 9 and res.report.ran == ref.report.ran - 9
    ids = [r.case_id for r in Journal(tmp_path)]
    assert len(ids) == len(set(ids)) == ref.report.ran
    assert len(workers) == 2  # the Dask workers made the rest
    assert res.rows() == ref.rows()
    assert (tmp_path / "envelope.png").is_file()


def test_an_adaptive_study_asking_for_a_case_twice_is_an_error(tmp_path):
    from cosim.sweep.execute import run_cases
    from cosim.sweep.spec import Case, case_id

    params = EnvelopeSpec(directions=1).params(0.0, 10.0)
    case = Case(case_id("shove", params), "shove", params, 0, 0)
    with pytest.raises(ValueError, match="already requested"):
        run_cases([case], tmp_path, run_fn=SUPPORT_FN, serial=True, progress=False, follow=lambda rec: [case])
    assert len(list(Journal(tmp_path))) == 1  # the run itself was made and journaled


# ------------------------------------------------------------------------------------ one real envelope run
@pytest.mark.slow
def test_real_envelope_run_end_to_end(tmp_path, capsys):
    """`robot3 envelope shove` with one direction (+x), three bisection runs of shortened shoves (0.1 s shoves,
    0.6 s windows, the return within 0.5 s): the real co-simulation, the table, the plot and the diagnosis."""
    import orjson

    from cosim.cli import main as robot3
    from cosim.envelope.diagnose import LIMITERS

    argv = ["envelope", "shove", "--directions", "1", "--max-runs", "3", "--serial", "--no-build", "--no-progress",
            "--shove-duration", "0.1", "--criterion", "return_time=0.5", "--set", "scenario.settle=0.3",
            "--set", "scenario.shove.period=0.6", "--out", str(tmp_path)]
    assert robot3(argv) == 0
    text = capsys.readouterr().out
    assert "3 cases: 0 already done, 3 run" in text
    data = orjson.loads((tmp_path / "envelope.json").read_bytes())
    (row,) = data["directions"]
    forces = [float(p.split(":")[0]) for p in row["probes"].split(";")]
    assert forces[0] == pytest.approx(row["limit_N"], abs=1e-3) == pytest.approx(0.8 * 13.6 * 9.81, abs=1e-3)
    assert forces[1] == pytest.approx(forces[0] / 2, abs=1e-3)
    assert row["probes"].split(";")[0].endswith("fail")  # the physical limit is not withstood
    assert row["withstood_N"] < row["first_failing_N"] and row["limiting"] in LIMITERS
    runs = row["runs_detail"]
    assert len(runs) == 3 and all(r["status"] in ("passed", "failed") for r in runs)
    for r in runs:  # the verdict is the envelope criteria of the real run's metrics
        m = r["metrics"]
        ok = m["shove1.slip_max"] <= 0.002 and m["shove1.return_time"] <= 0.5 and m["shove1.unloaded_time_max"] <= 0.05
        assert ok == (r["status"] == "passed"), m
    assert (tmp_path / "envelope.png").stat().st_size > 10_000
    assert robot3(argv) == 0 and "3 already done, 0 run" in capsys.readouterr().out


@pytest.mark.slow
def test_real_mu_sweep_end_to_end(tmp_path, capsys):
    """`robot3 envelope shove --mu 0.5,1.0` with one direction and two bisection runs each: one study per
    coefficient (its first probe at that coefficient's sliding limit mu m g), then the joined table."""
    from cosim.cli import main as robot3
    from cosim.envelope.mu_sweep import MU_CSV, read_rows

    argv = ["envelope", "shove", "--mu", "0.5,1.0", "--directions", "1", "--max-runs", "2", "--serial",
            "--no-build", "--no-progress", "--shove-duration", "0.1", "--criterion", "return_time=0.5",
            "--set", "scenario.settle=0.3", "--set", "scenario.shove.period=0.6", "--out", str(tmp_path)]
    assert robot3(argv) == 0
    rows = read_rows(tmp_path / MU_CSV)
    assert [float(r["mu"]) for r in rows] == [0.5, 1.0]
    for r in rows:
        mu = float(r["mu"])
        assert r["limit_N"] <= mu * 13.6 * 9.81 + 1e-3  # min(sliding, tipping) at that coefficient
        assert (tmp_path / f"mu-{mu:g}" / "envelope.csv").exists()
    assert rows[0]["limit_N"] == pytest.approx(0.5 * 13.6 * 9.81, abs=1e-3)  # at the front sliding limits
    assert (tmp_path / "envelope_mu.png").exists()
