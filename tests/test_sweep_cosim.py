"""Sweeps of real co-simulations: parallel equals serial, failures and a killed worker are recorded,
restart skips finished runs, the CLI runs a sweep end to end.

Every run is a real ``robot3 run``-equivalent co-simulation (FMI 2 FMUs + Exudyn plant) of the ``shove``
scenario, shortened to 30 ms of simulated time (one 10 ms shove after 10 ms) so a case costs about 2 s.
"""
from __future__ import annotations

import math
import os
import signal
from pathlib import Path

import pandas as pd
import pytest

from cosim.cli import main as robot3
from cosim.mcap_read import read_run
from cosim.connections import COMPONENT_FMUS, FMU_ROLES
from cosim.sweep.execute import local_cluster, run_sweep
from cosim.sweep.plots import plot_sweep
from cosim.sweep.results import Journal, read_table
from cosim.sweep.runner import PLUGIN_NAME
from cosim.sweep.spec import build_spec
from fmus.build import build_fmu

SHORT_SHOVE = [
    "scenario.settle=0.01",
    "scenario.duration=0.03",
    "scenario.shove.count=1",
    "scenario.shove.duration=0.01",
    "scenario.shove.period=0.02",
    "scenario.criteria.return_time=0.015",
]


@pytest.fixture(scope="module")
def fmus() -> dict[str, Path]:
    """FMI 2 FMUs by role (built once, file-locked and cached by fmus.build)."""
    return {role: build_fmu(COMPONENT_FMUS[role], 2) for role in FMU_ROLES}


@pytest.fixture(scope="module")
def client():
    """A 2-worker LocalCluster configured as run_sweep configures its own (allowed-failures 0, saturation 1)."""
    from distributed import Client

    cluster = local_cluster(2)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def _spec(grid: str):
    name = grid.partition("=")[0]
    return build_spec("shove", grids=[grid], sets=[s for s in SHORT_SHOVE if not s.startswith(name + "=")])


@pytest.fixture(scope="module")
def serial_reference(tmp_path_factory, fmus):
    """Six shortened shoves (force 10 to 60 N) run serially in this process."""
    out = tmp_path_factory.mktemp("serial")
    spec = _spec("scenario.shove.force=10:60:6")
    rep = run_sweep(spec, out, fmus=fmus, serial=True, progress=False)
    return spec, out, rep


def _metrics(df: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in df.columns if c.startswith("metric.")]
    return df.set_index("case_id")[cols + ["status"]].sort_index()


def test_parallel_sweep_gives_the_serial_metrics(serial_reference, fmus, client, tmp_path):
    spec, serial_dir, rep_s = serial_reference
    assert rep_s.ran == 6 and rep_s.errors == 0, [r.reason for r in rep_s.records]
    rep_p = run_sweep(spec, tmp_path, fmus=fmus, client=client, progress=False)
    assert rep_p.ran == 6 and rep_p.errors == 0, [r.reason for r in rep_p.records]
    a, b = _metrics(read_table(serial_dir)), _metrics(read_table(tmp_path))
    assert list(a.index) == list(b.index) == sorted(c.case_id for c in spec.expand())
    assert a.shape[1] > 5  # the shove criteria and sim_time
    # same binaries, same inputs, one thread each: bit-identical metrics
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    # the metrics do depend on the swept force (the runs are not trivially equal)
    peak = a["metric.shove1.peak_displacement"]
    assert peak.nunique() == 6
    # both workers ran cases, each extracted each of the 2 FMUs once into its local directory
    assert len({r.worker for r in rep_p.records}) == 2
    info = client.run(lambda dask_worker: (dask_worker.plugins[PLUGIN_NAME].cache.extractions,
                                           str(dask_worker.plugins[PLUGIN_NAME].cache.root),
                                           dask_worker.local_directory))
    for extractions, root, local in info.values():
        assert extractions == 2
        assert root.startswith(local)
    # each worker was warmed up for the sweep's first case before its first run: imports, FMUs and a short run
    # of that case, which left the worker its plant and both FMU instances
    assert rep_p.warm_up_s > 0 and rep_p.cluster_start_s == 0  # the cluster was given, not started
    warm = client.run(_warm_state)
    assert len(warm) == 2
    for name, (steps, error, plants, roles) in warm.items():
        assert error == "" and steps == ["import", "fmus", "run function"], (name, error)
        assert plants == 1 and roles == sorted(FMU_ROLES), name


