"""The r3pn_ C API: parameter validation, input sanitising flags, finite state, reentrancy, snapshots,
exported symbols, and a pure-C program linked against the static library (no Python)."""
from __future__ import annotations

import ctypes as ct
import math
import subprocess

import numpy as np
import pytest

from _pneumatics_support import Q_MID, library
from pneumatics_modelica_export import clib
from controller.cgen_toolchain import HOST_CC as CC, LIBM, STRICT
from pneumatics_modelica_export.codegen import C_DIR, export
from pneumatics_modelica_export.errors import PneumaticsParameterError
from _pneumatics_support import ROBOT

SUP_ATM, SUP_PS = ROBOT.supply.atmosphere, ROBOT.supply.pressure_abs


@pytest.mark.parametrize("field,value", [("dead_volume", -1e-6), ("dead_volume", 0.0), ("supply_pressure", 5e4),
                                         ("temperature", float("nan")), ("substep", 0.0), ("substep", 2e-3),
                                         ("substep_averaged", 0.0), ("substep_averaged", 2e-3),
                                         ("sonic_conductance", -1.0), ("pwm_frequency", 0.0),
                                         ("heat_capacity_ratio", 2.0), ("drive_mode", 3),
                                         ("valve_delay_open", 1e-5), ("valve_delay_close", 0.0)])
def test_bad_parameters_fail_at_init_with_a_named_message(field, value):
    # a valve lag shorter than the switching drive's RK4 sub-step is refused there; the averaged drive solves
    # the lag exactly and accepts it (test_averaged_drive_accepts_short_valve_lags)
    mode = clib.MODE_SWITCHING if (field, value) == ("valve_delay_open", 1e-5) else clib.MODE_AVERAGED
    with pytest.raises(PneumaticsParameterError, match=f"r3pn_params.{field}"):
        clib.Actuators(library(), **{"drive_mode": mode, field: value})
    lib = library()
    p = clib.Params()
    lib.r3pn_params_default(ct.byref(p))
    p.drive_mode = mode
    setattr(p, field, value)
    s = clib.state_type(lib)()
    assert lib.r3pn_init(ct.byref(s), ct.byref(p)) == -2  # R3PN_ERR_PARAM
    assert s.initialized == 0


def test_substep_too_large_for_the_pressure_dynamics_is_rejected():
    # a 7x smaller dead volume: |lambda| about 4.5e4 1/s, the switching drive's sub-step beyond |lambda h| <= 2.5
    with pytest.raises(PneumaticsParameterError, match=r"r3pn_params\.substep = .*dead_volume") as e:
        clib.Actuators(library(), dead_volume=5e-7, drive_mode=clib.MODE_SWITCHING)
    lam = float(str(e.value).rsplit("about ", 1)[1].split()[0])
    assert lam == pytest.approx(6.4e3 * 3.5e-6 / 5e-7, rel=0.02)  # the closed form of docs/pneumatics.md
    clib.Actuators(library(), dead_volume=5e-7, substep=0.99 * 2.5 / lam, drive_mode=clib.MODE_SWITCHING)
    # the averaged drive's L-stable step has no such limit (its accuracy: test_pneumatics_reference)
    clib.Actuators(library(), dead_volume=5e-7)


def test_averaged_drive_accepts_short_valve_lags():
    """The averaged drive advances the spools by their exact solution s(t) = c + (s0 - c) exp(-t / tau):
    after a duty step from 0.5 to 1 held for 1 ms, s = 1 - 0.5 exp(-1 ms / tau), also for a lag far below the
    step."""
    for tau in (1e-5, 3e-3):
        act = clib.Actuators(library(), valve_delay_open=tau, valve_delay_close=tau)
        act.step(1.0, Q_MID, 0.0, 1e-3)
        s_a, s_b = act.x[:, 4], act.x[:, 5]
        assert np.allclose(s_a, 1 - 0.5 * np.exp(-1e-3 / tau), rtol=0, atol=1e-14)
        assert np.allclose(s_b, 0.5 * np.exp(-1e-3 / tau), rtol=0, atol=1e-14)


