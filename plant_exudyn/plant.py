"""The Exudyn plant of Robot III: 24-DOF kinematic tree on a floating base, ground contact of the feet and the
body on a terrain, optional hanging payload and shoves (docs/plant.md).

Stepping (``plant_exudyn.solver``): one ``SolveDynamic`` run per ``run()`` call, implicit generalized-alpha at
a fixed step, the caller's exchange in the pre-step user function.  The contact (``plant_exudyn.contact``) is
linearised at the start of every step into an ``ObjectGenericODE2`` on the tree coordinates, so the
integrator's Jacobian is exact; its contact set (touch-down, lift-off, stick, slip) is checked after every
converged Newton solve by Exudyn's post-Newton discontinuous iteration.  The caller never sees Exudyn objects.

Sign conventions (checked by tests/test_plant_dynamics.py and tests/test_plant_statics.py):

* ``set_torques(tau)``: tau[i] (N m) acts on the child link of joint i about the joint axis of the
  description (positive = towards positive q), and oppositely on its parent.
* The controller's torque law tau_l = -J_l^T C_BN f_l (docs/controller.md, step 8) holds with f_l = the
  force of the ground on foot l in world coordinates (equal, for a massless leg, to the force the leg applies
  on the body), J_l = dW_l/dq_l in the body frame and C_BN = R_NB^T.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, Callable, Optional, Sequence

import numpy as np
import exudyn as exu
from exudyn import itemInterface as ei

from .body import body_contact_points
from .config import PlantConfig, PlantConfigError, PlantSolverError, Sensors
from . import kernels
from .contact import ContactLaw, ContactModel
from .imu import Imu
from .kinematics import TreeKinematics
from .payload import Payload
from .reset import initial_state
from .sensor_buffer import SensorBuffer
from .solver import simulation_settings
from .terrain import make_terrain
from .tree import BODY_LINK, N_BASE, body_omega, build_layout, rates_from_omega

if TYPE_CHECKING:  # the caller hands the description in; the plant never imports the controller package
    from controller.description import RobotDescription

Exchange = Callable[[float, Sensors], None]

_JT = exu.JointType
_BASE_TYPES = [_JT.PrismaticX, _JT.PrismaticY, _JT.PrismaticZ, _JT.RevoluteZ, _JT.RevoluteY, _JT.RevoluteX]


class Robot3Plant:
    """Robot III multibody plant built from a ``RobotDescription`` (``config``: a ``PlantConfig``)."""

    def __init__(self, robot: "RobotDescription", config: Optional[PlantConfig] = None):
        self.robot = robot
        self.config = cfg = (config or PlantConfig()).validate()
        self.layout = lay = build_layout(robot, add_armature=cfg.armature)
        self.n_joints = int(robot.n_joints)
        self.g = float(robot.gravity) if cfg.gravity else 0.0
        self.terrain = make_terrain(cfg)
        self.kin = TreeKinematics(lay, robot.rotation)
        damping = lay.joint_damping if cfg.joint_damping is None else np.full(self.n_joints, float(cfg.joint_damping))
        self._damping = np.concatenate([np.zeros(N_BASE), damping])
        law = ContactLaw(k=cfg.contact_stiffness, d=cfg.contact_damping, k_t=cfg.friction_stiffness,
                         d_t=cfg.friction_damping, mu=cfg.mu)
        pts, radii = body_contact_points(robot) if cfg.body_contact else (np.zeros((0, 3)), np.zeros(0))
        self.contact = ContactModel(self.kin, self.terrain, law, lay.foot_radius, pts, radii, cfg.step_size,
                                    enabled=cfg.contact)
        self.imu = Imu(cfg, robot.rotation)
        self._tau = np.zeros(self.n_joints)
        self._shove_force = np.zeros(3)
        self._shove_point = np.zeros(3)
        self._shove_moment = np.zeros(3)
        self._shove_q = None  # the shove's generalized force at _x0 (None: not computed for this state)
        self._shove_set = self._moment_set = False  # a nonzero force or moment / moment is held
        self._stops = np.zeros(self.n_joints, dtype=np.int8)  # -1 lower engaged, +1 upper, 0 none
        self._servo_kp = np.zeros(self.n_joints)
        self._servo_kd = np.zeros(self.n_joints)
        self._servo_ref = np.zeros(self.n_joints)
        self._servo_changed = True
        self._any_stop = False
        self._tvec = np.zeros(lay.n)  # generalized force buffer (jointForceVector)
        self._f_contact = np.zeros(lay.n)  # the contact law's F (linear element), without the shove
        self._shove_on = False  # the linear element's force vector holds a shove
        # wall-clock split (s) and counts, accumulated over runs; "solver": Exudyn's solver alone (its own CPU
        # time without the Python user functions, from its timers), "run": the solver runs' wall time in all
        self.timing = {"exchange": 0.0, "sensors": 0.0, "contact": 0.0, "apply": 0.0, "run": 0.0, "solver": 0.0,
                       "steps": 0, "contact_iterations": 0}
        self._initial_states: dict = {}  # reset's initial states by arguments (_initial_state)
        self._bound_sensors = None  # (sensor buffer, its kernels.BoundSensors) of the compiled sensor path
        self._own_buffer: Optional[SensorBuffer] = None  # the compiled path's buffer for fresh samples
        self._step_checks: Optional[kernels.StepChecks] = None  # the compiled checks at a step's start
        self._build()
        self.reset()

    # ------------------------------------------------------------------ model
    def _build(self) -> None:
        cfg, lay = self.config, self.layout
        self.SC = exu.SystemContainer()
        self.mbs = mbs = self.SC.AddSystem()
        n = lay.n
        self._node = mbs.AddNode(ei.NodeGenericODE2(
            referenceCoordinates=[0.0] * n, initialCoordinates=[0.0] * n, initialCoordinates_t=[0.0] * n,
            numberOfODE2Coordinates=n))
        tr, off, inert, com = exu.Matrix3DList(), exu.Vector3DList(), exu.Matrix3DList(), exu.Vector3DList()
        for i in range(n):
            tr.Append(lay.transformations[i])
            off.Append(lay.offsets[i])
            inert.Append(lay.inertias[i])
            com.Append(lay.coms[i])
        self._tree = mbs.AddObject(ei.ObjectKinematicTree(
            nodeNumber=self._node, jointTypes=_BASE_TYPES + [_JT.RevoluteZ] * self.n_joints,
            linkParents=lay.parents, jointTransformations=tr, jointOffsets=off, linkInertiasCOM=inert,
            linkCOMs=com, linkMasses=list(lay.masses), gravity=[0.0, 0.0, -self.g],
            jointForceVector=[0.0] * n, jointPositionOffsetVector=[0.0] * n, jointVelocityOffsetVector=[0.0] * n,
            jointPControlVector=[0.0] * n, jointDControlVector=list(self._damping),
            visualization=ei.VObjectKinematicTree(show=False)))
        # contact and shove: a linear element on the tree coordinates, rewritten at every step
        zero = np.zeros((n, n))
        self._linear = mbs.AddObject(ei.ObjectGenericODE2(
            nodeNumbers=[self._node], stiffnessMatrix=zero, dampingMatrix=zero, forceVector=[0.0] * n,
            visualization=ei.VObjectGenericODE2(show=False)))
        self.payload = Payload(mbs, self._tree, BODY_LINK, cfg, self.g) if cfg.payload_mass > 0 else None
        self._pre_step = None
        mbs.SetPreStepUserFunction(self._pre_step_function)
        if cfg.contact:
            mbs.SetPostNewtonUserFunction(self._post_newton_function)
        mbs.Assemble()
        self._sim = simulation_settings(cfg)

    # ------------------------------------------------------------------ state
    def reset(self, q0: Optional[Sequence[float]] = None, body_pose: Optional[Sequence[float]] = None,
              body_twist: Optional[Sequence[float]] = None, qd0: Optional[Sequence[float]] = None,
              preload: bool = False) -> None:
        """Set the state at t = 0 (``plant_exudyn.reset.initial_state``).

        ``q0``: 24 joint angles; ``body_pose``: (x, y, z, roll, pitch, yaw) of the body frame in N;
        ``body_twist``: (v_xyz, omega_xyz) in N (default 0); ``qd0``: 24 joint rates (default 0).  Without a
        ``body_pose`` the robot stands on the terrain: the body parallel to the terrain under the nominal feet
        at the nominal height, the legs' joint angles solved so that every foot touches the terrain (from
        ``q0`` or the description's ``nominal_q``).  ``preload=True`` (default pose only) sinks every foot by
        its share of the weight, (robot + payload) g / (n_feet k) along the terrain normal, and sets the
        friction deflections that hold the weight's tangential part, so the contacts carry the robot at t = 0
        instead of the robot dropping onto them.  The payload starts at rest at its equilibrium under the
        body.  Torques, servo and shove are cleared.
        """
        self.imu.reset()
        q = np.array(self.robot.nominal_q if q0 is None else q0, dtype=float)
        if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
            raise PlantConfigError(f"reset: q0 must be {self.n_joints} finite joint angles (rad), got shape {q.shape}")
        if body_pose is not None:
            pose = np.array(body_pose, dtype=float)
            if pose.shape != (6,) or not np.all(np.isfinite(pose)):
                raise PlantConfigError(f"reset: body_pose must be 6 finite values (x, y, z, roll, pitch, yaw), got "
                                       f"{body_pose!r}")
        if preload and body_pose is not None:
            raise PlantConfigError("reset: preload=True needs the default standing pose; omit body_pose")
        init = self._initial_state(q, None if body_pose is None else pose, preload)
        x = np.concatenate([init.pose[:3], init.pose[5:2:-1], init.q])  # tree order: x y z yaw pitch roll q
        v = np.zeros(self.layout.n)
        if qd0 is not None:
            qd = np.asarray(qd0, dtype=float)
            if qd.shape != (self.n_joints,) or not np.all(np.isfinite(qd)):
                raise PlantConfigError(f"reset: qd0 must be {self.n_joints} finite joint rates (rad/s)")
            v[N_BASE:] = qd
        if body_twist is not None:
            tw = np.asarray(body_twist, dtype=float)
            if tw.shape != (6,) or not np.all(np.isfinite(tw)):
                raise PlantConfigError("reset: body_twist must be 6 finite values (v_xyz m/s, omega_xyz rad/s)")
            v[:3] = tw[:3]
            v[3:6] = rates_from_omega(init.pose[3:6], tw[3:6])[::-1]
        sd = self.mbs.systemData
        coords = np.array(sd.GetODE2Coordinates(exu.ConfigurationType.Initial))
        coords_t = np.zeros_like(coords)
        coords[:self.layout.n], coords_t[:self.layout.n] = x, v
        if self.payload is not None:
            self.payload.place(coords, coords_t, self.layout.n, init.pose, self.robot.rotation(init.pose[3:6]), v[:3])
        for cfg_type in (exu.ConfigurationType.Initial, exu.ConfigurationType.Current,
                         exu.ConfigurationType.StartOfStep):
            sd.SetODE2Coordinates(list(coords), configuration=cfg_type)
            sd.SetODE2Coordinates_t(list(coords_t), configuration=cfg_type)
        self._t = 0.0
        self._k = 0  # solver steps since reset (t = k h, no round-off drift)
        self._failed = False
        self._tau[:] = 0.0
        self._shove_force[:] = 0.0
        self._shove_point[:] = 0.0
        self._shove_moment[:] = 0.0
        self._shove_set = self._moment_set = False
        self._stops[:] = 0
        self._any_stop = False
        self._servo_kp[:] = 0.0
        self._servo_kd[:] = 0.0
        self._servo_changed = True
        self.contact.reset()
        if self.config.contact and init.active is not None:
            self.contact.set_state(init.active, init.delta)
        self._begin_step(0.0, coords, coords_t)  # contact outputs for sensors() at t = 0
        self._apply(coords)

    def _initial_state(self, q: np.ndarray, pose: Optional[np.ndarray], preload: bool):
        """``initial_state`` for these arguments, computed once per plant (the configuration, terrain and
        description are fixed, so the same arguments give the same state: a sweep worker resets a kept plant
        for every run).  A copy is returned, so a caller never changes the kept one."""
        key = (q.tobytes(), None if pose is None else pose.tobytes(), bool(preload))
        init = self._initial_states.get(key)
        if init is None:
            init = self._initial_states[key] = initial_state(self, q, pose, preload)
        return dataclasses.replace(init, pose=init.pose.copy(), q=init.q.copy(),
                                   active=None if init.active is None else init.active.copy(),
                                   delta=None if init.delta is None else init.delta.copy())

    @property
    def time(self) -> float:
        """Current simulation time (s)."""
        return self._t

    # ------------------------------------------------------------------ inputs
    def set_torques(self, tau: Sequence[float]) -> None:
        """Joint torques (N m, 24, description order) held until changed."""
        tau = np.asarray(tau, dtype=float)
        # a NaN/inf makes the sum non-finite; the element check only when the sum is not finite (overflow)
        if tau.shape != (self.n_joints,) or not (math.isfinite(tau.sum()) or np.all(np.isfinite(tau))):
            raise PlantConfigError(f"set_torques: tau must be {self.n_joints} finite values (N m), got {tau!r}")
        self._tau[:] = tau

    def torque_route(self) -> tuple[np.ndarray, None]:
        """(the plant's own torque buffer, None): the 24 joint torques (N m) its next step applies, for a
        caller that writes checked values into it directly instead of calling :meth:`set_torques` (the
        co-simulation's compiled exchange, which checks them finite first). None: no correction term."""
        return self._tau, None

    def set_joint_servo(self, kp, kd, q_ref: Optional[Sequence[float]] = None) -> None:
        """An implicit joint PD, tau = kp (q_ref - q) - kd qdot, added to the torques (kp in N m/rad, kd in
        N m s/rad, scalars or 24-vectors; q_ref default the description's nominal_q).  Integrated
        implicitly, so it is stable at any stiffness (unlike a PD closed over the macro step); meant for
        tests, locked legs and the co-simulation's interface damping.  ``set_joint_servo(0, 0)`` removes it."""
        kp_v = np.broadcast_to(np.asarray(kp, dtype=float), (self.n_joints,)).copy()
        kd_v = np.broadcast_to(np.asarray(kd, dtype=float), (self.n_joints,)).copy()
        ref = np.array(self.robot.nominal_q if q_ref is None else q_ref, dtype=float)
        if (np.any(~(kp_v >= 0)) or np.any(~(kd_v >= 0)) or ref.shape != (self.n_joints,)
                or not np.all(np.isfinite(np.concatenate([kp_v, kd_v, ref])))):
            raise PlantConfigError("set_joint_servo: kp, kd must be finite and >= 0 and q_ref must have 24 finite "
                                   "entries")
        self._servo_kp, self._servo_kd, self._servo_ref = kp_v, kd_v, ref
        self._servo_changed = True

    def set_shove(self, force_xyz_world: Sequence[float], point_body: Optional[Sequence[float]] = None,
                  moment_world: Optional[Sequence[float]] = None) -> None:
        """A force (N, world frame) on the body at ``point_body`` (m, body frame; default the body reference
        point) and a couple ``moment_world`` (N m, world frame; default none), held until changed; zeros end
        them."""
        f = np.asarray(force_xyz_world, dtype=float)
        p = np.zeros(3) if point_body is None else np.asarray(point_body, dtype=float)
        m = np.zeros(3) if moment_world is None else np.asarray(moment_world, dtype=float)
        if (f.shape != (3,) or p.shape != (3,) or m.shape != (3,)
                or not (np.all(np.isfinite(f)) and np.all(np.isfinite(p)) and np.all(np.isfinite(m)))):
            raise PlantConfigError("set_shove: force_xyz_world, point_body and moment_world must be 3 finite values "
                                   "each")
        self._shove_force[:], self._shove_point[:], self._shove_moment[:] = f, p, m
        self._shove_set = bool(f.any() or m.any())
        self._moment_set = bool(m.any())
        self._shove_q = None

    # ------------------------------------------------------------------ per step
    def _begin_step(self, t0: float, x: np.ndarray, v: np.ndarray) -> None:
        """Start of a step (system coordinates x, v): the contact model re-linearises if needed."""
        self._x0, self._v0 = x, v
        self._shove_q = None
        n = self.layout.n
        self.contact.begin_step(t0, x[:n], v[:n])

    def _write_linear(self) -> None:
        """The contact law (if it changed) and the shove's generalized force into the linear element."""
        c, mbs = self.contact, self.mbs
        if c.changed:
            kk, dd, self._f_contact = c.linearisation(copy=False)  # F is kept until the next linearisation
            mbs.SetObjectParameter(self._linear, "stiffnessMatrix", kk)
            mbs.SetObjectParameter(self._linear, "dampingMatrix", dd)
            c.written()
            shove_changed = True
        else:
            shove_changed = self._shove_on
        if self._shove_set:
            if self._shove_q is None:  # once per state (a changed contact set rewrites it at the same state)
                mom = self._shove_moment if self._moment_set else None
                self._shove_q = self.kin.body_point_force(self._x0, self._shove_point, self._shove_force, mom)
            mbs.SetObjectParameter(self._linear, "forceVector", self._f_contact + self._shove_q)
            self._shove_on = True
        elif shove_changed:
            mbs.SetObjectParameter(self._linear, "forceVector", self._f_contact)
            self._shove_on = False

    def _apply(self, x: np.ndarray, beyond: Optional[bool] = None) -> None:
        """Write torques, joint-limit stops, servo, contact and shove into the Exudyn model. ``beyond``: whether a
        joint of ``x`` is beyond its limits, if the caller knows it (the compiled step checks)."""
        cfg, lay, mbs = self.config, self.layout, self.mbs
        n0 = N_BASE
        tvec = self._tvec
        tvec[n0:] = self._tau
        mbs.SetObjectParameter(self._tree, "jointForceVector", tvec)
        q = x[n0:lay.n]
        stops = self._stops
        if beyond is None:
            beyond = bool((q > lay.upper).any() or (q < lay.lower).any())
        # joint-limit stops: recomputed only when a joint is beyond a limit now or a stop was engaged
        if cfg.limit_stiffness > 0 and (self._any_stop or beyond):
            stops = np.where(q > lay.upper, 1, np.where(q < lay.lower, -1, 0)).astype(np.int8)
        if self._servo_changed or stops is not self._stops and np.any(stops != self._stops):
            self._any_stop = bool(stops.any())
            # soft stops and the optional servo act implicitly within the step, as Exudyn's joint P(D)
            # control: f = P (u_off - q) + D (0 - qdot)
            self._stops, self._servo_changed = stops, False
            ks = np.where(stops != 0, cfg.limit_stiffness, 0.0)
            lim = np.where(stops > 0, lay.upper, np.where(stops < 0, lay.lower, 0.0))
            p_tot = ks + self._servo_kp
            kp, off, kd = np.zeros(lay.n), np.zeros(lay.n), self._damping.copy()
            kp[n0:] = p_tot
            with np.errstate(invalid="ignore", divide="ignore"):
                off[n0:] = np.where(p_tot > 0, (ks * lim + self._servo_kp * self._servo_ref) / p_tot, 0.0)
            kd[n0:] += np.where(stops != 0, cfg.limit_damping, 0.0) + self._servo_kd
            mbs.SetObjectParameter(self._tree, "jointPControlVector", kp)
            mbs.SetObjectParameter(self._tree, "jointPositionOffsetVector", off)
            mbs.SetObjectParameter(self._tree, "jointDControlVector", kd)
        self._write_linear()

    # ------------------------------------------------------------------ outputs
    def sensors(self) -> Sensors:
        """Sensors at the current time (see ``Sensors``)."""
        return self._sensors(self._t, self._x0, self._v0)

    def _sensors(self, t: float, x: np.ndarray, v: np.ndarray, out: Optional[SensorBuffer] = None) -> Sensors:
        """The sample at state (x, v): a fresh ``Sensors``, or ``out``'s sample rewritten in place (the same
        values)."""
        c = self.contact
        if c.backend == "c" and c.lin is not None:
            if out is not None:
                return self._sensors_compiled(t, x, v, out)
            # a fresh sample: the same values through the plant's own buffer, copied out
            if self._own_buffer is None:
                self._own_buffer = self.sensor_buffer()
            s = self._sensors_compiled(t, x, v, self._own_buffer)
            return dataclasses.replace(s, **{f.name: getattr(s, f.name).copy() for f in dataclasses.fields(s)
                                             if f.name != "t"})
        lay, nf = self.layout, self.kin.n_legs
        n0 = N_BASE
        rpy = x[5:2:-1].copy()
        if self.payload is not None:
            pay, pay_v = self.payload.state(x, v, lay.n)
        else:
            pay, pay_v = np.full(3, np.nan), np.full(3, np.nan)
        o = self.contact.outputs(x[:lay.n], v[:lay.n])
        omega = body_omega(rpy, v[5:2:-1])
        imu_rpy, imu_omega = self.imu.read(rpy, omega)
        if out is not None:
            s = out.sensors
            s.t = float(t)
            s.q[:], s.qd[:], s.body_pos[:], s.body_rpy[:] = x[n0:lay.n], v[n0:lay.n], x[:3], rpy
            s.body_vel[:], s.body_omega[:], s.imu_rpy[:], s.imu_omega[:] = v[:3], omega, imu_rpy, imu_omega
            s.foot_pos[:], s.foot_vel[:], s.contact_point[:] = o["foot_pos"], o["foot_vel"], o["contact_point"]
            s.contact_force[:], s.payload_pos[:], s.payload_vel[:] = o["forces"][:nf], pay, pay_v
            s.body_contact_force[:] = o["forces"][nf:].sum(axis=0)
            s.in_contact[:], s.foot_slip[:] = o["in_contact"], o["slip"]
            return s
        return Sensors(
            t=float(t), q=x[n0:lay.n].copy(), qd=v[n0:lay.n].copy(), body_pos=x[:3].copy(), body_rpy=rpy,
            body_vel=v[:3].copy(), body_omega=omega, foot_pos=o["foot_pos"],
            foot_vel=o["foot_vel"], contact_point=o["contact_point"], contact_force=o["forces"][:nf],
            in_contact=o["in_contact"], payload_pos=pay, payload_vel=pay_v,
            body_contact_force=o["forces"][nf:].sum(axis=0), foot_slip=o["slip"], imu_rpy=imu_rpy,
            imu_omega=imu_omega)

    def _sensors_compiled(self, t: float, x: np.ndarray, v: np.ndarray, out: SensorBuffer) -> Sensors:
        """``_sensors`` into ``out`` with the compiled kernels (``plant_exudyn.kernels``): the contact outputs
        (laid out as the sample's foot_pos .. contact_force, one copy) and the state part, then the IMU noise."""
        c, nf, n = self.contact, self.kin.n_legs, self.layout.n
        bound = self._bound_sensors
        if bound is None or bound[0] is not out:
            o = out.offsets  # the contact outputs' block is the sample's foot_pos .. contact_force, in that order
            rel = [o[f] - o["foot_pos"] for f in ("foot_vel", "contact_point", "contact_force")]
            if rel != [3 * nf, 6 * nf, 9 * nf]:
                raise PlantConfigError("the sensor buffer's foot_pos, foot_vel, contact_point and contact_force must "
                                       "follow each other (plant_exudyn.sensor_buffer.FLOAT_FIELDS)")
            kb = kernels.BoundSensors(c._lib, n_tree=n, n_joints=self.n_joints, n_system=len(x),
                                      has_payload=self.payload is not None, values=out.values, offsets=out.offsets,
                                      bias_rpy=self.imu.bias_rpy, bias_omega=self.imu.bias_omega)
            a = o["foot_pos"]
            s = out.sensors
            # the contact outputs go straight into the sample (feet, the body's force, the contact flags)
            c._kern.write_sample(out.values[a:a + 12 * nf], s.body_contact_force, s.in_contact, s.foot_slip)
            self._bound_sensors = bound = (out, kb)
        kb = bound[1]
        c.outputs_block(x[:n], v[:n], sample=True)
        kb.x[:] = x
        kb.v[:] = v
        kb.fill(kb.addr)
        s = out.sensors
        s.t = float(t)
        self.imu.add_noise(s.imu_rpy, s.imu_omega)
        return s

    def sensor_buffer(self) -> SensorBuffer:
        """A preallocated sample for ``run(..., sensors=...)`` (``plant_exudyn.sensor_buffer``)."""
        return SensorBuffer(self.n_joints, self.kin.n_legs)

    # ------------------------------------------------------------------ stepping
    def _pre_step_function(self, mbs, t_next: float) -> bool:
        """Exudyn calls this before each (sub)step with the step's END time; the current state belongs to the
        step's start.  The exchange runs at the first (sub)step starting at or after the next macro-step
        time, so step reductions never call it in between."""
        ps = self._pre_step
        if ps is None:
            return True
        if ps["error"] is not None:  # the post-Newton check raised: stop
            return False
        ps["k"] += 1
        sd = mbs.systemData
        t = float(sd.GetTime(exu.ConfigurationType.StartOfStep))  # start time of the coming step
        try:
            x = np.asarray(sd.GetODE2Coordinates())
            v = np.asarray(sd.GetODE2Coordinates_t())
            checks = self._step_checks_for(len(x))
            if checks is not None:  # the finiteness and the joint-limit test in one C call
                checks.x[:] = x
                checks.v[:] = v
                flags = checks.flags()
                finite, beyond = not flags & checks.NOT_FINITE, bool(flags & checks.BEYOND_LIMITS)
            else:
                finite, beyond = math.isfinite(x.sum()) and math.isfinite(v.sum()), None
            if not finite:
                ps["error"] = (t, None, "")
                return False
            tc = time.perf_counter()
            self._begin_step(t, x, v)
            self.timing["contact"] += time.perf_counter() - tc
            if ps["exchange"] is not None and t >= ps["next"] - 1e-6 * self.config.step_size:
                n = ps["n"]
                ps["n"] = n + 1
                ps["next"] = ps["t0"] + (n + 1) * ps["macro"]
                t_macro = ps["t0"] + n * ps["macro"]  # nominal macro time (== t unless the step was cut)
                t0 = time.perf_counter()
                s = self._sensors(t if abs(t - t_macro) > 1e-9 else t_macro, x, v, ps["sensors"])
                t1 = time.perf_counter()
                ps["exchange"](s.t, s)
                t2 = time.perf_counter()
                self.timing["sensors"] += t1 - t0
                self.timing["exchange"] += t2 - t1
            t2 = time.perf_counter()
            self._apply(x, beyond)
            self.timing["apply"] += time.perf_counter() - t2
            return True
        except BaseException as exc:  # stop the solver cleanly, re-raise after it returned
            ps["error"] = (t, exc, "pre-step exchange")
            return False

    def _step_checks_for(self, n_system: int) -> Optional["kernels.StepChecks"]:
        """The compiled step-start checks for a state of ``n_system`` coordinates (built on first use), or None
        with the numpy reference."""
        sc = self._step_checks
        if sc is None or len(sc.x) != n_system:
            c = self.contact
            if c.backend != "c":
                return None
            lay = self.layout
            sc = self._step_checks = kernels.StepChecks(c._lib, n_system=n_system, n0=N_BASE, lower=lay.lower,
                                                        upper=lay.upper)
        return sc

    def _post_newton_function(self, mbs, t: float):
        """Exudyn calls this after every converged Newton solve: the contact set's check (discontinuous
        iteration).  Returns [error, recommended step size (-1: none)]; error > 0 repeats the step."""
        if self._pre_step is None:
            return [0.0, -1.0]
        try:
            tc = time.perf_counter()
            sd = mbs.systemData
            n = self.layout.n
            x = np.asarray(sd.GetODE2Coordinates())[:n]
            v = np.asarray(sd.GetODE2Coordinates_t())[:n]
            changes = self.contact.check(x, v)  # 0 for a state that is not finite
            if changes:
                self.timing["contact_iterations"] += 1
                self._write_linear()
            self.timing["contact"] += time.perf_counter() - tc
            return [float(changes), -1.0]
        except BaseException as exc:  # stops the run at the next step, re-raised after the solver returned
            self._pre_step["error"] = (float(t), exc, "contact check")
            return [0.0, -1.0]

    def run(self, t_end: float, exchange: Optional[Exchange] = None, macro_step: Optional[float] = None,
            sensors: Optional[SensorBuffer] = None) -> None:
        """Advance to ``t_end`` (s) in ONE Exudyn solver run.

        ``exchange(t, sensors)`` is called inside the pre-step user function at the start of every macro step
        (default: every solver step; else ``macro_step`` s, a multiple of ``step_size``), before the step, and
        may call ``set_torques``/``set_shove`` for that step.  With ``sensors`` (:meth:`sensor_buffer`) the
        exchange gets that buffer's sample every time, rewritten in place; without it a fresh sample.  Raises ``PlantSolverError`` (with time and
        reason) if the state becomes non-finite, the solver gives up, or the exchange raises (the exchange's
        exception is its ``__cause__``).
        """
        if self._failed:
            raise PlantConfigError("run: the previous run failed; call reset() before running again")
        h = self.config.step_size
        n_steps = int(round(t_end / h)) - self._k
        if abs((self._k + n_steps) * h - t_end) > 1e-9 * max(1.0, abs(t_end)):
            raise PlantConfigError(f"run: t_end - t = {t_end - self._t} s must be a multiple of step_size = {h} s")
        if n_steps <= 0:
            return
        macro = h
        if macro_step is not None:
            every = int(round(macro_step / h))
            if every < 1 or abs(every * h - macro_step) > 1e-9:
                raise PlantConfigError(f"run: macro_step = {macro_step} s must be a positive multiple of "
                                       f"step_size = {h} s")
            macro = every * h
        s = self._sim
        s.timeIntegration.startTime = self._t
        s.timeIntegration.endTime = (self._k + n_steps) * h
        s.timeIntegration.numberOfSteps = n_steps
        if sensors is not None and (sensors.n_joints, sensors.n_legs) != (self.n_joints, self.kin.n_legs):
            raise PlantConfigError(f"run: the sensor buffer is for {sensors.n_joints} joints and {sensors.n_legs} "
                                   f"legs, this plant has {self.n_joints} and {self.kin.n_legs}; use "
                                   "plant.sensor_buffer()")
        self._pre_step = {"exchange": exchange, "macro": macro, "t0": self._t, "next": self._t, "n": 0, "k": 0,
                          "error": None, "sensors": sensors}
        t0 = time.perf_counter()
        ok, err_text = True, ""
        try:
            ok = exu.SolveDynamic(self.mbs, s, solverType=exu.DynamicSolverType.GeneralizedAlpha,
                                  updateInitialValues=True, storeSolver=True)
        except Exception as exc:  # Exudyn raises when it gives up
            ok, err_text = False, str(exc)
        finally:
            self.timing["run"] += time.perf_counter() - t0
            ps, self._pre_step = self._pre_step, None
            solver = self.mbs.sys.pop("dynamicSolver", None)
            self.mbs.sys.pop("simulationSettings", None)
            if solver is not None:  # Exudyn's own CPU time of the run, without the Python user functions
                self.timing["solver"] += max(0.0, solver.timer.total - solver.timer.python)
        sd = self.mbs.systemData
        t_now = float(sd.GetTime())
        self.timing["steps"] += ps["k"]
        x = np.asarray(sd.GetODE2Coordinates())
        v = np.asarray(sd.GetODE2Coordinates_t())
        if ps["error"] is not None:
            t_err, exc, where = ps["error"]
            self._t, self._failed = t_now, True
            if exc is None:
                raise PlantSolverError(t_err, "the state is not finite (NaN or inf in the tree coordinates or "
                                       "velocities)")
            raise PlantSolverError(t_err, f"{where} raised {type(exc).__name__}: {exc}", exc) from exc
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            self._t, self._failed = t_now, True
            raise PlantSolverError(t_now, "the state is not finite (NaN or inf in the tree coordinates or velocities)")
        if not ok or abs(t_now - s.timeIntegration.endTime) > 0.5 * h:
            self._t, self._failed = t_now, True
            raise PlantSolverError(t_now, "the Exudyn solver gave up (Newton did not converge even at the minimum "
                                   "step)" + (f": {err_text}" if err_text else ""))
        self._k += n_steps
        self._t = self._k * h
        self._begin_step(self._t, x, v)  # sensors() at the new time
