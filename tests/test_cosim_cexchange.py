"""The master's compiled exchange (cosim/cexchange.py, cosim/c/exchange.c) against the Python exchange of
cosim/master.py, its reference: the same run log bit for bit, the same errors for an FMU failing mid-run and
for a non-finite signal, the same FMI calls for FMI 2 and 3; and the cases it leaves to the Python exchange."""
from __future__ import annotations

import pytest

from cosim.cexchange import ENV_SELECT, compiled_exchange
from cosim.fmu import Fmu
from cosim.run import ensure_fmus, run_scenario

from test_cosim_master import _NaNPlant
from test_sensor_buffer import SHORT, _messages


def _both(monkeypatch, tmp_path, **kw):
    """The same run with the compiled exchange and with the Python one."""
    res = {}
    for backend in ("c", "python"):
        if backend == "python":
            monkeypatch.setenv(ENV_SELECT, "python")
        res[backend] = run_scenario("shove", out_dir=tmp_path / backend, plots=False, **kw)
        monkeypatch.delenv(ENV_SELECT, raising=False)
    assert res["c"].summary["exchange"] == "c"
    assert res["python"].summary["exchange"] == f"{ENV_SELECT}=python"
    # the compiled exchange copies the run log's rows too (the plant's contact flags, bool, converted in C)
    assert res["c"].summary["log_writer"]["rows"] == "c"
    assert res["python"].summary["log_writer"]["rows"] == "python"
    return res["c"], res["python"]


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_compiled_exchange_logs_the_same_run(monkeypatch, tmp_path, fmi):
    """Every message of the run log (the /signals payloads with every exchanged buffer, /tf, /scene, /log)
    is the same bit for bit, and so are the summary's metrics; the FMUs' time is measured in C."""
    fmus = ensure_fmus(fmi)
    c, py = _both(monkeypatch, tmp_path, fmi=fmi, duration=0.1, sets=SHORT, fmus=fmus)
    # the compiled exchange also writes the torques into the plant, the interface correction included
    # (cosim/coupling.py): the same torques, so the same plant motion and log
    assert c.summary["plant_torques"] == "c" and py.summary["plant_torques"] == "set_torques"
    a, b = _messages(c.mcap), _messages(py.mcap)
    assert sorted(a) == sorted(b) == ["/log", "/scene", "/signals", "/tf"]
    for topic in a:
        assert a[topic] == b[topic], topic
    assert c.summary["metrics"] == py.summary["metrics"]
    t = c.summary["timing"]
    assert t["controller"] > 0 and t["actuators"] > 0 and t["master"] > 0
    assert t["controller"] + t["actuators"] + t["master"] + t["logging"] <= t["total"]


def test_an_fmu_failing_mid_run_is_the_same_error(monkeypatch, tmp_path):
    """The controller's DoStep fails from 0.05 s on (the fault injection): the same error, component, call and
    time, and the same log up to it."""
    fmus = ensure_fmus(3)
    c, py = _both(monkeypatch, tmp_path, duration=0.1, fmus=fmus, fault={"controller": 0.05})
    for key in ("error", "error_component", "error_call", "error_time", "steps"):
        assert c.summary[key] == py.summary[key], key
    assert c.summary["error_call"] == "fmi3DoStep" and c.summary["steps"] == 50
    assert _messages(c.mcap) == _messages(py.mcap)


def test_a_non_finite_sensor_is_the_same_error(monkeypatch, tmp_path):
    """A joint-angle sensor reads NaN from 0.05 s on: both exchanges stop there naming the plant's sensor."""
    fmus = ensure_fmus(3)
    c, py = _both(monkeypatch, tmp_path, duration=0.1, fmus=fmus, plant_wrapper=lambda p: _NaNPlant(p, 0.05))
    for key in ("error", "error_component", "error_call", "error_time", "steps"):
        assert c.summary[key] == py.summary[key], key
    assert c.summary["error_component"] == "plant" and "q[6]" in c.summary["error"]
    # a plant wrapper without a torque route of its own keeps its set_torques (it is not bypassed)
    assert c.summary["plant_torques"] == "set_torques"


class _OwnStep(Fmu):
    """An FMU instance with its own DoStep (as the target program in qemu has)."""

    def do_step(self, t: float, h: float) -> None:
        super().do_step(t, h)


def test_fmus_with_their_own_hot_path_keep_the_python_exchange():
    from types import SimpleNamespace

    f = _OwnStep("controller", ensure_fmus(3)["controller"])
    plan = SimpleNamespace(stages=[SimpleNamespace(role="controller", fmu=f, copies=[], in_port=None)],
                           plant_inputs=[])
    cx, why = compiled_exchange(plan, 1e-3, {})
    assert cx is None and "_OwnStep" in why


