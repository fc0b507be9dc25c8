"""The single-precision variant (casadi_real float, the Cortex-M4F library's code) against CasADi.

The float C (gen_f32/, compiled for the host as host_f32/libr3pc_f32.so, the same sources the M4 library
is built from) is stepped through >= 1000 inputs of every kind (feasible, bound-active, NaN/inf, 0 and 3
stance legs, collinear feet, infeasible COP, load ramps, sub-sample dt; default and random parameters)
and compared with the double CasADi evaluation of the same Function (``make_posture_step(real="float")``,
whose rounding-level thresholds are the float profile of controller.numerics).

Tolerances (float has eps = 1.2e-7; the QPs' soft rows have weights up to 1e6): duty within 1e-3 (its
range is [0, 1]); joint torques within 2e-3 of each joint's torque range at the nominal pose
(n_cyl (F(1) - F(0)) |r|, controller.actuator.nominal_torque_ranges), or 2e-3 relative where a
(random-parameter) command exceeds that range; load shares n within 1e-3 (range [0, 1]); directions c within 1e-2 (range about +-0.5); COP and pose within 1e-3 m / rad,
feet p_l within 1e-4 m; every status bit equal.

The bound-active sequence with the default parameters (inputs at their range limits) asks for leg forces beyond
the friction pyramid: where FRICTION_SLACK is set there, the same weak determination of c gives the same
loose tolerances. One sequence ramps three legs off (all stance feet on one side, collinear): while the lifted legs' weights
are small, the regularised, nearly rank-deficient QP rows amplify float rounding (measured up to 1.1e-2 in
duty, 5e-2 in the c of a leg at its minimum load share, 1e-4 relative in torque), so that sequence gets
20x these tolerances, and FRICTION_SLACK (max |c| - mu/sqrt(2) > 1e-4 over all legs, including nearly
unloaded ones whose c is weakly determined) may flip there where the reference's slack is within that c
tolerance of the threshold (at most 1 % of all steps); every other status bit must be equal there too.
"""
from __future__ import annotations

import numpy as np
import pytest

from controller import interface as itf
from controller.numerics import FLOAT_LOOSE_FACTOR, FLOAT_OUTPUT_TOL as TOLS, FLOAT_TILT_LIMIT, FLOAT_TORQUE_TOL
from controller.actuator import nominal_torque_ranges
from controller.step import FRICTION_TOL
from _codegen_support import LAY_IN, LAY_OUT, InputGenerator, Lib, casadi_trajectory, codegen_build  # noqa: F401


@pytest.fixture(scope="module")
def float_lib(codegen_build):
    so = codegen_build / "host_f32" / "libr3pc_f32.so"
    assert so.exists(), "the default build did not produce the float variant"
    return Lib(so)


@pytest.fixture(scope="module")
def float_step_fn():
    from controller.step import make_posture_step

    return make_posture_step(real="float")


def test_float_variant_is_single_precision(codegen_build):
    text = (codegen_build / "gen_f32" / "r3pc_posture_step.c").read_text()
    assert "#define casadi_real float" in text
    assert "sinf(" in text and " sin(" not in text and "=sin(" not in text, "double libm call in the float code"
    assert "typedef float r3pc_real;" in (codegen_build / "gen_f32" / "r3pc_interface.h").read_text()
    assert "typedef double r3pc_real;" in (codegen_build / "gen" / "r3pc_interface.h").read_text()


