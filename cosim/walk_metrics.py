"""Walking criteria (scenario kind ``walk``), evaluated on a run's log against the plant's ground truth.

The evaluation window is a whole number of gait cycles ending at the walk's stop command (the start
transient, ``criteria.transient`` seconds after the start, is left out): see :func:`walk_window`. Over it
(docs/walking-results.md, "Criteria"):

* travel against the commanded path (:func:`commanded_path`, :func:`travel_metrics`; the path from the body's
  pose at the walk's start): the mean speed along the commanded direction of travel and the mean yaw rate over
  the window, and the heading and lateral drift at the window's end;
* posture (:func:`posture_errors`): the body height and tilt against the support plane of the loaded feet'
  true contact points (``criteria.reference = "plane"``, :func:`cosim.metrics._plane_frames`) or against
  gravity (``"gravity"``: the attitude sensor levels the body), RMS over the window;
* feet (:func:`stance_slips`, :func:`stance_force_min`, :func:`swing_clearances`): slip of each stance
  phase (the controller's ``leg_state`` STANCE, rolling excluded, :func:`cosim.metrics.contact_slip`), the
  least normal force of a stance foot, the highest foot-bottom clearance of each swing above the true ground
  under the foot;
* the joints' distance from their range limits (:func:`joint_limit_margin`) and the static stability margin
  (:func:`stability_margin`): the signed distance of the true centre of mass's vertical projection from the
  edges of the support polygon of the loaded feet;
* the stop: the time from the stop command until the controller reports ``walk_state`` stopped, and the feet's
  loads from the latest allowed stop (``stop_time_max`` after the command) to the run's end.

Every function below the evaluator works on plain arrays, so the tests check it against closed forms.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from controller.description import RobotDescription
from controller.gait import LIFTOFF, STANCE, SWING, TOUCHDOWN  # leg_state codes: 0 stance, 1 lift-off, 2 swing, 3 touch-down
from cosim.envelope.limits import convex_hull
from cosim.mcap_read import Run
from cosim.metrics import Metric, _plane_frames, contact_slip, foot_normal_forces, rpy_matrices
from cosim.scenario import Scenario, ScenarioError, Schedule
from cosim.topics import TOPIC_ACTUATORS, TOPIC_CONTROLLER, TOPIC_PLANT

#: walk_state codes of the controller's outputs (controller/interface.py): 0 stopped, 1 walking, 2 stopping
STOPPED, WALKING, STOPPING = 0, 1, 2

#: defaults of the walking criteria a scenario file need not set
WALK_CRITERIA_DEFAULTS: dict[str, float] = {
    "transient": 1.5,  # s after the start command left out of the evaluation (the gait and the body speed up)
    "loaded_force": 2.0,  # N: a foot whose normal force is above this is loaded (support polygon, stop loads)
    "joint_limit_margin": 0.02,  # rad: every joint stays at least this far inside its range
    "steps_min": 1,  # every leg swings at least this many times in the window
}
INFO = (-math.inf, ">")  # limit and op of an informational metric (always passes when finite)


# ------------------------------------------------------------------------------------------------ helpers
def intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) of the runs of True in the 1-D boolean ``mask``."""
    x = np.r_[0, np.asarray(mask, dtype=np.int8), 0]
    edges = np.flatnonzero(np.diff(x))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def walk_window(t_start: float, t_stop: float, transient: float, step_freq: float) -> tuple[float, float, int]:
    """The evaluation window (t0, t1, cycles): the largest whole number of gait cycles (1 / step_freq each)
    that ends at the stop command ``t_stop`` and starts at least ``transient`` after the start ``t_start``;
    cycles 0 when not even one cycle fits (the window is then empty)."""
    period = 1.0 / float(step_freq)
    cycles = int(math.floor((t_stop - t_start - transient) / period + 1e-9))
    if cycles < 1:
        return t_stop, t_stop, 0
    return t_stop - cycles * period, t_stop, cycles


