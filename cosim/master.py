"""The fmpy co-simulation master: plant sensors -> PostureController -> PneumaticActuators -> plant.

Fixed macro step ``h`` (default 1 ms, equal to the plant's solver step). The whole run is ONE Exudyn solver
call (``Robot3Plant.run``) with the master's exchange inside the plant's pre-step callback (the fast pattern,
docs/cosimulation.md). Per step, in Gauss-Seidel order: the plant's sensors at t are checked for NaN and
written with the scenario's commands into the controller's input buffer (one raw Set), the controller does
its step [t, t+h] (it keeps its own sample period and holds its outputs between samples), its duty output
goes with q, qd to the actuators, their step gives the joint torques for the plant's step [t, t+h].

Connections are the table in :mod:`cosim.connections`, compiled once by :mod:`cosim.exchange` into copy
operations between preallocated buffers when the master is built (a missing or mistyped variable is a
:class:`ConnectionTableError` before any step); the exchange loops over them. Logging is
:class:`cosim.step_log.StepLogger`, timing the :class:`Timing` split below.
Failures stop the run cleanly: an FMI call returning Discard/Error/Fatal (:class:`FmuCallError`), a NaN in any
exchanged signal (:class:`SignalError`) or a plant solver failure (:class:`PlantFailure`); the error names the
component, the call and the simulated time, is written to /log, and the MCAP file is finished.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from math import isfinite
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from controller.description import RobotDescription
from cosim.cexchange import compiled_exchange
from cosim.connections import CONNECTIONS, PLANT_INPUTS, TOPIC_OF, WRENCH, Connection, Logged, logged_signals
from cosim.exchange import PLANT, SCENARIO, ExchangePlan, compile_plan, non_finite
from cosim.fmu import ConnectionTableError, CosimError, Fmu, Port, SignalError  # noqa: F401 (SignalError re-exported)
from cosim.master_defaults import MASTER_DEFAULTS
from cosim.mcap_log import RunLogger
from cosim.scenario import Schedule
from cosim.step_log import BATCH_STEPS, StepLogger
from cosim.param_overrides import resolve_overrides
from fmus.variables import group_by_signal


class PlantFailure(CosimError):
    """The plant's solver failed (or raised) during the run."""


@dataclass
class Timing:
    """Wall-clock split of a run (s)."""

    total: float = 0.0
    plant: float = 0.0
    controller: float = 0.0
    actuators: float = 0.0
    master: float = 0.0
    logging: float = 0.0
    paced: float = 0.0  # held back to real time (live view)
    steps: int = 0

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass
class RunOutcome:
    """What a run produced: completed steps, the error (None on success), timing."""

    steps: int
    sim_time: float
    error: CosimError | None
    timing: Timing
    fmu_info: dict[str, dict[str, str]] = field(default_factory=dict)
    exchange: str = ""  # which exchange ran the FMUs: "c" (cosim.cexchange) or why the Python one did
    log_rows: str = ""  # who copied the run log's rows: "c" (inside the compiled exchange) or "python"
    torques: str = ""  # how the torques reached the plant: "c" (the compiled exchange's torque route) or "set_torques"


