"""Plots of a sweep's results table: pass/fail and metric maps, the passing-region boundary, distributions.

* :func:`pass_fraction_grid` / :func:`metric_grid`: a results table reduced to a 2-D array over two swept
  parameters (the mean over Monte Carlo draws at each grid point; NaN where no completed run exists).
* :func:`passing_boundary`: for each value of one parameter, the largest value of another up to which
  every completed run passes (e.g. the largest shove force rejected at each payload mass).
* :func:`plot_map`, :func:`plot_distributions`, :func:`plot_sweep`: PNG figures (matplotlib, Agg backend).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
import orjson

from cosim.sweep.results import METRIC_PREFIX, SPEC_FILE, metric_columns, read_table


class SweepPlotError(ValueError):
    """The results table cannot give the requested plot (missing column, too few values)."""


def _need(df: pd.DataFrame, cols: Sequence[str]) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise SweepPlotError(f"results table has no column(s) {missing}; columns are {list(df.columns)}")


def _axes(df: pd.DataFrame, x: str, y: str) -> tuple[np.ndarray, np.ndarray]:
    _need(df, [x, y])
    return np.sort(df[x].dropna().unique()), np.sort(df[y].dropna().unique())


def _grid(df: pd.DataFrame, x: str, y: str, rows: pd.Series, values: pd.Series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean of ``values`` (over the rows selected by the boolean ``rows``) on the grid of all (x, y) in ``df``."""
    xs, ys = _axes(df, x, y)
    sub = df[rows]
    g = pd.DataFrame({"x": sub[x], "y": sub[y], "v": values[rows]}).groupby(["y", "x"])["v"].mean()
    z = np.full((len(ys), len(xs)), np.nan)
    for (yv, xv), v in g.items():
        z[np.searchsorted(ys, yv), np.searchsorted(xs, xv)] = v
    return xs, ys, z


def pass_fraction_grid(df: pd.DataFrame, x: str, y: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x values, y values, fraction of completed runs that passed, shape (len(y), len(x))).

    Runs with ``status == "error"`` did not complete and are left out (NaN if a point has no other run).
    """
    return _grid(df, x, y, df["status"] != "error", df["passed"].astype(float))


def metric_grid(df: pd.DataFrame, x: str, y: str, metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x values, y values, mean of ``metric`` over completed runs at each grid point)."""
    col = metric if metric in df.columns else METRIC_PREFIX + metric
    _need(df, [col])
    return _grid(df, x, y, df["status"] != "error", pd.to_numeric(df[col], errors="coerce"))