def commanded_path(t: np.ndarray, vel_cmd: np.ndarray, p0: Sequence[float], yaw0: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The path the velocity command describes from the pose (p0, yaw0) at ``t[0]``: (positions (N, 2),
    headings (N,)). ``vel_cmd`` (N, 3) holds the body-frame command (forward, sideways, yaw rate), held over
    each sample interval; over an interval of length dt with yaw rate w the body turns by w dt and moves along
    the chord of its arc, R(yaw + w dt / 2) v dt sinc(w dt / 2): exact for a command held constant."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(vel_cmd, dtype=float)
    dt = np.diff(t)
    w = v[:-1, 2]
    half = 0.5 * w * dt
    yaw = yaw0 + np.r_[0.0, np.cumsum(w * dt)]
    mid = yaw[:-1] + half
    sinc = np.where(np.abs(half) > 1e-12, np.sin(half) / np.where(half == 0, 1.0, half), 1.0)
    c, s = np.cos(mid), np.sin(mid)
    dx = (c * v[:-1, 0] - s * v[:-1, 1]) * dt * sinc
    dy = (s * v[:-1, 0] + c * v[:-1, 1]) * dt * sinc
    pos = np.asarray(p0, dtype=float)[:2] + np.c_[np.r_[0.0, np.cumsum(dx)], np.r_[0.0, np.cumsum(dy)]]
    return pos, yaw


def distance_to_polyline(p: Sequence[float], path: np.ndarray) -> float:
    """Least distance from the point ``p`` (2,) to the polyline through ``path`` (N, 2) (a single point if all
    of them coincide)."""
    p = np.asarray(p, dtype=float)[:2]
    a, b = path[:-1], path[1:]
    ab = b - a
    ll = np.einsum("ij,ij->i", ab, ab)
    if len(a) == 0 or not np.any(ll > 0):
        return float(np.linalg.norm(p - path[0]))
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + s[:, None] * ab - p, axis=1)))


def travel_metrics(t: np.ndarray, pos_xy: np.ndarray, yaw: np.ndarray, vel_cmd: np.ndarray,
                   t_eval: float | None = None) -> dict[str, float]:
    """The body's travel over samples ``t`` against its velocity command (module docstring). The commanded
    path (:func:`commanded_path`) starts from the body's pose at ``t[0]`` (the walk's start); the means are
    taken over the samples from ``t_eval`` (default ``t[0]``: after the start transient) to the end:

    * ``mean_speed``: the mean of the body's velocity along the commanded direction of travel,
      sum_k u_k . (p_{k+1} - p_k) / T, u_k the unit commanded travel direction R(yaw_c) v_xy / |v_xy| at the
      commanded heading yaw_c in the middle of the interval; ``commanded_speed`` the mean |v_xy|;
      ``speed_error`` |mean_speed / commanded_speed - 1| (NaN without a travel command);
    * ``mean_yaw_rate`` (yaw(t1) - yaw(t_eval)) / T, ``commanded_yaw_rate``, ``yaw_rate_error`` likewise;
    * ``heading_drift``: |yaw(t1) - yaw_c(t1)|; ``lateral_drift``: the distance of the body's position at t1
      from the commanded path, continued straight beyond its ends (a body faster or slower than commanded
      is measured across the path); from the start point itself for turning on the spot.
    """
    t = np.asarray(t, dtype=float)
    yaw = np.unwrap(np.asarray(yaw, dtype=float))
    v = np.asarray(vel_cmd, dtype=float)
    path, yaw_c = commanded_path(t, v, pos_xy[0], float(yaw[0]))
    e = 0 if t_eval is None else int(np.searchsorted(t, t_eval - 1e-9))
    te, ve, ye, ycs, pe = t[e:], v[e:], yaw[e:], yaw_c[e:], np.asarray(pos_xy)[e:, :2]
    T = float(te[-1] - te[0])
    dt = np.diff(te)
    speed = np.hypot(ve[:-1, 0], ve[:-1, 1])
    mid = 0.5 * (ycs[:-1] + ycs[1:])
    with np.errstate(invalid="ignore", divide="ignore"):
        ux = np.where(speed > 0, (np.cos(mid) * ve[:-1, 0] - np.sin(mid) * ve[:-1, 1]) / speed, 0.0)
        uy = np.where(speed > 0, (np.sin(mid) * ve[:-1, 0] + np.cos(mid) * ve[:-1, 1]) / speed, 0.0)
    dp = np.diff(pe, axis=0)
    mean_speed = float(np.sum(ux * dp[:, 0] + uy * dp[:, 1]) / T)
    cmd_speed = float(np.sum(speed * dt) / T)
    cmd_rate = float(np.sum(ve[:-1, 2] * dt) / T)
    rate = float((ye[-1] - ye[0]) / T)
    return {"mean_speed": mean_speed, "commanded_speed": cmd_speed,
            "speed_error": abs(mean_speed / cmd_speed - 1.0) if cmd_speed > 0 else float("nan"),
            "mean_yaw_rate": rate, "commanded_yaw_rate": cmd_rate,
            "yaw_rate_error": abs(rate / cmd_rate - 1.0) if cmd_rate != 0 else float("nan"),
            "heading_drift": float(abs(yaw[-1] - yaw_c[-1])),
            "lateral_drift": distance_to_polyline(pos_xy[-1], _extended(path))}