def test_non_finite_state_is_rolled_back_and_flagged():
    act = clib.Actuators(library())
    act.set_pressures(1.7e308, 1.7e308)  # finite but absurd: the flows overflow
    x0 = act.x
    out = act.step(0.5, Q_MID, 0.0, 1e-3)
    assert out.flags & clib.FLAG_STATE_RESET
    assert np.array_equal(act.x, x0) and np.all(np.isfinite(act.x))


def test_defaults_come_from_the_description():
    p = clib.Actuators(library()).params
    assert p.supply_pressure == ROBOT.supply.pressure_abs and p.dead_volume == ROBOT.cylinder.dead_volume
    assert p.pwm_frequency == ROBOT.valve.pwm_frequency and p.valve_delay_open == ROBOT.valve.delay_open


def test_init_is_the_duty_half_equilibrium():
    act = clib.Actuators(library())
    x0 = act.x
    out = act.step(0.5, Q_MID, 0.0, 1e-3)
    # all chambers at one pressure (the flows of the half-open supply and exhaust paths balance) ...
    assert np.allclose(x0[:, 0], x0[0, 0], rtol=1e-4) and np.allclose(x0[:, 2], x0[:, 0], rtol=1e-4)
    assert SUP_ATM < x0[0, 0] < SUP_PS
    assert np.allclose(out.p_a[:], x0[:, 0], rtol=1e-4)  # ... and already at rest


def test_duty_outside_range_is_clamped_and_flagged():
    a, b = clib.Actuators(library()), clib.Actuators(library())
    for _ in range(50):
        oa = a.step(1.7, Q_MID, 0.0, 1e-3)
        assert oa.flags & clib.FLAG_DUTY_CLAMPED
        ob = b.step(1.0, Q_MID, 0.0, 1e-3)
        assert not ob.flags & clib.FLAG_DUTY_CLAMPED
    assert np.array_equal(a.x, b.x)
    assert a.step(-0.3, Q_MID, 0.0, 1e-3).flags & clib.FLAG_DUTY_CLAMPED


@pytest.mark.parametrize("mode", [clib.MODE_AVERAGED, clib.MODE_SWITCHING])
def test_nan_inputs_are_flagged_and_the_state_stays_finite(mode):
    act = clib.Actuators(library(), drive_mode=mode)
    rng = np.random.default_rng(5)
    for k in range(200):
        duty, q, qd = rng.uniform(0, 1, 24), Q_MID.copy(), np.zeros(24)
        bad = rng.integers(0, 24)
        [duty, q, qd][k % 3][bad] = [math.nan, math.inf, -math.inf][k % 3]
        out = act.step(duty, q, qd, 1e-3)
        assert out.flags & clib.FLAG_NAN_INPUT
        assert np.all(np.isfinite(act.x)) and np.all(np.isfinite(out.tau[:])) and np.all(np.isfinite(out.p_a[:]))


def test_bad_step_arguments_are_rejected_without_state_change():
    lib = library()
    act = clib.Actuators(lib)
    x0 = act.x.copy()
    for h in (0.0, -1e-3, math.nan, math.inf):
        assert lib.r3pn_step(ct.byref(act.state), ct.byref(act.inp), h, ct.byref(act.out)) == -3
    assert np.array_equal(act.x, x0)
    s = clib.state_type(lib)()
    assert lib.r3pn_step(ct.byref(s), ct.byref(act.inp), 1e-3, ct.byref(act.out)) == -4  # not initialised
    assert lib.r3pn_step(None, ct.byref(act.inp), 1e-3, ct.byref(act.out)) == -1


def test_instances_are_independent_and_state_is_a_memcpy_snapshot():
    lib = library()
    a, b, c = (clib.Actuators(lib, drive_mode=clib.MODE_SWITCHING) for _ in range(3))
    for k in range(100):  # interleave a and c with b on a different input
        a.step(0.8, Q_MID, 0.0, 1e-3)
        b.step(0.1, Q_MID, 0.0, 1e-3)
    for k in range(100):
        c.step(0.8, Q_MID, 0.0, 1e-3)
    assert np.array_equal(a.x, c.x)
    snap = clib.state_type(lib)()
    ct.memmove(ct.byref(snap), ct.byref(a.state), ct.sizeof(clib.state_type(lib)))
    ref = [a.step(0.2, Q_MID, 0.0, 1e-3).force[J] for J in [3] * 30]
    ct.memmove(ct.byref(a.state), ct.byref(snap), ct.sizeof(clib.state_type(lib)))
    again = [a.step(0.2, Q_MID, 0.0, 1e-3).force[J] for J in [3] * 30]
    assert ref == again


