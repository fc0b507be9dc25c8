"""The co-simulation master end to end: real FMUs (built by `robot3 build`), the Exudyn plant, MCAP, metrics.

Scenarios are shortened (fewer shoves/steps/phases) to keep the suite within its budget; the full-length
runs are in tests/benchmarks/bench_cosim.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim.cli import main as robot3
from cosim.connections import CONNECTIONS, Connection
from cosim.mcap_read import read_run
from cosim.run import EXIT_CRITERIA, EXIT_ERROR, EXIT_OK, ensure_fmus, run_scenario

pytestmark = pytest.mark.slow

SHORT = {
    "stand": ["scenario.duration=2.5", "scenario.settle=1.5"],
    "shove": ["scenario.shove.count=1", "scenario.shove.period=2.5"],
    "payload": ["scenario.settle=2.5", "scenario.pushup.cycles=1"],
    "posture": ["scenario.posture.axes=['z', 'roll']"],
    "leg_lift": ["scenario.leg_lift.phase=1.5"],
    "terrain": ["scenario.duration=2.5", "scenario.settle=1.5"],
    "terrain_rough": ["scenario.duration=2.5", "scenario.settle=1.5"],
    "slope": ["scenario.duration=3.5", "scenario.settle=2.5"],
}


@pytest.fixture(scope="package")
def fmus3():
    return ensure_fmus(3)


@pytest.fixture(scope="package")
def fmus2():
    return ensure_fmus(2)


# Known misses of the shortened closed-loop scenarios (FMI 3, h = 1 ms; none today). A criterion that the
# current controller/plant misses would be a strict xfail naming the measured value and the component
# that seems at fault: the run still executes and is checked in full, the failure stays visible in the
# report, and an XPASS (someone fixed it) fails the suite until the marker is removed. Never loosen a
# criterion to make a scenario pass.
KNOWN_FAILURES: dict[str, str] = {}


def _scenario_params():
    return [pytest.param(n, marks=pytest.mark.xfail(strict=True, raises=AssertionError, reason=KNOWN_FAILURES[n]))
            if n in KNOWN_FAILURES else n for n in sorted(SHORT)]


@pytest.mark.parametrize("name", _scenario_params())
def test_scenario_passes_its_criteria(name, fmus3, tmp_path):
    res = run_scenario(name, out_dir=tmp_path, sets=SHORT[name], fmus=fmus3)
    s = res.summary
    assert s["error"] is None, s["error"]
    failed = [f"{m['name']} = {m['value']:.4g} (limit {m['op']} {m['limit']:.4g})" for m in s["metrics"]
              if not m["passed"]]
    # the run itself is complete and logged whatever the verdict
    run = read_run(res.mcap)
    assert run.finished and run.count("/plant") == s["steps"] == s["steps_planned"]
    assert run.count("/controller") == run.count("/actuators") == s["steps"]
    assert (res.out_dir / "summary.json").exists() and (res.out_dir / "summary.png").exists()
    assert not failed, f"{name}: criteria failed: {'; '.join(failed)}"
    assert res.exit_code == EXIT_OK


def test_topics_metadata_and_counts(fmus3, tmp_path):
    res = run_scenario("shove", out_dir=tmp_path, duration=0.1, fmus=fmus3, plots=False,
                       sets=["scenario.settle=0.02", "scenario.shove.duration=0.05", "master.flush_period=0.02"])
    run = read_run(res.mcap)
    n = res.summary["steps"]
    assert n == 100 and res.summary["error"] is None
    assert run.count("/tf") == 10 and run.count("/scene") == 5  # /tf: one FrameTransforms per tick
    assert {"scenario", "parameters", "versions", "fmus"} <= set(run.metadata)
    fm = run.meta("fmus")
    assert fm["controller"]["guid"] and fm["actuators"]["guid"]
    assert "robot3.urdf" in run.attachments
    logs = [m["message"] for m in run.messages("/log")]
    assert any("shove start" in m for m in logs) and any("shove end" in m for m in logs)
    c = run.signal("/controller")
    for f in ("n", "c", "cop", "F", "M", "pose_est", "status", "duty", "tau_cmd", "pose_cmd", "stance_weight"):
        assert f in c and len(c[f]) == n
    a = run.signal("/actuators")
    assert {"tau", "p_a", "p_b", "duty"} <= set(a)
    np.testing.assert_array_equal(a["duty"], c["duty"])  # the connection controller.duty -> actuators.duty
    p = run.signal("/plant")
    np.testing.assert_array_equal(p["tau"], a["tau"])  # actuators.tau -> plant
    # a run cut mid-way (killed process) can still be inspected and plotted up to its last complete chunk
    data = res.mcap.read_bytes()
    cut = tmp_path / "cut" / "run.mcap"
    cut.parent.mkdir()
    cut.write_bytes(data[: int(0.7 * len(data))])
    part = read_run(cut)
    assert not part.finished and 0 < part.count("/plant") < n
    np.testing.assert_array_equal(part.signal("/plant")["body_pos"], p["body_pos"][: part.count("/plant")])
    assert robot3(["plot", str(cut)]) == 0 and (cut.parent / "summary.png").exists()


def test_two_runs_are_identical(fmus3, tmp_path):
    runs = [read_run(run_scenario("stand", out_dir=tmp_path / str(k), duration=0.1, fmus=fmus3, plots=False).mcap)
            for k in range(2)]
    for topic in ("/plant", "/controller", "/actuators"):
        a, b = runs[0].signal(topic), runs[1].signal(topic)
        assert a.keys() == b.keys()
        for f in a:
            np.testing.assert_array_equal(a[f], b[f], err_msg=f"{topic}.{f}")
    assert [d for _, d in runs[0].raw["/tf"]] == [d for _, d in runs[1].raw["/tf"]]


def test_fmi2_and_fmi3_give_the_same_numbers(fmus2, fmus3, tmp_path):
    from fmpy import read_model_description

    for role in ("controller", "actuators"):
        s2 = {v.name: v.start for v in read_model_description(str(fmus2[role])).modelVariables}
        s3 = {v.name: v.start for v in read_model_description(str(fmus3[role])).modelVariables}
        diff = {k: (s2[k], s3.get(k)) for k in s2 if k != "time" and float(s2[k] or 0) != float(s3.get(k) or 0)}
        assert not diff, f"{role}: the FMI 2 and FMI 3 FMUs were built with different start values {diff}; rebuild"
    r2 = read_run(run_scenario("stand", fmi=2, out_dir=tmp_path / "2", duration=0.1, fmus=fmus2, plots=False).mcap)
    r3 = read_run(run_scenario("stand", fmi=3, out_dir=tmp_path / "3", duration=0.1, fmus=fmus3, plots=False).mcap)
    for f in ("duty", "tau_cmd", "n"):
        np.testing.assert_allclose(r2.signal("/controller")[f], r3.signal("/controller")[f], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r2.signal("/plant")["body_pos"], r3.signal("/plant")["body_pos"], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------ failure paths
def _fatal(mcap):
    run = read_run(mcap)
    assert run.finished, "the log must be finished after a failure"
    fatal = [m for m in run.messages("/log") if m["level"] == 5]
    assert fatal, "a FATAL /log entry must explain the stop"
    return run, fatal[-1]["message"]


def test_mistyped_connection_is_reported_before_any_step(fmus3, tmp_path):
    bad = tuple(Connection(c.source, c.output, c.target, "dutty", c.size) if c.input == "duty" else c
                for c in CONNECTIONS)
    res = run_scenario("stand", out_dir=tmp_path, duration=0.1, fmus=fmus3, connections=bad)
    assert res.exit_code == EXIT_ERROR and res.summary["steps"] == 0
    assert "dutty[1]" in res.summary["error"] and "actuators" in res.summary["error"]
    run, msg = _fatal(res.mcap)
    assert "dutty" in msg and run.count("/plant") == 0


def test_mistyped_parameter_exits_nonzero_from_the_cli(fmus3, tmp_path, capsys):
    code = robot3(["run", "stand", "--duration", "0.05", "--out", str(tmp_path), "--quiet",
                   "--set", "controller.Kpp=3000"])
    assert code == EXIT_ERROR
    out = capsys.readouterr()
    assert "Kpp" in out.err and "Traceback" not in out.err
    assert not (tmp_path / "run.mcap").exists()  # checked before the run starts (cosim.run_setup)


def test_fmu_error_mid_run_stops_cleanly(fmus3, tmp_path):
    res = run_scenario("stand", out_dir=tmp_path, duration=0.1, fmus=fmus3, fault={"controller": 0.05})
    s = res.summary
    assert res.exit_code == EXIT_ERROR and not s["passed"]
    assert s["error_component"] == "controller" and s["error_call"] == "fmi3DoStep"
    assert s["error_time"] == pytest.approx(0.05, abs=1e-9)
    assert "status Error" in s["error"]
    run, msg = _fatal(res.mcap)
    assert run.count("/plant") == 50 and "controller" in msg


class _NaNPlant:
    """The real plant whose joint-angle sensor of one joint reads NaN from ``t_nan`` on (a broken potentiometer)."""

    def __init__(self, plant, t_nan: float):
        self._p, self._t = plant, t_nan

    def __getattr__(self, name):
        return getattr(self._p, name)

    def run(self, t_end, exchange, **kw):
        def ex(t, s):
            if t >= self._t - 1e-12:
                s.q[5] = np.nan
            exchange(t, s)

        self._p.run(t_end, ex, **kw)


def test_nan_from_the_plant_stops_cleanly(fmus3, tmp_path):
    res = run_scenario("stand", out_dir=tmp_path, duration=0.1, fmus=fmus3,
                       plant_wrapper=lambda p: _NaNPlant(p, 0.05))
    s = res.summary
    assert res.exit_code == EXIT_ERROR
    assert s["error_component"] == "plant" and s["error_call"] == "sensors"
    assert s["error_time"] == pytest.approx(0.05, abs=1e-9) and "not finite" in s["error"]
    run, _ = _fatal(res.mcap)
    assert run.count("/plant") == 50


def test_cli_list_and_info(capsys):
    assert robot3(["list"]) == 0
    assert "shove" in capsys.readouterr().out
    assert robot3(["info"]) == 0
    assert "fmpy" in capsys.readouterr().out


def test_criteria_failure_gives_exit_code_1(fmus3, tmp_path):
    # an impossible criterion (height within 1 nm) must fail and be reported, never hidden
    res = run_scenario("stand", out_dir=tmp_path, duration=0.1, fmus=fmus3, plots=False,
                       sets=["scenario.settle=0.05", "scenario.criteria.height_error_max=1e-9"])
    assert res.summary["error"] is None and res.exit_code == EXIT_CRITERIA
    assert not next(m for m in res.summary["metrics"] if m["name"] == "height_error")["passed"]


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_preallocated_ports_agree_with_fmpy_list_api(fmi, fmus2, fmus3):
    """The raw ctypes buffers read exactly what fmpy's list-based getters read, for Real and Integer outputs."""
    from controller.description import load_robot
    from cosim.fmu import Fmu, element_names

    path = (fmus2 if fmi == "2" else fmus3)["actuators"]
    f = Fmu("actuators", path)
    pin = f.port(element_names("duty", 24) + element_names("q", 24) + element_names("qd", 24), "input", "test")
    outs = f.signal_names("output")
    reals = [n for b in outs for n in outs[b] if f.variables[n].type in ("Real", "Float64")]
    ints = [n for b in outs for n in outs[b] if f.variables[n].type in ("Integer", "Int32")]
    pr, pi = f.port(reals, "output", "test"), f.port(ints, "output", "test")
    f.instantiate()
    f.initialize(0.0, 1.0)
    rng = np.random.default_rng(0)
    pin.view[:24] = rng.uniform(0.2, 0.8, 24)
    pin.view[24:48] = load_robot().nominal_q
    for k in range(5):
        f.set(pin)
        f.do_step(k * 1e-3, 1e-3)
    f.get(pr)
    f.get(pi)
    s = f._slave
    vr_r = [f.variables[n].valueReference for n in reals]
    vr_i = [f.variables[n].valueReference for n in ints]
    ref_r = s.getFloat64(vr_r) if fmi == "3" else s.getReal(vr_r)
    ref_i = s.getInt32(vr_i) if fmi == "3" else s.getInteger(vr_i)
    np.testing.assert_array_equal(pr.view, ref_r)
    np.testing.assert_array_equal(pi.view, ref_i)
    assert np.all(np.isfinite(pr.view)) and np.any(pr.view != 0)
    f.close()