def _bare_sim(duration: float = 0.01):
    """A master over the real FMUs and plant, instantiated and initialised (its exchange not yet made)."""
    from controller.description import load_robot
    from cosim.master import CoSimulation
    from cosim.scenario import load_scenario
    from plant_exudyn import PlantConfig, Robot3Plant

    robot = load_robot()
    schedule = load_scenario("stand", {}).schedule(robot, 1e-3, duration)
    plant = Robot3Plant(robot, PlantConfig())
    plant.reset(preload=True)
    fmus = ensure_fmus(3)
    sim = CoSimulation(robot, plant, fmus["controller"], fmus["actuators"], schedule)
    for f in sim.fmus.values():
        f.instantiate()
        f.initialize(0.0, duration)
    return sim, plant


def test_a_step_beyond_the_schedule_is_refused():
    """The C exchange reads scenario row k itself, so it refuses a step index outside the schedule (the Python
    loop's row lookup would raise there) instead of reading past the arrays."""
    import numpy as np

    from cosim.fmu import CosimError

    sim, plant = _bare_sim()
    try:
        exchange = sim._exchange(None, None, 0.0)
        assert sim.exchange_backend == "c"
        sim._state["k"] = sim.schedule.n_steps  # one step past the last row
        with pytest.raises(CosimError, match="beyond the schedule"):
            exchange(0.01, plant.sensors())
        assert np.isfinite(sim.plan.stages[0].in_port.view).all()
    finally:
        for f in sim.fmus.values():
            f.close()


def test_the_compiled_row_copy_stays_inside_its_batch(tmp_path):
    """The C exchange writes the run log's row at an address the master computes from the step; a step
    outside the batch in progress is refused before any write (no write past the row buffers)."""
    from cosim.fmu import CosimError
    from cosim.mcap_log import RunLogger

    sim, plant = _bare_sim()
    with RunLogger(tmp_path / "b.mcap") as log:
        from cosim.master import CoSimulation

        sim = CoSimulation(sim.robot, plant, sim.fmus["controller"], sim.fmus["actuators"], sim.schedule, logger=log)
        try:
            exchange = sim._exchange(sim.step_log, None, 0.0)
            assert sim.exchange_backend == "c" and sim.log_rows == "c"
            exchange(0.0, plant.sensors())  # step 0: row 0
            sim._state["k"] = sim.schedule.n_steps + 5  # beyond the batch (and the schedule)
            with pytest.raises(CosimError, match="outside the run log's batch of steps 0..9"):
                exchange(0.0, plant.sensors())
        finally:
            for f in sim.fmus.values():
                f.close()


@pytest.mark.parametrize("which", ["force", "moment"])
def test_a_non_finite_plant_input_names_its_connection(monkeypatch, which):
    """A NaN in the scenario's row of each plant input (the disturbance's force, the moment: the second and
    third plant input) stops both exchanges with the same error naming that input."""
    import numpy as np

    from cosim.fmu import SignalError

    errors = {}
    for backend in ("c", "python"):
        if backend == "python":
            monkeypatch.setenv(ENV_SELECT, "python")
        sim, plant = _bare_sim()
        try:
            cp = dict(sim.plan.plant_inputs)[which]
            cp.src[0, 1] = np.nan  # row 0 of the schedule's array, read at step 0
            exchange = sim._exchange(None, None, 0.0)
            assert sim.exchange_backend == ("c" if backend == "c" else f"{ENV_SELECT}=python")
            with pytest.raises(SignalError) as info:
                exchange(0.0, plant.sensors())
            errors[backend] = str(info.value)
        finally:
            for f in sim.fmus.values():
                f.close()
        monkeypatch.delenv(ENV_SELECT, raising=False)
    assert errors["c"] == errors["python"] and "into the plant" in errors["c"] and which in errors["c"]


def test_the_exchange_tells_a_damped_plant_whether_its_torques_are_routed(monkeypatch):
    """InterfaceDampedPlant skips its per-step velocity recording only while the compiled exchange writes
    its torques: making a compiled exchange routes them, making the Python loop afterwards (the same
    wrapper) turns the recording on again, so its set_torques never uses a stale velocity."""
    from cosim.coupling import InterfaceDampedPlant
    from cosim.master import CoSimulation
    from pneumatics_modelica_export.coupling import torque_velocity_slope

    sim, plant = _bare_sim()
    try:
        damped = InterfaceDampedPlant(plant, torque_velocity_slope(robot=sim.robot))
        fmus = sim.fmus
        sim = CoSimulation(sim.robot, damped, fmus["controller"], fmus["actuators"], sim.schedule)
        sim._exchange(None, None, 0.0)
        assert sim.exchange_backend == "c" and sim._routed[0] and damped._routed
        monkeypatch.setenv(ENV_SELECT, "python")
        sim._exchange(None, None, 0.0)
        assert not sim._routed[0] and not damped._routed
    finally:
        for f in fmus.values():
            f.close()