def test_only_r3pn_symbols_are_exported():
    so = export().shared_lib
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert names and all(n.startswith("r3pn_") for n in names), names
    assert "r3pn_step" in names and not any(n.startswith("r3pn_gen_") for n in names)
    out = subprocess.run(["nm", "-g", "--defined-only", str(export().static_lib)], capture_output=True, text=True,
                         check=True).stdout
    glob = [line.split()[-1] for line in out.splitlines() if len(line.split()) == 3]
    assert glob and all(n.startswith("r3pn_") for n in glob), glob  # generated code prefixed too


def test_end_stop_is_flagged_and_pushes_back():
    from _pneumatics_support import ROBOT

    j = 4  # LF_ft
    act = ROBOT.joints[j].actuator
    q = Q_MID.copy()
    q_out = act.q_mid + 1.2  # beyond the stroke of the cylinder
    assert act.piston_position(q_out) > ROBOT.cylinder.stroke
    q[j] = q_out
    a = clib.Actuators(library())
    out = a.step(0.5, q, 0.0, 1e-3)
    assert out.flags & clib.FLAG_END_STOP
    assert out.x[j] == pytest.approx(act.piston_position(q_out), abs=1e-12)
    assert out.force[j] < -1000.0  # stiff end stop against the extension
    assert not a.step(0.5, Q_MID, 0.0, 1e-3).flags & clib.FLAG_END_STOP


