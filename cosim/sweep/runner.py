"""One sweep case on one worker: FMU cache, run context, and the error capture that turns any failure into a record.

``execute_case`` is the function Dask runs. It never raises for a failure of the run itself: an exception
from the co-simulation (FMU error, plant solver failure, invalid parameter), a non-finite metric or a
summary without a verdict becomes a :class:`RunRecord` with ``status="error"`` and the reason. Only the
death of the worker process escapes it; the executor records that one (``KilledWorker``).

FMUs: :class:`FMUCache` extracts each FMU once per worker process (through :mod:`cosim.fmu_cache`), into the
worker's local directory, and hands the extracted folders to every run on that worker (the co-simulation
re-instantiates from them).
It is installed on Dask workers as a :class:`distributed.WorkerPlugin` that carries the FMU files' bytes,
so workers of a remote cluster need the Python packages but not this machine's build folder.

Warm-up: the same plugin prepares each worker process when it starts (and again when the nanny restarts
it), before the worker takes its first case: it imports the run function's module, extracts the FMUs and,
if the run function carries a ``warm_up(case, ctx)`` attribute, calls it with one of the sweep's cases
(:func:`cosim.sweep.adapter.warm_up_cosim` runs that case for a few macro steps, which imports everything a
run imports and leaves the plant and FMU instances the worker keeps, :mod:`cosim.sweep.reuse`). Whatever
the warm-up does, a run's results are those of a fresh process; a failed warm-up is logged and kept in
:attr:`FMUCachePlugin.warm`, and the runs then pay the set-up themselves.
"""
from __future__ import annotations

import importlib
import math
import os
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from cosim.fmu_cache import ExtractedFmus
from cosim.sweep.results import RunRecord
from cosim.sweep.spec import Case

#: the name the FMU cache plugin is registered under on Dask workers
PLUGIN_NAME = "robot3-fmu-cache"
#: longest failure reason kept in the table (the head of the message and the innermost frame)
MAX_REASON = 600


class SweepRunError(RuntimeError):
    """The run function returned something that is not a usable summary."""


@dataclass(frozen=True)
class RunContext:
    """What a run function gets besides the case: extracted FMUs, a scratch folder, an optional MCAP path."""

    fmus: Mapping[str, Path]  # FMU file name (e.g. "fmi2/PostureController.fmu") -> extracted folder
    tmpdir: Path  # private scratch folder of this run, inside the worker's local directory
    mcap_path: Path | None  # where to write this run's MCAP log, or None for no log
    worker: str
    reuse: bool = True  # the run may use the instances the worker keeps between runs (cosim.sweep.reuse)


#: a run function: (case, context) -> summary mapping with at least "passed" (bool) and "metrics" (mapping);
#: it may carry a ``warm_up`` attribute, a :data:`WarmUpFunction` (see :func:`warm_up`)
RunFunction = Callable[[Case, RunContext], Mapping[str, Any]]
#: a run function's warm-up: (a case of the sweep, context) -> None; prepares what the runs of this process
#: need (imports, kept instances) and must leave every later run's results unchanged
WarmUpFunction = Callable[[Case, RunContext], None]


@dataclass
class WarmUp:
    """What :func:`warm_up` did in one process: its steps in order, their wall time, the error if one failed."""

    worker: str
    steps: list[str]
    seconds: float
    error: str = ""


