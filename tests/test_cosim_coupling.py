"""Interface damping (cosim.coupling): the actuators' torque-velocity slope from the Modelica export against
the compiled actuator FMU, and the coupling's effect in the closed loop against the fully explicit one."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from controller.description import load_robot
from cosim.coupling import InterfaceDampedPlant
from cosim.run import run_scenario
from pneumatics_modelica_export.coupling import torque_velocity_slope

ROBOT = load_robot()


@pytest.fixture(scope="module")
def fmus():
    from cosim.run import ensure_fmus

    return ensure_fmus(2, True)


def _tau_after(fmu: str, qd: np.ndarray, h: float = 1e-6) -> np.ndarray:
    start = {f"q[{i + 1}]": ROBOT.nominal_q[i] for i in range(24)}
    start.update({f"qd[{i + 1}]": qd[i] for i in range(24)})
    start.update({f"duty[{i + 1}]": 0.5 for i in range(24)})
    res = simulate_fmu(fmu, start_values=start, stop_time=h, output_interval=h,
                       output=[f"tau[{i + 1}]" for i in range(24)])
    return np.array([res[f"tau[{i + 1}]"][-1] for i in range(24)])


def test_slope_matches_the_compiled_actuator_fmu(fmus):
    # central difference in qd of the FMU's torque over a 1 us step (no pressure change): -dtau/dqd
    d = 1e-6  # rad/s: piston speed ~3e-8 m/s, deep inside the friction regularisation
    fd = (_tau_after(str(fmus["actuators"]), -d * np.ones(24)) - _tau_after(str(fmus["actuators"]), d * np.ones(24))) / (2 * d)
    s = torque_velocity_slope(robot=ROBOT)
    np.testing.assert_allclose(fd, s, rtol=1e-4)
    # the closed form of the regularised Stribeck law at v = 0: n_cyl r^2 (F_s / v_eps + b_v), v_eps = 1 mm/s
    c = ROBOT.cylinder
    closed = np.array([j.actuator.n_cylinders * j.actuator.moment_arm(ROBOT.nominal_q[j.index]) ** 2 for j in ROBOT.joints])
    np.testing.assert_allclose(s, closed * (c.static_friction / 1e-3 + c.viscous_friction), rtol=1e-9)
    # away from stick the slope is the Stribeck/viscous one, far smaller (and may be slightly negative)
    assert np.all(np.abs(torque_velocity_slope(qd=np.full(24, 0.5), robot=ROBOT)) < 0.05 * s)


def test_wrapper_adds_the_explicit_half():
    class Plant:
        n_joints = 24

        def __init__(self):
            self.kd = None
            self.tau = None

        def set_joint_servo(self, kp, kd):
            self.kd = np.asarray(kd)

        def set_torques(self, tau):
            self.tau = np.asarray(tau)

        def run(self, t_end, exchange, **kw):
            s = type("S", (), {"qd": np.arange(24.0)})()
            exchange(0.0, s)

    p = Plant()
    c = np.linspace(1.0, 2.0, 24)
    w = InterfaceDampedPlant(p, c)
    np.testing.assert_array_equal(p.kd, c)
    w.run(0.001, lambda t, s: w.set_torques(np.ones(24)))
    np.testing.assert_array_equal(p.tau, 1.0 + c * np.arange(24.0))
    with pytest.raises(ValueError, match="interface damping"):
        InterfaceDampedPlant(p, -c)


def _chatter(run) -> float:
    """Largest mean |second difference| of the joint velocities (rad/s): the period-2h coupling mode."""
    qd = run.signal("/plant")["qd"][20:]
    return float(np.abs(qd[2:] - 2 * qd[1:-1] + qd[:-2]).mean(axis=0).max())


def test_interface_damping_removes_the_coupling_chatter(fmus, tmp_path):
    explicit = run_scenario("stand", fmus=fmus, out_dir=tmp_path / "explicit", duration=0.06, plots=False,
                            sets=["master.interface_damping=0"])
    damped = run_scenario("stand", fmus=fmus, out_dir=tmp_path / "damped", duration=0.06, plots=False)
    from cosim.mcap_read import read_run

    ch_e, ch_d = _chatter(read_run(explicit.mcap)), _chatter(read_run(damped.mcap))
    assert ch_e > 0.05, f"explicit coupling should chatter (measured {ch_e} rad/s)"
    assert ch_d < 0.05 * ch_e, (ch_d, ch_e)


def test_a_reset_through_the_wrapper_keeps_the_implicit_half(fmus, tmp_path):
    """The plant's reset removes its joint servos; reset through the wrapper puts the implicit half back, so
    wrapping and then resetting runs the same (bit for bit) as resetting and then wrapping, instead of the
    explicit half alone, with which the solver gives up within a few steps."""
    from controller.description import load_robot
    from cosim.master import CoSimulation
    from cosim.mcap_log import RunLogger
    from cosim.scenario import load_scenario
    from plant_exudyn import PlantConfig, Robot3Plant
    from pneumatics_modelica_export.coupling import torque_velocity_slope
    from test_sensor_buffer import _messages

    robot = load_robot()
    schedule = load_scenario("stand", {}).schedule(robot, 1e-3, 0.05)
    slope = torque_velocity_slope(robot=robot)
    runs = {}
    for order in ("reset, wrap", "wrap, reset"):
        base = Robot3Plant(robot, PlantConfig())
        if order == "reset, wrap":
            base.reset(preload=True)
            plant = InterfaceDampedPlant(base, slope)
        else:
            plant = InterfaceDampedPlant(base, slope)
            plant.reset(preload=True)
        path = tmp_path / f"{order.replace(', ', '-')}.mcap"
        with RunLogger(path) as log:
            out = CoSimulation(robot, plant, fmus["controller"], fmus["actuators"], schedule, logger=log).run()
        assert out.error is None and out.steps == 50, order
        runs[order] = _messages(path)
    assert runs["reset, wrap"] == runs["wrap, reset"]
