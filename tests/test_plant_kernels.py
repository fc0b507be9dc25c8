"""The plant's compiled per-step kernels (plant_exudyn/kernels.py, plant_exudyn/c/contact_kernels.c) against
the numpy reference of the contact model and the sensors: the same law and sample to round-off, state by
state and along whole runs."""

import numpy as np
import pytest

from plant_exudyn import PlantConfig, Robot3Plant, kernels
from plant_exudyn.contact import ContactLaw, ContactModel
from plant_exudyn.kinematics import TreeKinematics
from plant_exudyn.terrain import Plane
from plant_exudyn.tree import N_BASE, build_layout

from _plant_support import robot


@pytest.fixture(scope="module")
def rb():
    return robot()


def _numpy_plant(monkeypatch, rb, cfg):
    """A plant whose contact model runs the numpy reference (the selection is read when a plant is built)."""
    monkeypatch.setenv(kernels.ENV_SELECT, "numpy")
    kernels.available.cache_clear()
    try:
        return Robot3Plant(rb, cfg)
    finally:
        monkeypatch.delenv(kernels.ENV_SELECT)
        kernels.available.cache_clear()


def test_kernels_build_here(monkeypatch):
    """The README's machine has a C compiler: the kernels must build and load and the plant must run them (a
    failed build would only warn at run time and fall back to the slower reference)."""
    monkeypatch.delenv(kernels.ENV_SELECT, raising=False)
    kernels.available.cache_clear()
    try:
        lib, why = kernels.available()
        assert lib is not None and why == "c", why
        assert Robot3Plant(robot(), PlantConfig()).contact.backend == "c"
    finally:
        kernels.available.cache_clear()


def test_the_environment_selects_the_reference(monkeypatch, rb):
    """R3_PLANT_KERNELS=numpy runs the numpy reference and says so; another value is refused by name."""
    plant = _numpy_plant(monkeypatch, rb, PlantConfig())
    assert plant.contact.backend == "numpy" and plant.contact.backend_reason == f"{kernels.ENV_SELECT}=numpy"
    monkeypatch.setenv(kernels.ENV_SELECT, "fortran")
    kernels.available.cache_clear()
    try:
        with pytest.raises(kernels.KernelBuildError, match=kernels.ENV_SELECT):
            kernels.available()
    finally:
        monkeypatch.delenv(kernels.ENV_SELECT)
        kernels.available.cache_clear()


def _models(rb, pts, angle=0.15):
    """The numpy and the compiled contact model of one robot (each with its own kinematics: the model sets
    its kinematics' backend too)."""
    lay = build_layout(rb)
    law = ContactLaw(k=1e5, d=400.0, k_t=5e4, d_t=100.0, mu=0.6)
    plane = Plane(normal=np.array([-np.sin(angle), 0.0, np.cos(angle)]), point=np.zeros(3))
    return [ContactModel(TreeKinematics(lay, rb.rotation), plane, law, lay.foot_radius, pts, np.full(len(pts), 0.01),
                         1e-3, backend=b) for b in ("numpy", "c")]


def test_kinematics_match_the_reference(rb):
    """The compiled frames and point Jacobians against the numpy reference at random states: every link
    frame, joint axis, w x O, and the Jacobians of the feet and of body points."""
    lay = build_layout(rb)
    ref, comp = TreeKinematics(lay, rb.rotation), TreeKinematics(lay, rb.rotation)
    comp.use_kernels(kernels.library())
    rng = np.random.default_rng(8)
    for _ in range(20):
        x = np.zeros(lay.n)
        x[:3], x[3:6] = rng.normal(0.0, 0.2, 3), rng.uniform(-1.0, 1.0, 3)
        x[6:] = rb.nominal_q + rng.uniform(-0.5, 0.5, 24)
        fa, fb = ref.frames(x), comp.frames(x)
        for name in ("body_rot", "body_pos", "rot", "org", "w", "wxo"):
            np.testing.assert_allclose(getattr(fb, name), getattr(fa, name), rtol=0, atol=1e-14, err_msg=name)
        feet_a, _ = ref.feet(fa)
        legs = np.arange(6)
        for a, b in zip(ref.foot_jacobians(fa, legs, feet_a), comp.foot_jacobians(fb, legs, feet_a)):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-14)
        pts = rng.normal(0.0, 0.1, (4, 3))
        bp = ref.body_points(fa, pts)
        np.testing.assert_allclose(comp.body_points(fb, pts), bp, rtol=0, atol=1e-14)
        for a, b in zip(ref.body_jacobians(fa, bp), comp.body_jacobians(fb, bp)):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-14)