def path_deviation(t: np.ndarray, pos_xy: np.ndarray, yaw: np.ndarray, vel_cmd: np.ndarray, every: int = 10) -> float:
    """The largest distance (m) of the body from the path commanded from its pose at ``t[0]`` (continued
    straight beyond its ends), over every ``every``-th sample."""
    path = _extended(commanded_path(t, vel_cmd, pos_xy[0], float(np.unwrap(yaw)[0]))[0])
    return max(distance_to_polyline(q, path) for q in pos_xy[::every])


def _extended(path: np.ndarray) -> np.ndarray:
    """The path continued straight beyond both ends along its end tangents (by 10 times its length and 1 m),
    so that a body ahead of or behind the commanded position is measured across the path, not to its end."""
    seg = np.diff(path, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    moving = np.flatnonzero(lengths > 0)
    if moving.size == 0:
        return path
    reach = 10.0 * float(np.sum(lengths)) + 1.0
    u0, u1 = seg[moving[0]] / lengths[moving[0]], seg[moving[-1]] / lengths[moving[-1]]
    return np.vstack([path[0] - reach * u0, path, path[-1] + reach * u1])


def posture_errors(body_pos: np.ndarray, body_rpy: np.ndarray, contacts: np.ndarray, loaded: np.ndarray,
                   height_cmd: np.ndarray, reference: str = "plane") -> tuple[np.ndarray, np.ndarray]:
    """Height error (m) and tilt error (rad) of the body per sample, NaN where fewer than three feet are loaded.

    The support plane is the least-squares plane through the loaded feet's true contact points
    (:func:`cosim.metrics._plane_frames`, ``loaded`` (N, legs) the weights). ``"plane"``: the height is the body
    reference point's distance from the plane along its normal, the tilt the angle between the body's z axis and
    the normal. ``"gravity"``: the height is the vertical distance from the plane at the body's x, y, the tilt the
    angle between the body's z axis and the vertical. The height error is the height minus ``height_cmd``
    (N,) (the nominal height plus the commanded offset)."""
    w = np.asarray(loaded, dtype=float)
    ok = np.sum(w > 0, axis=1) >= 3
    n_s = len(body_pos)
    herr, tilt = np.full(n_s, np.nan), np.full(n_s, np.nan)
    if not ok.any():
        return herr, tilt
    normal, centroid = _plane_frames(np.asarray(contacts, dtype=float)[ok], w[ok])
    z_body = rpy_matrices(np.asarray(body_rpy)[ok])[:, :, 2]
    rel = np.asarray(body_pos, dtype=float)[ok] - centroid
    if reference == "gravity":
        # the plane z = z_c - (n_x (x - x_c) + n_y (y - y_c)) / n_z below the body
        h = rel[:, 2] + (normal[:, 0] * rel[:, 0] + normal[:, 1] * rel[:, 1]) / normal[:, 2]
        up = np.tile([0.0, 0.0, 1.0], (len(h), 1))
    elif reference == "plane":
        h = np.einsum("ni,ni->n", rel, normal)
        up = normal
    else:
        raise ScenarioError(f"criteria.reference must be 'plane' or 'gravity', got {reference!r}")
    herr[ok] = h - np.asarray(height_cmd, dtype=float)[ok]
    tilt[ok] = np.arccos(np.clip(np.einsum("ni,ni->n", z_body, up), -1.0, 1.0))
    return herr, tilt


def rms(x: np.ndarray) -> float:
    """Root mean square of the finite values of ``x`` (NaN if there are none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


def phases(leg_state: np.ndarray, state: int, window: np.ndarray) -> list[list[tuple[int, int]]]:
    """Per leg, the index ranges [i0, i1) in which ``leg_state`` (N, legs) equals ``state`` inside ``window``
    (N,) (a phase cut by the window's edges counts with its part inside)."""
    ls = np.rint(np.asarray(leg_state)).astype(int)
    return [intervals((ls[:, k] == state) & window) for k in range(ls.shape[1])]


def stance_slips(robot: RobotDescription, plant: Mapping[str, np.ndarray], leg_state: np.ndarray,
                 window: np.ndarray, every: int = 5) -> list[list[float]]:
    """Per leg, the slip (m) of each stance phase in ``window``: the largest horizontal displacement of the
    foot's contact (rolling excluded, :func:`cosim.metrics.contact_slip`) accumulated since the phase began."""
    t = plant["t"]
    out: list[list[float]] = []
    for k, runs in enumerate(phases(leg_state, STANCE, window)):
        vals = []
        for i0, i1 in runs:
            if i1 - i0 < 2:
                continue
            t1 = float(t[i1]) if i1 < len(t) else float(t[-1]) + 1e-9
            vals.append(float(contact_slip(robot, plant, float(t[i0]), t1 + 1e-9, every=every)[k]))
        out.append(vals)
    return out


def stance_force_min(fn: np.ndarray, leg_state: np.ndarray, window: np.ndarray) -> float:
    """The least normal force (N) of any foot while its leg is in STANCE in ``window`` (NaN: no stance sample)."""
    m = (np.rint(leg_state).astype(int) == STANCE) & window[:, None]
    return float(np.min(fn[m])) if m.any() else float("nan")


def stance_load_delays(t: np.ndarray, fn: np.ndarray, leg_state: np.ndarray, window: np.ndarray, force: float
                       ) -> list[list[float]]:
    """Per leg, for each stance phase that begins inside ``window``: the time (s) from the phase's first sample
    until the foot's normal force ``fn`` (N, legs) first reaches ``force`` (0 for a foot loaded from the start;
    the phase's length if it never does). A stance phase begun unloaded is the walk's main failure (the
    touch-down was declared with the foot in the air); these delays measure it."""
    out = []
    n = len(t)
    for k, runs in enumerate(phases(leg_state, STANCE, np.ones(n, dtype=bool))):
        vals = []
        for i0, i1 in runs:
            if i0 == 0 or not window[i0]:
                continue
            hit = np.flatnonzero(fn[i0:i1, k] >= force)
            end = float(t[i1]) if i1 < n else float(t[-1])
            vals.append((float(t[i0 + hit[0]]) if hit.size else end) - float(t[i0]))
        out.append(vals)
    return out


def swing_clearances(clearance: np.ndarray, leg_state: np.ndarray, window: np.ndarray
                     ) -> list[list[tuple[float, float]]]:
    """Per leg, for each complete swing phase in ``window``: (the highest clearance of the swing, the least
    clearance over its middle half). ``clearance`` (N, legs) is the foot bottom's height above the true ground
    under the foot (m). A swing cut by the window's edges is left out (its peak may lie outside)."""
    out = []
    n = len(window)
    for k, runs in enumerate(phases(leg_state, SWING, np.ones(n, dtype=bool))):
        vals = []
        for i0, i1 in runs:
            if i0 == 0 or i1 >= n or not (window[i0] and window[i1 - 1]):
                continue
            c = clearance[i0:i1, k]
            a, b = i0 + (i1 - i0) // 4, i0 + (3 * (i1 - i0)) // 4
            vals.append((float(np.max(c)), float(np.min(clearance[a:max(b, a + 1), k]))))
        out.append(vals)
    return out


def joint_limit_margin(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[float, int]:
    """The least distance (rad) of any joint angle from its range limits over the samples ``q`` (N, joints),
    and the joint's index (negative: beyond a limit)."""
    m = np.minimum(np.asarray(q) - lower, upper - np.asarray(q))
    j = int(np.argmin(np.min(m, axis=0)))
    return float(np.min(m[:, j])), j


def _hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of 2-D points (:func:`cosim.envelope.limits.convex_hull`); fewer than
    three points are returned as they are (no polygon: the stability margin is then -inf)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        return pts
    return convex_hull(pts)


def polygon_margin(point: Sequence[float], vertices: np.ndarray) -> float:
    """Signed distance (m) of the 2-D ``point`` from the boundary of the convex hull of ``vertices``: positive
    inside (the distance to the nearest edge), negative outside or when the hull has no area (fewer than three
    non-collinear points: minus the distance to the segment or point)."""
    p = np.asarray(point, dtype=float)[:2]
    hull = _hull(vertices)
    if len(hull) == 0:
        return -math.inf
    a, b = hull, np.roll(hull, -1, axis=0)
    ab = b - a
    ll = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(ll > 0, ll, 1.0), 0.0, 1.0)
    dist = float(np.min(np.linalg.norm(a + s[:, None] * ab - p, axis=1)))
    if len(hull) < 3:
        return -dist
    inside = bool(np.all(ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0]) >= 0))
    return dist if inside else -dist


