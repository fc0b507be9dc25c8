"""Per-foot contact forces, reconstructed from the penetration.

GeneralContact (the fast contact of DESIGN.md section 5) does not report
per-item forces, so the plant recomputes them from the state with the same
force law GeneralContact applies to a marker-based sphere on a static
triangle (Exudyn 1.13, ``keepContactWhilePenetrating = False``):

    gap      g  = |c - p| - r            (c sphere centre, p closest ground point, r radius)
    normal   n  = (c - p) / |c - p|      (from the ground towards the sphere)
    rate     gd = v_c . n                (static ground)
    normal force  f_n = max(0, -(k g + d gd))       (pressing only)
    slip     v_t = v_p - gd n,  v_p = v_c + omega x (p - c)   (foot material point at p)
    friction f_t = -mu f_n v_t / max(|v_t|, v_reg)  (regularised Coulomb, linear below v_reg)
    force of the ground on the foot  f = f_n n + f_t

with the effective k and d of ``PlantConfig``.  The slip is taken at the
ground point p (distance r + g from the centre), with the foot's world
angular velocity omega: this reproduces the solver's generalized contact
forces to round-off (measured, and checked by the test below).  Only
where GeneralContact's discontinuous iteration keeps a contact in the
"regularised" state while |v_t| > v_reg (or vice versa) within one step
may the friction differ; the normal force is always exact.  The plant gives
sphere and triangles 2k each, in series k, and d/2 each (the plant gives sphere and
triangles 2k each, in series k, and d/2 each, in parallel d).  The test
``tests/test_plant_contact.py`` checks the sum of these forces against the
solver's own generalized contact forces on the base coordinates.
"""
from __future__ import annotations

import numpy as np

from .ground import Ground


def contact_forces(ground: Ground, centres: np.ndarray, velocities: np.ndarray, omegas: np.ndarray,
                   radius: np.ndarray, k: float, d: float, mu: float, v_reg: float):
    """Ground-on-foot forces (K, 3), contact points p on the ground (K, 3),
    in-contact flags (K,) and gaps (K,) (m, negative = penetration) for sphere
    ``centres``, centre ``velocities`` and world angular velocities ``omegas``."""
    p, dist = ground.closest(centres)
    rel = centres - p
    n = rel / np.maximum(dist, 1e-12)[:, None]  # a centre exactly on the ground has no normal: n = 0
    gap = dist - radius
    gd = (velocities * n).sum(axis=1)
    fn = np.maximum(-(k * gap + d * gd), 0.0) * (gap < 0.0)
    lever = p - centres  # omega x lever, written out (np.cross is slow for 6 rows)
    w = omegas
    vp = velocities + np.stack([w[:, 1] * lever[:, 2] - w[:, 2] * lever[:, 1],
                                w[:, 2] * lever[:, 0] - w[:, 0] * lever[:, 2],
                                w[:, 0] * lever[:, 1] - w[:, 1] * lever[:, 0]], axis=1)
    vt = vp - gd[:, None] * n
    speed = np.sqrt((vt * vt).sum(axis=1))
    ft = -(mu * fn / np.maximum(speed, v_reg))[:, None] * vt
    force = fn[:, None] * n + ft
    return force, p, fn > 0.0, gap
