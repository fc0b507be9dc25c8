"""Physical outcome of a run, evaluated for every run on its MCAP log and written to ``summary.json``.

What happened to the robot, independent of the scenario's pass criteria (docs/plant.md, "Outcome metrics"):

* ``min_body_height`` (m): the smallest height of the body reference point above the terrain below it.
* ``min_body_clearance`` (m): the smallest height of the body's collision geometry (the corners and edge
  points of its ``<collision>`` box) above the terrain below each point.
* ``fell`` (bool): the body touched the ground, ``min_body_clearance`` < ``FELL_CLEARANCE``.
* ``max_tilt`` (deg): the largest angle between the body's z axis and the terrain normal below the body.
* ``tipped`` (bool): ``max_tilt`` > ``TIPPED_TILT``.
* ``max_slip`` (m, one per foot, description leg order): the largest horizontal slip of each foot's contact
  point over the run while loaded, rolling excluded (``cosim.metrics.contact_slip``).
* ``time_all_feet_lost`` (s or None): the first time no foot is in contact (None if it never happens).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from controller.description import RobotDescription
from cosim.mcap_read import Run
from cosim.metrics import contact_slip, rpy_matrices
from cosim.topics import TOPIC_PLANT

FELL_CLEARANCE = 1e-3  # m: the body's collision geometry closer than this to the terrain has touched it
TIPPED_TILT = 45.0  # deg: a body tilted further than this from the terrain normal has tipped over


def body_points(robot: RobotDescription) -> np.ndarray:
    """Points (k, 3) of the body's collision geometry in the body frame: box corners and edge points."""
    from plant_exudyn.body import body_contact_points

    return body_contact_points(robot)[0]


def evaluate_outcome(robot: RobotDescription, run: Run, terrain: Any) -> dict[str, Any]:
    """The outcome metrics of ``run`` (module docstring); ``terrain`` is the run's plant terrain
    (``plant_exudyn.terrain.make_terrain`` of its ``PlantConfig``)."""
    p = run.signal(TOPIC_PLANT)
    t = p["t"]
    if len(t) == 0:
        return {"min_body_height": None, "min_body_clearance": None, "fell": None, "max_tilt": None,
                "tipped": None, "max_slip": None, "time_all_feet_lost": None}
    pos, rpy = p["body_pos"], p["body_rpy"]
    every = max(1, len(t) // 2000)  # geometry on at most ~2000 samples (every sample near the minimum below)
    idx = np.arange(0, len(t), every)
    height = pos[idx, 2] - terrain.height(pos[idx, :2])
    k = idx[int(np.argmin(height))]
    rots = rpy_matrices(rpy[idx])
    pts = body_points(robot)
    world = pos[idx, None, :] + np.einsum("nij,kj->nki", rots, pts)
    clear = world[:, :, 2] - terrain.height(world.reshape(-1, 3)[:, :2]).reshape(world.shape[:2])
    clearance = clear.min(axis=1)
    normal = terrain.surface_normal(pos[idx, :2])
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", rots[:, :, 2], normal), -1.0, 1.0)))
    # refine the minima on every sample around the coarse ones
    lo, hi = max(0, k - every), min(len(t), k + every + 1)
    fine_h = pos[lo:hi, 2] - terrain.height(pos[lo:hi, :2])
    contact = p["in_contact"] > 0.5
    none = np.flatnonzero(~contact.any(axis=1))
    slip = contact_slip(robot, p, float(t[0]), float(t[-1]) + 1e-9, every=max(1, every))
    min_clear = float(clearance.min())
    max_tilt = float(tilt.max())
    return {
        "min_body_height": float(min(height.min(), fine_h.min())),
        "min_body_clearance": min_clear,
        "fell": bool(min_clear < FELL_CLEARANCE),
        "max_tilt": max_tilt,
        "tipped": bool(max_tilt > TIPPED_TILT),
        "max_slip": [float(v) for v in slip],
        "time_all_feet_lost": float(t[none[0]]) if len(none) else None,
    }