def passing_boundary(df: pd.DataFrame, x: str, y: str) -> pd.DataFrame:
    """For each value of ``y``: the largest ``x`` such that every completed run with ``x' <= x`` passed.

    Columns ``y``, ``x_pass_max`` (NaN if even the smallest x fails) and ``x_fail_min`` (the smallest
    failing x, NaN if none fails): the passing region's boundary lies between the two.
    """
    xs, ys, frac = pass_fraction_grid(df, x, y)
    rows = []
    for i, yv in enumerate(ys):
        best = np.nan
        fail = np.nan
        for j, xv in enumerate(xs):
            f = frac[i, j]
            if np.isnan(f):
                continue
            if f < 1.0:
                fail = xv
                break
            best = xv
        rows.append({y: yv, "x_pass_max": best, "x_fail_min": fail})
    return pd.DataFrame(rows)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_map(df: pd.DataFrame, x: str, y: str, metric: str | None, path: str | Path) -> Path:
    """Map over (x, y): the pass fraction (``metric=None``) or a metric's mean, with the 0.5-pass contour.

    Markers: circle passed, square failed criteria, cross error (did not complete).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if metric is None:
        xs, ys, z = pass_fraction_grid(df, x, y)
        label, cmap, vmin, vmax = "fraction of runs passing", "RdYlGn", 0.0, 1.0
    else:
        xs, ys, z = metric_grid(df, x, y, metric)
        label, cmap, vmin, vmax = metric, "viridis", None, None
    if len(xs) >= 2 and len(ys) >= 2:
        mesh = ax.pcolormesh(xs, ys, z, shading="nearest", cmap=cmap, vmin=vmin, vmax=vmax)
        fig.colorbar(mesh, ax=ax, label=label)
        _, _, frac = pass_fraction_grid(df, x, y)
        if np.nanmin(frac) < 0.5 < np.nanmax(frac):
            ax.contour(xs, ys, np.nan_to_num(frac, nan=0.0), levels=[0.5], colors="k", linewidths=2)
            ax.plot([], [], "k-", lw=2, label="passing boundary (50 %)")
    style = {"passed": ("o", "tab:green"), "failed": ("s", "tab:red"), "error": ("x", "k")}
    for status, (marker, color) in style.items():
        sub = df[df["status"] == status]
        if len(sub):
            ax.scatter(sub[x], sub[y], marker=marker, c=color, s=22, edgecolors="k", linewidths=0.6, label=f"{status} ({len(sub)})", zorder=3)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{df['scenario'].iloc[0]}: {'pass/fail' if metric is None else metric}")
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_line(df: pd.DataFrame, x: str, metric: str, path: str | Path) -> Path:
    """A metric against one swept parameter, marker by outcome."""
    plt = _plt()
    col = metric if metric in df.columns else METRIC_PREFIX + metric
    _need(df, [x, col])
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for status, (marker, color) in {"passed": ("o", "tab:green"), "failed": ("s", "tab:red")}.items():
        sub = df[df["status"] == status]
        ax.scatter(sub[x], sub[col], marker=marker, c=color, label=f"{status} ({len(sub)})")
    ax.set_xlabel(x)
    ax.set_ylabel(col)
    ax.set_title(f"{df['scenario'].iloc[0]}: {col.removeprefix(METRIC_PREFIX)}")
    ax.legend(fontsize="small")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_distributions(df: pd.DataFrame, metrics: Sequence[str], path: str | Path, bins: int = 20) -> Path:
    """Histograms of metrics over completed runs (passed and failed stacked), pass rate in each title."""
    plt = _plt()
    done = df[df["status"] != "error"]
    n = max(1, len(metrics))
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, m in zip(axes.flat, metrics):
        col = m if m in df.columns else METRIC_PREFIX + m
        _need(df, [col])
        v = pd.to_numeric(done[col], errors="coerce")
        ok = v[done["passed"]].dropna()
        bad = v[~done["passed"]].dropna()
        ax.hist([ok, bad], bins=bins, stacked=True, color=["tab:green", "tab:red"], label=["passed", "failed"])
        rate = 100.0 * len(ok) / max(1, len(ok) + len(bad))
        ax.set_title(f"{col.removeprefix(METRIC_PREFIX)} (pass {rate:.0f} %, n={len(v.dropna())})", fontsize="small")
        ax.legend(fontsize="x-small")
        ax.locator_params(axis="x", nbins=4)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_sweep(out_dir: str | Path, metrics: Sequence[str] | None = None) -> list[Path]:
    """Every plot that fits the sweep in ``out_dir`` (from its ``sweep.json`` and journal) into ``plots/``.

    Two or more grid parameters: pass/fail map and one map per metric over the first two, plus the
    boundary table ``boundary.csv``; one grid parameter: metric against it; sampled parameters (or several
    draws per grid point): metric distributions.
    """
    out = Path(out_dir)
    spec = orjson.loads((out / SPEC_FILE).read_bytes())
    df = read_table(out)
    if df.empty:
        raise SweepPlotError(f"sweep folder {str(out)!r} has no completed runs to plot")
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    done = df[df["status"] != "error"]
    ms = list(metrics) if metrics else [c for c in metric_columns(df) if pd.api.types.is_numeric_dtype(df[c])]
    grid = [g for g in spec["grid"] if len(spec["grid"][g]) > 1]
    made: list[Path] = []
    if len(grid) >= 2:
        x, y = grid[0], grid[1]
        made.append(plot_map(df, x, y, None, plots / "pass_map.png"))
        for m in ms:
            made.append(plot_map(df, x, y, m, plots / f"map_{m.removeprefix(METRIC_PREFIX)}.png"))
        b = passing_boundary(df, x, y)
        b.to_csv(plots / "boundary.csv", index=False)
        made.append(plots / "boundary.csv")
    elif len(grid) == 1 and len(done):
        for m in ms:
            made.append(plot_line(df, grid[0], m, plots / f"line_{m.removeprefix(METRIC_PREFIX)}.png"))
    varying = [m for m in ms if pd.to_numeric(done[m], errors="coerce").replace([np.inf, -np.inf], np.nan).nunique() > 1]
    if (spec["sample"] or spec["samples"] > 1) and varying:
        made.append(plot_distributions(df, varying, plots / "distributions.png"))
    return made
