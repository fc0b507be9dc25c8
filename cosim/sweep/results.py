"""Sweep results: an append-only run journal and the results table derived from it.

Every finished run (passed, failed its criteria, or errored) is appended at once to ``runs.jsonl`` in the
output folder, one JSON object per line, flushed and fsync'ed, so a killed sweep loses nothing but the runs
in flight; a torn last line is ignored on reading. The journal is the source of truth for restarts: a case
whose id is in it is done. ``results.parquet`` (and ``results.csv``) is the same data as one flat table,
one row per run: ``case_id, scenario, index, sample, status, passed, reason, duration_s, worker, mcap``,
then every parameter under its own name, then every metric as ``metric.<name>``. It is rewritten from the
journal periodically during the sweep and at its end (``write_table``).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import orjson
import pandas as pd

JOURNAL = "runs.jsonl"
TABLE_PARQUET = "results.parquet"
TABLE_CSV = "results.csv"
SPEC_FILE = "sweep.json"
METRIC_PREFIX = "metric."

#: run outcomes: the scenario's criteria held / did not hold / the run did not complete
STATUSES = ("passed", "failed", "error")


_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _encode(v: Any) -> Any:
    """JSON has no inf/NaN: store non-finite floats as the strings "inf", "-inf", "nan"."""
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def _decode(v: Any) -> Any:
    if v is None:
        return math.nan
    return _NONFINITE.get(v, v) if isinstance(v, str) else v


@dataclass
class RunRecord:
    """The outcome of one case (small: this is what a worker sends back)."""

    case_id: str
    scenario: str
    index: int
    sample: int
    params: dict[str, Any]
    status: str
    reason: str = ""
    metrics: dict[str, Any] | None = None
    duration_s: float = float("nan")
    worker: str = ""
    mcap: str | None = None

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"RunRecord.status must be one of {STATUSES}, got {self.status!r}")

    def to_json(self) -> dict[str, Any]:
        return {
            "case_id": self.case_id,
            "scenario": self.scenario,
            "index": self.index,
            "sample": self.sample,
            "status": self.status,
            "reason": self.reason,
            "duration_s": self.duration_s,
            "worker": self.worker,
            "mcap": self.mcap,
            "params": self.params,
            "metrics": {k: _encode(v) for k, v in (self.metrics or {}).items()},
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "RunRecord":
        return cls(
            case_id=d["case_id"],
            scenario=d["scenario"],
            index=int(d["index"]),
            sample=int(d["sample"]),
            params=dict(d["params"]),
            status=d["status"],
            reason=d.get("reason", ""),
            metrics={k: _decode(v) for k, v in (d.get("metrics") or {}).items()},
            duration_s=float("nan") if d.get("duration_s") is None else float(d["duration_s"]),
            worker=d.get("worker", ""),
            mcap=d.get("mcap"),
        )


class Journal:
    """Append-only JSON-lines log of run records in ``out_dir/runs.jsonl``."""

    def __init__(self, out_dir: str | Path) -> None:
        self.path = Path(out_dir) / JOURNAL
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def append(self, rec: RunRecord) -> None:
        """Append one record durably (flush + fsync) before returning."""
        line = orjson.dumps(rec.to_json(), option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS) + b"\n"
        with open(self.path, "ab") as f:
            # a previous process killed mid-write may have left a torn line: start on a fresh one
            if f.tell() > 0:
                with open(self.path, "rb") as r:
                    r.seek(-1, os.SEEK_END)
                    if r.read(1) != b"\n":
                        f.write(b"\n")
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def __iter__(self) -> Iterator[RunRecord]:
        if not self.path.exists():
            return
        with open(self.path, "rb") as f:
            for raw in f:
                raw = raw.strip()
                if not raw:
                    continue
                try:
                    yield RunRecord.from_json(orjson.loads(raw))
                except (orjson.JSONDecodeError, KeyError, ValueError):
                    continue  # torn line of a killed writer

    def latest(self) -> dict[str, RunRecord]:
        """The last record of every case id (a retried case's newest outcome wins)."""
        return {r.case_id: r for r in self}


def records_to_frame(records: Iterable[RunRecord]) -> pd.DataFrame:
    """One row per record; parameters under their own names, metrics as ``metric.<name>``."""
    rows = []
    for r in records:
        row: dict[str, Any] = {
            "case_id": r.case_id,
            "scenario": r.scenario,
            "index": r.index,
            "sample": r.sample,
            "status": r.status,
            "passed": r.status == "passed",
            "reason": r.reason,
            "duration_s": r.duration_s,
            "worker": r.worker,
            "mcap": r.mcap or "",
        }
        row.update(r.params)
        row.update({METRIC_PREFIX + k: v for k, v in (r.metrics or {}).items()})
        rows.append(row)
    df = pd.DataFrame(rows)
    if not df.empty:
        df = df.sort_values("index", kind="stable").reset_index(drop=True)
    return df


def write_table(out_dir: str | Path) -> pd.DataFrame:
    """Rewrite ``results.parquet`` and ``results.csv`` from the journal (atomically: temp file + rename)."""
    out = Path(out_dir)
    df = records_to_frame(Journal(out).latest().values())
    for name, writer in ((TABLE_PARQUET, lambda p: df.to_parquet(p, index=False)), (TABLE_CSV, lambda p: df.to_csv(p, index=False))):
        tmp = out / f".{name}.tmp"
        writer(tmp)
        os.replace(tmp, out / name)
    return df


def read_table(out_dir: str | Path) -> pd.DataFrame:
    """The results table of a sweep folder (from the journal, so it is current even mid-sweep)."""
    return records_to_frame(Journal(out_dir).latest().values())


def metric_columns(df: pd.DataFrame) -> list[str]:
    """Names of the metric columns of a results table."""
    return [c for c in df.columns if c.startswith(METRIC_PREFIX)]


class ThrottledTable:
    """Rewrites the table at most every ``period_s`` seconds (and on ``flush``)."""

    def __init__(self, out_dir: str | Path, period_s: float = 5.0) -> None:
        self.out_dir = Path(out_dir)
        self.period_s = period_s
        self._last = time.monotonic()

    def touch(self) -> None:
        if time.monotonic() - self._last >= self.period_s:
            self.flush()

    def flush(self) -> pd.DataFrame:
        self._last = time.monotonic()
        return write_table(self.out_dir)