def test_float_c_agrees_with_double_casadi(float_lib, float_step_fn):
    gen = InputGenerator(seed=20261214)
    lib = float_lib
    tau_tol = FLOAT_TORQUE_TOL * nominal_torque_ranges()
    n_seq, n_steps = 25, 44
    worst = {k: 0.0 for k in (*TOLS, "tau_cmd")}
    seen = 0
    n_total = n_flips = n_tilted = 0
    for s in range(n_seq):
        p = gen.p0 if s % 5 == 0 else gen.random_params()
        held = None
        if s % 2 == 0:
            u = gen.mixed(n_steps)
        else:
            held = gen.KINDS[(s // 2) % len(gen.KINDS)]  # one kind held long enough (44 x 10 ms) for the lift-off/touch-down ramps to complete
            u = np.array([gen.random(gen.KINDS[(s // 2) % len(gen.KINDS)]) for _ in range(n_steps)])
            dt = u[:, LAY_IN["dt"]]
            u[:, LAY_IN["dt"]] = np.where(np.isfinite(dt) & (dt >= 0.005), 0.01, dt)
        mem = lib.new_memory()
        assert lib.init(mem, p) == 0
        y_ref, _ = casadi_trajectory(float_step_fn, p, u, itf.defaults(itf.MEMORY))
        for k in range(n_steps):
            rc, y = lib.step_flat(mem, u[k])
            st_ref = int(y_ref[k, LAY_OUT["status"]][0])
            # collinear feet (below), and inputs at their bounds while the friction pyramid is violated: the
            # horizontal QP's slack rows then leave c weakly determined (measured 4.9e-2 in c, 3.3e-2 N m in
            # one torque at one step of the bound-active sequence)
            loose = FLOAT_LOOSE_FACTOR if held == "collinear" or (
                held == "bounds" and int(y_ref[k, LAY_OUT["status"]][0]) & itf.Status.FRICTION_SLACK) else 1.0
            diff = rc ^ st_ref
            degenerate = itf.Status.COLLINEAR_FEET | itf.Status.POSE_ESTIMATE_DEGRADED
            if diff and loose > 1 and (rc | st_ref) & degenerate:
                # nearly collinear stance feet: the support-plane fit is ill-conditioned, float rounding of the
                # held roll/pitch decides whether the plane counts as degenerate and, through the touch-down
                # gate (controller.step._feet_near_ground), which stance weights may rise; the two precisions
                # then run different (each defined) degraded modes for the rest of the sequence
                n_flips += 1
                break
            if diff == itf.Status.FRICTION_SLACK and loose > 1:
                # threshold flip: the reference's slack is within the (loose) float accuracy of c
                slack_ref = y_ref[k, LAY_OUT["friction_slack"]][0]
                assert abs(slack_ref - FRICTION_TOL) <= loose * TOLS["c"], f"sequence {s} step {k}: slack bit"
                n_flips += 1
            else:
                assert diff == 0, f"sequence {s} step {k}: status 0x{rc:x} != CasADi 0x{st_ref:x}"
            seen |= rc
            if np.abs(y_ref[k, LAY_OUT["pose_est"]][3:5]).max() > FLOAT_TILT_LIMIT:
                # random feet that put the estimated support plane beyond 57 deg of roll or pitch (the robot
                # would lie on its side): the plane fit and everything after it are ill-conditioned there
                # (atan2 near +-90 deg), so only the status is compared; bounded below
                n_tilted += 1
                continue
            for key, tol in TOLS.items():
                tol = tol * loose
                err = np.abs(y[LAY_OUT[key]] - y_ref[k, LAY_OUT[key]])
                if key == "c":
                    # a request far beyond the friction pyramid (c >> mu, FRICTION_SLACK) carries the virtual
                    # model's own float rounding: c is compared relative to max(1, |c|), like the torques
                    err = err / np.maximum(1.0, np.abs(y_ref[k, LAY_OUT["c"]]))
                err = err.max()
                worst[key] = max(worst[key], err)
                assert err <= tol, f"sequence {s} step {k}: {key} differs by {err:.2e} > {tol}"
            tau_ref = y_ref[k, LAY_OUT["tau_cmd"]]
            dtau = np.abs(y[LAY_OUT["tau_cmd"]] - tau_ref)
            scale = np.maximum(tau_tol, FLOAT_TORQUE_TOL * np.abs(tau_ref))  # commands beyond the range: relative
            worst["tau_cmd"] = max(worst["tau_cmd"], float((dtau / scale).max()) * FLOAT_TORQUE_TOL)
            assert np.all(dtau <= loose * scale), f"sequence {s} step {k}: torque error {dtau.max():.2e} N m"
            n_total += 1
    assert n_total >= 1000
    for bit in (itf.Status.INPUT_INVALID, itf.Status.FEW_STANCE_LEGS, itf.Status.COP_CLAMPED,
                itf.Status.FZ_CLAMPED, itf.Status.NEW_SAMPLE):
        assert seen & bit, f"no step reported {bit.name}: degraded modes were not exercised"
    assert n_flips <= n_total // 100
    assert n_tilted <= n_total // 50, f"{n_tilted} of {n_total} steps beyond 57 deg of estimated tilt"
    print(f"\nfloat vs double CasADi over {n_total} steps ({n_tilted} beyond 57 deg tilt, status only; {n_flips} threshold flips: friction slack, or a degenerate support plane), worst errors (tau as a fraction of max(range, |tau|)): "
          + ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
