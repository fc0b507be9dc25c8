"""PneumaticActuators FMU: the Robot III valves, cylinders and linkages (pneumatics C API, r3pn_) as FMI 2/3 CS.

Inputs ``duty[24]`` (cap-side valve duty, the rod-side valve is complementary), ``q[24]``, ``qd[24]``;
outputs ``tau[24]``, the chamber pressures ``p_a[24]``/``p_b[24]``, piston force and position and the
``flags`` of the last step; parameters: the run-time fields of ``r3pn_params`` (supply pressure, drive
mode, internal RK4 sub-step, gas, valve and volume data).  All parameters are ``fixed`` (set before
exitInitializationMode): the C API has no way to change them without re-initialising the chambers.

Start values are not retyped: they are the export pipeline's run-time defaults
(:func:`pneumatics_modelica_export.modelica_data.global_params`, from robot3.urdf) and its default sub-step;
``q`` starts at the description's nominal standing pose.  ``doStep(t, h)`` calls ``r3pn_step`` once with
the inputs held over the step (the model sub-steps internally with at most ``substep``); outputs are
``initial="calculated"``: ``r3pn_outputs`` at exitInitializationMode.
"""
from __future__ import annotations

from pathlib import Path

from controller.description import load_robot
from controller.interface import N_JOINTS, Signal
from fmus.model_description import FmuSpec
from fmus.variables import FmuVariable

HERE = Path(__file__).resolve().parent


def _table() -> tuple[FmuVariable, ...]:
    from pneumatics_modelica_export.codegen import DEFAULT_SUBSTEP
    from pneumatics_modelica_export.modelica_data import global_params

    g = global_params()
    robot = load_robot()
    nq = tuple(float(x) for x in robot.nominal_q)
    J = N_JOINTS
    inputs = (
        Signal("duty", J, "1", "cap-side valve duty cycle per joint (rod-side valve complementary)", 0.5, 0.0, 1.0),
        Signal("q", J, "rad", "joint angles at the start of the step (linkage geometry)", nq),
        Signal("qd", J, "rad/s", "joint angular velocities (chamber volume rates)"),
    )
    params = (
        Signal("supply_pressure", 1, "Pa", "absolute supply pressure", g["p_supply"], g["p_atm"]),
        Signal("atmosphere", 1, "Pa", "absolute exhaust (atmospheric) pressure", g["p_atm"], 1.0),
        Signal("temperature", 1, "K", "air temperature", g["T"], 1.0),
        Signal("heat_capacity_ratio", 1, "1", "polytropic exponent of the chambers (1 isothermal)", g["kappa"], 1.0,
               1.67),
        Signal("sonic_conductance", 1, "m3/(s.Pa)", "ISO 6358 sonic conductance C of each valve", g["C"], 0.0),
        Signal("valve_delay_open", 1, "s", "time constant of the spool moving to supply", g["delay_open"], 1e-6),
        Signal("valve_delay_close", 1, "s", "time constant of the spool moving to exhaust", g["delay_close"], 1e-6),
        Signal("pwm_frequency", 1, "Hz", "PWM carrier frequency (switching mode)", g["f_pwm"], 1e-3),
        Signal("dead_volume", 1, "m3", "dead volume per chamber", g["V_dead"], 1e-9),
        Signal("substep", 1, "s", "internal fixed RK4 sub-step (at most this)", DEFAULT_SUBSTEP, 1e-7, 1e-3),
    )
    drive = Signal("drive_mode", 1, "1", "0: cycle-averaged duty, 1: true PWM switching", g["switching"], 0.0, 1.0)
    outputs = (
        Signal("tau", J, "N.m", "joint torque of all cylinders of the joint"),
        Signal("p_a", J, "Pa", "cap-chamber absolute pressure"),
        Signal("p_b", J, "Pa", "rod-chamber absolute pressure"),
        Signal("force", J, "N", "piston force of one cylinder (positive extending)"),
        Signal("x", J, "m", "piston position (0 retracted .. stroke)"),
    )
    flags = Signal("flags", 1, "1", "R3PN_FLAG_* of the last step: 1 duty clamped, 2 NaN input replaced, "
                   "4 state rolled back, 8 end stop active")
    return (tuple(FmuVariable(s, "input", "continuous") for s in inputs)
            + tuple(FmuVariable(s, "parameter", "fixed") for s in params)
            + (FmuVariable(drive, "parameter", "fixed", "Integer"),)
            + tuple(FmuVariable(s, "output", "continuous", "Real", "calculated") for s in outputs)
            + (FmuVariable(flags, "output", "discrete", "Integer", "calculated"),))


TABLE = _table()

SPEC = FmuSpec(
    model_identifier="PneumaticActuators",
    description="Robot III pneumatic actuators: 24 joints, complementary 3-way PWM valves (ISO 6358), "
                "double-acting cylinders and linkages (Modelica package compiled to C), fixed-step RK4 inside",
    table=TABLE,
    stop_time=1.0,
    step_size=1e-3,
)

MODEL_FILES = (HERE / "r3fmu_model.h", HERE / "pneumatic_model.c")


def model_sources(force: bool = False) -> tuple[list[Path], list[Path]]:
    """Run the pneumatics export (cached) and return (plain C + headers, generated C), copied into
    ``fmus/build/deps/PneumaticActuators/`` under the export's build lock."""
    from pneumatics_modelica_export import codegen

    from fmus import snapshot

    res = codegen.export(force=force)
    with codegen.build_lock():
        gen = Path(res.gen_dir)
        headers = sorted(set(codegen.C_DIR.glob("*.h")) | set(gen.glob("*.h")))
        plain = snapshot.copy("PneumaticActuators", sorted(codegen.C_DIR.glob("*.c")) + headers)
        generated = snapshot.copy("PneumaticActuators", sorted(gen.glob("*.c")))
    return list(MODEL_FILES) + plain, generated
