"""Plots of a run (matplotlib, Agg backend, PNG): the paper's Figs. 4, 5 and 6 and a summary figure per scenario.

- Fig. 4: body y and the controller's y_cop (eq. 16) against time, shove intervals shaded.
- Fig. 5: summed vertical load shares n (eq. 17) of the left and of the right legs.
- Fig. 6: body height during the payload push-ups with the command.
- summary: body pose, load shares, duty cycles and foot normal forces, with the pass/fail table in the title.
- walking runs: the gait diagram and the body's travel against the command (:mod:`cosim.walk_plots`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.description import RobotDescription  # noqa: E402
from cosim.mcap_read import Run  # noqa: E402
from cosim.topics import TOPIC_ACTUATORS, TOPIC_CONTROLLER, TOPIC_PLANT


def _shove_spans(ax, plant: dict) -> None:
    on = np.any(plant["shove"] != 0, axis=1)
    t = plant["t"]
    edges = np.flatnonzero(np.diff(on.astype(int)))
    starts = [t[i + 1] for i in edges if not on[i]]
    ends = [t[i + 1] for i in edges if on[i]]
    if on[0]:
        starts.insert(0, t[0])
    if len(ends) < len(starts):
        ends.append(t[-1])
    for k, (a, b) in enumerate(zip(starts, ends)):
        ax.axvspan(a, b, color="tab:red", alpha=0.15, label="shove" if k == 0 else None)


def fig4(run: Run, path: Path) -> Path:
    """Paper Fig. 4: body y (plant truth) and y_cop (controller) with shove markers."""
    p, c = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(p["t"], 1e3 * (p["body_pos"][:, 1] - p["body_pos"][0, 1]), label="body y (truth)", zorder=3, lw=2)
    ax.plot(c["t"], 1e3 * c["cop"][:, 1], label="y_cop (controller, eq. 16)", lw=0.8)
    _shove_spans(ax, p)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("lateral position (mm)")
    ax.set_title("Fig. 4: lateral shoves, body y and y_cop")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig5(run: Run, robot: RobotDescription, path: Path) -> Path:
    """Paper Fig. 5: summed vertical load shares n of the left and right legs."""
    p, c = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    left = [i for i, leg in enumerate(robot.legs) if leg.side > 0]
    right = [i for i, leg in enumerate(robot.legs) if leg.side < 0]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(c["t"], c["n"][:, left].sum(axis=1), label="left legs  sum n")
    ax.plot(c["t"], c["n"][:, right].sum(axis=1), label="right legs sum n")
    _shove_spans(ax, p)
    ax.axhline(0.5, color="k", lw=0.6, ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("summed load share (1)")
    ax.set_title("Fig. 5: left/right load distribution (eq. 17)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig6(run: Run, robot: RobotDescription, path: Path) -> Path:
    """Paper Fig. 6: body height during push-ups with a payload, and the commanded height."""
    p, c = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(p["t"], 1e3 * p["body_pos"][:, 2], label="body height (truth)")
    ax.plot(c["t"], 1e3 * (robot.nominal_body_height + c["pose_cmd"][:, 2]), "--", label="command (before prefilter)")
    if np.any(np.isfinite(p["payload_pos"][:, 2])):
        ax2 = ax.twinx()
        ax2.plot(p["t"], 1e3 * p["payload_pos"][:, 2], color="tab:gray", lw=0.8, label="payload height")
        ax2.set_ylabel("payload height (mm)", color="tab:gray")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("body height (mm)")
    ax.set_title("Fig. 6: push-ups with a 13.6 kg payload")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary_figure(run: Run, robot: RobotDescription, title: str, metrics: Sequence[dict], path: Path) -> Path:
    """Summary of any scenario: pose, load shares, duty, normal forces; the criteria table beside them."""
    p, c, a = run.signal(TOPIC_PLANT), run.signal(TOPIC_CONTROLLER), run.signal(TOPIC_ACTUATORS)
    fig = plt.figure(figsize=(13, 8))
    gs = fig.add_gridspec(4, 3)
    ax = [fig.add_subplot(gs[i, :2]) for i in range(4)]
    t = p["t"]
    for k, lab in enumerate("xyz"):
        ax[0].plot(t, 1e3 * (p["body_pos"][:, k] - (0 if k < 2 else robot.nominal_body_height)), label=f"{lab}")
    ax[0].set_ylabel("body pos (mm)\n(z - nominal)")
    for k, lab in enumerate(("roll", "pitch", "yaw")):
        ax[0].plot(t, np.rad2deg(p["body_rpy"][:, k]) * 10, ls="--", label=f"{lab} (0.1 deg)")
    ax[0].legend(ncol=6, fontsize=7)
    names = [leg.name for leg in robot.legs]
    for k in range(c["n"].shape[1]):
        ax[1].plot(c["t"], c["n"][:, k], label=names[k])
    ax[1].set_ylabel("load share n")
    ax[1].legend(ncol=6, fontsize=7)
    ax[2].plot(a["t"], a["duty"], lw=0.5)
    ax[2].set_ylabel("duty (24)")
    fz = p["contact_force"].reshape(len(t), -1, 3)[:, :, 2]
    for k in range(fz.shape[1]):
        ax[3].plot(t, fz[:, k], label=names[k])
    ax[3].set_ylabel("foot normal force (N)")
    ax[3].set_xlabel("time (s)")
    ax[3].legend(ncol=6, fontsize=7)
    for x in ax:
        x.grid(True, alpha=0.3)
    tx = fig.add_subplot(gs[:, 2])
    tx.axis("off")
    lines = [f"{'PASS' if m['passed'] else 'FAIL'}  {m['name']}: {m['value']:.4g} {m['op']} {m['limit']:.4g} {m['unit']}"
             for m in metrics]
    tx.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_run(run: Run, robot: RobotDescription, kind: str, out_dir: Path, title: str,
             metrics: Sequence[dict]) -> list[Path]:
    """Every figure that applies to a run of scenario kind ``kind``; returns the PNG paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [summary_figure(run, robot, title, metrics, out_dir / "summary.png")]
    if kind == "shove":
        paths += [fig4(run, out_dir / "fig4_shove_y_cop.png"), fig5(run, robot, out_dir / "fig5_load_shares.png")]
    if kind == "payload":
        paths.append(fig6(run, robot, out_dir / "fig6_payload_pushups.png"))
    if kind == "walk":
        from cosim.walk_plots import walk_figures

        paths += walk_figures(run, robot, out_dir, title.split(":")[0])
    return paths