class FMUCache:
    """FMU archives (as bytes, so they travel to remote workers) and their folders, extracted once per
    process into ``<root>/fmus`` by :class:`cosim.fmu_cache.ExtractedFmus`."""

    def __init__(self, fmu_bytes: Mapping[str, bytes] | None = None) -> None:
        self.fmu_bytes = dict(fmu_bytes or {})
        self.root: Path | None = None
        self.folders: dict[str, Path] = {}
        self._extracted: ExtractedFmus | None = None

    @property
    def extractions(self) -> int:
        """How many archives this process extracted (checked by the tests)."""
        return 0 if self._extracted is None else self._extracted.extractions

    @classmethod
    def from_files(cls, files: Mapping[str, str | Path]) -> "FMUCache":
        """Read FMU files (name -> path) into a cache; raises FileNotFoundError naming the missing file."""
        data = {}
        for name, path in files.items():
            p = Path(path)
            if not p.is_file():
                raise FileNotFoundError(f"FMU {name!r} not found at {str(p)!r}; run `robot3 build` first")
            data[name] = p.read_bytes()
        return cls(data)

    def setup_root(self, local_directory: str | Path, process_tempdir: bool = True) -> None:
        """Use ``local_directory`` for extracted FMUs and run folders (and, if ``process_tempdir``, as this
        process's temporary-file folder: on a Dask worker, everything a run writes stays in its local directory)."""
        self.root = Path(local_directory) / "robot3-sweep"
        (self.root / "tmp").mkdir(parents=True, exist_ok=True)
        self._extracted = ExtractedFmus(self.root / "fmus")
        if process_tempdir:
            tempfile.tempdir = str(self.root / "tmp")
            os.environ["TMPDIR"] = tempfile.tempdir

    def cleanup(self) -> None:
        """Delete the extracted FMUs and run folders (the serial executor's cache, at the end of a sweep)."""
        if self.root is not None:
            import shutil

            shutil.rmtree(self.root.parent if self.root.parent.name.startswith("robot3-sweep-") else self.root,
                          ignore_errors=True)
            self.root = None
            self.folders.clear()

    def get(self) -> dict[str, Path]:
        """Every FMU's extracted folder, extracting those not yet extracted in this process."""
        if self.root is None:  # outside Dask: a private folder, the process's tempdir left alone
            self.setup_root(tempfile.mkdtemp(prefix="robot3-sweep-"), process_tempdir=False)
        assert self._extracted is not None
        for name, data in self.fmu_bytes.items():
            if name not in self.folders:
                self.folders[name] = self._extracted.folder(data, name)
        return dict(self.folders)


try:
    from distributed import WorkerPlugin
except ImportError:  # pragma: no cover - dask[distributed] is a dependency
    WorkerPlugin = object  # type: ignore[misc,assignment]


class FMUCachePlugin(WorkerPlugin):  # type: ignore[misc]
    """Dask worker plugin: one :class:`FMUCache` per worker process, rooted in the worker's local directory,
    and the warm-up of that process (module docstring) when ``run_fn`` is given.

    ``warm_case``: the case the run function's own warm-up prepares for (one of the sweep's cases, usually
    its first). The warm-up runs in the worker's task thread, the thread its runs use; ``warm`` holds its
    :class:`WarmUp` once it is done (None without ``run_fn``).
    """

    name = PLUGIN_NAME

    def __init__(self, fmu_bytes: Mapping[str, bytes], run_fn: str | None = None,
                 warm_case: Case | None = None) -> None:
        self.cache = FMUCache(fmu_bytes)
        self.run_fn = run_fn
        self.warm_case = warm_case
        self.warm: WarmUp | None = None

    async def setup(self, worker: Any) -> None:
        self.cache.setup_root(worker.local_directory)
        if self.run_fn is None:
            return
        import asyncio

        executor = worker.executors["default"]
        self.warm = await asyncio.get_running_loop().run_in_executor(
            executor, warm_up, self.cache, self.run_fn, self.warm_case, str(worker.name))
        if self.warm.error:
            import logging

            logging.getLogger(__name__).warning("warm-up of worker %s failed after %s: %s", worker.name,
                                                self.warm.steps, self.warm.error)


def _current_cache(local: FMUCache | None) -> tuple[FMUCache, str]:
    """The FMU cache of the calling Dask worker (its plugin), else ``local``, and the worker's name."""
    try:
        from distributed import get_worker

        w = get_worker()
    except (ImportError, ValueError):
        w = None
    if w is not None:
        plugin = w.plugins.get(PLUGIN_NAME)
        if plugin is not None:
            return plugin.cache, str(w.name)
        raise SweepRunError(f"Dask worker {w.name} has no {PLUGIN_NAME!r} plugin; submit cases through run_sweep")
    if local is None:
        raise SweepRunError("execute_case outside Dask needs its FMU cache (local_fmus)")
    return local, f"serial-{os.getpid()}"


def resolve(path: str) -> RunFunction:
    """Import ``"package.module:function"``; raises ValueError naming the path on a bad spec."""
    mod, sep, attr = path.partition(":")
    if not sep or not mod or not attr:
        raise ValueError(f"run function {path!r}: write it as 'package.module:function'")
    fn = getattr(importlib.import_module(mod), attr, None)
    if not callable(fn):
        raise ValueError(f"run function {path!r}: {attr!r} is not a callable of {mod!r}")
    return fn  # type: ignore[no-any-return]


