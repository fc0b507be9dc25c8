"""The air drawn from the supply (state ``m_sup``, the actuators' ``air_used`` output) against two
independent references: an integration of the same pymoca DAE (CVODES on its causalised ODE, IDAS on its
implicit residual) over duty steps in both drive modes, and, at a cycle-averaged steady state, the ISO 6358
flow of the two supply paths written out here from the standard."""
from __future__ import annotations

import math

import numpy as np
import pytest

from _pneumatics_support import Q_MID, c_run, model_params, reference_run
from pneumatics_modelica_export import clib
from pneumatics_modelica_export.discrete import STATE_SHORT

SEGMENTS = [(0.04, 0.0), (0.10, 1.0), (0.16, 0.3), (0.22, 0.7), (0.26, 0.55)]
K_SUP, K_PA, K_PB, K_SA, K_SB = (STATE_SHORT.index(k) for k in ("m_sup", "p_a", "p_b", "s_a", "s_b"))


@pytest.mark.parametrize("solver", ["cvodes", "idas"])
@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_supply_air_matches_reference(mode, solver):
    tc, xc, _ = c_run(3, SEGMENTS, Q_MID[3], 0.0, mode)
    tr, xr = reference_run(3, xc[0], SEGMENTS, Q_MID[3], 0.0, switching=mode == clib.MODE_SWITCHING,
                           solver=solver, reltol=1e-10 if solver == "cvodes" else 1e-8)
    assert np.allclose(tc, tr)
    m_c, m_r = xc[:, K_SUP], xr[:, K_SUP]
    assert xc[0, K_SUP] == 0.0  # counted from the start
    assert m_r[-1] > 1e-5  # 0.26 s of filling and venting two cylinders draws tens of milligrams of air
    assert np.max(np.abs(m_c - m_r)) < 1e-4 * m_r[-1]


def _iso6358(p_up: float, p_dn: float, opening: float, par: dict[str, float]) -> float:
    """ISO 6358 mass flow (kg/s) of a path of sonic conductance C, critical ratio b, with the linear
    (laminar) patch above the pressure ratio r_lam; reference state ISO 8778 (293.15 K, 1e5 Pa)."""
    t_ref, p_ref = 293.15, 1.0e5
    rho_ref = p_ref / (par["R_gas"] * t_ref)
    b, r_lam = par["b_crit"], par["r_lam"]
    r = p_dn / p_up
    if r <= b:
        phi = 1.0
    elif r <= r_lam:
        phi = math.sqrt(1.0 - ((r - b) / (1.0 - b)) ** 2)
    else:
        phi = math.sqrt(1.0 - ((r_lam - b) / (1.0 - b)) ** 2) * (1.0 - r) / (1.0 - r_lam)
    return opening * par["C"] * rho_ref * p_up * math.sqrt(t_ref / par["T"]) * phi


@pytest.mark.parametrize("duty", [0.3, 0.5, 0.8])
def test_supply_air_near_steady_state_is_the_iso6358_flow(duty):
    joint = 3
    tc, xc, _ = c_run(joint, [(0.6, duty)], Q_MID[joint], 0.0, clib.MODE_AVERAGED)
    par = model_params(joint)
    last = slice(-101, None)  # the last 0.1 s: pressures and spools nearly still, so 1 ms samples resolve the flow
    assert np.max(np.abs(np.diff(xc[last, K_PA]))) < 1e-4 * xc[-1, K_PA]
    flow = np.array([_iso6358(par["p_supply"], x[K_PA], x[K_SA], par) + _iso6358(par["p_supply"], x[K_PB], x[K_SB], par)
                     for x in xc[last]])
    assert flow.min() > 1e-5  # averaged valves partly open pass a steady supply-to-exhaust flow
    drawn = xc[-1, K_SUP] - xc[-101, K_SUP]
    expected = float(np.sum(0.5 * (flow[1:] + flow[:-1]) * np.diff(tc[last])))  # trapezoid of the closed form
    assert drawn == pytest.approx(expected, rel=1e-5)