def test_connection_table_compiles_into_the_copies_the_exchange_runs(fmus3):
    """Every declared connection becomes exactly one copy (the scenario's commands into the controller merged
    into one block), each copy's destination is the declared input's slice of the target's input buffer,
    and a connection the FMUs do not have is rejected before any step."""
    from controller.description import load_robot
    from cosim.exchange import FMU, PLANT, SCENARIO, compile_plan
    from cosim.fmu import ConnectionTableError, Fmu
    from cosim.scenario import load_scenario

    robot = load_robot()
    sched = load_scenario("stand").schedule(robot, 1e-3, 0.01)
    fmus = {"controller": Fmu("controller", fmus3["controller"]), "actuators": Fmu("actuators", fmus3["actuators"])}
    from cosim.connections import PLANT_INPUTS

    plan = compile_plan(CONNECTIONS, fmus, sched, PLANT_INPUTS)
    covered = [c for st in plan.stages for cp in st.copies for c in cp.connections]
    covered += [c for _, cp in plan.plant_inputs for c in cp.connections]
    assert sorted(map(str, covered)) == sorted(map(str, CONNECTIONS))
    ctrl = plan.stages[0]
    assert [st.role for st in plan.stages] == ["controller", "actuators"]
    kinds = [cp.kind for cp in ctrl.copies]
    assert kinds.count(SCENARIO) == 1 and kinds.count(PLANT) == 4  # three command connections merged
    merged = next(cp for cp in ctrl.copies if cp.kind == SCENARIO)
    from_scenario = [c for c in CONNECTIONS if c.source == "scenario" and c.target == "controller"]
    assert set(merged.connections) == set(from_scenario) and len(from_scenario) >= 3
    assert merged.src.shape == (sched.n_steps, merged.dst.size)
    for cp in ctrl.copies:  # destinations are the declared slices of the one input buffer
        lo = ctrl.in_slices[cp.connections[0].input].start
        assert np.shares_memory(cp.dst, ctrl.in_port.view)
        assert cp.dst.size == sum(c.size for c in cp.connections)
        ctrl.in_port.view[:] = 0.0
        cp.dst[:] = 1.0
        assert np.flatnonzero(ctrl.in_port.view)[0] == lo
    duty = next(cp for cp in plan.stages[1].copies if cp.kind == FMU)
    assert np.shares_memory(duty.src, plan.outputs.view("controller", "duty"))
    name, tau = plan.plant_inputs[0]
    assert name == "tau" and tau.kind == FMU and tau.dst is tau.src  # handed over without a copy
    wrench = dict(plan.plant_inputs)  # the disturbance: the schedule's shove rows and zero moment rows
    np.testing.assert_array_equal(wrench["force"].src, sched.shove)
    assert wrench["moment"].src.shape == (sched.n_steps, 3) and not wrench["moment"].src.any()
    bad = CONNECTIONS + (Connection("controller", "nonexistent", "actuators", "extra", 2),)
    with pytest.raises(ConnectionTableError, match="nonexistent"):
        compile_plan(bad, fmus, sched, PLANT_INPUTS)