def warm_up(cache: FMUCache, run_fn: str, case: Case | None, worker: str) -> WarmUp:
    """Prepare this process for the runs of ``run_fn``: import it, extract the FMUs of ``cache`` and, with a
    ``case``, call the run function's ``warm_up`` attribute if it has one. Never raises: a failure ends the
    warm-up and is returned in :attr:`WarmUp.error` (the runs then report their own errors)."""
    t0 = time.perf_counter()
    steps: list[str] = []
    error = ""
    try:
        fn = resolve(run_fn)
        steps.append("import")
        fmus = cache.get()
        steps.append("fmus")
        hook = getattr(fn, "warm_up", None)
        if case is not None and callable(hook):
            assert cache.root is not None
            tmp = Path(tempfile.mkdtemp(dir=cache.root / "tmp", prefix="warm-up-"))
            try:
                hook(case, RunContext(fmus=fmus, tmpdir=tmp, mcap_path=None, worker=worker))
            finally:
                import shutil

                shutil.rmtree(tmp, ignore_errors=True)
            steps.append("run function")
    except Exception as exc:  # noqa: BLE001 - a failed warm-up only leaves the set-up to the first run
        error = _reason(exc)
    return WarmUp(worker=worker, steps=steps, seconds=time.perf_counter() - t0, error=error)


def _reason(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    msg = f"{type(exc).__name__}: {exc}"
    if len(msg) > MAX_REASON - len(where):
        msg = msg[: MAX_REASON - len(where) - 3] + "..."
    return msg + where


def _check_summary(summary: Any) -> tuple[bool, dict[str, Any], list[str]]:
    """(verdict, metrics as plain numbers, names of NaN metrics); raises SweepRunError on a malformed summary.

    Infinite metrics are valid values (e.g. a return time when the body never returned); NaN is not.
    """
    if not isinstance(summary, Mapping) or "passed" not in summary:
        raise SweepRunError(f"the run function returned {type(summary).__name__} without a 'passed' verdict")
    metrics = dict(summary.get("metrics") or {})
    nan = []
    for k, v in metrics.items():
        if isinstance(v, bool) or isinstance(v, str):
            continue
        if v is None:
            v = float("nan")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise SweepRunError(f"metric {k!r} is {type(v).__name__}, not a number, bool or string") from None
        if math.isnan(f):
            nan.append(k)
        metrics[k] = int(v) if isinstance(v, int) else f
    return bool(summary["passed"]), metrics, sorted(nan)


def execute_case(
    case: Case,
    run_fn: str,
    mcap_dir: str | None = None,
    local_fmus: FMUCache | None = None,
) -> RunRecord:
    """Run one case with the run function ``run_fn`` ("module:function") and return its record.

    On a Dask worker the FMUs come from the worker's plugin; in serial mode from ``local_fmus``.
    """
    t0 = time.perf_counter()
    cache, worker = _current_cache(local_fmus)
    base = dict(case_id=case.case_id, scenario=case.scenario, index=case.index, sample=case.sample,
                params=dict(case.params), worker=worker)
    mcap_path = Path(mcap_dir) / f"{case.scenario}-{case.case_id}.mcap" if mcap_dir else None
    try:
        fn = resolve(run_fn)
        fmus = cache.get()
        assert cache.root is not None
        tmp = Path(tempfile.mkdtemp(dir=cache.root / "tmp", prefix=f"run-{case.case_id}-"))
        try:
            summary = fn(case, RunContext(fmus=fmus, tmpdir=tmp, mcap_path=mcap_path, worker=worker))
        finally:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
        passed, metrics, nan = _check_summary(summary)
        mcap = str(mcap_path) if mcap_path is not None and mcap_path.exists() else None
        if summary.get("error"):  # the run did not complete (FMU error, NaN signal, plant solver failure)
            status, reason = "error", str(summary["error"])[:MAX_REASON]
        elif nan:
            status, reason = "error", f"NaN metrics {nan}: the run diverged or could not be evaluated"
        elif passed:
            status, reason = "passed", ""
        else:
            status, reason = "failed", str(summary.get("reason") or "scenario criteria not met")[:MAX_REASON]
        return RunRecord(**base, status=status, reason=reason, metrics=metrics,
                         duration_s=time.perf_counter() - t0, mcap=mcap)
    except Exception as exc:  # noqa: BLE001 - every failure of a run is data, not a crash of the sweep
        return RunRecord(**base, status="error", reason=_reason(exc), duration_s=time.perf_counter() - t0)
