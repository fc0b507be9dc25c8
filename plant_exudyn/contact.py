"""Ground contact: penalty normal force and elastoplastic (stick-anchor) friction, as a piecewise-linear law in
the tree coordinates that Exudyn integrates implicitly with its exact Jacobian (docs/plant.md, "Contact").

Every contact *site* is a sphere fixed on a link: a foot, or a point of the body's collision geometry (radius
r >= 0).  At a linearisation point x_L (a step start) the model evaluates, for each site near the terrain,
the closest terrain point p, the terrain normal n there (from p towards the sphere centre c), the gap
g_L = n.(c - p) - r and the Jacobian J of the site's material point at the contact, p_c = c - r n
(J = J_v + r [n]x J_w, so rolling is not slip).  The contact force on the site is then the linear function of
the tree coordinates x and velocities v

    normal          f_n = k (-g_L - n.J (x - x_L)) - d n.J v                    (pressing: f_n >= 0)
    stick           f_t = -k_t (delta_L + P J (x - x_L)) - d_t P J v,   P = I - n n^T
    slip            f_t = -mu f_n s                                             (s: unit slip direction)
    force on site   f = f_n n + f_t,

and the generalized force sum_s J^T f is linear in (x, v): K, D and F of an Exudyn ``ObjectGenericODE2`` on
the tree coordinates (M xdd + D xd + K x = F, ``linearisation``), so the implicit integrator has the exact
Jacobian of the contact.  delta is the bristle deflection, the tangential offset of the material point from
its anchor on the ground: stick is no slip at all (a load changes only the deflection, by at most
mu f_n / k_t), slip is kinetic Coulomb friction |f_t| = mu f_n against the slip.

The discrete states (in contact or not; stick, or slip with direction s) form an active set that the plant
checks after every converged Newton solve (``check``, Exudyn's post-Newton discontinuous iteration): a site in
contact whose normal force at the step end is negative separates; a free site whose gap at the step end is
negative touches down; a sticking site whose end force leaves the friction cone |f_t| <= mu f_n slips in the
direction of that force; a slipping site whose slip velocity at the step end has reversed sticks.  A changed
set repeats the step (each site switches at most twice per step, then keeps its state).

The model re-linearises (``begin_step``) after a change of the set, while a site slips, when any tree
coordinate has moved more than ``relinearise_dx`` since x_L, and at least every ``relinearise_steps`` steps;
in between the linear law at x_L is the model (its second-order error in the foot positions, about
0.5 L dx^2 for a lever L = 0.3 m, stays below 1e-6 m for the default 2e-3 threshold).  Re-linearising carries the deflections over (the stick law's value at the
new point, or mu f_n / k_t along s for a slipping site: the return mapping) onto the new tangent plane.
"""
from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from . import kernels
from .kinematics import TreeKinematics, skew
from .terrain import Terrain


@dataclass(frozen=True)
class ContactLaw:
    """Contact parameters (SI): normal stiffness k (N/m) and damping d (N s/m), bristle stiffness k_t (N/m)
    and damping d_t (N s/m), friction coefficient mu (1)."""

    k: float
    d: float
    k_t: float
    d_t: float
    mu: float


@dataclass
class Linearisation:
    """Everything the linear law needs, evaluated at x_L."""

    x: np.ndarray  # x_L (n)
    sites: np.ndarray  # candidate sites (k,): all feet, plus body points near the terrain
    jac: np.ndarray  # (k, 3, n) material-point Jacobians at the contact points
    normal: np.ndarray  # (k, 3)
    gap: np.ndarray  # (k,)
    delta: np.ndarray  # (k, 3) deflections at x_L
    centres: np.ndarray  # (S, 3) all site centres at x_L
    foot_jv: np.ndarray  # (L, 3, n) foot-centre Jacobians (sensors)
    # jac and foot_jv stacked (k + L, 3, n): one batched product per state gives the sites' and the foot
    # centres' motion (each block is the same product as on its own)
    stacked: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.stacked is None:
            self.stacked = np.concatenate([self.jac, self.foot_jv])


