"""Inclined and stepped ground, and solver-failure reporting."""
import numpy as np
import pytest

from plant_exudyn import PlantConfig, PlantSolverError, Robot3Plant
from plant_exudyn.contact import contact_forces
from plant_exudyn.ground import make_ground

from _plant_support import robot


@pytest.fixture(scope="module")
def rb():
    return robot()


def test_standing_on_an_incline_holds_by_friction(rb):
    """Legs locked (stiff implicit servo) on a 0.15 rad slope: the contact
    forces carry m g vertically (normal part m g cos a, tangential m g sin a,
    0.5 %), the body starts parallel to the slope, and the feet only creep."""
    angle = 0.15
    plant = Robot3Plant(rb, PlantConfig(ground="incline", incline_angle=angle))
    plant.reset(preload=True)
    s0 = plant.sensors()
    n = plant.ground.plane[0]
    assert np.isclose(s0.body_rpy[1], -angle)
    gaps = s0.foot_pos @ n - np.array([leg.foot_radius for leg in rb.legs])
    assert np.ptp(gaps) < 1e-6  # all feet equally (pre)loaded
    plant.set_joint_servo(3000.0, 5.0)
    log = []
    plant.run(0.4, lambda t, s: log.append(s))
    late = log[-100:]
    total = np.mean([s.contact_force.sum(axis=0) for s in late], axis=0)
    w = rb.total_mass * rb.gravity
    assert np.allclose(total, [0.0, 0.0, w], atol=5e-3 * w)
    assert abs(total @ n - w * np.cos(angle)) < 5e-3 * w
    assert max(np.abs(s.foot_vel).max() for s in late) < plant.config.friction_regularisation


def test_step_face_pushes_horizontally():
    """A foot pressed against the vertical face of a step gets a horizontal (-x)
    normal force k * penetration (closed form), none from the floor it hovers over."""
    ground = make_ground("step", 1.0, step_x=0.3, step_height=0.05)
    r, k, d = 0.02, 1e5, 0.0
    c = np.array([[0.3 - r + 1e-4, 0.0, 0.03]])  # 0.1 mm into the face, 1 cm above the floor
    f, p, on, gap = contact_forces(ground, c, np.zeros((1, 3)), np.zeros((1, 3)), np.array([r]), k, d, 0.8, 1e-3)
    assert on[0] and np.isclose(gap[0], -1e-4)
    assert np.allclose(f[0], [-k * 1e-4, 0.0, 0.0]) and np.allclose(p[0], [0.3, 0.0, 0.03])


def test_solver_failure_raises_with_time_and_reason(rb):
    # few Newton iterations and no step halving: the violent step below cannot converge (error-path test)
    plant = Robot3Plant(rb, PlantConfig(adaptive_fallback=False, max_newton_iterations=10))
    plant.reset(preload=True)
    plant.set_torques(np.full(rb.n_joints, 50.0))  # far beyond what the light legs can take in one step
    with pytest.raises(PlantSolverError) as err:
        plant.run(0.2)
    assert 0.0 < err.value.time < 0.2 and "solver failed" in err.value.reason