C_PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include "pneumatic_actuators.h"
int main(void) {
    static r3pn_state s;
    r3pn_params p;
    r3pn_input in;
    r3pn_output out;
    int i, k;
    r3pn_params_default(&p);
    p.drive_mode = R3PN_MODE_SWITCHING;
    if (r3pn_init(&s, &p) != R3PN_OK) return 2;
    for (i = 0; i < R3PN_N_JOINTS; ++i) { in.duty[i] = 1.0; in.q[i] = 0.0; in.qd[i] = 0.0; }
    for (k = 0; k < 300; ++k) if (r3pn_step(&s, &in, 1e-3, &out) != R3PN_OK) return 3;
    printf("%.6f %.3f %.3f\n", r3pn_time(&s), out.p_a[0], out.p_b[0]);
    p.dead_volume = -1.0;
    return r3pn_init(&s, &p) == R3PN_ERR_PARAM ? 0 : 4;
}
"""


def test_pure_c_program_links_the_static_library(tmp_path):
    res = export()
    src = tmp_path / "main.c"
    src.write_text(C_PROGRAM)
    exe = tmp_path / "main"
    subprocess.run([CC, *STRICT, "-I", str(C_DIR), "-I", str(res.gen_dir), str(src), str(res.static_lib), *LIBM,
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    r = subprocess.run([str(exe)], capture_output=True, text=True)
    assert r.returncode == 0, r
    t, pa, pb = (float(v) for v in r.stdout.split())
    assert t == pytest.approx(0.3)
    assert pa == pytest.approx(ROBOT.supply.pressure_abs, rel=1e-6)
    assert pb == pytest.approx(ROBOT.supply.atmosphere, rel=1e-6)


def test_ctypes_mirror_has_the_c_struct_sizes(tmp_path):
    src = tmp_path / "sz.c"
    src.write_text('#include <stdio.h>\n#include "pneumatic_actuators.h"\nint main(void) {\n'
                   '    printf("%lu %lu %lu %lu\\n", (unsigned long)sizeof(r3pn_state), (unsigned long)sizeof(r3pn_params),\n'
                   '           (unsigned long)sizeof(r3pn_input), (unsigned long)sizeof(r3pn_output));\n    return 0;\n}\n')
    exe = tmp_path / "sz"
    subprocess.run([CC, *STRICT, "-I", str(C_DIR), "-I", str(export().gen_dir), str(src), "-o", str(exe)], check=True,
                   capture_output=True)
    sizes = [int(v) for v in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()]
    assert sizes == [ct.sizeof(c) for c in (clib.state_type(library()), clib.Params, clib.Input, clib.Output)]
    # the library reports the same state size and its work-array lengths (the mirror takes them from it)
    nbytes, nw, niw = ct.c_size_t(), ct.c_size_t(), ct.c_size_t()
    library().r3pn_sizes(ct.byref(nbytes), ct.byref(nw), ct.byref(niw))
    assert nbytes.value == sizes[0] and nw.value > 0 and niw.value > 0
    st = clib.state_type(library())
    assert st.w.size == 8 * nw.value and st.iw.size == 8 * niw.value


def _boundary_values(p):
    """Values just inside and just outside each absolute bound of a table parameter: (value, valid)."""
    out = []
    for bound, is_open, sign in ((p.min, p.min_open, -1.0), (p.max, p.max_open, 1.0)):
        if bound is None:
            continue
        step = 1 if p.integer else max(abs(bound), 1e-6) * 1e-6
        out.append((bound, not is_open))
        out.append((bound + sign * step, False))
        out.append((bound - sign * step, True))
    return out


def test_c_checks_and_python_validation_are_the_same_table():
    """The generated C range checks and the Python validation come from one table: at every absolute bound of
    every run-time parameter both reject the same values (the C message naming the field); a value the table
    allows is accepted by C unless the hand-written numerical rules (RK4 stability of the sub-step against the
    valve lags and the pressure dynamics) reject it, and then the message says so."""
    from pneumatics_modelica_export import interface as pitf

    lib = library()
    defaults = pitf.defaults(ROBOT)
    msg = ct.create_string_buffer(256)
    checked = 0
    for p in pitf.API:
        for value, valid in _boundary_values(p):
            c = clib.Params()
            lib.r3pn_params_default(ct.byref(c))
            setattr(c, p.api, int(value) if p.integer else value)
            c_ok = lib.r3pn_param_error(ct.byref(c), msg, 256) == 0
            text = msg.value.decode()
            try:
                pitf.validate({**defaults, p.key: value})
                py_ok = True
            except PneumaticsParameterError as exc:
                py_ok = False
                assert p.api in str(exc)
            assert py_ok == valid, (p.api, value)
            if valid:
                assert c_ok or "RK4 stability" in text, (p.api, value, text)
            else:
                assert not c_ok and text.startswith(f"r3pn_params.{p.api} ="), (p.api, value, text)
            checked += 1
    assert checked >= 3 * len([p for p in pitf.API if p.min is not None])


def _fast_strokes(h: float, qd: float = 20.0, duration: float = 0.06) -> tuple[int, bool]:
    """Steps of h with every piston swung at qd through +-0.5 rad about mid-stroke (beyond its stroke ends)
    and the duty switching between 0 and 1 every 10 ms; returns the steps flagged ACCURACY_LIMIT and
    whether the state stayed finite."""
    act = clib.Actuators(library())
    q, flagged = Q_MID.copy(), 0
    for k in range(int(round(duration / h))):
        out = act.step(1.0 if int(k * h / 0.01) % 2 else 0.0, q, qd, h)
        flagged += bool(out.flags & clib.FLAG_ACCURACY_LIMIT)
        q = q + qd * h
        if abs(q[0] - Q_MID[0]) > 0.5:
            qd = -qd
    return flagged, bool(np.all(np.isfinite(act.x)))


def test_averaged_step_flags_an_estimate_it_cannot_refine():
    """A 10 ms macro step starts with 10 sub-steps of 1 ms and cannot double them within the limit of 16:
    where its error estimate is too large the result is kept and flagged; at 1 ms steps the same motion is
    refined and never flagged."""
    flagged, finite = _fast_strokes(1e-2)
    assert flagged > 0 and finite
    flagged, finite = _fast_strokes(1e-3)
    assert flagged == 0 and finite