def _warm_state(dask_worker) -> tuple:
    """On a worker: its warm-up's steps and error, its kept plants and FMU roles (cosim.sweep.reuse)."""
    from cosim.sweep.reuse import process_reuse

    w = dask_worker.plugins[PLUGIN_NAME].warm
    keep = process_reuse()
    return w.steps, w.error, len(keep._plants), sorted(role for role, _ in keep._fmus)


def test_invalid_case_and_killed_worker_are_recorded_and_the_rest_kept(fmus, client, tmp_path):
    # runs of 1 s simulated time (0.3-0.5 s of wall time): long enough that another run is still in flight when
    # the first ends, and stays so until the kill lands (a run that finished before it would be in the dead
    # worker's memory, lost and run again: passed, not killed)
    spec = build_spec("shove", grids=["plant.mu=0.8,0.7,-0.5,0.9,0.6,0.75"],
                      sets=[s for s in SHORT_SHOVE if not s.startswith("scenario.duration=")] + ["scenario.duration=1.0"])
    bad_id = next(c.case_id for c in spec.expand() if c.params["plant.mu"] == -0.5)
    pids = client.run(os.getpid)
    killed: dict = {}
    most_on_a_worker = []

    def kill_one_running_worker(_rec) -> None:
        # the cluster holds no case besides the running ones: at most one per worker thread
        most_on_a_worker.append(max(map(len, client.processing().values()), default=0))
        if killed:
            return
        for addr, keys in client.processing().items():
            keys = [k for k in keys if bad_id not in k]
            if keys and addr in pids:
                killed["key"] = keys[0]
                os.kill(pids[addr], signal.SIGKILL)
                return

    rep = run_sweep(spec, tmp_path, fmus=fmus, client=client, progress=False, on_record=kill_one_running_worker)
    assert killed, "no run was in flight to kill"
    df = read_table(tmp_path).set_index("case_id")
    assert len(df) == 6 and rep.ran == 6
    bad = df.loc[bad_id]
    assert bad["status"] == "error" and "PlantConfig.mu" in bad["reason"]
    dead_id = killed["key"].removeprefix("robot3-run-")
    assert df.loc[dead_id, "status"] == "error"
    assert "worker process died" in df.loc[dead_id, "reason"]
    rest = df.drop(index=[bad_id, dead_id])
    assert len(rest) == 4
    assert set(rest["status"]) <= {"passed", "failed"}
    assert rest["metric.sim_time"].between(0.999, 1.001).all()
    assert max(most_on_a_worker) == 1
    # the sweep goes on after the kill: the cluster has 2 workers again (the nanny restarted the dead one),
    # and the new worker process was warmed up when it joined
    client.wait_for_workers(2, timeout=60)
    warm = client.run(_warm_state)
    assert len(warm) == 2 and all(steps and not error for steps, error, _, _ in warm.values()), warm