def test_law_check_and_outputs_match_the_reference(rb):
    """Random states about a linearisation with feet in contact (some deflected, one slipping) and a body
    point near the ground: the linear law's values, the sensor outputs and the active-set check (its changes,
    the new set, slip directions, switch counts, the pending flag) agree with the numpy reference, including
    states that separate, touch down, slip and stick."""
    lay = build_layout(rb)
    kin = TreeKinematics(lay, rb.rotation)  # the numpy reference
    rng = np.random.default_rng(11)
    x = np.zeros(lay.n)
    x[6:] = rb.nominal_q
    feet, _ = kin.feet(kin.frames(x))
    nrm = np.array([-np.sin(0.15), 0.0, np.cos(0.15)])
    x[:3] -= (np.min(feet @ nrm - lay.foot_radius) + 4e-4) * nrm  # the lowest foot 0.4 mm into the plane
    # body points: one 3 mm above the plane (a candidate site), one far from it
    near = np.array([0.1, 0.0, 0.0])
    near = near - ((x[:3] + near) @ nrm - 0.01 - 3e-3) * nrm
    ref, comp = _models(rb, np.array([near, [-0.1, 0.05, 0.0]]))
    active = np.zeros(ref.n_sites, dtype=bool)
    active[[0, 1, 3, 4]] = True
    delta = np.zeros((ref.n_sites, 3))
    delta[:6] = rng.normal(0.0, 2e-5, (6, 3))
    n_changes = 0
    for trial in range(40):
        for m in (ref, comp):
            m.reset()
            m.set_state(active, delta)
            m.begin_step(0.0, x, np.zeros(lay.n))
            m.slip[4], m.slip_dir[4] = True, np.array([np.cos(0.15), 0.0, np.sin(0.15)])
        assert np.array_equal(ref.lin.sites, comp.lin.sites) and list(ref.lin.sites) == [0, 1, 2, 3, 4, 5, 6]
        xs = x + rng.normal(0.0, 3e-4, lay.n)
        vs = rng.normal(0.0, 0.02, lay.n)
        for a, b in zip(ref.end_values(xs, vs), comp.end_values(xs, vs)):
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)
        for a, b in zip(ref.linearisation(), comp.linearisation()):  # K, D, F of the linear element
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-9 * np.abs(a).max())
        oa, ob = ref.outputs(xs, vs), comp.outputs(xs, vs)
        for key in oa:
            np.testing.assert_allclose(ob[key], oa[key], rtol=1e-11, atol=1e-12, err_msg=key)
        ca, cb = ref.check(xs, vs), comp.check(xs, vs)
        assert ca == cb and ref.pending == comp.pending
        for name in ("active", "slip", "switched"):
            assert np.array_equal(getattr(ref, name), getattr(comp, name)), name
        np.testing.assert_allclose(comp.slip_dir, ref.slip_dir, rtol=0, atol=1e-12)
        n_changes += ca
        # the step start made consistent with the law at a moved state
        for m in (ref, comp):
            m._consistent(xs, vs)
            assert m.pending is False
        for name in ("active", "slip"):
            assert np.array_equal(getattr(ref, name), getattr(comp, name)), name
        np.testing.assert_allclose(comp.slip_dir, ref.slip_dir, rtol=0, atol=1e-12)
        assert ref.changed == comp.changed
    assert n_changes > 20  # the random states did exercise the switching


