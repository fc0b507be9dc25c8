"""Ground geometry: static triangles for Exudyn's GeneralContact and the same
triangles in numpy for contact-force reconstruction and initial placement.

Kinds (``PlantConfig.ground``):

* ``"flat"``: the plane z = 0.
* ``"incline"``: a plane through the origin rising along x with slope angle
  ``incline_angle`` (rad): z = tan(angle) x.
* ``"step"``: z = 0 for x < ``step_x``, z = ``step_height`` for x >= ``step_x``,
  joined by a vertical face at x = ``step_x``.

All triangles have outward (upward or, for the step face, -x) normals
n = (p1 - p0) x (p2 - p0), as GeneralContact requires.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


class GroundError(ValueError):
    """The ground specification is invalid."""


@dataclass(frozen=True)
class Ground:
    """A static triangle mesh (points, triangles) in world coordinates."""

    points: np.ndarray  # (P, 3) m
    triangles: np.ndarray  # (T, 3) int
    plane: Optional[tuple] = None  # (unit normal, point) when the ground is one plane

    @property
    def corners(self) -> np.ndarray:
        """Triangle vertices, (T, 3, 3)."""
        return self.points[self.triangles]

    def closest(self, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For sphere centres (K, 3): the closest point on the mesh (K, 3) and
        its distance (K,); the nearest triangle wins (ties: the first)."""
        k = len(centres)
        if self.plane is not None:  # one plane: closed form
            n, p0 = self.plane
            d = (centres - p0) @ n
            return centres - d[:, None] * n, np.abs(d)
        tri = self.corners  # (T, 3, 3)
        t = len(tri)
        pts = np.tile(centres, (t, 1))  # (T*K, 3), triangle-major
        a, b, c = (np.repeat(tri[:, i, :], k, axis=0) for i in range(3))
        p = _closest_on_triangles(pts, a, b, c).reshape(t, k, 3)
        d = np.linalg.norm(p - centres[None], axis=2)  # (T, K)
        best = np.argmin(d, axis=0)
        idx = np.arange(k)
        return p[best, idx], d[best, idx]

    def height(self, x: float, y: float) -> float:
        """Highest ground point on the vertical line through (x, y) (m)."""
        zs = []
        for tri in self.corners:
            n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
            if abs(n[2]) < 1e-12:
                continue  # vertical face
            z = tri[0, 2] - (n[0] * (x - tri[0, 0]) + n[1] * (y - tri[0, 1])) / n[2]
            if _inside_xy(np.array([x, y]), tri):
                zs.append(z)
        if not zs:
            raise GroundError(f"point ({x}, {y}) lies outside the ground mesh; enlarge ground_size")
        return float(max(zs))


def _inside_xy(p: np.ndarray, tri: np.ndarray) -> bool:
    a, b, c = tri[:, :2]

    def cross2(u, v):
        return u[0] * v[1] - u[1] * v[0]

    d1 = cross2(b - a, p - a)
    d2 = cross2(c - b, p - b)
    d3 = cross2(a - c, p - c)
    neg = (d1 < -1e-12) or (d2 < -1e-12) or (d3 < -1e-12)
    pos = (d1 > 1e-12) or (d2 > 1e-12) or (d3 > 1e-12)
    return not (neg and pos)


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points on triangles (a, b, c) (each (M, 3)) to points ``p`` (M, 3)
    (Ericson, Real-Time Collision Detection, sec. 5.1.5), vectorised over M."""
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = dot(ap, ab), dot(ap, ac)
    d3, d4 = dot(bp, ab), dot(bp, ac)
    d5, d6 = dot(cp, ab), dot(cp, ac)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        out = a + (vb * denom)[:, None] * ab + (vc * denom)[:, None] * ac  # interior (default)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        w_ac = d2 / (d2 - d6)
        w_ab = d1 / (d1 - d3)
    cases = [  # later entries override earlier ones: apply in reverse priority order
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), lambda: b + w_bc[:, None] * (c - b)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), lambda: a + w_ac[:, None] * ac),
        ((d6 >= 0) & (d5 <= d6), lambda: c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), lambda: a + w_ab[:, None] * ab),
        ((d3 >= 0) & (d4 <= d3), lambda: b),
        ((d1 <= 0) & (d2 <= 0), lambda: a),
    ]
    for mask, val in cases:
        if np.any(mask):
            out[mask] = val()[mask]
    return out


def make_ground(kind: str, size: float, incline_angle: float = 0.0, step_x: float = 0.3,
                step_height: float = 0.03) -> Ground:
    """Build the ground mesh of ``kind`` ("flat", "incline", "step") covering
    [-size, size]^2 in x and y (m)."""
    s = float(size)
    if not s > 0:
        raise GroundError(f"ground_size must be > 0 m, got {size}")
    if kind == "flat":
        pts = np.array([[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]])
        tris = np.array([[0, 1, 2], [0, 2, 3]])
    elif kind == "incline":
        if not abs(incline_angle) < np.pi / 3:
            raise GroundError(f"incline_angle must be within +-60 deg, got {incline_angle} rad")
        t = np.tan(incline_angle)
        pts = np.array([[-s, -s, -s * t], [s, -s, s * t], [s, s, s * t], [-s, s, -s * t]])
        tris = np.array([[0, 1, 2], [0, 2, 3]])
    elif kind == "step":
        if not -s < step_x < s:
            raise GroundError(f"step_x must lie inside the ground (+-{s} m), got {step_x}")
        if not step_height > 0:
            raise GroundError(f"step_height must be > 0 m, got {step_height}")
        h, x = float(step_height), float(step_x)
        pts = np.array([
            [-s, -s, 0.0], [x, -s, 0.0], [x, s, 0.0], [-s, s, 0.0],  # low part
            [x, -s, h], [s, -s, h], [s, s, h], [x, s, h],  # high part
        ])
        tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7],
                         [1, 4, 7], [1, 7, 2]])  # vertical face, normal -x
    else:
        raise GroundError(f"ground must be 'flat', 'incline' or 'step', got {kind!r}")
    plane = None
    if kind in ("flat", "incline"):
        n = np.cross(pts[1] - pts[0], pts[2] - pts[0])
        plane = (n / np.linalg.norm(n), pts[0].copy())
    g = Ground(points=pts, triangles=tris, plane=plane)
    for tri in g.corners:  # sanity: normals point up or, for the step face, towards -x
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        if not (n[2] > 1e-12 or n[0] < -1e-12):
            raise GroundError("internal: ground triangle normal points into the ground")
    return g