def test_restart_after_interruption_skips_completed_runs(fmus, client, tmp_path):
    spec = build_spec("shove", grids=["scenario.shove.force=15,45", "plant.mu=0.6,0.9"], sets=SHORT_SHOVE)
    seen = []

    def interrupt_after_two(rec) -> None:
        seen.append(rec.case_id)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path, fmus=fmus, serial=True, progress=False, on_record=interrupt_after_two)
    assert [r.case_id for r in Journal(tmp_path)] == seen
    assert len(read_table(tmp_path)) == 2
    # continue on the cluster: only the two missing cases run (these with per-run MCAP logs)
    rep = run_sweep(spec, tmp_path, fmus=fmus, client=client, progress=False, mcap=True)
    assert rep.skipped == 2 and rep.ran == 2
    assert {r.case_id for r in rep.records}.isdisjoint(seen)
    for r in rep.records:
        log = tmp_path / "mcap" / f"shove-{r.case_id}.mcap"
        assert r.mcap == str(log)
        run = read_run(log)
        assert run.finished and len(run.signal("/plant")["t"]) == 30
    df = read_table(tmp_path)
    assert sorted(df["case_id"]) == sorted(c.case_id for c in spec.expand())
    assert (df["status"] != "error").all(), list(df["reason"])
    # a third start has nothing left to do
    rep3 = run_sweep(spec, tmp_path, fmus=fmus, serial=True, progress=False)
    assert rep3.skipped == 4 and rep3.ran == 0
    # maps over the two grid parameters from the real table; the boundary agrees with the table itself
    made = {p.name for p in plot_sweep(tmp_path)}
    assert {"pass_map.png", "map_shove1.peak_displacement.png", "boundary.csv"} <= made
    b = pd.read_csv(tmp_path / "plots" / "boundary.csv").set_index("plant.mu")
    for mu in (0.6, 0.9):
        rows = df[df["plant.mu"] == mu].sort_values("scenario.shove.force")
        ok = list(rows["passed"])
        expect = rows["scenario.shove.force"].iloc[0] if ok[0] else float("nan")
        expect = rows["scenario.shove.force"].iloc[1] if all(ok) else expect
        got = b.loc[mu, "x_pass_max"]
        assert (math.isnan(expect) and math.isnan(got)) or got == expect


def test_cli_sweep_resumes_the_serial_sweep_and_plots(serial_reference, capsys):
    spec, serial_dir, _ = serial_reference
    argv = ["sweep", "shove", "--grid", "scenario.shove.force=10:60:6", "--serial", "--no-progress", "--fmi", "2",
            "--no-build", "--out", str(serial_dir)]
    for s in SHORT_SHOVE:
        argv += ["--set", s]
    assert robot3(argv + ["--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "6 cases" in out and all(c.case_id in out for c in spec.expand())
    assert robot3(argv) == 0
    out = capsys.readouterr().out
    assert "6 already done, 0 run" in out
    assert (serial_dir / "results.parquet").is_file()
    assert (serial_dir / "plots" / "line_shove1.peak_displacement.png").is_file()
    df = pd.read_parquet(serial_dir / "results.parquet")
    assert len(df) == 6 and math.isclose(df["scenario.shove.force"].max(), 60.0)


def test_a_run_over_its_time_limit_is_recorded_and_its_worker_restarted(fmus, client, tmp_path):
    # 0.03 s simulated takes a few seconds; 150 s simulated with the actuators' true PWM (their slowest drive,
    # a real-time factor of about 2 on a fast machine) takes far longer than the limit, on any machine this
    # suite runs on: it is stopped (60 s of the averaged drive once finished within the limit on a fast one)
    spec = build_spec("shove", grids=["scenario.duration=0.03,150.0"],
                      sets=[s for s in SHORT_SHOVE if not s.startswith("scenario.duration=")]
                      + ["actuators.drive_mode=1"])
    rep = run_sweep(spec, tmp_path, fmus=fmus, client=client, progress=False, timeout_s=15.0)
    df = read_table(tmp_path).set_index("scenario.duration")
    assert df.loc[0.03, "status"] != "error", df.loc[0.03, "reason"]
    assert df.loc[150.0, "status"] == "error"
    assert df.loc[150.0, "reason"].startswith("timed out after") and "worker process died" in df.loc[150.0, "reason"]
    assert rep.wall_s < 90
    client.wait_for_workers(2, timeout=60)


def test_an_fmu_error_is_an_error_record_with_the_fmu_and_call(fmus, tmp_path):
    # the master's fault hook makes the controller FMU's DoStep fail at t = 15 ms (a real FMI error status)
    spec = build_spec("shove", grids=["fault.controller=0.015"], sets=SHORT_SHOVE)
    rep = run_sweep(spec, tmp_path, fmus=fmus, serial=True, progress=False)
    (rec,) = rep.records
    assert rec.status == "error"
    assert "controller" in rec.reason and "DoStep" in rec.reason, rec.reason
    assert "t = 0.015" in rec.reason
    assert rec.metrics["sim_time"] == pytest.approx(0.015)  # the run stopped cleanly at the fault
