"""Figures of a walking run (matplotlib, Agg backend, PNG), drawn from its MCAP log.

- ``gait_diagram.png``: stance (black), lift-off and touch-down (grey) and swing (white) of every leg against
  time, from the controller's ``leg_state``; the walk command shaded.
- ``walk_tracking.png``: the true body x, y and yaw (plant) against the commanded travel (the logged velocity
  command integrated from the start pose, :func:`cosim.walk_metrics.commanded_path`, and the controller's own
  ``travel_cmd``); the height and tilt errors against the support plane of the loaded feet; the feet's normal
  loads.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.description import RobotDescription  # noqa: E402
from cosim.mcap_read import Run  # noqa: E402
from cosim.metrics import foot_normal_forces  # noqa: E402
from cosim.walk_metrics import LIFTOFF, STANCE, SWING, TOUCHDOWN, commanded_path, intervals, posture_errors  # noqa: E402
from cosim.topics import TOPIC_CONTROLLER, TOPIC_PLANT

_STATE_COLOURS = {STANCE: "0.1", LIFTOFF: "0.6", TOUCHDOWN: "0.6", SWING: "white"}
LOADED_FORCE = 2.0  # N, a foot above this normal force is loaded (the support plane of the posture errors)


def _walk_spans(ax, t: np.ndarray, walk: np.ndarray) -> None:
    for k, (i0, i1) in enumerate(intervals(walk > 0.5)):
        ax.axvspan(t[i0], t[min(i1, len(t) - 1)], color="tab:green", alpha=0.08, label="walk = 1" if k == 0 else None)


def gait_diagram(run: Run, robot: RobotDescription, path: Path, title: str = "", dpi: int = 100) -> Path:
    """Stance and swing of every leg against time (from leg_state), one row per leg, the front legs on top."""
    c = run.signal(TOPIC_CONTROLLER)
    t, state = c["t"], np.rint(c["leg_state"]).astype(int)
    names = [leg.name for leg in robot.legs]
    fig, ax = plt.subplots(figsize=(9, 3.2))
    h = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    for row, k in enumerate(range(len(names))):
        for code, colour in _STATE_COLOURS.items():
            spans = [(t[i0], (i1 - i0) * h) for i0, i1 in intervals(state[:, k] == code)]
            if spans:
                ax.broken_barh(spans, (row - 0.4, 0.8), facecolors=colour, edgecolors="0.1", linewidth=0.3)
    if "walk" in c:
        _walk_spans(ax, t, c["walk"][:, 0])
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_title((title + ": " if title else "") + "gait diagram (black stance, grey lift-off/touch-down, white swing)",
                 fontsize=10)
    ax.set_xlim(t[0], t[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def tracking_figure(run: Run, robot: RobotDescription, path: Path, title: str = "", dpi: int = 90) -> Path:
    """Body x, y, yaw with the commanded travel; height and tilt errors; foot loads."""
    p, c = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    t = p["t"]
    n_legs = len(robot.legs)
    fig, ax = plt.subplots(5, 1, figsize=(10, 11), sharex=True)
    pos, yaw = p["body_pos"], np.unwrap(p["body_rpy"][:, 2])
    ref = None
    if "vel_cmd" in c:
        ref = commanded_path(c["t"], c["vel_cmd"], pos[0, :2], float(yaw[0]))
    for i, lab in enumerate("xy"):
        ax[i].plot(t, pos[:, i] - pos[0, i], label=f"body {lab} (truth, from the start)", lw=1.5)
        if ref is not None:
            ax[i].plot(c["t"], ref[0][:, i] - pos[0, i], "--", label="command (vel_cmd integrated)")
        if "travel_cmd" in c:
            ax[i].plot(c["t"], c["travel_cmd"][:, i], ":", label="controller travel_cmd")
        ax[i].set_ylabel(f"{lab} (m)")
        ax[i].legend(fontsize=7, loc="best")
    ax[2].plot(t, np.degrees(yaw - yaw[0]), label="body yaw (truth)", lw=1.5)
    if ref is not None:
        ax[2].plot(c["t"], np.degrees(ref[1] - yaw[0]), "--", label="command")
    if "travel_cmd" in c:
        ax[2].plot(c["t"], np.degrees(c["travel_cmd"][:, 2]), ":", label="controller travel_cmd")
    ax[2].set_ylabel("yaw (deg)")
    ax[2].legend(fontsize=7, loc="best")
    fn = foot_normal_forces(p, n_legs)
    cmd_z = c["pose_cmd"][:, 2] if "pose_cmd" in c else np.zeros(len(t))
    herr, tilt = posture_errors(pos, p["body_rpy"], p["contact_point"].reshape(-1, n_legs, 3), fn > LOADED_FORCE,
                                robot.nominal_body_height + cmd_z[: len(t)])
    ax[3].plot(t, 1e3 * herr, label="height error (mm, against the loaded feet's plane)")
    ax[3].plot(t, np.degrees(tilt), label="tilt from the plane's normal (deg)")
    ax[3].set_ylabel("posture error")
    ax[3].legend(fontsize=7, loc="best")
    for k, leg in enumerate(robot.legs):
        ax[4].plot(t, fn[:, k], lw=0.7, label=leg.name)
    ax[4].set_ylabel("foot normal force (N)")
    ax[4].set_xlabel("time (s)")
    ax[4].legend(ncol=6, fontsize=7, loc="best")
    for a in ax:
        a.grid(True, alpha=0.3)
        if "walk" in c:
            _walk_spans(a, c["t"], c["walk"][:, 0])
    fig.suptitle((title + ": " if title else "") + "body travel against the command, posture, foot loads")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def walk_figures(run: Run, robot: RobotDescription, out_dir: Path, title: str = "") -> list[Path]:
    """Every figure of a walking run (module docstring)."""
    return [gait_diagram(run, robot, out_dir / "gait_diagram.png", title),
            tracking_figure(run, robot, out_dir / "walk_tracking.png", title)]
