"""Foot contact: the per-foot force reconstruction against the solver's own
generalized contact forces, and Coulomb friction below/above mu N."""
import numpy as np
import pytest

from plant_exudyn import PlantConfig, Robot3Plant

from _plant_support import holding_torques, robot, static_distribution


@pytest.fixture(scope="module")
def rb():
    return robot()


def _locked_stand(rb, alpha, t_end, t_push=0.05):
    """Standing on legs locked by a stiff implicit servo (a near-rigid robot on
    six spheres), pushed horizontally by alpha * mu * m g at ground level below
    the COM (no tipping moment) from t_push on."""
    cfg = PlantConfig(record_solver_contact=True)
    plant = Robot3Plant(rb, cfg)
    plant.reset(preload=True)
    s0 = plant.sensors()
    f, pts = static_distribution(rb, rb.nominal_q, s0.body_pos, rb.gravity)
    plant.set_torques(holding_torques(rb, rb.nominal_q, f, pts - s0.body_pos))
    plant.set_joint_servo(3000.0, 5.0)
    weight = rb.total_mass * rb.gravity
    push = np.array([alpha * cfg.mu * weight, 0.0, 0.0])
    log = []

    def exchange(t, s):
        if t >= t_push:
            plant.set_shove(push, point_body=[rb.com(rb.nominal_q)[0], 0.0, -s0.body_pos[2]])
        log.append((s, plant.solver_contact_base_forces() if t > 0 else None))

    plant.run(t_end, exchange)
    return plant, push, log


def test_reconstructed_forces_match_the_solver(rb):
    """Sum over feet of the reconstructed forces equals the solver's
    generalized contact force on the base prismatic joints, and their moment
    about the body yaw axis equals the yaw entry (force applied at the ground
    point), through a push that makes the feet creep."""
    _, _, log = _locked_stand(rb, 0.5, 0.12)
    worst_f = worst_m = 0.0
    for s, q in log[1:]:
        total = s.contact_force.sum(axis=0)
        yaw = sum(np.cross(s.contact_point[i] - s.body_pos, s.contact_force[i])[2] for i in range(6))
        worst_f = max(worst_f, np.abs(total - q[:3]).max())
        worst_m = max(worst_m, abs(yaw - q[3]))
    assert worst_f < 1e-6 and worst_m < 1e-6, (worst_f, worst_m)


def test_friction_below_mu_n_only_creeps(rb):
    plant, push, log = _locked_stand(rb, 0.5, 0.3)
    v_reg = plant.config.friction_regularisation
    late = [s for s, _ in log if s.t >= 0.15]
    creep = max(np.abs(s.foot_vel[:, :2]).max() for s in late)
    assert creep < v_reg, f"feet moved at {creep * 1e3:.3f} mm/s > regularisation {v_reg * 1e3} mm/s"
    # regularised Coulomb: creep speed = v_reg * |f_t| / (mu f_n) = v_reg * 0.5 here
    assert creep > 0.3 * v_reg
    friction = np.mean([s.contact_force[:, 0].sum() for s in late])
    assert abs(friction + push[0]) < 0.02 * push[0]


def test_friction_above_mu_n_slides(rb):
    plant, push, log = _locked_stand(rb, 1.4, 0.2)
    mu, m = plant.config.mu, rb.total_mass
    slide = [s for s, _ in log if s.t >= 0.1]
    for s in slide:
        ft = np.linalg.norm(s.contact_force[:, :2], axis=1)
        fn = s.contact_force[:, 2]
        on = fn > 1.0
        assert np.allclose(ft[on], mu * fn[on], rtol=1e-3)  # Coulomb: |f_t| = mu f_n while sliding
    v = np.array([s.body_vel[0] for s in slide])
    t = np.array([s.t for s in slide])
    accel = np.polyfit(t, v, 1)[0]
    expected = (push[0] - mu * m * rb.gravity) / m  # the legs are ~rigid: the whole robot slides
    assert abs(accel - expected) < 0.05 * expected, (accel, expected)
    assert np.all(log[-1][0].foot_pos[:, 0] - log[0][0].foot_pos[:, 0] > 0.01)  # every foot slid > 1 cm
