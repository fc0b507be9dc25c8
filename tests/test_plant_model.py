"""The Exudyn model against the robot description it is built from."""
import numpy as np
import pytest

from plant_exudyn import PlantConfig, PlantConfigError, PlantSolverError, Robot3Plant
from plant_exudyn.ground import make_ground
from plant_exudyn.tree import body_rotation, build_layout, rotation_z_to

from _plant_support import robot, world_link_poses


@pytest.fixture(scope="module")
def rb():
    return robot()


def test_rotation_z_to_maps_ez_onto_any_axis():
    rng = np.random.default_rng(1)
    for a in list(rng.normal(size=(20, 3))) + [np.array([0, 0, -1.0]), np.array([0, 0, 1.0]), np.array([-1.0, 0, 0])]:
        a = a / np.linalg.norm(a)
        m = rotation_z_to(a)
        assert np.allclose(m @ [0, 0, 1], a, atol=1e-12)
        assert np.allclose(m.T @ m, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(m), 1.0)


def test_layout_mass_and_links_come_from_the_description(rb):
    lay = build_layout(rb, add_armature=False)
    assert lay.n == 6 + rb.n_joints
    assert np.isclose(lay.total_mass, rb.total_mass, rtol=1e-12)
    assert np.allclose(lay.joint_damping, [j.damping for j in rb.joints])
    with_arm = build_layout(rb, add_armature=True)
    assert np.all(with_arm.armature > 0)  # every joint has a cylinder with a piston mass
    j = rb.joints[0]
    r = j.actuator.moment_arm(rb.nominal_q[0])
    assert np.isclose(with_arm.armature[0], j.actuator.n_cylinders * rb.cylinder.piston_mass * r * r)


def test_feet_match_the_description_kinematics_at_random_poses(rb):
    """Foot-sphere centres of the Exudyn tree equal the description's numpy
    forward kinematics (paper eqs. 3-4) for random joint angles and body poses."""
    plant = Robot3Plant(rb, PlantConfig(contact=False))
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(rb.lower, rb.upper)
        pose = np.concatenate([rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.5], rng.uniform(-0.5, 0.5, 3)])
        plant.reset(q0=q, body_pose=pose)
        s = plant.sensors()
        ref = pose[:3] + rb.foot_positions(q) @ body_rotation(pose[3:]).T
        assert np.allclose(s.foot_pos, ref, atol=1e-12)
        assert np.allclose(s.q, q) and np.allclose(s.body_pos, pose[:3]) and np.allclose(s.body_rpy, pose[3:])
        poses = world_link_poses(rb, pose[:3], pose[3:], q)
        assert np.allclose(poses[rb.legs[0].foot_link][1], s.foot_pos[0], atol=1e-12)


def test_default_reset_puts_the_feet_on_the_ground(rb):
    plant = Robot3Plant(rb, PlantConfig())
    s = plant.sensors()
    r = np.array([leg.foot_radius for leg in rb.legs])
    assert np.allclose(s.foot_pos[:, 2] - r, 0.0, atol=1e-6)
    assert np.isclose(s.body_pos[2], rb.nominal_body_height, atol=1e-6)
    assert np.allclose(s.contact_force, 0.0, atol=1e-6)  # touching, not loaded


def test_ground_kinds_closest_points():
    flat = make_ground("flat", 1.0)
    p, d = flat.closest(np.array([[0.1, 0.2, 0.3], [-0.5, 0.4, -0.01]]))
    assert np.allclose(p, [[0.1, 0.2, 0], [-0.5, 0.4, 0]]) and np.allclose(d, [0.3, 0.01])
    inc = make_ground("incline", 1.0, incline_angle=0.2)
    c = np.array([[0.3, 0.0, 0.5]])
    p, d = inc.closest(c)
    n = np.array([-np.sin(0.2), 0, np.cos(0.2)])
    assert np.isclose(d[0], (c[0] - [0, 0, 0]) @ n) and np.isclose(inc.height(0.3, 0.0), 0.3 * np.tan(0.2))
    step = make_ground("step", 1.0, step_x=0.3, step_height=0.05)
    p, d = step.closest(np.array([[0.0, 0.0, 0.1], [0.5, 0.1, 0.08], [0.28, 0.0, 0.02]]))
    assert np.allclose(p[0], [0, 0, 0]) and np.allclose(p[1], [0.5, 0.1, 0.05])
    assert np.allclose(p[2], [0.3, 0.0, 0.02]) and np.isclose(d[2], 0.02)  # nearest: the vertical face
    assert step.height(0.2, 0) == 0.0 and step.height(0.4, 0) == 0.05