def test_runs_match_the_reference(monkeypatch, rb):
    """The same 0.3 s run (standing, a shove, a joint servo pulling one leg up so its foot lifts off and
    lands again, a payload and a biased, noisy IMU) on both backends: every sensor agrees to round-off
    growth, the contact flags exactly. The difference starts at 1e-13 of a signal's range and grows as
    round-off does through the stiff contacts (1.5e-6 at 0.3 s, measured); 1e-5 bounds it, while a wrong
    term of the law or of the kinematics shows at 1e-3 or more."""
    cfg = PlantConfig(payload_mass=2.0, imu_bias_rpy=(0.01, -0.02, 0.0), imu_noise_omega=1e-3)
    plants = [_numpy_plant(monkeypatch, rb, cfg), Robot3Plant(rb, cfg)]
    assert [p.contact.backend for p in plants] == ["numpy", "c"]
    lift = np.array(rb.nominal_q, dtype=float)
    lift[rb.legs[0].q_slice.start + 1] += 0.25
    logs = []
    for plant in plants:
        plant.reset(preload=True)
        buf = plant.sensor_buffer()
        rows = []

        def exchange(t, s, plant=plant, rows=rows):
            plant.set_shove([25.0 if 0.05 <= t < 0.15 else 0.0, 8.0, 0.0])
            if t >= 0.1:
                plant.set_joint_servo(np.where(np.arange(24) < 5, 40.0, 0.0), 0.5,
                                      lift if t < 0.2 else rb.nominal_q)
            rows.append(np.concatenate([buf.values,
                                        s.in_contact, s.foot_slip]))

        plant.run(0.3, exchange, sensors=buf)
        logs.append(np.array(rows))
    a, b = logs
    n_float = len(plants[0].sensor_buffer().values)
    span = np.ptp(a[:, :n_float], axis=0) + 1e-3
    err = np.nanmax(np.abs(b[:, :n_float] - a[:, :n_float]) / span)
    assert err < 1e-5, err
    first = np.nanmax(np.abs(b[0, :n_float] - a[0, :n_float]) / span)
    assert first < 1e-12, first  # the reset state: the same state, the same sample
    assert np.array_equal(a[:, n_float:], b[:, n_float:])
    assert not a[:, n_float].all() and a[:, n_float].any()  # the first foot did lift off and land


def test_compiled_sample_matches_the_reference(monkeypatch, rb):
    """The compiled sensor sample (into a preallocated buffer, and as a fresh sample) against the numpy
    reference's fresh sample at the same states: every field, with a payload, IMU bias and noise (the same
    draws), at the reset state and at states moved from it (within the linearisation)."""
    cfg = PlantConfig(payload_mass=1.5, imu_bias_rpy=(0.02, 0.0, -0.01), imu_bias_omega=(0.0, 0.01, 0.0),
                      imu_noise_rpy=1e-3, imu_noise_omega=1e-3)
    ref, comp = _numpy_plant(monkeypatch, rb, cfg), Robot3Plant(rb, cfg)
    assert (ref.contact.backend, comp.contact.backend) == ("numpy", "c")
    rng = np.random.default_rng(3)
    buf = comp.sensor_buffer()
    for plant in (ref, comp):
        plant.reset(preload=True)
    x0, v0 = ref._x0.copy(), ref._v0.copy()
    # the reset's leg angles come from the kinematics too: the same to round-off
    np.testing.assert_allclose(comp._x0, x0, rtol=0, atol=1e-13)
    for trial in range(5):
        x = x0 + (trial > 0) * rng.normal(0.0, 2e-4, len(x0))
        v = v0 + (trial > 0) * rng.normal(0.0, 0.05, len(v0))
        samples = []
        for plant, out in ((ref, None), (comp, buf), (comp, None)):
            plant.imu.reset()
            samples.append(plant._sensors(0.02, x, v, out))
        want = samples[0]
        for got in samples[1:]:
            for name in ("q", "qd", "body_pos", "body_rpy", "body_vel", "body_omega", "imu_rpy", "imu_omega",
                         "foot_pos", "foot_vel", "contact_point", "contact_force", "payload_pos", "payload_vel",
                         "body_contact_force"):
                # forces: the reset states differ by round-off (1e-16 m) times the contact stiffness (1e5 N/m)
                atol = 1e-9 if "force" in name else 1e-13
                np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-12, atol=atol,
                                           err_msg=name)
            assert np.array_equal(got.in_contact, want.in_contact) and np.array_equal(got.foot_slip, want.foot_slip)
        assert want.in_contact.all() and np.all(np.isfinite(want.payload_pos))
    assert samples[2].q is not buf.sensors.q  # a fresh sample owns its arrays