class ContactModel:
    """The contact of all sites of a robot with one terrain (module docstring).

    Sites 0..L-1 are the feet (on the last link of each leg), L.. the body points (fixed in the body frame).
    The per-step work runs in the compiled kernels of :mod:`plant_exudyn.kernels` when they load, else in the
    numpy reference below (``backend``: "c" or "numpy"; the same law, to round-off). The contact state
    (``active``, ``slip``, ``slip_dir``, ``delta``) lives in arrays allocated once, changed in place.
    """

    relinearise_dx = 2e-3  # m or rad: largest change of any tree coordinate before re-linearising
    relinearise_steps = 50  # re-linearise at least this often (steps)
    # a site switches at most twice per step (e.g. touches down, then separates again within the step); the
    # second state is kept, so a step never oscillates between two sets
    max_switches = 2
    touch_tolerance = 1e-9  # m: a free site touches down once its gap is below -1 nm (round-off of the reset's IK)

    def __init__(self, kin: TreeKinematics, terrain: Terrain, law: ContactLaw, foot_radius: np.ndarray,
                 body_points: np.ndarray, body_radii: np.ndarray, step_size: float, enabled: bool = True,
                 backend: str | None = None):
        self.kin, self.terrain, self.law, self.h = kin, terrain, law, float(step_size)
        self.enabled = bool(enabled)  # False: geometry and sensors only, no site ever touches
        self.n_feet = kin.n_legs
        self.body_local = np.asarray(body_points, dtype=float).reshape(-1, 3)
        self.radius = np.concatenate([np.asarray(foot_radius, dtype=float),
                                      np.asarray(body_radii, dtype=float).reshape(-1)])
        self.n_sites = len(self.radius)
        # body points closer than this to the terrain at x_L are candidates (5 mm plus 2 m/s for one step;
        # re-linearisation bounds the motion in between to about relinearise_dx times the body size)
        self.margin = 5e-3 + 2.0 * self.h
        self._legs = np.arange(self.n_feet)
        self._xv = np.empty((kin.n, 2))  # (x - x_L, v) of the state being evaluated (C order, as column_stack)
        ns = self.n_sites
        self.active = np.zeros(ns, dtype=bool)
        self.slip = np.zeros(ns, dtype=bool)
        self.slip_dir = np.zeros((ns, 3))
        self.delta = np.zeros((ns, 3))  # deflections to use at the next linearisation
        self.switched = np.zeros(ns, dtype=np.int8)  # switches of each site within the current step
        # the step's start state, restored when the solver repeats a step
        self._saved = (np.zeros(ns, dtype=bool), np.zeros(ns, dtype=bool), np.zeros((ns, 3)), np.zeros((ns, 3)))
        # backend None: the compiled kernels when they load; "numpy": the reference; "c": the kernels or an error
        if backend not in (None, "c", "numpy"):
            raise ValueError(f"ContactModel: backend = {backend!r} must be None, 'c' or 'numpy'")
        if backend == "numpy":
            self._lib, why = None, "backend='numpy'"
        elif backend == "c":
            self._lib, why = kernels.library(), "c"
        else:
            self._lib, why = kernels.available()
        self.backend = "c" if self._lib is not None else "numpy"
        self.backend_reason = why
        self._xin, self._vin = np.zeros(kin.n), np.zeros(kin.n)  # the kernels' state inputs
        # the kernels' outputs: foot_pos, foot_vel, contact_point (feet, 3 each), forces (every site, 3)
        self._out = np.zeros(9 * self.n_feet + 3 * ns)
        kin.use_kernels(self._lib)  # the frames and Jacobians of every re-linearisation
        self._kern = None if self._lib is None else kernels.ContactKernels(
            self._lib, n=kin.n, nf=self.n_feet, n_sites=ns, max_switches=self.max_switches, law=law,
            touch_tol=self.touch_tolerance, relin_dx=self.relinearise_dx, radius=self.radius,
            state=(self.active, self.slip, self.slip_dir, self.switched), x=self._xin, v=self._vin, out=self._out)
        self.reset()

    def reset(self) -> None:
        """No site in contact, no deflection, no linearisation."""
        for a in (self.active, self.slip, self.slip_dir, self.delta, self.switched):
            a[...] = 0
        self.lin: Linearisation | None = None
        self.changed = True  # the law (set or linearisation) changed since it was last written to the solver
        self.pending = False  # the last check wanted a change the solver did not solve for (see begin_step)
        self._cache = None  # (linearisation, state bytes, end_values, foot motion) of the last evaluation
        self._since = 0
        self._snapshot = None  # (linearisation, steps since, changed) of the step start; the arrays in _saved
        self._t0 = None

    def set_state(self, active: np.ndarray, delta: np.ndarray) -> None:
        """Preset the contact set and deflections (reset with preload): ``active`` sites stick with
        deflections ``delta`` (S, 3)."""
        self.active[:] = active
        self.slip[:] = False
        self.delta[:] = delta
        self.lin = None
        self.changed = True
        self._t0 = None

    # ------------------------------------------------------------------ the linear law
    def end_values(self, x: np.ndarray, v: np.ndarray):
        """Gap, normal force, stick-law tangential force, tangential velocity and deflection of the
        candidate sites at state (x, v) from the linear law (cached for the last state)."""
        return self._evaluate(x, v)[0]

    def _evaluate(self, x: np.ndarray, v: np.ndarray):
        """(end_values, foot-centre motion (L, 3, 2)) at state (x, v), cached for the last state (a state is
        the same if its bytes are)."""
        lin, law = self.lin, self.law
        kern = self._bound_kernels()
        if kern is not None:  # compiled: cheaper than the cache's key
            self._xin[:] = x
            self._vin[:] = v
            kern.evaluate(kern.addr)
            return kern.results, kern.feet
        c = self._cache
        key = x.tobytes() + v.tobytes()
        if c is not None and c[0] is lin and c[1] == key:
            return c[2], c[3]
        xv = self._xv
        np.subtract(x, lin.x, out=xv[:, 0])
        xv[:, 1] = v
        motion = lin.stacked @ xv  # (k + L, 3, 2): displacement and velocity of the sites, then the feet
        k = len(lin.sites)
        both, feet = motion[:k], motion[k:]
        n = lin.normal
        dnv = np.einsum("kij,ki->kj", both, n)  # normal parts (k, 2)
        dn, vn = dnv[:, 0], dnv[:, 1]
        gap = lin.gap + dn
        fn = -law.k * gap - law.d * vn
        tang = both - n[:, :, None] * dnv[:, None, :]
        vt = tang[:, :, 1]
        delta = lin.delta + tang[:, :, 0]
        ft = -law.k_t * delta - law.d_t * vt
        out = (gap, fn, ft, vt, delta)
        self._cache = (lin, key, out, feet)
        return out, feet

    def linearisation(self, copy: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K, D (n x n) and F (n) of the contact law for the current set (zeros if no site is in contact).
        ``copy=False``: with the compiled kernels, their buffers (valid until the next call)."""
        lin, law = self.lin, self.law
        nq = self.kin.n
        on = self.active[lin.sites] if lin is not None else np.zeros(0, dtype=bool)
        if not on.any():
            return np.zeros((nq, nq)), np.zeros((nq, nq)), np.zeros(nq)
        kern = self._bound_kernels()
        if kern is not None:
            out = kern.linear()
            return tuple(a.copy() for a in out) if copy else out
        j = lin.jac[on]
        n = lin.normal[on]
        sl = self.slip[lin.sites[on]]
        dirn = n - law.mu * self.slip_dir[lin.sites[on]] * sl[:, None]  # force per unit f_n: n or n - mu s
        dn = dirn[:, :, None] * n[:, None, :]
        st = (~sl)[:, None, None] * (np.eye(3) - n[:, :, None] * n[:, None, :])  # P on sticking sites
        kc = law.k * dn + law.k_t * st
        dc = law.d * dn + law.d_t * st
        f0 = -law.k * lin.gap[on][:, None] * dirn - law.k_t * lin.delta[on] * (~sl)[:, None]
        kj = kc @ j  # (k, 3, n)
        jt = j.reshape(-1, nq).T  # (n, 3k)
        return jt @ kj.reshape(-1, nq), jt @ (dc @ j).reshape(-1, nq), jt @ (f0 + kj @ lin.x).reshape(-1)

    # ------------------------------------------------------------------ step protocol
    def begin_step(self, t0: float, x0: np.ndarray, v0: np.ndarray) -> bool:
        """Start of a step at time ``t0``: re-linearise at x0 if needed (module docstring).  A repeated step
        (the solver reduced it) restores the state its first attempt started from.  Returns True if the law
        changed and must be written to the solver."""
        state = (self.active, self.slip, self.slip_dir, self.delta)
        if self._t0 is not None and abs(t0 - self._t0) < 1e-12 and self._snapshot is not None:
            for a, saved in zip(state, self._saved):
                a[...] = saved
            self.lin, self._since, _ = self._snapshot
            self.changed = True
        else:
            self._since += 1
            for a, saved in zip(state, self._saved):
                saved[...] = a
            self._snapshot = (self.lin, self._since, self.changed)
        self._t0 = t0
        self.switched[:] = 0
        lin = self.lin
        relin = lin is None or self.changed or self._since >= self.relinearise_steps
        if not relin:
            kern = self._bound_kernels()
            if kern is not None:
                self._xin[:] = x0
                relin = bool(kern.moved(kern.addr))
            else:
                relin = np.abs(x0 - lin.x).max() > self.relinearise_dx or (self.slip & self.active).any()
        if relin:
            self._linearise(x0)
        # after an unsolved change, or a new linearisation (whose exact geometry may differ from the old
        # law's prediction by the second-order error), the set must agree with the law at the step start
        if (self.pending or relin) and self.lin is not None and self.enabled:
            self._consistent(x0, v0)
        return relin or self.changed

    def _bound_kernels(self) -> "kernels.ContactKernels | None":
        """The compiled kernels bound to the current linearisation (bound anew after a new or restored one),
        or None with the numpy reference."""
        kern = self._kern
        if kern is not None and kern.bound is not self.lin:
            kern.bind(self.lin)
        return kern

    def _consistent(self, x0: np.ndarray, v0: np.ndarray) -> None:
        """Make the set consistent with the law at the step start: no pulling normal force, no free site
        inside the terrain (and pressing), no sticking force outside the cone."""
        law = self.law
        gap, fn, ft, _, _ = self.end_values(x0, v0)
        kern = self._kern
        if kern is not None:  # end_values bound the linearisation
            if kern.consistent(kern.addr):
                self.changed = True
            self.pending = False
            return
        i = self.lin.sites
        act = self.active[i]
        off = act & (fn < 0.0)
        on = ~act & (gap < -self.touch_tolerance) & (fn > 0.0)
        mag = np.sqrt((ft * ft).sum(axis=1))
        slide = act & ~off & ~self.slip[i] & (mag > law.mu * fn)
        if off.any() or on.any() or slide.any():
            self.active[i[off]] = False
            self.active[i[on]] = True
            self.slip[i[off | on]] = False
            self.slip[i[slide]] = True
            self.slip_dir[i[slide]] = -ft[slide] / mag[slide][:, None]
            self.changed = True
        self.pending = False

    def _linearise(self, x0: np.ndarray) -> None:
        law, kin, nf = self.law, self.kin, self.n_feet
        old = self.lin
        if old is not None:  # carry the deflections to x0 (return mapping for slipping sites)
            _, fn, _, vt, delta = self.end_values(x0, np.zeros_like(x0))
            i = old.sites
            act = self.active[i]
            sl = act & self.slip[i]
            self.delta[i] = delta * (act & ~sl)[:, None]
            if sl.any():
                self.delta[i[sl]] = (law.mu * np.maximum(fn[sl], 0.0) / law.k_t)[:, None] * self.slip_dir[i[sl]]
        fr = kin.frames(x0)
        feet, _ = kin.feet(fr)
        foot_jv, foot_jw = kin.foot_jacobians(fr, self._legs, feet)
        p, n, d = self.terrain.closest(feet)
        sites = self._legs
        jac = foot_jv + self.radius[:nf, None, None] * (skew(n) @ foot_jw)
        gap = d - self.radius[:nf]
        centres = feet
        if len(self.body_local):
            bp = kin.body_points(fr, self.body_local)
            centres = np.vstack([feet, bp])
            near = (self.terrain.distance_bound(bp) - self.radius[nf:] < self.margin) | self.active[nf:]
            if near.any():
                b = np.flatnonzero(near)
                pb, nb, db = self.terrain.closest(bp[b])
                bj, _ = kin.body_jacobians(fr, bp[b] - self.radius[nf + b][:, None] * nb)
                sites = np.concatenate([sites, nf + b])
                jac = np.concatenate([jac, bj])
                n = np.vstack([n, nb])
                gap = np.concatenate([gap, db - self.radius[nf + b]])
        dl = self.delta[sites]
        dl = dl - (dl * n).sum(axis=1)[:, None] * n  # onto the tangent plane at x0
        act = self.active[sites]
        # return mapping at x0: deflections within the cone of the spring part of the normal force
        lim = law.mu * np.maximum(-law.k * gap, 0.0) / law.k_t
        mag = np.sqrt((dl * dl).sum(axis=1))
        over = act & (mag > lim)
        if over.any():
            dl[over] *= (lim[over] / mag[over])[:, None]
        dl[~act] = 0.0
        sl = act & self.slip[sites]
        if sl.any():  # slip directions stay tangential
            s = self.slip_dir[sites[sl]]
            s = s - (s * n[sl]).sum(axis=1)[:, None] * n[sl]
            self.slip_dir[sites[sl]] = s / np.maximum(np.sqrt((s * s).sum(axis=1)), 1e-300)[:, None]
        self.delta[sites] = dl
        self.lin = Linearisation(x=np.array(x0, dtype=float), sites=sites, jac=jac, normal=n, gap=gap, delta=dl,
                                 centres=centres, foot_jv=foot_jv)
        self.changed = True
        self._since = 0

    def written(self) -> None:
        """The current law has been written to the solver."""
        self.changed = False

    def check(self, x1: np.ndarray, v1: np.ndarray) -> int:
        """Active-set check at the end of a converged step; returns the number of sites whose state changed
        (the law changed: the step must be repeated with the new ``linearisation``). A state that is not finite
        changes nothing (0; the step's start check stops the run)."""
        lin, law = self.lin, self.law
        if lin is None:
            return 0
        kern = self._kern
        if kern is not None:
            self._evaluate(x1, v1)  # binds lin
            changes = int(kern.check(kern.addr))
            if changes < 0:  # not finite (the kernel's test, as below)
                return 0
            self.pending = bool(kern.record.pending)
            if changes:
                self.changed = True
            return changes
        if not (math.isfinite(x1.sum()) and math.isfinite(v1.sum())):  # as the kernel judges it
            return 0
        gap, fn, ft, vt, _ = self.end_values(x1, v1)
        i = lin.sites
        act = self.active[i]
        sl = self.slip[i]
        mag = np.sqrt((ft * ft).sum(axis=1))
        if act.all() and not sl.any() and (mag <= law.mu * fn).all():  # all sticking and pressing: nothing to do
            self.pending = False
            return 0
        free = self.switched[i] < self.max_switches
        separate = free & act & (fn < 0.0)
        touch = free & ~act & (gap < -self.touch_tolerance) & (fn > 0.0)
        to_slip = free & act & ~sl & ~separate & (mag > law.mu * fn * (1.0 + 1e-9) + 1e-12)
        to_stick = free & act & sl & ~separate & ((vt * self.slip_dir[i]).sum(axis=1) < 0.0)
        change = separate | touch | to_slip | to_stick
        blocked = ~free & ((act & (fn < 0.0)) | (~act & (gap < -self.touch_tolerance) & (fn > 0.0)))
        self.pending = bool(change.any() or blocked.any())
        if not change.any():
            return 0
        idx = i[change]
        self.active[i[separate]] = False
        self.active[i[touch]] = True
        self.slip[i[separate | touch | to_stick]] = False
        if to_slip.any():
            self.slip[i[to_slip]] = True
            self.slip_dir[i[to_slip]] = -ft[to_slip] / mag[to_slip][:, None]
        self.switched[idx] += 1
        self.changed = True
        return int(change.sum())

    # ------------------------------------------------------------------ outputs
    def outputs(self, x: np.ndarray, v: np.ndarray) -> dict:
        """Sensor values at state (x, v) from the linear law: foot centres and their velocities, the closest
        terrain points below the feet (c - (g + r) n), forces on every site (zero for sites not in contact),
        in-contact and slip flags."""
        lin, law, nf = self.lin, self.law, self.n_feet
        if self._kern is not None:
            o = self.outputs_block(x, v)
            return {"foot_pos": o[:3 * nf].reshape(nf, 3).copy(), "foot_vel": o[3 * nf:6 * nf].reshape(nf, 3).copy(),
                    "contact_point": o[6 * nf:9 * nf].reshape(nf, 3).copy(),
                    "forces": o[9 * nf:].reshape(self.n_sites, 3).copy(), "in_contact": self.active[:nf].copy(),
                    "slip": (self.active & self.slip)[:nf]}
        (gap, fn, ft, _, _), fv = self._evaluate(x, v)  # fv: (L, 3, 2) foot-centre displacement and velocity
        feet = lin.centres[:nf] + fv[:, :, 0]
        i = lin.sites
        act = self.active[i]
        f = fn[:, None] * lin.normal + ft
        sl = self.slip[i] & act
        if sl.any():
            f[sl] = fn[sl, None] * (lin.normal[sl] - law.mu * self.slip_dir[i[sl]])
        forces = np.zeros((self.n_sites, 3))
        forces[i] = f * act[:, None]
        # the feet are the first nf candidate sites
        point = feet - (gap[:nf] + self.radius[:nf])[:, None] * lin.normal[:nf]
        return {"foot_pos": feet, "foot_vel": fv[:, :, 1], "contact_point": point, "forces": forces,
                "in_contact": self.active[:nf].copy(), "slip": (self.active & self.slip)[:nf]}

    def outputs_block(self, x: np.ndarray, v: np.ndarray, sample: bool = False) -> np.ndarray:
        """The compiled kernels' :meth:`outputs` at state (x, v) as one array, rewritten by the next call:
        foot_pos, foot_vel, contact_point (L x 3 each), then the forces on every site (S x 3), in the order of
        the sensor sample (``plant_exudyn.sensor_buffer``). With ``sample`` the kernels also write the
        contact part of the sensor sample bound with ``ContactKernels.write_sample``. Only with
        ``backend == "c"``."""
        kern = self._kern
        self._evaluate(x, v)  # binds the linearisation
        (kern.outputs_sample if sample else kern.outputs)(kern.addr)
        return self._out
