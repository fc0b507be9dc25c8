"""The compiled C (libr3pc.so) equals the CasADi step on a walking sequence: the inputs the kinematic world
(tests/_gait_support.py) fed the CasADi step while the gait started, walked a tripod with a turn, met a
raised foothold and stopped, replayed through the C library (outputs and memory to 1e-12, relative)."""
from __future__ import annotations

import numpy as np

from controller import interface as itf

from _codegen_support import LAY_OUT, N_OUT, casadi_trajectory, codegen_build, codegen_lib, codegen_step_fn  # noqa: F401
from _gait_support import KinematicWorld

TOL = 1e-12


def test_c_equals_casadi_while_walking(codegen_lib, codegen_step_fn):
    z_bump = None

    def ground(l, xy):
        return w.z_nom + (0.015 if l == 3 and xy[0] > z_bump else 0.0)

    w = KinematicWorld(codegen_step_fn, ground=ground)
    z_bump = w.feet_w[3, 0] + 0.01
    w.run(2)
    w.set(walk=1.0, gait=0.0, vel_cmd=[0.07, 0.0, 0.15])
    w.run(150)
    w.set(walk=0.0)
    w.run(60)
    u = np.array(w.inputs)
    n_memory = itf.total_size(itf.MEMORY)
    lib = codegen_lib
    mem = lib.new_memory()
    assert lib.init(mem, w.p) == 0
    m0 = lib.memory_vector(mem, n_memory)
    y_ref, m_ref = casadi_trajectory(codegen_step_fn, w.p, u, m0)
    states = set()
    for k in range(u.shape[0]):
        rc, y = lib.step_flat(mem, u[k])
        m = lib.memory_vector(mem, n_memory)
        scale = np.maximum(1.0, np.abs(y_ref[k]))
        assert np.all(np.abs(y - y_ref[k]) <= TOL * scale), f"step {k}: outputs differ"
        assert np.all(np.abs(m - m_ref[k]) <= TOL * np.maximum(1.0, np.abs(m_ref[k]))), f"step {k}: memory differs"
        states |= set(y[LAY_OUT["leg_state"]].astype(int))
    assert states == {0, 1, 2, 3} and N_OUT == y_ref.shape[1]