def test_config_errors_name_the_field(rb):
    with pytest.raises(PlantConfigError, match="step_size"):
        Robot3Plant(rb, PlantConfig(step_size=0.0))
    with pytest.raises(PlantConfigError, match="ground"):
        Robot3Plant(rb, PlantConfig(ground="moon"))
    plant = Robot3Plant(rb, PlantConfig(contact=False))
    with pytest.raises(PlantConfigError, match="tau"):
        plant.set_torques(np.zeros(23))
    with pytest.raises(PlantConfigError, match="multiple of step_size"):
        plant.run(0.0105)


def test_exchange_exception_stops_the_solver_and_is_chained(rb):
    plant = Robot3Plant(rb, PlantConfig(contact=False))
    calls = []

    class Boom(RuntimeError):
        pass

    def exchange(t, s):
        calls.append(t)
        if len(calls) == 5:
            raise Boom("controller died")

    with pytest.raises(PlantSolverError) as err:
        plant.run(0.05, exchange)
    assert isinstance(err.value.__cause__, Boom) and "controller died" in str(err.value)
    assert np.isclose(err.value.time, calls[-1]) and len(calls) == 5
    with pytest.raises(PlantConfigError, match="reset"):
        plant.run(0.1)
    plant.reset()
    plant.run(0.01, lambda t, s: None)  # the plant is usable again after a failed run
    assert np.isclose(plant.time, 0.01)


def test_exchange_called_once_per_macro_step_before_the_step(rb):
    plant = Robot3Plant(rb, PlantConfig(contact=False, gravity=False))
    times = []
    plant.run(0.02, lambda t, s: times.append((t, s.t)))
    assert len(times) == 20 and np.allclose([t for t, _ in times], np.arange(20) * 1e-3, atol=1e-12)
    times.clear()
    plant.run(0.04, lambda t, s: times.append(t), macro_step=0.005)
    assert np.allclose(times, 0.02 + np.arange(4) * 0.005, atol=1e-12)


def test_linear_payload_suspension_is_the_cables_linearisation(rb):
    """Stiffness of payload_model='linear' equals central differences of the
    four cables' net force on the payload about its hanging equilibrium, and
    its offset balances the payload weight there."""
    cfg = PlantConfig(contact=False, payload_mass=13.6, payload_model="linear")
    plant = Robot3Plant(rb, cfg)
    k, d, off = plant._linear_suspension()
    attach = np.array([[x, y, 0.0] for x, y in cfg.payload_attach])
    p0 = attach.mean(axis=0) - [0.0, 0.0, cfg.payload_drop]
    l0 = plant._cable_length

    def cable_force(p):  # net force of the cables on the payload
        v = attach - p
        ln = np.linalg.norm(v, axis=1)
        return (cfg.cable_stiffness * (ln - l0) / ln) @ v

    assert np.allclose(cable_force(p0), [0.0, 0.0, cfg.payload_mass * rb.gravity])
    eps = 1e-7
    k_fd = np.array([-(cable_force(p0 + eps * e) - cable_force(p0 - eps * e)) / (2 * eps) for e in np.eye(3)]).T
    assert np.allclose(np.diag(k_fd), k, rtol=1e-6) and np.allclose(k_fd - np.diag(np.diag(k_fd)), 0.0, atol=1e-6 * k.max())
    # the Cartesian spring at rest (payload at p0) pushes the payload up by m g
    assert np.isclose(k[2] * (-cfg.payload_drop - off[2]), -cfg.payload_mass * rb.gravity)


def test_chunked_runs_continue_the_state(rb):
    """Twenty run() calls of 10 ms reproduce one 0.2 s run (generalized-alpha
    restarts from the stored state; only its auxiliary accelerations are
    re-initialised)."""
    def make():
        p = Robot3Plant(rb, PlantConfig())
        p.reset(preload=True)
        p.set_joint_servo(100.0, 0.5)
        return p

    def shove(p):
        return lambda t, s: p.set_shove([0.0, 10.0 * np.sin(20.0 * t), 0.0])

    one = make()
    one.run(0.2, shove(one))
    many = make()
    for k in range(1, 21):
        many.run(0.01 * k, shove(many))
    a, b = one.sensors(), many.sensors()
    assert a.t == b.t == 0.2
    assert np.abs(a.body_pos - b.body_pos).max() < 1e-6 and np.abs(a.q - b.q).max() < 1e-5
