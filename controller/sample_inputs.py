"""Controller inputs for tests, benchmarks and target checks: random inputs around the standing pose of every
kind the controller must handle, including its degraded modes.

Kinds (``InputGenerator.KINDS``): feasible, bound-active (large commands, joints anywhere in range), NaN and
inf inputs, no stance leg, three stance legs (tripods), collinear stance feet (one side), an infeasible
centre-of-pressure request, load ramps, a sub-sample ``dt`` and walking (the gait stage owns the legs: random
gait, velocity command, step frequency and swing height). :func:`sequences` strings them into
stepped sequences with default and random parameters (the single-precision tests' scheme).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import interface as itf
from controller.description import load_robot

N_IN = itf.total_size(itf.INPUTS)
LAY_IN = itf.layout(itf.INPUTS)
LAY_PAR = itf.layout(itf.PARAMS)


@dataclass
class Case:
    """A sequence of inputs stepped on one instance with one parameter vector."""

    label: str
    p: np.ndarray
    u: np.ndarray  # (n_steps, N_IN)
    held: str | None = None  # the input kind held over the whole sequence, if one is


class InputGenerator:
    """Random controller inputs around the standing pose, with bound-active and degraded cases."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.robot = load_robot()
        self.p0 = itf.defaults(itf.PARAMS)
        self.u0 = itf.standing_input(self.robot)
        self.u0[LAY_IN["dt"]] = self.p0[LAY_PAR["sample_period"]][0]  # every call computes a sample
        self.lo = self.robot.lower
        self.hi = self.robot.upper

    def nominal(self) -> np.ndarray:
        return self.u0.copy()

    def random(self, kind: str = "feasible") -> np.ndarray:
        """One input of the given kind: feasible, bounds, nan, inf, zero_stance, three_stance, collinear,
        infeasible_cop, ramp, short_dt, walk."""
        r = self.rng
        u = self.u0.copy()
        q = self.robot.nominal_q + r.normal(0, 0.05, itf.N_JOINTS)
        u[LAY_IN["q"]] = np.clip(q, self.lo, self.hi)
        u[LAY_IN["qd"]] = r.normal(0, 0.3, itf.N_JOINTS)
        u[LAY_IN["pose_cmd"]] = np.r_[r.normal(0, 0.01, 3), r.normal(0, 0.03, 3)]
        u[LAY_IN["swing_target"]] += r.normal(0, 0.01, 3 * itf.N_LEGS)
        w = np.ones(itf.N_LEGS)
        if kind == "bounds":  # large commands: bounds on n, friction and duty active
            u[LAY_IN["pose_cmd"]] = np.r_[r.uniform(-0.08, 0.08, 3), r.uniform(-0.4, 0.4, 3)]
            u[LAY_IN["qd"]] = r.normal(0, 3.0, itf.N_JOINTS)
            u[LAY_IN["q"]] = r.uniform(self.lo, self.hi)
        elif kind == "nan":
            u[r.integers(0, N_IN)] = np.nan
        elif kind == "inf":
            u[r.integers(0, N_IN)] = r.choice([np.inf, -np.inf])
        elif kind == "zero_stance":
            w[:] = 0.0
        elif kind == "three_stance":
            w[:] = 0.0
            w[r.choice([[0, 2, 4], [1, 3, 5]])] = 1.0  # tripods (LF LR RM) / (LM RF RR)
        elif kind == "collinear":
            w[:] = 0.0
            w[[0, 1, 2] if r.random() < 0.5 else [3, 4, 5]] = 1.0  # one side only
        elif kind == "infeasible_cop":
            u[LAY_IN["pose_cmd"]] = np.r_[r.choice([-1, 1]) * r.uniform(0.3, 1.0), r.choice([-1, 1]) * r.uniform(0.3, 1.0),
                                          0.0, r.uniform(-1, 1, 3)]
        elif kind == "ramp":
            w = r.uniform(0, 1, itf.N_LEGS)
        elif kind == "short_dt":
            u[LAY_IN["dt"]] = r.uniform(0, 0.004)
        elif kind == "walk":  # held over a sequence, the gait runs through its states
            u[LAY_IN["walk"]] = 1.0
            u[LAY_IN["gait"]] = float(r.integers(0, itf.N_GAITS))
            u[LAY_IN["vel_cmd"]] = np.r_[r.uniform(-0.3, 0.3, 2), r.uniform(-0.5, 0.5)]
            u[LAY_IN["step_freq"]] = r.uniform(0.3, 2.0)
            u[LAY_IN["swing_height"]] = r.uniform(0.0, 0.06)
        elif kind != "feasible":
            raise ValueError(f"unknown input kind {kind!r}; kinds are {self.KINDS}")
        u[LAY_IN["stance_weight"]] = w
        return u

    #: (walk second: the held sequences of a short run, such as the target check's, include walking)
    KINDS = ("feasible", "walk", "bounds", "nan", "inf", "zero_stance", "three_stance", "collinear",
             "infeasible_cop", "ramp", "short_dt")

    def random_params(self) -> np.ndarray:
        """Parameters drawn inside the interface ranges (log-uniform around the default)."""
        p = self.p0.copy()
        for s in itf.PARAMS:
            sl = LAY_PAR[s.name]
            lo = s.min if s.min is not None else -1e3
            hi = s.max if s.max is not None else 1e3
            v = p[sl] * np.exp(self.rng.normal(0, 0.3, s.size))
            p[sl] = np.clip(v, lo, hi)
        return p

    def mixed(self, n: int) -> np.ndarray:
        """n inputs cycling through every kind."""
        return np.array([self.random(self.KINDS[k % len(self.KINDS)]) for k in range(n)])


def sequences(n_total: int, seed: int, n_steps: int = 44) -> list[Case]:
    """Stepped sequences of about ``n_total`` inputs: every fifth with the default parameters, the others with
    random ones; the even sequences cycle through every kind step by step, the odd ones hold one kind (in turn)
    for the whole sequence with dt = 10 ms where a kind's dt is a full sample, so that lift-off and touch-down
    ramps complete and the degraded modes persist."""
    gen = InputGenerator(seed=seed)
    out: list[Case] = []
    s = 0
    while sum(c.u.shape[0] for c in out) < n_total:
        p = gen.p0 if s % 5 == 0 else gen.random_params()
        n = min(n_steps, n_total - sum(c.u.shape[0] for c in out))
        if s % 2 == 0:
            u, label = gen.mixed(n), f"seq{s}:mixed"
        else:
            kind = gen.KINDS[(s // 2) % len(gen.KINDS)]
            u = np.array([gen.random(kind) for _ in range(n)])
            dt = u[:, LAY_IN["dt"]]
            u[:, LAY_IN["dt"]] = np.where(np.isfinite(dt) & (dt >= gen.p0[LAY_PAR["sample_period"]][0]), 0.01, dt)
            label = f"seq{s}:{kind}"
        out.append(Case(label, p.copy(), u, None if s % 2 == 0 else kind))
        s += 1
    return out
