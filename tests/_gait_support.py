"""A kinematic world for the gait tests: the body follows the controller's commanded travel exactly, stance
feet roll without slipping about anchors that stay where they are on the ground, swing feet follow the controller's foot targets (ideal tracking) but
cannot enter the ground; joint angles by damped least-squares inverse kinematics of each foot, joint rates
by finite differences. The controller senses only these q, qd (never the world's ground)."""
from __future__ import annotations

from typing import Callable

import numpy as np

from controller import interface as itf

from _controller_support import robot

LAY_IN = itf.layout(itf.INPUTS)
LAY_OUT = itf.layout(itf.OUTPUTS)
LAY_PAR = itf.layout(itf.PARAMS)


def leg_ik(rob, leg, q: np.ndarray, target: np.ndarray, iters: int = 30) -> np.ndarray:
    """q with leg ``leg``'s foot centre at ``target`` (B), damped least squares from ``q``, within limits."""
    q = q.copy()
    sl = leg.q_slice
    k = rob.legs.index(leg)
    for _ in range(iters):
        e = target - rob.foot_positions(q)[k]
        if np.linalg.norm(e) < 1e-10:
            break
        jac = rob.leg_jacobian(leg.name, q)
        q[sl] = np.clip(q[sl] + jac.T @ np.linalg.solve(jac @ jac.T + 1e-9 * np.eye(3), e), rob.lower[sl], rob.upper[sl])
    return q


def roll_shift(rob, leg, q: np.ndarray) -> np.ndarray:
    """r (phi_y, -phi_x): how far a foot that rolls without slipping has carried its centre (x, y) from its
    rolling anchor, phi the foot's rotation relative to the standing pose (level body; the controller's
    foot rotation: joint axes times angle changes, each component limited to legs.ROLL_ANGLE_MAX)."""
    from controller.legs import ROLL_ANGLE_MAX

    poses = rob.link_poses(q)
    phi = sum((poses[j.child][0] @ j.axis) * (q[j.index] - rob.nominal_q[j.index]) for j in leg.joints)
    phi = np.clip(phi, -ROLL_ANGLE_MAX, ROLL_ANGLE_MAX)
    return leg.foot_radius * np.array([phi[1], -phi[0]])


def rz2(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


class KinematicWorld:
    """Body pose (x, y, yaw; height and attitude nominal) and feet in the world; ``ground(leg, xy_world)`` is
    the height of the ground under a foot in the body's z (foot-centre height at contact, B z)."""

    def __init__(self, function, ground: Callable[[int, np.ndarray], float] | None = None,
                 params: dict | None = None):
        self.rob = robot()
        self.f = function
        self.p = itf.defaults(itf.PARAMS)
        for k, v in (params or {}).items():
            self.p[LAY_PAR[k]] = v
        self.ts = float(self.p[LAY_PAR["sample_period"]][0])
        self.m = itf.defaults(itf.MEMORY)
        self.q = self.rob.nominal_q.copy()
        self.q_prev = self.q.copy()
        self.body = np.zeros(3)  # x, y, yaw in the world
        w0 = self.rob.foot_positions(self.q)
        self.z_nom = float(w0[0, 2])
        self.ground = ground or (lambda l, xy: self.z_nom)
        self.feet_w = np.array([np.r_[self._to_world(w0[l, :2]), w0[l, 2]] for l in range(6)])
        self.u = itf.standing_input(self.rob)
        self.u[LAY_IN["dt"]] = self.ts
        self.y = None
        self.log: list[dict] = []
        self.inputs: list[np.ndarray] = []  # every call's input vector, as the controller got it

    def _to_world(self, xy_b):
        return self.body[:2] + rz2(self.body[2]) @ xy_b

    def _to_body(self, xy_w):
        return rz2(self.body[2]).T @ (xy_w - self.body[:2])

    def set(self, **inputs):
        for k, v in inputs.items():
            self.u[LAY_IN[k]] = v

    def step(self) -> dict:
        """One controller sample, then the world moves: body to the commanded travel, feet per leg state."""
        self.u[LAY_IN["q"]] = self.q
        self.u[LAY_IN["qd"]] = (self.q - self.q_prev) / self.ts
        self.inputs.append(self.u.copy())
        y, m = self.f(self.u, self.p, self.m)
        self.y, self.m = np.array(y).ravel(), np.array(m).ravel()
        out = {k: self.y[s] for k, s in LAY_OUT.items()}
        self.log.append(out)
        self.body = out["travel_cmd"].copy()
        states = out["leg_state"]
        targets = out["foot_target"].reshape(6, 3)
        q_new = self.q.copy()
        walking = out["walk_state"][0] > 0.5
        for l, leg in enumerate(self.rob.legs):
            if walking and (states[l] == 2 or (states[l] == 3 and self._airborne(l))):
                # a lifted foot follows its target, but not into the ground
                tgt = targets[l].copy()
                g = self.ground(l, self._to_world(tgt[:2]))
                tgt[2] = max(tgt[2], g)
                on_ground = tgt[2] <= g + 1e-12
                q_new = leg_ik(self.rob, leg, q_new, tgt)
                if on_ground:
                    anchor_b = tgt[:2] - roll_shift(self.rob, leg, q_new)
                    self.feet_w[l] = np.r_[self._to_world(anchor_b), tgt[2]]
                else:
                    self.feet_w[l, 2] = np.inf  # airborne
            else:
                if not np.isfinite(self.feet_w[l, 2]):  # loaded in the air: it drops onto the ground here
                    fb = self.rob.foot_positions(q_new)[l]
                    anchor_b = fb[:2] - roll_shift(self.rob, leg, q_new)
                    self.feet_w[l] = np.r_[self._to_world(anchor_b), self.ground(l, self._to_world(fb[:2]))]
                fw = self.feet_w[l]
                for _ in range(6):  # the centre rolls with the foot's rotation at the new q
                    q_new = leg_ik(self.rob, leg, q_new, np.r_[self._to_body(fw[:2]) + roll_shift(self.rob, leg, q_new), fw[2]])
        self.q_prev, self.q = self.q, q_new
        return out

    def _airborne(self, l: int) -> bool:
        return not np.isfinite(self.feet_w[l, 2])

    def run(self, n: int) -> list[dict]:
        return [self.step() for _ in range(n)]
