"""The WrenchSchedule C FMU (FMI 2.0 and 3.0 through fmpy) against a closed-form table lookup: the outputs at a
communication point t are row i of the table for the last i with row_time[i] <= t (within 1e-9 s), zero before
the first row; bad tables fail exitInitializationMode with the row named; the scenario's shove played through
the SSP export's parameters is the schedule the project's master feeds the plant, step by step."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest

from fmus.WrenchSchedule import ROWS, parameters

from _fmu_support import FMICallException, Instance, fmu_file, status_of, unzipped

ERROR = 3
TOL = 1e-9  # s: a row starting at a communication point holds there despite the rounding of summed steps


def _table(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n increasing times in [0, 0.2] s, two of them on communication points of a 1 ms grid, and n wrenches."""
    rng = np.random.default_rng(seed)
    times = np.sort(rng.choice(np.arange(1, 2000), size=n, replace=False)) * 1e-4
    k = min(2, n - 1)
    times[k] = max(round(times[k], 3), 1e-3)  # lands on a grid point (where the sum of steps rounds)
    times = np.unique(times)
    return times, rng.uniform(-50.0, 50.0, size=(len(times), 6))


def _lookup(times: np.ndarray, wrenches: np.ndarray, t: float) -> np.ndarray:
    """The closed-form reference: the row holding at t, zero before the first."""
    i = int(np.searchsorted(times, t + TOL, side="right")) - 1
    return np.zeros(6) if i < 0 else wrenches[i]


def _wrench(inst: Instance) -> np.ndarray:
    return np.r_[inst.get("force"), inst.get("moment")]


def _play(version: int, times, wrenches, steps, start: float = 0.0, name: str = "inst"):
    """Outputs after initialisation and after each step of ``steps`` (s), with the communication points."""
    inst = Instance("WrenchSchedule", version, name)
    inst.init(parameters(times, wrenches), start_time=start)
    got, ts = [_wrench(inst)], [start]
    for h in steps:
        inst.step(h)
        got.append(_wrench(inst))
        ts.append(inst.time)
    inst.free()
    return np.array(ts), np.array(got)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("n, seed", [(1, 1), (17, 2), (ROWS, 3)])
def test_outputs_are_the_row_holding_at_each_communication_point(version, n, seed):
    times, wrenches = _table(n, seed)
    ts, got = _play(version, times, wrenches, [1e-3] * 250)
    ref = np.array([_lookup(times, wrenches, t) for t in ts])
    np.testing.assert_array_equal(got, ref)
    # the zero start and many rows were played (rows shorter than a step may fall between two points)
    assert np.all(got[0] == 0.0) and times[0] > 0
    assert len({tuple(r) for r in got}) >= min(n, 10) + 1


@pytest.mark.parametrize("version", [2, 3])
def test_variable_steps_and_a_late_start(version):
    times, wrenches = _table(20, 4)
    rng = np.random.default_rng(7)
    steps = rng.uniform(1e-4, 7e-3, size=60)
    ts, got = _play(version, times, wrenches, steps, start=0.05)
    np.testing.assert_array_equal(got, np.array([_lookup(times, wrenches, t) for t in ts]))
    assert np.any(got[0] != 0.0)  # at the start time 0.05 s a row already holds


@pytest.mark.parametrize("version", [2, 3])
def test_an_empty_table_and_a_row_on_the_communication_point(version):
    ts, got = _play(version, [], np.zeros((0, 6)), [1e-3] * 5)
    assert np.all(got == 0.0)
    # a row at 0.1 s holds from the tenth step of 0.01 s on, though the summed steps fall short of 0.1 s
    assert sum([0.01] * 10) < 0.1
    ts, got = _play(version, [0.1], [[1, 2, 3, 4, 5, 6]], [0.01] * 12)
    np.testing.assert_array_equal(got[:, 0], [0] * 10 + [1] * 3)
    # and a row 2e-9 s after a point does not hold there yet
    ts, got = _play(version, [0.05 + 2e-9], [[1, 2, 3, 4, 5, 6]], [0.01] * 7)
    np.testing.assert_array_equal(got[:, 0], [0] * 6 + [1] * 2)


