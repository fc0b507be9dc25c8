"""Generated C step against independent integrations of the same pymoca DAE: CVODES on its
causalised ODE and IDAS on its implicit residual; chamber pressures within 0.5 % over duty steps and a
PWM run, both drive modes; the averaged drive's Rosenbrock step (pneumatics_modelica_export.discrete): its
order, its L-stability where RK4 would be unstable, and its error-estimate refinement."""
from __future__ import annotations

import numpy as np
import pytest

from _pneumatics_support import Q_MID, c_run, discrete_model as _discrete_model, library, reference_run
from pneumatics_modelica_export import clib
from pneumatics_modelica_export.errors import PneumaticsParameterError

# duty steps; the PWM edges of these duties fall on the 1 ms grid (20 ms period)
SEGMENTS = [(0.04, 0.0), (0.10, 1.0), (0.16, 0.3), (0.22, 0.7), (0.26, 0.55)]


def _max_rel_error(joint, mode, q0, qd, substep=None, solver="cvodes", segments=SEGMENTS, model=None, **c_over):
    tc, xc, _ = c_run(joint, segments, q0, qd, mode, substep=substep, **c_over)
    tr, xr = reference_run(joint, xc[0], segments, q0, qd, switching=mode == clib.MODE_SWITCHING,
                           solver=solver, reltol=1e-10 if solver == "cvodes" else 1e-8, **(model or {}))
    assert np.allclose(tc, tr)
    p_c, p_r = xc[:, [0, 2]], xr[:, [0, 2]]
    return float(np.max(np.abs(p_c - p_r) / p_r)), p_r


@pytest.mark.parametrize("solver", ["cvodes", "idas"])
@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_c_matches_reference_blocked_piston(mode, solver):
    err, p_r = _max_rel_error(3, mode, Q_MID[3], 0.0, solver=solver)
    assert p_r.max() - p_r.min() > 4e5  # the run really swings the pressures
    assert err < 5e-3
    # and in fact much better: RK4 at 0.2 ms between PWM edges; one third-order Rosenbrock step per 1 ms
    assert err < (1e-4 if mode == clib.MODE_SWITCHING else 5e-4)


@pytest.mark.parametrize("solver", ["cvodes", "idas"])
@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_c_matches_reference_moving_piston(mode, solver):
    # LF_ft swings 0.26 rad through mid-stroke: volume change and dV/dt enter the chamber equation
    err, _ = _max_rel_error(4, mode, Q_MID[4] - 0.13, 1.0, solver=solver)
    assert err < 5e-3


def test_c_matches_cvodes_pwm_edges_off_the_substep_grid():
    """Duties whose PWM edges fall between sub-steps (the controller's general case)."""
    segs = [(0.04, 0.0), (0.10, 0.3337), (0.16, 0.7123), (0.22, 0.0481)]
    tc, xc, _ = c_run(3, segs, Q_MID[3], 0.0, clib.MODE_SWITCHING)
    tr, xr = reference_run(3, xc[0], segs, Q_MID[3], 0.0, switching=True)
    err = np.max(np.abs(xc[:, [0, 2]] - xr[:, [0, 2]]) / xr[:, [0, 2]])
    assert err < 5e-3


@pytest.mark.parametrize("joint,q0,qd", [(3, Q_MID[3], 0.0), (4, Q_MID[4] - 0.13, 1.0)])
def test_averaged_step_converges(joint, q0, qd):
    """The averaged drive's error against CVODES as the sub-step halves three times, 1 ms to 0.125 ms: ROS3
    is third order, the kinks of the ISO 6358 flow function (choked, subsonic, laminar) take some of that
    away from step to step (measured: factors of 35 and 200 in all). A first-order error (a wrong coefficient)
    would give 8."""
    errs = [_max_rel_error(joint, clib.MODE_AVERAGED, q0, qd, substep_averaged=h)[0]
            for h in (1e-3, 5e-4, 2.5e-4, 1.25e-4)]
    assert errs[0] < 5e-4
    assert errs[-1] < errs[0] / 25, errs
    assert all(b < a for a, b in zip(errs, errs[1:])), errs


def test_averaged_step_is_stable_far_beyond_rk4():
    """A 7x smaller dead volume: |lambda| about 4.5e4 1/s, |lambda h| = 45 at the 1 ms default, where RK4
    (stable to 2.785) diverges and the switching drive's check refuses its sub-step. The L-stable averaged step
    stays accurate."""
    with pytest.raises(PneumaticsParameterError, match=r"r3pn_params\.substep = .*dead_volume"):
        clib.Actuators(library(), dead_volume=5e-7, drive_mode=clib.MODE_SWITCHING)
    err, p_r = _max_rel_error(3, clib.MODE_AVERAGED, Q_MID[3], 0.0, dead_volume=5e-7, model={"V_dead": 5e-7})
    assert p_r.max() - p_r.min() > 4e5
    assert err < 1e-3


def test_averaged_refinement_holds_a_fast_stroke_into_the_dead_volume():
    """A piston driven at 15 rad/s (beyond what the robot's joints do) through its whole stroke, the duty
    switching between the ends: one Rosenbrock step per 1 ms without the error-estimate refinement (the model's
    one-joint step, evaluated here in CasADi) is several times further from CVODES (measured 1.7e-3) than the C
    API (3.3e-4), which repeats the steps whose estimate is too large with more sub-steps."""
    joint, qd = 3, 15.0
    q0 = Q_MID[joint] - 0.3
    segs = [(0.012, 0.0), (0.028, 1.0), (0.04, 0.0)]
    tc, xc, _ = c_run(joint, segs, q0, qd, clib.MODE_AVERAGED)
    tr, xr = reference_run(joint, xc[0], segs, q0, qd, switching=False)
    model = _discrete_model()
    pr = model.pr_default.copy()
    x = xc[0].copy()
    xs = [x.copy()]
    k = 0
    t = 0.0
    for t_end, duty in segs:
        for _ in range(int(round((t_end - t) / 1e-3))):
            x = np.array(model.joint_substep_avg(k * 1e-3, x, duty, q0 + qd * k * 1e-3, qd, 1e-3,
                                                 model.pj[:, joint], pr)[0]).ravel()
            xs.append(x.copy())
            k += 1
        t = t_end
    xs = np.array(xs)

    def rel(xa):
        return float(np.max(np.abs(xa[:, [0, 2]] - xr[:, [0, 2]]) / xr[:, [0, 2]]))

    err_c, err_single = rel(xc), rel(xs)
    assert err_c < 1e-3
    assert err_single > 3 * err_c, (err_c, err_single)
