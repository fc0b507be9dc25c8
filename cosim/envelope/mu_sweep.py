"""The shove envelope over the ground's friction coefficient: one envelope study per ``plant.mu``, compared
as the share of each direction's physical limit (docs/cosimulation.md, "Shove envelope").

``robot3 envelope shove --mu 0.5,0.6,...`` runs :func:`cosim.envelope.study.run_envelope` once per value into
``OUT/mu-<value>/`` (each resumable on its own) and then :func:`write_mu_sweep` joins their tables:
``OUT/envelope_mu.csv`` (one row per coefficient and direction: the force withstood, the physical limit at
that coefficient, their ratio, what gave way) and ``OUT/envelope_mu.png`` (the ratio against the direction,
one line per coefficient, beside the 60 % goal). The physical limit scales with mu where sliding limits it
(mu m g) and not where tipping does, so the ratio is what compares across coefficients.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

MU_CSV, MU_PLOT = "envelope_mu.csv", "envelope_mu.png"
#: the columns of envelope_mu.csv, after mu (from each study's envelope table)
COLUMNS = ("direction_deg", "withstood_N", "first_failing_N", "limit_N", "limited_by", "fraction_of_limit",
           "limiting")


class MuSweepError(ValueError):
    """A friction sweep that cannot run as asked (the message names the option and the fix)."""


def parse_mu_list(text: str) -> list[float]:
    """``"0.5,0.6"`` -> [0.5, 0.6]: finite coefficients > 0, each once, in the given order."""
    vals = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise MuSweepError(f"--mu {text!r}: {part!r} is not a number; give coefficients like 0.5,0.6,0.8") from None
        if not (math.isfinite(v) and v > 0):
            raise MuSweepError(f"--mu {text!r}: {part.strip()} must be a finite friction coefficient > 0")
        if v in vals:
            raise MuSweepError(f"--mu {text!r}: {part.strip()} is given twice")
        vals.append(v)
    return vals


def mu_dir(out: str | Path, mu: float) -> Path:
    """The folder of the study at coefficient ``mu``."""
    return Path(out) / f"mu-{mu:g}"


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """An envelope table (``envelope.csv``) with its numeric columns as floats."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("direction_deg", "withstood_N", "first_failing_N", "limit_N", "fraction_of_limit"):
            r[k] = float(r[k]) if r.get(k) not in (None, "") else float("nan")
    return rows


def write_mu_sweep(tables: Mapping[float, Sequence[Mapping[str, Any]]], out: str | Path,
                   goal: float = 0.6, plot: bool = True) -> list[Path]:
    """``envelope_mu.csv`` and (with ``plot``) ``envelope_mu.png`` from the envelope tables by coefficient."""
    out = Path(out)
    rows = [{"mu": mu, **{k: r[k] for k in COLUMNS}} for mu, tab in tables.items() for r in tab]
    if not rows:
        raise MuSweepError("the friction sweep has no envelope rows to write")
    with open(out / MU_CSV, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["mu", *COLUMNS])
        w.writeheader()
        w.writerows(rows)
    files = [out / MU_CSV]
    if plot:
        files.append(plot_mu_sweep(tables, out / MU_PLOT, goal))
    return files


def plot_mu_sweep(tables: Mapping[float, Sequence[Mapping[str, Any]]], path: str | Path, goal: float = 0.6) -> Path:
    """The share of the physical limit withstood against the direction, one line per coefficient."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for mu, tab in sorted(tables.items()):
        ang = [float(r["direction_deg"]) for r in tab]
        share = [100.0 * float(r["fraction_of_limit"]) for r in tab]
        ax.plot(ang, share, "o-", lw=1.5, label=f"mu = {mu:g} (worst {min(share):.0f} %)")
    ax.axhline(100.0 * goal, color="0.4", ls="--", lw=1.0, label=f"goal {100 * goal:.0f} % of the limit")
    ax.set_xlabel("shove direction (deg, 0 = front +x, 90 = left +y)")
    ax.set_ylabel("force withstood / physical limit (%)")
    ax.set_xticks(range(0, 360, 45))
    ax.set_ylim(0, 105)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower center", ncol=3)  # the shares lie above 25 %: the band below is free
    ax.set_title("Shove envelope over the ground's friction coefficient")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