def _expect_init_error(inst: Instance, params: dict, match: str) -> None:
    inst.log.clear()
    with pytest.raises(FMICallException) as e:
        inst.init(params)
    assert status_of(e.value) == ERROR
    assert any(match in m for m in inst.log.errors()), inst.log.errors()


@pytest.mark.parametrize("version", [2, 3])
def test_bad_tables_fail_with_the_row_named(version):
    inst = Instance("WrenchSchedule", version)
    _expect_init_error(inst, {"n_rows": 3, "row_time[1]": 0.1, "row_time[2]": 0.3, "row_time[3]": 0.2},
                       "row_time[3] = 0.2 s is not after row_time[2] = 0.3 s")
    inst.fmu.reset()
    _expect_init_error(inst, {"n_rows": 2, "row_time[1]": 0.1, "row_time[2]": 0.1}, "row_time[2] = 0.1 s is not after")
    inst.fmu.reset()
    # n_rows out of range is refused when set (the table's range), naming the variable
    setter = inst.fmu.setInteger if version == 2 else inst.fmu.setInt32
    for bad in (-1, ROWS + 1):
        inst.log.clear()
        with pytest.raises(FMICallException):
            setter([inst.vr["n_rows"]], [bad])
        assert any("n_rows" in m and "outside its range" in m for m in inst.log.errors())
    # rows beyond n_rows are not read: unordered times there are fine
    inst.fmu.reset()
    inst.init({"n_rows": 1, "row_time[1]": 0.2, "row_time[2]": 0.1, "row_force[1]": 5.0})
    inst.step(0.25)
    assert inst.get("force")[0] == 5.0
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
def test_state_roundtrip_replays_the_table(version):
    times, wrenches = _table(30, 5)
    inst = Instance("WrenchSchedule", version)
    inst.init(parameters(times, wrenches))
    for _ in range(40):
        inst.step(1e-3)
    fmu = inst.fmu
    state = fmu.getFMUstate() if version == 2 else fmu.getFMUState()
    t_saved = inst.time
    first = []
    for _ in range(100):
        inst.step(1e-3)
        first.append(_wrench(inst))
    (fmu.setFMUstate if version == 2 else fmu.setFMUState)(state)
    inst.time = t_saved
    again = []
    for _ in range(100):
        inst.step(1e-3)
        again.append(_wrench(inst))
    np.testing.assert_array_equal(np.array(again), np.array(first))
    assert len({tuple(r) for r in first}) > 5
    inst.free()


@pytest.mark.parametrize("version", [2, 3])
def test_the_fmu_needs_no_python(version):
    folder, md = unzipped("WrenchSchedule", version)
    import pathlib

    libs = list(pathlib.Path(folder, "binaries").glob("*linux*/WrenchSchedule.so"))
    assert len(libs) == 1
    needed = subprocess.run(["readelf", "-d", str(libs[0])], capture_output=True, text=True, check=True).stdout
    assert "NEEDED" in needed and "python" not in needed.lower()
    assert not pathlib.Path(folder, "resources").exists()
    assert md.coSimulation.canBeInstantiatedOnlyOncePerProcess is False
    assert fmu_file("WrenchSchedule", version).suffix == ".fmu"


@pytest.mark.parametrize("version", [2, 3])
def test_the_exported_shove_is_the_masters_disturbance(version):
    """cosim.ssp.wrench_parameters of the shove schedule, played by the FMU: at every communication point
    t_k = k h the wrench is row k of the schedule, the one robot3 run hands the plant over [t_k, t_k + h]."""
    from controller.description import load_robot
    from cosim.connections import CONNECTIONS
    from cosim.scenario import load_scenario
    from cosim.ssp import wrench_parameters

    h = 1e-3
    sch = load_scenario("shove", {"settle": 0.1, "shove.duration": 0.1, "shove.force": 30.0}).schedule(
        load_robot(), h, 0.3)
    inst = Instance("WrenchSchedule", version)
    inst.init(wrench_parameters(sch, CONNECTIONS))
    got = [_wrench(inst)]
    for _ in range(sch.n_steps - 1):
        inst.step(h)
        got.append(_wrench(inst))
    ref = np.hstack([sch.disturbance("force"), sch.disturbance("moment")])
    np.testing.assert_array_equal(np.array(got), ref)
    assert np.abs(ref).max() == 30.0
    inst.free()