def test_the_sample_binding_refuses_other_arrays(rb):
    """ContactKernels.write_sample takes the sample's own contiguous float64 and bool arrays of the right sizes
    (the C writes through their pointers at every step): anything else is a TypeError before any pointer is set."""
    plant = Robot3Plant(rb)
    plant.reset(preload=True)
    kern = plant.contact._kern
    if kern is None:
        pytest.fail(f"the compiled kernels did not load: {plant.contact.backend_reason}")
    nf = plant.kin.n_legs
    good = (np.zeros(12 * nf), np.zeros(3), np.zeros(nf, dtype=bool), np.zeros(nf, dtype=bool))
    kern.write_sample(*good)
    before = (kern.record.sample_feet, kern.record.in_contact)
    for bad in ((np.zeros(12 * nf - 1),) + good[1:], (good[0], np.zeros(3, dtype=np.float32)) + good[2:],
                good[:2] + (np.zeros(nf, dtype=np.int8), good[3]), (np.zeros(24 * nf)[::2],) + good[1:]):
        with pytest.raises(TypeError, match="write_sample"):
            kern.write_sample(*bad)
    assert (kern.record.sample_feet, kern.record.in_contact) == before


def test_the_step_checks_match_numpy(rb):
    """The compiled step-start checks against the reference tests: math.isfinite of each vector's sum, and any
    joint of x beyond the layout's limits, for states within, at, and beyond the limits, and non-finite."""
    plant = Robot3Plant(rb)
    plant.reset(preload=True)
    n = len(plant._x0)
    checks = plant._step_checks_for(n)
    if checks is None:
        pytest.fail(f"the compiled kernels did not load: {plant.contact.backend_reason}")
    lay, n0 = plant.layout, N_BASE
    rng = np.random.default_rng(5)

    def reference(x, v):
        if not (np.isfinite(x.sum()) and np.isfinite(v.sum())):
            return checks.NOT_FINITE
        q = x[n0:lay.n]
        return checks.BEYOND_LIMITS if ((q > lay.upper).any() or (q < lay.lower).any()) else 0

    cases = []
    for _ in range(50):
        x, v = plant._x0 + rng.normal(0, 0.3, n), rng.normal(0, 1, n)
        cases.append((x, v))
    x = plant._x0.copy()
    x[n0:lay.n] = lay.upper  # at the limits: not beyond
    cases.append((x, np.zeros(n)))
    for j, bound, step in ((3, lay.upper, 1e-12), (17, lay.lower, -1e-12)):
        x = plant._x0.copy()
        x[n0 + j] = bound[j] + step
        cases.append((x, np.zeros(n)))
    for bad in (np.nan, np.inf, -np.inf):
        x, v = plant._x0.copy(), np.zeros(n)
        x[2] = bad
        cases += [(x, v), (plant._x0.copy(), np.where(np.arange(n) == 9, bad, 0.0))]
    seen = set()
    for x, v in cases:
        checks.x[:] = x
        checks.v[:] = v
        assert checks.flags() == reference(x, v)
        seen.add(reference(x, v))
    assert seen == {0, checks.NOT_FINITE, checks.BEYOND_LIMITS}


def test_the_check_of_a_non_finite_state_changes_nothing(rb):
    """A converged step that ends in a NaN or inf state (the run is about to stop at the next step's start
    check): both backends return 0 changes and leave the contact set, the slip state and the pending flag."""
    lay = build_layout(rb)
    x = np.zeros(lay.n)
    x[6:] = rb.nominal_q
    kin = TreeKinematics(lay, rb.rotation)
    feet, _ = kin.feet(kin.frames(x))
    x[2] -= np.min(feet[:, 2] - lay.foot_radius) + 4e-4  # the lowest foot 0.4 mm into the ground
    ref, comp = _models(rb, np.zeros((0, 3)))
    for bad in (np.nan, np.inf):
        for m in (ref, comp):
            m.reset()
            active = np.zeros(m.n_sites, dtype=bool)
            active[:6] = True
            m.set_state(active, np.zeros((m.n_sites, 3)))
            m.begin_step(0.0, x, np.zeros(lay.n))
            m.pending = True
            state = (m.active.copy(), m.slip.copy(), m.slip_dir.copy(), m.switched.copy())
            xs, vs = x.copy(), np.zeros(lay.n)
            (xs if bad is np.nan else vs)[7] = bad
            assert m.check(xs, vs) == 0
            assert m.pending
            for a, b in zip(state, (m.active, m.slip, m.slip_dir, m.switched)):
                assert np.array_equal(a, b)
