"""The pneumatic actuators' interface: the single source of their parameters, inputs, outputs and flags.

``controller/interface.py`` is this for the controller. Every parameter of the Modelica ``JointActuator``
that is the same for all joints is declared here once, with its Modelica name, its name in the C API and
the FMU (``api``; ``None``: fixed at export), SI unit, description, valid range and where its value comes
from in the robot description. Everything else is generated from these tables:

* the ``JointActuator`` modifiers of the generated ``Robot3Actuators`` model and the export-time
  validation (:mod:`.modelica_data`),
* the run-time parameter vector of the generated C and its order (:data:`RUNTIME`),
* the C structs ``r3pn_params``/``r3pn_input``/``r3pn_output``, the flag bits, the defaults, the range
  checks and the packing into the generated code's parameter vector (``r3pn_interface.h/.c``, written by
  :mod:`.codegen` into the build folder),
* the ctypes mirror (:mod:`.clib`) and the PneumaticActuators FMU's variable table.

Per-joint parameters (the linkage ``n_cyl a b phi0 sgn`` and the PWM carrier phase ``pwm_phase``) come from
each joint's actuator and the valve data in the description (:data:`JOINT_PARAMS`).
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from controller.description.model import RobotDescription
from controller.interface import N_JOINTS

from .errors import PneumaticsParameterError

__all__ = ["N_JOINTS", "NX_JOINT", "DEFAULT_SUBSTEP", "DEFAULT_SUBSTEP_AVERAGED", "JOINT_PARAMS", "Param", "PARAMS", "API", "RUNTIME",
           "Signal", "INPUTS", "OUTPUTS", "Flag", "FLAGS", "param", "name_of", "defaults", "validate",
           "input_starts", "flags_text"]
#: states per joint: p_a, m_a, p_b, m_b and the two spool positions
NX_JOINT = 7  # p_a, m_a, p_b, m_b, s_a, s_b, m_sup (discrete.STATE_ORDER)
#: default internal RK4 sub-step of the switching drive (s): a quarter of it resolves a PWM edge; docs/pneumatics.md
#: gives the stiffness and accuracy argument
DEFAULT_SUBSTEP = 2e-4
#: default internal sub-step of the cycle-averaged drive (s): one L-stable Rosenbrock step per 1 ms macro step,
#: refined where its error estimate asks for it (pneumatics_modelica_export.discrete; docs/pneumatics.md)
DEFAULT_SUBSTEP_AVERAGED = 1e-3
#: JointActuator parameters that differ per joint (the linkage and the PWM carrier's phase), in this order
JOINT_PARAMS = ("n_cyl", "a", "b", "phi0", "sgn", "pwm_phase")


@dataclass(frozen=True)
class Param:
    """One parameter shared by all joints.

    ``modelica``: its name in ``JointActuator`` (None: an API-only setting such as the sub-step);
    ``api``: its name in ``r3pn_params`` and the FMU (None: fixed at export); ``value``: its default from
    the description; the range is ``min`` (exclusive if ``min_open``) .. ``max`` (exclusive if
    ``max_open``) and, relative to another parameter (by Modelica name), ``above`` (strictly greater) or
    ``below`` (strictly less) or ``at_least`` (greater or equal)."""

    modelica: Optional[str]
    api: Optional[str]
    unit: str
    description: str
    value: Callable[[RobotDescription], float]
    min: Optional[float] = None
    max: Optional[float] = None
    min_open: bool = False
    max_open: bool = False
    above: Optional[str] = None
    below: Optional[str] = None
    at_least: Optional[str] = None
    integer: bool = False

    @property
    def key(self) -> str:
        """The name the parameter goes by in a parameter mapping (the Modelica name when it has one)."""
        return self.modelica or str(self.api)

    def bounds(self) -> list[tuple[str, float | str]]:
        """The range as (operator, bound) pairs, the value ``v`` valid when ``v op bound`` holds for each: a
        number for ``min``/``max``, another parameter's key for ``above``/``below``/``at_least``; the one
        reading of the range that the error text, the Python check and the generated C check share."""
        out: list[tuple[str, float | str]] = []
        if self.min is not None:
            out.append((">" if self.min_open else ">=", self.min))
        if self.max is not None:
            out.append(("<" if self.max_open else "<=", self.max))
        out += [(op, rel) for rel, op in ((self.above, ">"), (self.below, "<"), (self.at_least, ">="))
                if rel is not None]
        return out

    def range_text(self) -> str:
        """The valid range in words, for error messages and docs."""
        parts = [f"{op} {name_of(b)}" if isinstance(b, str) else f"{op} {b:g}" for op, b in self.bounds()]
        head = "an integer" if self.integer else "finite"
        return head + (", " + " and ".join(parts) if parts else "")


PARAMS: tuple[Param, ...] = (
    # run-time parameters (r3pn_params and the FMU), in the order of r3pn_params
    Param("p_supply", "supply_pressure", "Pa", "absolute supply pressure", lambda r: r.supply.pressure_abs,
          above="p_atm"),
    Param("p_atm", "atmosphere", "Pa", "absolute exhaust (atmospheric) pressure", lambda r: r.supply.atmosphere,
          min=0.0, min_open=True),
    Param("T", "temperature", "K", "air temperature", lambda r: r.supply.temperature, min=0.0, min_open=True),
    Param("kappa", "heat_capacity_ratio", "1", "polytropic exponent of the chambers (1 isothermal)",
          lambda r: r.supply.heat_capacity_ratio, min=1.0, max=1.67),
    Param("C", "sonic_conductance", "m3/(s.Pa)", "ISO 6358 sonic conductance C of each valve (0: closed)",
          lambda r: r.valve.sonic_conductance, min=0.0),
    Param("delay_open", "valve_delay_open", "s", "time constant of the spool moving to supply",
          lambda r: r.valve.delay_open, min=0.0, min_open=True),
    Param("delay_close", "valve_delay_close", "s", "time constant of the spool moving to exhaust",
          lambda r: r.valve.delay_close, min=0.0, min_open=True),
    Param("f_pwm", "pwm_frequency", "Hz", "PWM carrier frequency (switching mode)", lambda r: r.valve.pwm_frequency,
          min=0.0, min_open=True),
    Param("V_dead", "dead_volume", "m3", "dead volume per chamber", lambda r: r.cylinder.dead_volume, min=0.0,
          min_open=True),
    Param(None, "substep", "s", "internal fixed RK4 sub-step of the switching drive (at most this)",
          lambda r: DEFAULT_SUBSTEP, min=0.0, max=1e-3, min_open=True),
    Param(None, "substep_averaged", "s", "internal sub-step of the cycle-averaged drive (at most this; halved "
          "while the step's error estimate exceeds its tolerance)",
          lambda r: DEFAULT_SUBSTEP_AVERAGED, min=0.0, max=1e-3, min_open=True),
    Param("switching", "drive_mode", "1", "0: cycle-averaged duty, 1: true PWM switching", lambda r: 0.0, min=0.0,
          max=1.0, integer=True),
    # fixed at export (baked into the generated C)
    Param("R_gas", None, "J/(kg.K)", "specific gas constant", lambda r: r.supply.gas_constant, min=0.0,
          min_open=True),
    Param("b_crit", None, "1", "ISO 6358 critical pressure ratio b", lambda r: r.valve.critical_pressure_ratio,
          min=0.0, max=1.0, max_open=True),
    Param("r_lam", None, "1", "pressure ratio above which the orifice flow is linearised (laminar patch)",
          lambda r: r.valve.laminar_ratio, max=1.0, max_open=True, above="b_crit"),
    Param("bore", None, "m", "cylinder bore", lambda r: r.cylinder.bore, min=0.0, min_open=True),
    Param("rod", None, "m", "piston rod diameter", lambda r: r.cylinder.rod, min=0.0, below="bore"),
    Param("stroke", None, "m", "cylinder stroke", lambda r: r.cylinder.stroke, min=0.0, min_open=True),
    Param("F_s", None, "N", "static (breakaway) piston friction", lambda r: r.cylinder.static_friction,
          at_least="F_c"),
    Param("F_c", None, "N", "Coulomb piston friction", lambda r: r.cylinder.coulomb_friction, min=0.0),
    Param("v_s", None, "m/s", "Stribeck velocity", lambda r: r.cylinder.stribeck_velocity, min=0.0, min_open=True),
    Param("b_v", None, "N.s/m", "viscous piston friction", lambda r: r.cylinder.viscous_friction, min=0.0),
)

_BY_KEY = {p.key: p for p in PARAMS}
#: the run-time parameters (r3pn_params fields, FMU parameters), in struct order
API: tuple[Param, ...] = tuple(p for p in PARAMS if p.api is not None)
#: Modelica names of the generated code's run-time parameter vector ``pr``, in its order
RUNTIME: tuple[str, ...] = tuple(p.modelica for p in API if p.modelica is not None)


def param(key: str) -> Param:
    """The parameter with Modelica name (or API-only name) ``key``."""
    try:
        return _BY_KEY[key]
    except KeyError:
        raise KeyError(f"{key!r} is not a pneumatic parameter; known: {sorted(_BY_KEY)}") from None


def name_of(key: str) -> str:
    """The name a user sees for a parameter: its API name when it has one, else its Modelica name."""
    p = param(key)
    return p.api or str(p.modelica)


@dataclass(frozen=True)
class Signal:
    """One per-joint input or output array of the C API and the FMU (size N_JOINTS)."""

    name: str
    unit: str
    description: str
    start: float | None = None  # None: the description's nominal joint angles (q)
    min: Optional[float] = None
    max: Optional[float] = None


INPUTS: tuple[Signal, ...] = (
    Signal("duty", "1", "cap-side valve duty cycle per joint (rod-side valve complementary)", 0.5, 0.0, 1.0),
    Signal("q", "rad", "joint angles at the start of the step (linkage geometry)", None),
    Signal("qd", "rad/s", "joint angular velocities (chamber volume rates)", 0.0),
)
OUTPUTS: tuple[Signal, ...] = (
    Signal("tau", "N.m", "joint torque of all cylinders of the joint"),
    Signal("p_a", "Pa", "cap-chamber absolute pressure"),
    Signal("p_b", "Pa", "rod-chamber absolute pressure"),
    Signal("force", "N", "piston force of one cylinder (positive extending)"),
    Signal("x", "m", "piston position (0 retracted .. stroke)"),
    Signal("air_used", "kg", "air mass drawn from the supply by the joint's valve pair since the start "
           "(both valves, all the joint's cylinders)"),
)


@dataclass(frozen=True)
class Flag:
    """One bit of ``r3pn_output.flags`` (the FMU's ``flags`` output)."""

    name: str
    bit: int
    description: str


FLAGS: tuple[Flag, ...] = (
    Flag("DUTY_CLAMPED", 0x1, "some duty was outside [0, 1] and was clamped"),
    Flag("NAN_INPUT", 0x2, "some input was NaN/Inf and was replaced"),
    Flag("STATE_RESET", 0x4, "the step produced a non-finite state; it was rolled back"),
    Flag("END_STOP", 0x8, "some piston is beyond its stroke (end-stop force active)"),
    Flag("ACCURACY_LIMIT", 0x10, "averaged drive: the step's error estimate stayed above its tolerance at the most "
         "sub-steps; the result was kept"),
)


def flags_text() -> str:
    """The flag bits in one line (the FMU's description of ``flags``)."""
    return "R3PN_FLAG_* of the last step: " + ", ".join(f"{f.bit} {f.description}" for f in FLAGS)


def defaults(robot: RobotDescription, switching: bool = False, modelica_only: bool = False) -> dict[str, float]:
    """Every shared parameter's value from the description, by key (Modelica name, or ``substep``,
    ``substep_averaged``);
    validated (:func:`validate`). ``modelica_only``: only the JointActuator parameters, in table order."""
    p = {q.key: float(q.value(robot)) for q in PARAMS if q.modelica is not None or not modelica_only}
    p["switching"] = 1.0 if switching else 0.0
    validate(p)
    return p


def validate(p: dict[str, float]) -> None:
    """Raise PneumaticsParameterError naming the first parameter of ``p`` (keys as :func:`defaults`)
    outside its range; parameters missing from ``p`` are not checked."""
    for q in PARAMS:
        if q.key not in p:
            continue
        v = p[q.key]
        ok = isinstance(v, (int, float)) and math.isfinite(v)
        if ok and q.integer:
            ok = float(v).is_integer()
        for op, b in q.bounds():
            if ok and (not isinstance(b, str) or b in p):  # a relation to a parameter p lacks is not checked
                ok = _OPS[op](v, p[b] if isinstance(b, str) else b)
        if not ok:
            alias = f" (Modelica {q.modelica})" if q.api and q.modelica and q.api != q.modelica else ""
            raise PneumaticsParameterError(
                f"pneumatic parameter {name_of(q.key)}{alias} = {v!r} {q.unit} is invalid: it must be "
                f"{q.range_text()}; fix it in controller/description/robot3.urdf or in the caller's override")


_OPS = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}


def input_starts(robot: RobotDescription) -> dict[str, np.ndarray]:
    """Start values of the inputs (q at the description's nominal pose)."""
    out = {}
    for s in INPUTS:
        out[s.name] = (np.asarray(robot.nominal_q, dtype=float) if s.start is None
                       else np.full(N_JOINTS, float(s.start)))
    return out
