"""PneumaticActuators FMU: the Robot III valves, cylinders and linkages (pneumatics C API, r3pn_) as FMI 2/3 CS.

Inputs ``duty[24]`` (cap-side valve duty, the rod-side valve is complementary), ``q[24]``, ``qd[24]``;
outputs ``tau[24]``, the chamber pressures ``p_a[24]``/``p_b[24]``, piston force and position, the air
drawn from the supply since the start ``air_used[24]`` (kg) and the ``flags`` of the last step; parameters: the run-time fields of ``r3pn_params`` (supply pressure, drive
mode, internal RK4 sub-step, gas, valve and volume data).  All parameters are ``fixed`` (set before
exitInitializationMode): the C API has no way to change them without re-initialising the chambers.

Names, units, ranges and start values are not retyped: they come from the pneumatics interface table
(:mod:`pneumatics_modelica_export.interface`: the run-time defaults from robot3.urdf and the default
sub-step); ``q`` starts at the description's nominal standing pose.  ``doStep(t, h)`` calls ``r3pn_step`` once with
the inputs held over the step (the model sub-steps internally with at most ``substep``); outputs are
``initial="calculated"``: ``r3pn_outputs`` at exitInitializationMode.
"""
from __future__ import annotations

import functools
from pathlib import Path

from controller.description import load_robot
from controller.interface import Signal
from fmus.model_description import FmuSpec
from fmus.variables import FmuVariable, element_names

HERE = Path(__file__).resolve().parent


def _table() -> tuple[FmuVariable, ...]:
    """The variables from the pneumatics interface table (:mod:`pneumatics_modelica_export.interface`)."""
    from pneumatics_modelica_export import interface as pitf

    robot = load_robot()
    vals = pitf.defaults(robot)
    starts = pitf.input_starts(robot)
    J = pitf.N_JOINTS

    def param(p: pitf.Param) -> FmuVariable:
        # FMI min/max are inclusive: an exclusive bound is stated as the bound itself and the C API's check
        # rejects the bound value with a message naming the parameter; a bound relative to another parameter
        # is the other parameter's default (its documented range is in the description)
        lo = p.min if p.min is not None else (vals[p.above] if p.above is not None else None)
        sig = Signal(p.api, 1, p.unit, p.description, vals[p.key], lo, p.max)
        return FmuVariable(sig, "parameter", "fixed", "Integer" if p.integer else "Real")

    inputs = tuple(Signal(s.name, J, s.unit, s.description, tuple(float(x) for x in starts[s.name]), s.min, s.max)
                   for s in pitf.INPUTS)
    outputs = tuple(Signal(s.name, J, s.unit, s.description) for s in pitf.OUTPUTS)
    flags = Signal("flags", 1, "1", pitf.flags_text())
    return (tuple(FmuVariable(s, "input", "continuous") for s in inputs)
            + tuple(param(p) for p in pitf.API)
            + tuple(FmuVariable(s, "output", "continuous", "Real", "calculated") for s in outputs)
            + (FmuVariable(flags, "output", "discrete", "Integer", "calculated"),))


TABLE = _table()

#: FMU output (``interface.OUTPUTS``) -> row of the exported model's output function (``discrete.API_OUTPUT_ORDER``)
_MODEL_ROW = {"tau": "tau", "p_a": "p_a", "p_b": "p_b", "force": "F", "x": "x", "air_used": "m_supply"}
#: r3pn_init settles for 1 s with the averaged drive's step at 1 ms (pneumatic_actuators.c): the parameters of the
#: pressure dynamics and the valve lags shape how far it settles, so the settled state is declared to depend on them
_SETTLE_STEP_PARAMS = ("sonic_conductance", "heat_capacity_ratio", "temperature", "dead_volume", "valve_delay_open",
                       "valve_delay_close")


@functools.cache  # the Modelica translation takes about 0.7 s; every model description of a build asks
def initial_dependencies() -> dict[str, tuple[str, ...]]:
    """Knowns of every initial unknown (the outputs at exitInitializationMode), as the C computes them.

    ``r3pn_init`` settles the chambers from a fixed start with duty 0.5, q = qd = 0 and the averaged-mode
    sub-step, so the settled state depends on the run-time parameters that sub-step reads (structural
    Jacobian sparsity of the exported CasADi model, ``substep_avg`` w.r.t. ``pr``; the drive mode is fixed to
    averaged there) and on those of the settling step size. ``r3pn_outputs`` then evaluates the model's
    output function at that state with the inputs: joint i's outputs read joint i's inputs where the output
    function's sparsity says so, plus the parameters it reads directly. ``flags`` ORs the input-sanitising
    bits of every joint and the end-stop bits of every piston, so it depends on every input.
    """
    import casadi as ca
    import numpy as np

    from pneumatics_modelica_export import interface as pitf
    from pneumatics_modelica_export.codegen import make_model
    from pneumatics_modelica_export.discrete import API_OUTPUT_ORDER

    model, _ = make_model()
    param = [pitf.name_of(k) for k in pitf.RUNTIME]  # FMU parameter of each entry of the model's pr vector

    def pattern(f: ca.Function, arg: str) -> np.ndarray:
        return np.array(ca.DM(f.sparsity_jac(f.index_in(arg), 0), 1)) != 0

    settle_pr = pattern(model.substep_avg, "pr").any(axis=0)
    settled = {p for p, used in zip(param, settle_pr) if used and p != "drive_mode"} | set(_SETTLE_STEP_PARAMS)
    y = model.output
    n_rows = y.size1_out(0)  # output rows per joint; the Jacobian rows run row-fastest, joint by joint
    inputs = [s.name for s in pitf.INPUTS]  # duty, q, qd: also the output function's argument names
    jac = {a: pattern(y, a) for a in ("x", *inputs, "pr")}
    out: dict[str, tuple[str, ...]] = {}
    for name, row in _MODEL_ROW.items():
        r0 = API_OUTPUT_ORDER.index(row)
        for j in range(pitf.N_JOINTS):
            r = r0 + n_rows * j
            deps = {element_names(a, pitf.N_JOINTS)[i] for a in inputs for i in np.flatnonzero(jac[a][r])}
            deps |= {p for p, used in zip(param, jac["pr"][r]) if used}
            if jac["x"][r].any():
                deps |= settled
            out[element_names(name, pitf.N_JOINTS)[j]] = tuple(sorted(deps))
    out["flags"] = tuple(n for s in pitf.INPUTS for n in element_names(s.name, pitf.N_JOINTS))
    return out


SPEC = FmuSpec(
    model_identifier="PneumaticActuators",
    description="Robot III pneumatic actuators: 24 joints, complementary 3-way PWM valves (ISO 6358), "
                "double-acting cylinders and linkages (Modelica package compiled to C), fixed-step RK4 inside",
    table=TABLE,
    stop_time=1.0,
    step_size=1e-3,
    initial_dependencies=initial_dependencies,
)

MODEL_FILES = (HERE / "r3fmu_model.h", HERE / "pneumatic_model.c")


def model_sources(force: bool = False) -> tuple[list[Path], list[Path]]:
    """Run the pneumatics export (cached) and return (plain C + headers, generated C), copied into
    ``fmus/build/deps/PneumaticActuators/`` under the export's build lock."""
    from pneumatics_modelica_export import codegen

    from fmus import snapshot

    res = codegen.export(force=force)
    with codegen.build_lock():
        plain, generated = snapshot.snapshot_sources("PneumaticActuators", codegen.sources(Path(res.gen_dir)))
    return list(MODEL_FILES) + plain, generated
