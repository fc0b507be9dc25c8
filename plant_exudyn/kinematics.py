"""Forward kinematics and point Jacobians of the plant's kinematic tree (numpy, vectorised over the legs).

The same chain as Exudyn's ``ObjectKinematicTree`` built by :mod:`plant_exudyn.tree` (tests/test_plant_model.py
checks it against the solver's own marker outputs): the six virtual base joints give the body frame
R_NB = Rz(yaw) Ry(pitch) Rx(roll) at (x, y, z) (the description's rotation formula), and joint d of a leg
(a revolute joint about its tree z axis) gives the homogeneous transform of its link

    G_d = G_(d-1) H_d,    H_d = [[T_d Rz(q_d), o_d], [0, 1]],    G_(-1) = [[R_NB, p_B], [0, 1]],

with T_d, o_d the layout's constant joint transformation and offset.  Every leg is a serial chain from the
body, so the legs are padded to the longest chain with identity joints and evaluated together, one matrix
product per depth.

A *site* is a point fixed on a link: a foot-sphere centre on the last link of a leg, or a point of the body's
collision geometry.  Its translational Jacobian J_v = ds/dx (3 x n) and the link's angular-velocity
Jacobian J_w (omega = J_w xdot) follow from the world axes w_i and origins O_i of the joints moving it:

    revolute i:   J_v[:, i] = w_i x (s - O_i),   J_w[:, i] = w_i;        prismatic i (x, y, z):  J_v[:, i] = e_i.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .tree import N_BASE, TreeLayout, base_axes

Rotation = Callable[[np.ndarray], np.ndarray]


def skew(a: np.ndarray) -> np.ndarray:
    """[a]x for rows a (k, 3): (k, 3, 3) with [a]x b = a x b."""
    s = np.zeros((len(a), 3, 3))
    s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    s[:, 1, 0], s[:, 2, 0], s[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    return s


@dataclass
class Frames:
    """The tree's frames at one state: body rotation and position; per leg and depth the link rotation
    (L, D, 3, 3) and origin (L, D, 3) (padded entries repeat the last link); per tree coordinate the world
    joint axis w_i (n, 3, zero for the prismatic base joints) and w_i x O_i (n, 3), O_i the joint's origin."""

    body_rot: np.ndarray
    body_pos: np.ndarray
    rot: np.ndarray
    org: np.ndarray
    w: np.ndarray
    wxo: np.ndarray


