"""Physics of the generated model against closed forms and identities: closed valves, adiabatic
compression P V^k = const, pressure bounds, mass balance, force rise time, mean force vs duty, drive modes,
and the committed actuator curve against a fresh fit."""
from __future__ import annotations

import json

import numpy as np
import pytest

from _pneumatics_support import Q_MID, ROBOT, library
from controller.actuator_fit import CURVE_PATH
from pneumatics_modelica_export import clib, curve

CYL = ROBOT.cylinder
SUP = ROBOT.supply
J = 3  # LF_cf, a two-cylinder joint


def _volumes(q):
    """Chamber volumes from the description's linkage (independent of the Modelica model)."""
    x = ROBOT.joints[J].actuator.piston_position(q)
    return CYL.dead_volume + CYL.area_cap * x, CYL.dead_volume + CYL.area_rod * (CYL.stroke - x)


@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_closed_valves_fixed_piston_keep_pressure(mode):
    act = clib.Actuators(library(), drive_mode=mode, sonic_conductance=0.0)
    act.set_pressures(4.2e5, 2.1e5)
    for k in range(200):
        out = act.step(0.3 + 0.4 * (k % 2), Q_MID, 0.0, 1e-3)
    assert np.allclose(out.p_a[:], 4.2e5, rtol=1e-14) and np.allclose(out.p_b[:], 2.1e5, rtol=1e-14)


def test_adiabatic_compression_follows_p_v_kappa():
    act = clib.Actuators(library(), sonic_conductance=0.0)
    act.set_pressures(3.0e5, 3.0e5)
    q0, qd, h = Q_MID[J] - 0.2, 2.0, 1e-3  # sweep 0.4 rad through the stroke in 0.2 s
    va0, vb0 = _volumes(q0)
    q = Q_MID.copy()
    k = SUP.heat_capacity_ratio
    qdv = np.zeros(24)
    qdv[J] = qd
    for i in range(200):
        q[J] = q0 + qd * i * h
        out = act.step(0.0, q, qdv, h)
        va, vb = _volumes(q0 + qd * (i + 1) * h)
        assert out.p_a[J] * va**k == pytest.approx(3.0e5 * va0**k, rel=1e-7)
        assert out.p_b[J] * vb**k == pytest.approx(3.0e5 * vb0**k, rel=1e-7)
    assert out.p_a[J] < 2.5e5 or out.p_a[J] > 3.5e5  # the volume really changed