def stability_margin(com_xy: np.ndarray, feet_xy: np.ndarray, loaded: np.ndarray) -> np.ndarray:
    """Static stability margin (m) per sample: :func:`polygon_margin` of the centre of mass's ground projection
    ``com_xy`` (N, 2) in the support polygon of the loaded feet ``feet_xy`` (N, legs, 2), ``loaded`` (N, legs)."""
    return np.array([polygon_margin(c, f[m]) for c, f, m in zip(com_xy, feet_xy, np.asarray(loaded, dtype=bool))])


def true_com(robot: RobotDescription, body_pos: np.ndarray, body_rpy: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The robot's centre of mass (N, 3) in the world: body position + R_NB com_B(q) (the description's links)."""
    rots = rpy_matrices(body_rpy)
    com_b = np.array([robot.com(qk) for qk in q])
    return body_pos + np.einsum("nij,nj->ni", rots, com_b)


def settle_after(t: np.ndarray, stopped: np.ndarray, t_stop: float) -> float:
    """Time (s) from ``t_stop`` until ``stopped`` (N,) holds from then on (inf: not stopped by the run's end)."""
    after = t >= t_stop - 1e-9
    idx = np.flatnonzero(after & ~stopped)
    if not after.any():
        return math.inf
    if idx.size == 0:
        return 0.0
    if idx[-1] + 1 >= len(t):
        return math.inf
    return float(t[idx[-1] + 1] - t_stop)


# ---------------------------------------------------------------------------------------------- evaluator
def _terrain_of(run: Run) -> Any:
    """The run's terrain (its logged PlantConfig), for the ground height under a swing foot."""
    import dataclasses

    from plant_exudyn import PlantConfig
    from plant_exudyn.terrain import make_terrain

    plant = run.meta("parameters")["plant"]
    names = {f.name for f in dataclasses.fields(PlantConfig)}
    kw = {k: (tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v)
          for k, v in plant.items() if k in names}
    return make_terrain(PlantConfig(**kw))


def eval_walk(sc: Scenario, robot: RobotDescription, run: Run, sch: Schedule, params: Mapping,
              terrain: Any = None) -> list[Metric]:
    """The walking criteria of ``sc`` on ``run`` (module docstring; docs/walking-results.md). A criterion
    missing from the file's ``[criteria]`` is reported without a limit (informational)."""
    c = {**WALK_CRITERIA_DEFAULTS, **sc.criteria}
    p, ctl = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    t = p["t"]
    h = sch.h
    t_end = float(t[-1]) + h
    n_legs = len(robot.legs)
    ev = sch.events["walk"]
    t_start, t_stop, f_step = float(ev["start"]), float(ev["stop"]), float(ev["step_freq"])
    t0, t1, cycles = walk_window(t_start, t_stop, float(c["transient"]), f_step)

    def crit(name: str, op: str) -> tuple[float, str]:
        return (float(c[name]), op) if name in c else INFO

    walk_names = [("speed_error", "speed_error_max", "<=", "1"), ("heading_drift", "heading_drift_max", "<=", "rad"),
                  ("lateral_drift", "lateral_drift_max", "<=", "m"), ("height_rms_error", "height_rms_max", "<=", "m"),
                  ("attitude_rms_error", "attitude_rms_max", "<=", "deg"),
                  ("stance_slip_max", "slip_max", "<=", "m"), ("stance_force_min", "stance_force_min", ">=", "N"),
                  ("swing_clearance_min", "clearance_min", ">=", "m"),
                  ("joint_limit_margin", "joint_limit_margin", ">=", "rad"),
                  ("stability_margin_min", "stability_margin_min", ">=", "m"), ("steps_min", "steps_min", ">=", "1")]
    if cycles < 1 or t1 > t_end + 1e-9:
        what = (f"the walk is evaluated over whole gait cycles from {t_start + float(c['transient']):g} s (start + "
                f"transient) to the stop at {t_stop:g} s")
        need = max(t_stop, t_start + float(c["transient"]) + 1.0 / f_step)
        return [Metric.not_evaluated(n, *crit(k, op), u, what, t_end, need) for n, k, op, u in walk_names]
    win = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    iw = np.flatnonzero(win)
    leg_state = ctl["leg_state"]
    fn = foot_normal_forces(p, n_legs)
    loaded = fn > float(c["loaded_force"])
    out: list[Metric] = []

    # travel against the command
    walked = np.flatnonzero((t >= t_start - 1e-9) & (t <= t1 + 1e-9))  # the path from the walk's start pose
    tr = travel_metrics(t[walked], p["body_pos"][walked, :2], p["body_rpy"][walked, 2], sch.vel_cmd[walked], t0)
    out += [Metric("mean_speed", tr["mean_speed"], *INFO, "m/s"),
            Metric("commanded_speed", tr["commanded_speed"], *INFO, "m/s")]
    if math.isfinite(tr["speed_error"]):
        out.append(Metric("speed_error", tr["speed_error"], *crit("speed_error_max", "<="), "1"))
    out.append(Metric("mean_yaw_rate", tr["mean_yaw_rate"], *INFO, "rad/s"))
    if math.isfinite(tr["yaw_rate_error"]):
        out.append(Metric("yaw_rate_error", tr["yaw_rate_error"], *crit("yaw_rate_error_max", "<="), "1"))
    out += [Metric("heading_drift", tr["heading_drift"], *crit("heading_drift_max", "<="), "rad"),
            Metric("lateral_drift", tr["lateral_drift"], *crit("lateral_drift_max", "<="), "m")]

    # air drawn from the supply (the actuators' air_used, summed over the joints) over the window, per metre
    # travelled along the commanded direction and per second (informational)
    act = run.signal(TOPIC_ACTUATORS)
    if "air_used" in act:
        out += air_metrics(act["t"], act["air_used"], t0, t1, tr["mean_speed"], tr["commanded_speed"])

    # shoves during the walk: how far the body was pushed off its commanded path (informational)
    for i, (ts, _, _) in enumerate(sch.events.get("shoves", [])):
        sw = np.flatnonzero((t >= ts - 1e-9) & (t < min(ts + float(sch.events["shove_period"]), t_end) - 1e-9))
        if len(sw) < 2:
            continue
        out.append(Metric(f"shove{i + 1}.peak_path_deviation",
                          path_deviation(t[sw], p["body_pos"][sw, :2], p["body_rpy"][sw, 2], sch.vel_cmd[sw]),
                          *INFO, "m"))

    # posture against the support plane (or gravity)
    contacts = p["contact_point"].reshape(-1, n_legs, 3)
    z_cmd = robot.nominal_body_height + sch.pose_cmd[: len(t), 2]
    herr, tilt = posture_errors(p["body_pos"][iw], p["body_rpy"][iw], contacts[iw], loaded[iw], z_cmd[iw],
                                str(c.get("reference", "plane")))
    out += [Metric("height_rms_error", rms(herr), *crit("height_rms_max", "<="), "m"),
            Metric("attitude_rms_error", math.degrees(rms(tilt)), *crit("attitude_rms_max", "<="), "deg")]

    # feet: stance slip and load, swing clearance, steps
    slips = stance_slips(robot, p, leg_state, win)
    all_slips = [s for leg in slips for s in leg]
    out.append(Metric("stance_slip_max", max(all_slips) if all_slips else float("nan"), *crit("slip_max", "<="), "m"))
    out.append(Metric("stance_force_min", stance_force_min(fn, leg_state, win), *crit("stance_force_min", ">="), "N"))
    # how the stance load fails (informational): stance phases begun below the criterion's force, and the
    # longest wait for that force after a stance phase began
    delays = [d for leg in stance_load_delays(t, fn, leg_state, win, float(c.get("stance_force_min", 5.0)))
              for d in leg]
    out.append(Metric("unloaded_stance_starts", float(sum(d > 0 for d in delays)), *INFO, "1"))
    out.append(Metric("stance_load_delay_max", max(delays) if delays else float("nan"), *INFO, "s"))
    terrain = terrain if terrain is not None else _terrain_of(run)
    radius = np.array([leg.foot_radius for leg in robot.legs])
    feet = p["foot_pos"].reshape(-1, n_legs, 3)
    ground = terrain.height(feet[:, :, :2].reshape(-1, 2)).reshape(-1, n_legs)
    clear = feet[:, :, 2] - radius - ground
    sw = swing_clearances(clear, leg_state, win)
    peaks = [a for leg in sw for a, _ in leg]
    mids = [b for leg in sw for _, b in leg]
    out.append(Metric("swing_clearance_min", min(peaks) if peaks else float("nan"), *crit("clearance_min", ">="), "m"))
    out.append(Metric("swing_mid_clearance_min", min(mids) if mids else float("nan"), *INFO, "m"))
    steps = [len(leg) for leg in phases(leg_state, SWING, win)]
    out.append(Metric("steps_min", float(min(steps)), *crit("steps_min", ">="), "1"))

    # joints and static stability
    margin, j = joint_limit_margin(p["q"][iw], robot.lower, robot.upper)
    out.append(Metric("joint_limit_margin", margin, *crit("joint_limit_margin", ">="), "rad"))
    sub = iw[::10]
    com = true_com(robot, p["body_pos"][sub], p["body_rpy"][sub], p["q"][sub])
    stab = stability_margin(com[:, :2], contacts[sub, :, :2], loaded[sub])
    out.append(Metric("stability_margin_min", float(np.min(stab)), *crit("stability_margin_min", ">="), "m"))

    # the controller's own account of the walk (informational): commands clamped, touch-downs missed
    if "status" in ctl:
        from controller.interface import Status

        bits = np.rint(ctl["status"][iw, 0]).astype(np.int64)
        out.append(Metric("gait_limited_fraction", float(np.mean((bits & int(Status.GAIT_LIMITED)) != 0)), *INFO, "1"))
        missed = (bits & int(Status.TOUCHDOWN_MISSED)) != 0
        out.append(Metric("touchdown_missed_events", float(len(intervals(missed))), *INFO, "1"))

    # the stop: walk_state back to stopped; every foot loaded from the latest allowed stop to the run's end
    ws = np.rint(ctl["walk_state"][:, 0]).astype(int)
    t_stopped = settle_after(t, ws == STOPPED, t_stop)
    out.append(Metric("stop_time", t_stopped, *crit("stop_time_max", "<="), "s"))
    t_rest = t_stop + float(c.get("stop_time_max", 2.0))
    rest = t >= t_rest - 1e-9
    if rest.any():
        out.append(Metric("stopped_force_min", float(np.min(fn[rest])), *crit("stopped_force_min", ">="), "N"))
    else:
        out.append(Metric.not_evaluated("stopped_force_min", *crit("stopped_force_min", ">="), "N",
                                        f"measured from the latest allowed stop, {t_rest:g} s, to the run's end",
                                        t_end, t_rest + h))
    return out


def air_metrics(t: np.ndarray, air_used: np.ndarray, t0: float, t1: float, mean_speed: float,
                commanded_speed: float) -> list[Metric]:
    """``air_per_metre`` (kg/m) and ``air_mass_flow`` (kg/s): the air the joints' valves drew from the supply
    between ``t0`` and ``t1`` (``air_used``: n x joints, kg since the start, sampled at ``t``), over the distance
    ``mean_speed (t1 - t0)`` travelled along the commanded direction (NaN if it is not positive: the walk did
    not travel) and over the time. The air is linearly interpolated to the window's ends. A walk commanded
    no travel (``commanded_speed`` 0, turning on the spot) has no air per metre: only the mass flow."""
    total = np.asarray(air_used, dtype=float).reshape(len(t), -1).sum(axis=1)
    drawn = float(np.interp(t1, t, total) - np.interp(t0, t, total))
    dist = mean_speed * (t1 - t0)
    flow = Metric("air_mass_flow", drawn / (t1 - t0), *INFO, "kg/s")
    if not commanded_speed > 0:
        return [flow]
    return [Metric("air_per_metre", drawn / dist if dist > 0 else float("nan"), *INFO, "kg/m"), flow]


def walk_notes(run: Run) -> list[str]:
    """What the walking evaluation does not measure, said in every walking run's summary.json (``notes``): the
    air used per metre walked needs the actuators' ``air_used`` output (a log of an actuators FMU without it
    says so here)."""
    outputs = sorted(k for k in run.signal(TOPIC_ACTUATORS) if k not in ("t", "duty"))
    if "air_used" in outputs:
        return []
    return [f"air used per metre walked: not evaluated: this log's actuators have no air_used output (their "
            f"outputs: {', '.join(outputs)}); rebuild the FMUs (robot3 build) and run again"]


EVALUATORS: dict[str, Callable[..., list[Metric]]] = {"walk": eval_walk}