class TreeKinematics:
    """Kinematics of the tree of ``layout``.

    ``rotation(rpy)`` is the robot description's R = Rz(yaw) Ry(pitch) Rx(roll) for (roll, pitch, yaw); the
    plant passes it in so that one formula serves every package.
    """

    def __init__(self, layout: TreeLayout, rotation: Rotation):
        n = layout.n
        self.n = n
        self.rotation = rotation
        parents = list(layout.parents)
        if parents[:N_BASE] != list(range(-1, N_BASE - 1)):
            raise ValueError("the tree must start with the six virtual base joints in a chain")
        chains: list[list[int]] = []
        for i in range(N_BASE, n):
            if parents[i] == N_BASE - 1:
                chains.append([i])
            elif chains and parents[i] == chains[-1][-1]:
                chains[-1].append(i)
            else:
                raise ValueError(f"tree link {i} does not continue a serial leg chain from the body")
        if [c[-1] for c in chains] != list(layout.foot_links):
            raise ValueError("every leg chain must end at its foot link")
        n_legs, depth = len(chains), max(len(c) for c in chains)
        self.n_legs, self.depth = n_legs, depth
        index = np.full((n_legs, depth), n, dtype=int)  # tree index per (leg, depth); n = padding
        for leg, c in enumerate(chains):
            index[leg, :len(c)] = c
        self.index = index
        self.valid = index < n
        self._scatter = index[self.valid]  # tree indices of the valid (leg, depth) entries, row-major
        trans = np.array(layout.transformations, dtype=float)
        offs = np.array(layout.offsets, dtype=float)
        self._t = np.broadcast_to(np.eye(3), (n_legs, depth, 3, 3)).copy()
        self._h = np.zeros((n_legs, depth, 4, 4))
        self._h[..., 3, 3] = 1.0
        for leg, c in enumerate(chains):
            for d, i in enumerate(c):
                self._t[leg, d] = trans[i]
                self._h[leg, d, :3, 3] = offs[i]
        self._h[..., :3, 2] = self._t[..., :, 2]
        self.foot_offset = np.array(layout.foot_offsets, dtype=float)  # in the foot (last) link frame
        self.foot_depth = self.valid.sum(axis=1) - 1
        self._legs = np.arange(n_legs)
        support = np.zeros((n, n), dtype=bool)  # support[l, i]: joint i moves link l
        for i in range(n):
            j = i
            while j >= 0:
                support[i, j] = True
                j = parents[j]
        self.support = support
        self.foot_support = support[list(layout.foot_links)].astype(float)  # (L, n)
        self.body_support = support[N_BASE - 1].astype(float)  # (n,)
        self._kern = None  # the compiled kinematics (use_kernels), else the numpy below

    def use_kernels(self, lib) -> None:
        """Evaluate :meth:`frames` and :meth:`jacobians` with the compiled kernels of ``lib``
        (``plant_exudyn.kernels.library()``; ``None``: the numpy reference)."""
        from .kernels import TreeKernels

        self._kern = None if lib is None else TreeKernels(lib, n=self.n, index=self.index, t=self._t,
                                                          offsets=self._h[..., :3, 3])

    def frames(self, x: np.ndarray) -> Frames:
        """All frames at tree coordinates ``x`` (n)."""
        n = self.n
        kern = self._kern
        if kern is not None:
            kern.frames(x)
            return Frames(body_rot=kern.body_rot.copy(), body_pos=np.array(x[:3], dtype=float), rot=kern.rot.copy(),
                          org=kern.org.copy(), w=kern.w.copy(), wxo=kern.wxo.copy())
        rpy = np.array([x[5], x[4], x[3]])
        rb = self.rotation(rpy)
        q = np.append(x, 0.0)[self.index]  # (L, D), padding 0
        c, s = np.cos(q)[..., None], np.sin(q)[..., None]
        h = self._h.copy()
        t0, t1 = self._t[..., :, 0], self._t[..., :, 1]
        h[..., :3, 0] = t0 * c + t1 * s  # T Rz(q) e_x
        h[..., :3, 1] = t1 * c - t0 * s  # T Rz(q) e_y
        g = np.empty((self.n_legs, self.depth, 4, 4))
        prev = np.zeros((self.n_legs, 4, 4))
        prev[:, :3, :3] = rb
        prev[:, :3, 3] = x[:3]
        prev[:, 3, 3] = 1.0
        for d in range(self.depth):
            g[:, d] = prev = prev @ h[:, d]
        rot = g[..., :3, :3]
        w = np.zeros((n, 3))
        o = np.empty((n, 3))
        w[3:N_BASE] = base_axes(rpy).T[::-1]  # yaw: e_z, pitch: Rz e_y, roll: Rz Ry e_x
        o[:N_BASE] = x[:3]
        w[self._scatter] = rot[..., :, 2][self.valid]  # a leg joint turns about the z axis of its link
        # joint origin = origin of the link's parent frame plus the offset = translation of G_d (offset first)
        o[self._scatter] = g[..., :3, 3][self.valid]
        wxo = np.empty((n, 3))  # w x O, written out (np.cross costs more than the product)
        wxo[:, 0] = w[:, 1] * o[:, 2] - w[:, 2] * o[:, 1]
        wxo[:, 1] = w[:, 2] * o[:, 0] - w[:, 0] * o[:, 2]
        wxo[:, 2] = w[:, 0] * o[:, 1] - w[:, 1] * o[:, 0]
        return Frames(body_rot=rb, body_pos=np.array(x[:3], dtype=float), rot=rot, org=g[..., :3, 3], w=w, wxo=wxo)

    def feet(self, fr: Frames) -> tuple[np.ndarray, np.ndarray]:
        """Foot-sphere centres (L, 3) and foot-link rotations (L, 3, 3)."""
        r = fr.rot[self._legs, self.foot_depth]
        return fr.org[self._legs, self.foot_depth] + (r @ self.foot_offset[:, :, None])[:, :, 0], r

    def jacobians(self, fr: Frames, pos: np.ndarray, support: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J_v and J_w (k, 3, n) of points at world positions ``pos`` (k, 3) fixed on links whose supporting
        joints are ``support`` (k, n, 1 where joint i moves the link): J_v = w x (s - O) = -[s]x W - w x O
        for the revolute joints, e_i for the prismatic ones."""
        if self._kern is not None:
            return self._kern.jacobians(fr.w, fr.wxo, pos, support)
        wt = fr.w.T  # (3, n)
        m = support[:, None, :]
        jv = (-(skew(pos) @ wt) - fr.wxo.T) * m
        jv[:, :, :3] = np.eye(3)
        return jv, wt * m

    def foot_jacobians(self, fr: Frames, legs: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J_v and J_w (k, 3, n) of points ``pos`` (k, 3) fixed on the foot links of ``legs`` (indices)."""
        return self.jacobians(fr, pos, self.foot_support[legs])

    def body_points(self, fr: Frames, local: np.ndarray) -> np.ndarray:
        """World positions (k, 3) of points ``local`` (k, 3) fixed in the body frame."""
        return fr.body_pos + local @ fr.body_rot.T

    def body_jacobians(self, fr: Frames, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J_v and J_w (k, 3, n) of body-fixed points at world positions ``pos`` (k, 3)."""
        return self.jacobians(fr, pos, np.broadcast_to(self.body_support, (len(pos), self.n)))

    def body_point_jacobian(self, x: np.ndarray, local: np.ndarray) -> np.ndarray:
        """J_v (3, n) of the body-fixed point ``local`` (body frame) at tree coordinates ``x`` (base only):
        e_x, e_y, e_z on the prismatic joints, w x r on yaw, pitch and roll (w their axes, r = R_NB local)."""
        rpy = np.array([x[5], x[4], x[3]])
        r = self.rotation(rpy) @ local
        j = np.zeros((3, self.n))
        j[:, :3] = np.eye(3)
        j[:, 3:N_BASE] = np.cross(base_axes(rpy).T[::-1], r).T
        return j

    def body_point_force(self, x: np.ndarray, local: np.ndarray, f: np.ndarray,
                         moment: np.ndarray | None = None) -> np.ndarray:
        """The generalized force J_v^T f (n) of the world force ``f`` (3) at the body-fixed point ``local`` (body
        frame) at tree coordinates ``x`` (base only), without forming J_v: f on x, y, z and on yaw, pitch, roll
        the moment m = r x f about the body reference point (r = R_NB local) along their axes, E^T m (E the
        ``base_axes``); equal to ``body_point_jacobian(x, local).T @ f`` up to round-off.  ``moment`` (3, N m,
        world frame, optional) is a pure couple on the body added to m (J_omega^T moment)."""
        rpy = np.array([x[5], x[4], x[3]])
        rx, ry, rz = (self.rotation(rpy) @ local).tolist()
        fx, fy, fz = (float(v) for v in f)
        m = np.array([ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx])  # r x f, written out
        if moment is not None:
            m = m + moment
        out = np.zeros(self.n)
        out[:3] = fx, fy, fz
        out[3:N_BASE] = (m @ base_axes(rpy))[::-1]  # (roll, pitch, yaw) -> tree order yaw, pitch, roll
        return out