def test_isothermal_mass_balance():
    """With kappa = 1 the chamber holds m = P V / (R T): the integrated valve mass flow (state m_a, m_b)
    must equal the change of P V / (R T), with the piston moving and the valves switching."""
    act = clib.Actuators(library(), heat_capacity_ratio=1.0, drive_mode=clib.MODE_SWITCHING)
    rt = SUP.gas_constant * SUP.temperature
    q0, qd, h = Q_MID[J] - 0.15, 1.0, 1e-3
    va0, vb0 = _volumes(q0)
    pa0, pb0 = act.x[J, 0], act.x[J, 2]
    q = Q_MID.copy()
    qdv = np.zeros(24)
    qdv[J] = qd
    duties = [0.0, 1.0, 0.35, 0.8]
    for i in range(300):
        q[J] = q0 + qd * i * h
        act.step(duties[i // 75], q, qdv, h)
        if i % 25 == 24:
            va, vb = _volumes(q0 + qd * (i + 1) * h)
            x = act.x[J]
            scale = SUP.pressure_abs * va / rt
            assert x[1] == pytest.approx((x[0] * va - pa0 * va0) / rt, abs=1e-6 * scale)
            assert x[3] == pytest.approx((x[2] * vb - pb0 * vb0) / rt, abs=1e-6 * scale)


@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_pressures_stay_within_atmosphere_and_supply(mode):
    act = clib.Actuators(library(), drive_mode=mode)
    rng = np.random.default_rng(3)
    lo, hi = np.inf, -np.inf
    duty = rng.uniform(0, 1, 24)
    for k in range(400):
        if k % 20 == 0:
            duty = rng.choice([0.0, 1.0, 0.5], 24) if k % 40 == 0 else rng.uniform(0, 1, 24)
        out = act.step(duty, Q_MID, 0.0, 1e-3)
        lo = min(lo, min(out.p_a), min(out.p_b))
        hi = max(hi, max(out.p_a), max(out.p_b))
    # within the integration's accuracy: RK4 at 0.2 ms (switching) keeps the bounds to 1e-6; the averaged
    # drive's Rosenbrock step, not monotone, passes them by its local error (measured 2.3e-5 of the supply)
    tol = (1e-6 if mode == clib.MODE_SWITCHING else 5e-5) * SUP.pressure_abs
    assert SUP.atmosphere - tol <= lo and hi <= SUP.pressure_abs + tol
    assert lo < SUP.atmosphere * 1.05 and hi > SUP.pressure_abs * 0.95  # the bounds are approached


def _rise_time(mode: int, joint: int) -> tuple[float, float, float]:
    act = clib.Actuators(library(), drive_mode=mode)
    for _ in range(300):
        act.step(0.0, Q_MID, 0.0, 1e-3)
    f0 = act.step(0.0, Q_MID, 0.0, 1e-3).force[joint]
    f = np.array([act.step(1.0, Q_MID, 0.0, 1e-3).force[joint] for _ in range(400)])
    return (np.argmax(f - f0 >= 0.9 * (f[-1] - f0)) + 1) * 1e-3, f0, f[-1]


@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_force_rise_time_after_full_step(mode):
    j1 = 0  # LF_bcz: one cylinder on its valve pair, the nominal cylinder
    t90, f0, f_end = _rise_time(mode, j1)
    assert f0 == pytest.approx(-(SUP.pressure_abs - SUP.atmosphere) * CYL.area_rod, rel=1e-6)
    assert f_end == pytest.approx((SUP.pressure_abs - SUP.atmosphere) * CYL.area_cap, rel=1e-6)
    assert 0.015 <= t90 <= 0.050
    # two cylinders sharing one valve pair (LF_cf) fill twice the volume through the same valves
    t90_2, _, _ = _rise_time(mode, J)
    assert t90 < t90_2 < 2.5 * t90


@pytest.fixture(scope="module")
def mean_force_tables():
    sw = curve.mean_forces(curve.DUTIES, mode=clib.MODE_SWITCHING)
    av = curve.mean_forces(curve.DUTIES, mode=clib.MODE_AVERAGED)
    return np.array(curve.DUTIES), sw, av


def test_mean_force_vs_duty_is_monotone_s_curve(mean_force_tables):
    d, f, _ = mean_force_tables
    assert f[0] == pytest.approx(-175.0, abs=5.0) and f[-1] == pytest.approx(197.0, abs=5.0)
    assert np.all(np.diff(f) > 0)
    slope = np.diff(f) / np.diff(d)
    mid = slope[len(slope) // 2 - 2: len(slope) // 2 + 2].mean()
    assert mid > 2.5 * slope[0] and mid > 2.5 * slope[-1]  # flat ends, steep middle: S-shaped
    curv = np.diff(slope)
    assert np.all(curv[:4] > 0) and np.all(curv[-4:] < 0)


def test_averaged_and_switching_modes_agree_on_mean_force(mean_force_tables):
    _, sw, av = mean_force_tables
    span = sw[-1] - sw[0]
    assert np.max(np.abs(sw - av)) <= 0.05 * span  # 5 % of the force range


def test_committed_curve_equals_fresh_fit(mean_force_tables, tmp_path):
    """The build's check passes on the committed curve (which is the fit of the current model), fails with
    the fix in its message on a curve perturbed beyond the tolerance, and never writes the file."""
    before = CURVE_PATH.read_bytes()
    doc = json.loads(before)
    fresh = curve.check()
    assert set(doc) == set(fresh) and doc["model"] == "logistic"
    assert curve.differences(doc, fresh) == []
    np.testing.assert_allclose(doc["table"]["force"], mean_force_tables[1], rtol=0, atol=curve.CURVE_TOLERANCE["force"])
    stale = dict(doc, F_hi=doc["F_hi"] * (1 + 10 * curve.CURVE_TOLERANCE["rel"]))
    path = tmp_path / "actuator_curve.json"
    path.write_text(json.dumps(stale))
    with pytest.raises(curve.StaleActuatorCurveError, match="F_hi.*--write"):
        curve.check(path)
    # a refit that differs at the 1e-10 level (another machine's libm and least-squares path) is not stale
    near = dict(doc, F_lo=doc["F_lo"] * (1 + 1e-9))
    assert curve.differences(near, fresh) == []
    assert CURVE_PATH.read_bytes() == before