class CoSimulation:
    """One configured co-simulation: two FMU instances, the plant, a schedule and a run log."""

    def __init__(self, robot: RobotDescription, plant: Any, controller_fmu: str | Path | Fmu,
                 actuators_fmu: str | Path | Fmu,
                 schedule: Schedule, *, parameters: Mapping[str, Mapping[str, Any]] | None = None,
                 logger: RunLogger | None = None, tf_rate: float = MASTER_DEFAULTS["tf_rate"],
                 scene_rate: float = MASTER_DEFAULTS["scene_rate"],
                 connections: tuple[Connection, ...] = CONNECTIONS,
                 fault: Mapping[str, float] | None = None, pace: Callable[[float], None] | None = None,
                 log_batch: int = BATCH_STEPS):
        self.robot, self.plant, self.schedule, self.log = robot, plant, schedule, logger
        self.pace, self.log_batch = pace, log_batch
        self.exchange_backend = ""  # set when the exchange is made: "c", or why the Python loop runs
        self.log_rows = ""  # set when the exchange is made: "c" or "python" (RunOutcome.log_rows)
        self._routed = [False]  # set when the exchange is made (RunOutcome.torques)
        self.h = schedule.h
        self.fault = dict(fault or {})
        # an Fmu instance (e.g. cosim.target.pil.TargetController, the controller as its target program, or a
        # sweep worker's kept instance, cosim.sweep.reuse.ReusedFmu) is used as is; a path is loaded here
        self.fmus = {role: f if isinstance(f, Fmu) else Fmu(role, f)
                     for role, f in (("controller", controller_fmu), ("actuators", actuators_fmu))}
        self.parameters = {k: dict(v) for k, v in (parameters or {}).items()}
        self.connections = tuple(connections)
        # the plant's preallocated sensor sample, rewritten in place every step (a plant without one hands
        # over a fresh sample per step): the exchange and the run log copy from fixed views of it
        make_buffer = getattr(plant, "sensor_buffer", None)
        self.sensor_buffer = make_buffer() if make_buffer is not None else None
        self.sensors = None if self.sensor_buffer is None else self.sensor_buffer.sensors
        self.plan: ExchangePlan = compile_plan(connections, self.fmus, schedule, PLANT_INPUTS, self.sensors)
        self.param_ports = {role: self._parameter_ports(role, fmu) for role, fmu in self.fmus.items()}
        self._rates = (tf_rate, scene_rate)
        self.timing = Timing()
        # the run log's topics exist from here on (a live view started now advertises all of them at once)
        self.step_log = self._step_logger()

    # ------------------------------------------------------------------ set-up
    def _parameter_ports(self, role: str, fmu: Fmu) -> list[tuple[Port, None]]:
        """Ports holding the run's parameter overrides of one FMU (written in its initialization mode)."""
        ports = []
        over = self.parameters.get(role, {})
        if not over:
            return ports
        groups = group_by_signal(fmu.md.modelVariables, "parameter")
        for name, value in over.items():
            scalars = resolve_overrides(role, groups, {name: value}, Path(fmu.path).name)
            p = fmu.port([s.name for s in scalars], "parameter", f"--set {role}.{name}")
            p.view[:] = [s.value for s in scalars]
            ports.append((p, None))
        return ports

    def outputs(self, role: str) -> dict[str, np.ndarray]:
        """Views of every output signal of an FMU (valid after a step)."""
        return self.plan.outputs.signals(role)

    def fmu_info(self) -> dict[str, dict[str, str]]:
        """Path, FMI version, GUID and generation tool of each FMU (for the run's metadata)."""
        return {r: {"path": str(f.path), "fmi_version": f.version, "guid": f.guid,
                    "generation_tool": f.md.generationTool or "", "model_name": f.md.modelName}
                for r, f in self.fmus.items()}

    def _received(self, r: Logged) -> np.ndarray | str:
        """The buffer a logged signal is read from: the plant's sensor (a view of its preallocated sample, or
        the Sensors attribute's name), or the view of what the connection's target received (its input port,
        or the plant's input array)."""
        if r.source == "plant" and r.topic == TOPIC_OF["plant"]:
            return r.signal if self.sensors is None else getattr(self.sensors, r.signal).reshape(-1)
        c = next(c for c in self.connections if (c.source, c.output) == (r.source, r.signal)
                 and TOPIC_OF[c.target] == r.topic)
        if c.target == "plant":
            return dict(self.plan.plant_inputs)[c.input].dst
        st = next(st for st in self.plan.stages if st.role == c.target)
        return st.in_port.view[st.in_slices[c.input]]

    def _step_logger(self) -> StepLogger | None:
        if self.log is None:
            return None
        topics: dict[str, list[tuple[str, int, Any]]] = {TOPIC_OF["plant"]: []}
        for role in self.fmus:  # every FMU output on the FMU's topic
            topics[TOPIC_OF[role]] = [(b, v.size, v) for b, v in self.outputs(role).items()]
        for r in logged_signals(self.connections):
            topics[r.topic].append((r.field, r.size, self._received(r)))
        tf_rate, scene_rate = self._rates
        return StepLogger(self.log, self.robot, self.schedule, self.h, topics, tf_rate, scene_rate,
                          batch=self.log_batch)

    # ------------------------------------------------------------------ exchange
    def _exchange(self, step_log: StepLogger | None, progress: Callable[[int, float], None] | None,
                  wall0: float) -> Callable[[float, Any], None]:
        """The function the plant calls at the start of every macro step (see :mod:`cosim.exchange`)."""
        h, plan, tm = self.h, self.plan, self.timing
        pc = time.perf_counter
        # everything the step needs is resolved here, once: buffer views, bound calls, copy lists
        # per stage its copies as (dst, src, how): 0 a fixed view (an FMU's output, the plant's sample), 1 row k
        # of the scenario's array, 2 a field of the step's fresh sensor sample
        how = {SCENARIO: 1, PLANT: 2}
        stages = [(st.role, [(cp.dst, cp.src, how.get(cp.kind, 0)) for cp in st.copies], st.copies, st.in_port,
                   st.out_ports, st.fmu.set, st.fmu.do_step, st.fmu.get, self.fault.get(st.role, np.inf), [0.0])
                  for st in plan.stages]
        plant_copies = [cp for _, cp in plan.plant_inputs]
        plant_in = dict(plan.plant_inputs)
        set_torques, tau = self.plant.set_torques, plant_in["tau"].dst
        set_shove = self.plant.set_shove
        # the wrench (a table without it: none); the plant holds it, so it is handed over when it changes
        n = self.schedule.n_steps
        wrench = [plant_in.get(name) for name in WRENCH]  # force, moment
        if any(cp is not None and cp.kind is not SCENARIO for cp in wrench):
            raise ConnectionTableError("the plant's force and moment must come from per-step rows (the disturbance "
                                       "or the scenario): the plant holds the wrench between changes", "plant",
                                       "resolve")
        f_dst, m_dst = (np.zeros(3) if cp is None else cp.dst for cp in wrench)
        wrench_rows = np.hstack([np.zeros((n, 3)) if cp is None else cp.src for cp in wrench])
        wrench_changes = np.r_[True, np.any(np.diff(wrench_rows, axis=0) != 0, axis=1)].tolist()
        write_log = step_log.write if step_log is not None else None
        pace = self.pace
        self._stage_time = {role: acc for role, *_, acc in stages}
        state = self._state = {"k": 0}

        routed = self._routed = [False]  # the compiled exchange writes the torques into the plant (torque_route)

        def finish(k: int, t: float, s: Any, t0: float, fmu_wall: float, log_step) -> None:
            """The step after the FMUs (both exchanges): the plant's inputs, the run log, timing, pacing."""
            if not routed[0]:
                set_torques(tau)
            if wrench_changes[k]:  # the plant holds the wrench until it is changed
                set_shove(f_dst, None, m_dst if m_dst.any() else None)
            t5 = pc()
            if log_step is not None:
                log_step(k, s)
            t6 = pc()
            state["k"] = k + 1
            tm.logging += t6 - t5
            tm.master += (t5 - t0) - fmu_wall
            if pace is not None:  # live view: real-time pacing and the time broadcast, not plant time
                pace(t + h)
                tm.paced += pc() - t6
            if progress is not None and (k + 1) % 100 == 0:
                progress(k + 1, pc() - wall0)

        # the FMU part of the step in C when the plan allows it (cosim.cexchange), else the Python loop below
        cx, self.exchange_backend = compiled_exchange(plan, h, self.fault)
        self._compiled = cx
        if cx is not None:
            cx_step, cx_addr = cx.step, cx.addr
            # the run log's row copied in C too when every logged field is a buffer (then commit keeps it)
            gather = step_log is not None and cx.gather_log(step_log.gather_sources())
            # the rows of a batch: step k at base + (k - first) * stride; the batch is handed over after `full`
            base = list(step_log.gather_base()) if gather else [0, 0, -1, 0]
            self.log_rows = "c" if gather else "python"
            routed[0] = self._route_torques(cx, tau)

            def written(k: int, s: Any) -> None:
                if k >= base[2]:
                    base[:] = step_log.written_through(k)

            log_step = written if gather else write_log

            def compiled(t_plant: float, s: Any) -> None:
                t0 = pc()
                k = state["k"]
                t = k * h
                if gather and not base[1] <= k <= base[2]:  # the C writes the row: never outside the batch
                    raise CosimError(f"exchange at t = {t:.6f} s: step {k} lies outside the run log's batch of "
                                     f"steps {base[1]}..{base[2]} (steps must follow each other)", "cosim",
                                     "exchange", t)
                rc = cx_step(cx_addr, k, t, base[0] + (k - base[1]) * base[3] if gather else None)
                if rc:
                    cx.raise_error(rc, t)
                finish(k, t, s, t0, 0.0, log_step)  # the FMUs' share is taken out in _finish_timing

            return compiled

        self.log_rows = "python"
        if getattr(type(self.plant), "torques_routed", None) is not None:
            self.plant.torques_routed(False)  # set_torques below: the plant records what it needs again

        def exchange(t_plant: float, s: Any) -> None:
            t0 = pc()
            k = state["k"]
            t = k * h  # the master's clock: FMUs see exact communication points k h (the plant's
            # exchange time may lie a cut sub-step later when its adaptive fallback halved a step)
            fmu_wall = 0.0
            for role, ops, copies, port, outs, fmu_set, fmu_step, fmu_get, fault_t, acc in stages:
                for dst, src, mode in ops:
                    if mode == 0:
                        dst[:] = src
                    elif mode == 1:
                        dst[:] = src[k]
                    else:
                        dst[:] = getattr(s, src)
                buf = port.view
                if not isfinite(buf.sum()):  # a NaN/inf makes the sum non-finite
                    src, call, what = non_finite(copies)
                    raise SignalError(f"signal into {role} not finite at t = {t:.6f} s: {what}", src, call, t)
                ta = pc()
                fmu_set(port)
                fmu_step(t, -h if t >= fault_t else h)
                for p in outs:
                    fmu_get(p)
                dt = pc() - ta
                acc[0] += dt
                fmu_wall += dt
            for cp in plant_copies:
                if cp.dst is not cp.src:
                    cp.dst[:] = (cp.src[k] if cp.kind is SCENARIO else getattr(s, cp.src) if cp.kind is PLANT
                                 else cp.src)
                if not isfinite(cp.dst.sum()):
                    src, call, what = non_finite((cp,))
                    raise SignalError(f"signal into the plant not finite at t = {t:.6f} s: {what}", src, call, t)
            finish(k, t, s, t0, fmu_wall, write_log)

        return exchange

    def _route_torques(self, cx: Any, tau: np.ndarray) -> bool:
        """Let the compiled exchange write the checked torques ``tau`` into the plant's own buffer (with the
        interface correction of :class:`cosim.coupling.InterfaceDampedPlant`), if the plant's class offers
        ``torque_route`` (a wrapper reached through attribute delegation does not count: its own
        ``set_torques`` would be bypassed) and the plant hands over a preallocated sample. The plant is told
        either way (``torques_routed``, where it has it)."""
        routed = False
        if getattr(type(self.plant), "torque_route", None) is not None and self.sensors is not None:
            route = self.plant.torque_route()
            if route is not None:
                out, damping = route
                routed = cx.route_torques(tau, out, damping, None if damping is None else np.asarray(self.sensors.qd))
        if getattr(type(self.plant), "torques_routed", None) is not None:
            self.plant.torques_routed(routed)
        return routed

    # ------------------------------------------------------------------ run
    def run(self, progress: Callable[[int, float], None] | None = None) -> RunOutcome:
        """Run the whole schedule. Never raises for a run failure: the error is in the outcome and in /log."""
        h, n = self.h, self.schedule.n_steps
        wall0 = time.perf_counter()
        error: CosimError | None = None
        step_log = self.step_log
        self._state = {"k": 0}
        try:
            for role, f in self.fmus.items():
                f.instantiate()
                f.initialize(0.0, n * h, self.param_ports[role])
            exchange = self._exchange(step_log, progress, wall0)
            error = self._run_plant(n * h, exchange)
            if error is None and step_log is not None:
                step_log.sync(self._state["k"])
                step_log.close()  # a run that ended without its last step still writes what it buffered
        except CosimError as exc:
            error = exc
        finally:
            for f in self.fmus.values():
                f.close()
        steps = self._state["k"]
        self._finish_timing(steps)
        if error is not None and step_log is not None:
            step_log.sync(steps)
            step_log.fatal(steps, f"run stopped: {error}", error.component)
        elif error is not None and self.log is not None and not self.log.finished:
            self.log.log(0, "FATAL", f"run stopped: {error}", name=f"robot3.{error.component or 'cosim'}")
        if progress is not None:
            progress(steps, time.perf_counter() - wall0)
        return RunOutcome(steps=steps, sim_time=steps * h, error=error, timing=self.timing,
                          fmu_info=self.fmu_info(), exchange=self.exchange_backend,
                          log_rows=self.log_rows if step_log is not None else "",
                          torques="c" if self._routed[0] else "set_torques")

    def _run_plant(self, t_end: float, exchange: Callable[[float, Any], None]) -> CosimError | None:
        """One plant solver run with ``exchange`` inside; a failure becomes the returned error."""
        pc = time.perf_counter
        t0 = pc()
        try:
            if self.sensor_buffer is None:
                self.plant.run(t_end, exchange)
            else:
                self.plant.run(t_end, exchange, sensors=self.sensor_buffer)
            return None
        except CosimError as exc:
            return exc
        except Exception as exc:  # the plant wraps an exchange failure; unwrap ours
            cause = exc.__cause__
            if isinstance(cause, CosimError):
                return cause
            tt = float(getattr(exc, "time", self._state["k"] * self.h))
            err = PlantFailure(f"plant failed at t = {tt:.6f} s: {exc}", "plant", "run", tt)
            err.__cause__ = exc
            return err
        finally:
            self.timing.total = pc() - t0

    def _finish_timing(self, steps: int) -> None:
        tm = self.timing
        tm.steps = steps
        cx = getattr(self, "_compiled", None)
        if cx is not None:  # the C exchange timed its FMU calls; the master's share is the rest of its call
            for i, st in enumerate(cx.plan.stages):
                self._stage_time[st.role][0] = cx.wall(i)
            tm.master -= sum(cx.wall(i) for i in range(len(cx.plan.stages)))
            self._compiled = None
        for role, acc in getattr(self, "_stage_time", {}).items():
            setattr(tm, role, acc[0])
        tm.plant = max(0.0, tm.total - tm.controller - tm.actuators - tm.master - tm.logging - tm.paced)


def plant_config(base: Any, overrides: Mapping[str, Any]) -> Any:
    """A PlantConfig with ``plant.*`` overrides applied (unknown names are a clear error)."""
    names = {f.name for f in dataclasses.fields(base)}
    for k in overrides:
        if k not in names:
            raise ConnectionTableError(f"--set plant.{k}: PlantConfig has no field {k!r}; fields: {sorted(names)}",
                                       "plant", "configure")
    return dataclasses.replace(base, **dict(overrides))
