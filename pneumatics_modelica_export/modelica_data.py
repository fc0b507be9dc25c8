"""Parameters of the Modelica model from the robot description, and the generated ``Robot3Actuators``.

The component models of ``package.mo`` declare their parameters without values; every value comes from
the robot description (``controller/description/robot3.urdf`` via ``load_robot()``). This module gives the
parameters of ``JointActuator`` (global ones from the table of :mod:`.interface`, per joint from each
joint's actuator), validates them (a bad value is an export-time error), and generates the ``Robot3Actuators`` model (the 24 joints with their modifiers)
between the BEGIN/END GENERATED markers of ``package.mo``. ``check_package()`` fails when that block is
stale. Regenerate with ``python -m pneumatics_modelica_export.modelica_data``.
"""
from __future__ import annotations

from pathlib import Path

from controller.description import load_robot
from controller.description.model import RobotDescription

from . import interface as itf
from .errors import PneumaticsParameterError, StaleModelicaError

PACKAGE_MO = Path(__file__).resolve().with_name("package.mo")
BEGIN = "// BEGIN GENERATED Robot3Actuators (python -m pneumatics_modelica_export.modelica_data; do not edit)\n"
END = "// END GENERATED Robot3Actuators\n"

#: JointActuator parameters that differ per joint (linkage), in this order (pneumatics interface table)
JOINT_PARAMS = itf.JOINT_PARAMS
#: parameters the C API may change at run time (r3pn_params), in the order of the generated code's vector
RUNTIME_PARAMS = itf.RUNTIME


def global_params(robot: RobotDescription | None = None, switching: bool = False) -> dict[str, float]:
    """JointActuator parameters shared by all joints, by Modelica name, from the description (SI units;
    the table of :mod:`.interface`)."""
    return itf.defaults(robot or load_robot(), switching=switching, modelica_only=True)


def joint_params(robot: RobotDescription | None = None) -> list[dict[str, float]]:
    """Per-joint parameters (JOINT_PARAMS: the linkage n_cyl, a, b, phi0, sgn and the PWM carrier phase) in
    q order."""
    r = robot or load_robot()
    out = []
    for j in r.joints:
        a = j.actuator
        d = {"n_cyl": float(a.n_cylinders), "a": a.a, "b": a.b, "phi0": a.phi0, "sgn": a.sign,
             "pwm_phase": r.pwm_phase(j.index)}
        if d["n_cyl"] not in (1.0, 2.0) or not (a.a > 0 and a.b > 0) or d["sgn"] not in (1.0, -1.0):
            raise PneumaticsParameterError(f"actuator of {j.name}: n_cylinders must be 1 or 2, a and b > 0, "
                                           f"sign +-1; got {d}; fix robot3.urdf")
        out.append(d)
    return out


def validate_params(p: dict[str, float]) -> None:
    """Raise PneumaticsParameterError naming the first parameter outside its physical range (the ranges of
    the pneumatics interface table)."""
    itf.validate(p)


def robot3_actuators_modelica(robot: RobotDescription | None = None) -> str:
    """The ``Robot3Actuators`` model text (24 JointActuator instances with description values)."""
    r = robot or load_robot()
    g = global_params(r)
    g.pop("switching")
    gmods = ", ".join(f"{k}={g[k]!r}" for k in g)
    lines = [BEGIN,
             '  model Robot3Actuators "The 24 joint actuators of Robot III (generated from robot3.urdf)"\n',
             '    parameter Real switching(unit="1") = 0.0 "Drive mode: 1 PWM switching, 0 cycle-averaged";\n',
             '    input Real duty[24](each unit="1") "Cap-side valve duty per joint, q order";\n',
             '    input Real q[24](each unit="rad") "Joint angles";\n',
             '    input Real qd[24](each unit="rad/s") "Joint velocities";\n',
             '    output Real tau[24](each unit="N.m") "Joint torques";\n',
             '    output Real p_a[24](each unit="Pa") "Cap-chamber pressures";\n',
             '    output Real p_b[24](each unit="Pa") "Rod-chamber pressures";\n',
             '    output Real m_supply[24](each unit="kg") "Air drawn from the supply per joint since t = 0";\n']
    for j, jp in zip(r.joints, joint_params(r)):
        mods = ", ".join(f"{k}={jp[k]!r}" for k in JOINT_PARAMS)
        lines.append(f'    JointActuator {j.name}({mods}, switching=switching,\n      {gmods}) "joint {j.name}";\n')
    lines.append("  equation\n")
    for i, j in enumerate(r.joints, start=1):
        lines.append(f"    {j.name}.duty = duty[{i}]; {j.name}.q = q[{i}]; {j.name}.qd = qd[{i}];\n")
        lines.append(f"    tau[{i}] = {j.name}.tau; p_a[{i}] = {j.name}.p_a; p_b[{i}] = {j.name}.p_b; "
                     f"m_supply[{i}] = {j.name}.m_supply;\n")
    lines.append("  end Robot3Actuators;\n")
    lines.append(END)
    return "".join(lines)


def _split(text: str) -> tuple[str, str, str]:
    if BEGIN not in text or END not in text:
        raise StaleModelicaError(f"{PACKAGE_MO} lacks the generated-block markers {BEGIN.strip()!r} / {END.strip()!r}")
    head, rest = text.split(BEGIN, 1)
    block, tail = rest.split(END, 1)
    return head, BEGIN + block + END, tail


def write_package(robot: RobotDescription | None = None, path: Path = PACKAGE_MO) -> bool:
    """Regenerate the Robot3Actuators block in package.mo; returns True if the file changed."""
    text = path.read_text()
    head, block, tail = _split(text)
    new = head + robot3_actuators_modelica(robot) + tail
    if new != text:
        path.write_text(new)
        return True
    return False


def check_package(robot: RobotDescription | None = None, path: Path = PACKAGE_MO) -> None:
    """Raise StaleModelicaError if package.mo's Robot3Actuators block differs from the description."""
    _, block, _ = _split(path.read_text())
    if block != robot3_actuators_modelica(robot):
        raise StaleModelicaError(f"the Robot3Actuators block of {path} is stale with respect to robot3.urdf; "
                                 f"run `python -m pneumatics_modelica_export.modelica_data`")


if __name__ == "__main__":
    print("package.mo", "updated" if write_package() else "up to date")
