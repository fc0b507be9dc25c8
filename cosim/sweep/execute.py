"""Run a sweep: serially in this process, on a Dask ``LocalCluster`` of processes, or on an existing cluster.

The default cluster is a ``LocalCluster(processes=True, threads_per_worker=1)`` with one worker per CPU
this process may use (the co-simulation is single-threaded and fmpy's library loading is not thread-safe,
so one thread per process). ``scheduler="tcp://HOST:PORT"`` (or the Dask config key
``scheduler-address``) sends the very same tasks to an existing cluster instead; only the client changes.

Start-up: the FMU cache plugin (:class:`cosim.sweep.runner.FMUCachePlugin`) warms every worker process up
before it takes a case (imports, FMU extraction and the run function's own warm-up for the sweep's first
case, :func:`cosim.sweep.runner.warm_up`); :class:`SweepReport` holds the cluster's start time and the
warm-up's time apart from the runs'. Scheduling: the next case is submitted as soon as a run's end is seen,
before its result is fetched and journaled, so a worker waits for one worker-scheduler-client round trip
between two runs and not for the journal's writes.

Robustness: every case ends as one journal record. Failures inside a run come back as ``error`` records
(see :mod:`cosim.sweep.runner`). A worker process that dies mid-run makes Dask raise ``KilledWorker`` for
the task it was running: the client keeps at most one task per worker thread on the cluster (a client-side
queue), and the local cluster is configured with ``allowed-failures = 0``, so exactly the run in flight on
the dead worker is recorded (with that reason) and no other; the nanny restarts the worker and the sweep
continues. The queue stays on the client because the scheduler's own queuing does not keep that promise:
with ``worker-saturation`` 1.0 it holds back only "root-ish" tasks, those of a task group larger than twice
the cluster's threads, so the first tasks of a sweep (and of a group emptied between two runs) would be
sent to a busy worker, where a second task waits in the worker's queue, is listed by
``Client.processing()`` as if running, and fails with the running one when that worker dies. Restarting a sweep with the same output folder skips every case already in the journal
(``retry_errors=True`` re-runs the ``error`` ones).

:func:`run_sweep` runs a sweep's fixed set of cases; :func:`run_cases`, which it calls, also runs adaptive
studies: a ``follow`` function turns each outcome into the next cases to run (the shove envelope's
bisection, :mod:`cosim.envelope.study`). A case already in the journal is then not run again but its record
is handed to ``follow``, so an interrupted adaptive study replays its journal and continues.
"""
from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import orjson

from cosim.cpus import usable_cpus
from cosim.sweep.results import SPEC_FILE, Journal, RunRecord, ThrottledTable
from cosim.sweep.reuse import process_reuse
from cosim.sweep.runner import FMUCache, FMUCachePlugin, execute_case
from cosim.sweep.spec import Case, SweepSpec

#: Dask settings of the clusters this module creates (see the module docstring)
LOCAL_CLUSTER_CONFIG = {
    "distributed.scheduler.allowed-failures": 0,
    "distributed.scheduler.worker-saturation": 1.0,
    # no statistical profiler thread sampling the run every 10 ms (its gain was within noise on the shared machine)
    "distributed.worker.profile.enabled": False,
}


#: thread-pool sizes of the numeric libraries, set to 1 in the local cluster's worker processes
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def default_workers() -> int:
    """Worker count for a local cluster: the CPUs this process may run on."""
    return usable_cpus()


def local_cluster(n_workers: int | None = None, **kwargs: Any) -> Any:
    """A ``LocalCluster`` of single-threaded worker processes with this module's failure settings."""
    import dask
    from distributed import LocalCluster

    n = n_workers or default_workers()
    # the workers import the same code as this process, installed or not (a source checkout on sys.path)
    root = str(Path(__file__).resolve().parents[2])
    path = os.environ.get("PYTHONPATH", "")
    env = {"PYTHONPATH": root + (os.pathsep + path if path else "")}
    # one thread per worker process: a BLAS or OpenMP pool per worker would put several busy threads on each
    # core the workers already fill (the runs' matrices are small; their products do not use the pool)
    env.update({name: "1" for name in THREAD_ENV})
    env.update(kwargs.pop("env", {}))
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=kwargs.pop("dashboard_address", None),
            silence_logs=kwargs.pop("silence_logs", logging.ERROR),
            env=env,
            **kwargs,
        )


@dataclass
class SweepReport:
    """What a sweep did: counts, wall time, the output folder and the records of the runs it made."""

    out_dir: Path
    total: int
    skipped: int
    ran: int = 0
    passed: int = 0
    failed: int = 0
    errors: int = 0
    wall_s: float = 0.0
    #: start-up inside ``wall_s`` on Dask: starting the sweep's own cluster (0 with a given client or
    #: scheduler) and the workers' FMU shipping and warm-up (:func:`cosim.sweep.runner.warm_up`)
    cluster_start_s: float = 0.0
    warm_up_s: float = 0.0
    records: list[RunRecord] = field(default_factory=list)

    def add(self, rec: RunRecord) -> None:
        self.ran += 1
        self.records.append(rec)
        if rec.status == "passed":
            self.passed += 1
        elif rec.status == "failed":
            self.failed += 1
        else:
            self.errors += 1

    def summary(self) -> str:
        return (f"{self.total} cases: {self.skipped} already done, {self.ran} run in {self.wall_s:.1f} s "
                f"({self.passed} passed, {self.failed} failed criteria, {self.errors} errors)")


def _progress(total: int | None, initial_note: str, enabled: bool, desc: str = "sweep") -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{desc}{initial_note}", unit="run", disable=not enabled, dynamic_ncols=True)


def _write_spec(out_dir: Path, spec: SweepSpec, run_fn: str) -> None:
    data = spec.to_dict()
    data["run_function"] = run_fn
    (out_dir / SPEC_FILE).write_bytes(orjson.dumps(data, option=orjson.OPT_INDENT_2))


def _killed_record(case: Case, exc: BaseException, worker: str) -> RunRecord:
    name = type(exc).__name__
    if name == "KilledWorker":
        reason = f"worker process died during the run ({name}: {exc})"
    else:
        reason = f"the run's task failed outside the run function ({name}: {exc})"
    return RunRecord(case_id=case.case_id, scenario=case.scenario, index=case.index, sample=case.sample,
                     params=dict(case.params), status="error", reason=reason[:600], worker=worker)


def pending_cases(cases: Sequence[Case], out_dir: str | Path, retry_errors: bool = False) -> list[Case]:
    """Cases without a journal record in ``out_dir`` (plus those recorded as errors if ``retry_errors``)."""
    done = Journal(out_dir).latest()
    return [c for c in cases if c.case_id not in done or (retry_errors and done[c.case_id].status == "error")]


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    run_fn: str = "cosim.sweep.adapter:run_cosim",
    fmus: Mapping[str, str | Path] | None = None,
    serial: bool = False,
    client: Any = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    mcap: bool = False,
    retry_errors: bool = False,
    progress: bool = True,
    table_period_s: float = 5.0,
    timeout_s: float | None = None,
    on_record: Callable[[RunRecord], None] | None = None,
) -> SweepReport:
    """Expand ``spec``, run every case not yet done in ``out_dir``, journal each outcome, write the table.

    Parameters
    ----------
    run_fn: ``"module:function"`` of the run function (importable on the workers).
    fmus: FMU files (name -> path) to ship to workers and extract once per worker process.
    serial: run in this process, one case after another (the reference for the parallel result).
    client / scheduler / n_workers: an existing ``distributed.Client``; else the address of a running
        scheduler; else a new local cluster of ``n_workers`` processes (default: one per CPU).
    mcap: write one MCAP log per run to ``out_dir/mcap/<scenario>-<case_id>.mcap``.
    timeout_s: wall-clock limit per run on Dask (the worker is restarted, the run recorded as an error);
        not enforced in serial mode.
    on_record: called in this process with each record as soon as it is journaled.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_spec(out, spec, run_fn)
    return run_cases(spec.expand(), out, run_fn=run_fn, fmus=fmus, serial=serial, client=client,
                     scheduler=scheduler, n_workers=n_workers, mcap=mcap, retry_errors=retry_errors,
                     progress=progress, table_period_s=table_period_s, timeout_s=timeout_s, on_record=on_record)


#: an adaptive study's next step: the cases to run after one case's outcome (a new or a journaled record)
FollowUp = Callable[[RunRecord], Sequence[Case]]


class _Feed:
    """The cases still to run: the given ones, then whatever ``follow`` derives from each outcome.

    A case already in the journal when the run started (``done``) is not run again: its record is handed
    to ``follow`` as if it had just finished, so an adaptive study replays its journal and resumes where it
    was interrupted.
    """

    def __init__(self, cases: Sequence[Case], done: Mapping[str, RunRecord], retry_errors: bool,
                 follow: FollowUp | None, report: SweepReport):
        self.queue = list(cases)
        self.done, self.retry_errors, self.follow, self.report = done, retry_errors, follow, report
        self.requested = {c.case_id for c in self.queue}
        report.total = len(self.queue)

    def after(self, rec: RunRecord) -> None:
        """Queue the follow-up cases of ``rec``."""
        if self.follow is None:
            return
        for c in self.follow(rec):
            if c.case_id in self.requested:
                raise ValueError(f"follow-up case {c.case_id} ({dict(c.params)}) was already requested: an adaptive "
                                 "study must ask for each case once")
            self.requested.add(c.case_id)
            self.queue.append(c)
            self.report.total += 1

    def take(self) -> Case | None:
        """The next case to run (journaled ones are skipped and followed up), or None when there is none."""
        while self.queue:
            c = self.queue.pop(0)
            prev = self.done.get(c.case_id)
            if prev is not None and not (self.retry_errors and prev.status == "error"):
                self.report.skipped += 1
                self.after(prev)
                continue
            return c
        return None


def run_cases(
    cases: Sequence[Case],
    out_dir: str | Path,
    *,
    run_fn: str = "cosim.sweep.adapter:run_cosim",
    fmus: Mapping[str, str | Path] | None = None,
    serial: bool = False,
    client: Any = None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    mcap: bool = False,
    retry_errors: bool = False,
    progress: bool = True,
    table_period_s: float = 5.0,
    timeout_s: float | None = None,
    on_record: Callable[[RunRecord], None] | None = None,
    follow: FollowUp | None = None,
    desc: str = "sweep",
) -> SweepReport:
    """Run ``cases`` (and, with ``follow``, the cases it derives from each outcome: an adaptive study such as
    the shove envelope's bisection) with the journal, table, FMU cache and executors of :func:`run_sweep`,
    whose parameters these are. Cases already journaled in ``out_dir`` are skipped (and followed up)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = SweepReport(out_dir=out, total=0, skipped=0)
    feed = _Feed(cases, Journal(out).latest(), retry_errors, follow, report)
    journal = Journal(out)
    table = ThrottledTable(out, table_period_s)
    mcap_dir = str(out / "mcap") if mcap else None
    if mcap_dir:
        Path(mcap_dir).mkdir(exist_ok=True)
    cache = FMUCache.from_files(fmus or {})
    t0 = time.perf_counter()
    if follow is None:  # a fixed set of cases: the progress bar knows its length
        total: int | None = len(pending_cases(cases, out, retry_errors))
        before = len(cases) - total
    first = feed.take()  # replays what the journal holds; None: nothing left to run
    if follow is not None:
        total, before = None, report.skipped
    note = f" ({before} done before)" if before else ""

    def record(rec: RunRecord, bar: Any) -> None:
        journal.append(rec)
        report.add(rec)
        bar.update(1)
        bar.set_postfix(failed=report.failed, errors=report.errors, refresh=False)
        table.touch()
        if on_record is not None:
            on_record(rec)
        feed.after(rec)

    pending_first = [first]

    def take() -> Case | None:
        if pending_first:
            return pending_first.pop()
        return feed.take()

    try:
        with _progress(total, note, progress, desc) as bar:
            if serial:
                while (case := take()) is not None:
                    record(execute_case(case, run_fn, mcap_dir, cache), bar)
            elif first is not None:
                _run_dask(take, run_fn, mcap_dir, cache, client, scheduler, n_workers, lambda r: record(r, bar),
                          timeout_s, report)
    finally:  # also on Ctrl-C: the table then holds every journaled run
        report.wall_s = time.perf_counter() - t0
        table.flush()
        if serial:  # the instances this process kept refer to the cache's folders, deleted next
            process_reuse().release()
        cache.cleanup()
    return report


def _enforce_timeout(client: Any, keys: set, first_seen: dict, timed_out: dict, timeout_s: float) -> None:
    """Restart the worker of any task that has been on a worker longer than ``timeout_s`` (wall clock).

    The time counts from when the task is first seen assigned to a worker (with the client-side queue of
    one task per thread, that is when it starts; on a worker the nanny has just restarted, the task may
    first wait for that worker's warm-up, about a second). The restart makes the scheduler raise
    ``KilledWorker``.
    """
    now = time.monotonic()
    running = {}
    for addr, ks in client.processing().items():
        for k in ks:
            if k in keys:
                running[k] = addr
                first_seen.setdefault(k, now)
    for k in list(first_seen):
        if k not in running:
            del first_seen[k]
    stale = {running[k] for k, t in first_seen.items() if now - t > timeout_s and k not in timed_out}
    if not stale:
        return
    for k, t in first_seen.items():
        if running.get(k) in stale:
            timed_out[k] = now - t
    try:
        client.restart_workers(sorted(stale))
    except Exception as exc:  # noqa: BLE001 - e.g. workers without a nanny cannot be restarted
        logging.getLogger(__name__).warning("could not restart timed-out workers %s: %s", sorted(stale), exc)


def _run_dask(
    take: Callable[[], Case | None],
    run_fn: str,
    mcap_dir: str | None,
    cache: FMUCache,
    client: Any,
    scheduler: str | None,
    n_workers: int | None,
    record: Callable[[RunRecord], None],
    timeout_s: float | None = None,
    report: SweepReport | None = None,
) -> None:
    """Run every case ``take`` hands out on Dask (module docstring), calling ``record`` with each outcome."""
    import dask
    from distributed import Client, wait

    own_cluster = None
    own_client = None
    t0 = time.perf_counter()
    if client is None:
        address = scheduler or dask.config.get("scheduler-address", None)
        if address:
            own_client = client = Client(address)
        else:
            own_cluster = local_cluster(n_workers)
            own_client = client = Client(own_cluster)
            client.wait_for_workers(len(own_cluster.workers))  # the warm-up below then covers all of them
    try:
        t1 = time.perf_counter()
        first = take()
        if first is None:
            return
        # every worker (also one the nanny restarts later) is warmed up for the first case before it runs one
        client.register_plugin(FMUCachePlugin(cache.fmu_bytes, run_fn, first), name=FMUCachePlugin.name)
        if report is not None:
            report.cluster_start_s = t1 - t0 if own_client is not None else 0.0
            report.warm_up_s = time.perf_counter() - t1
        held = [first]
        futures: dict[str, tuple[Any, Case]] = {}
        pending: set = set()
        first_seen: dict[str, float] = {}
        timed_out: dict[str, float] = {}

        def next_case() -> Case | None:
            return held.pop() if held else take()

        def top_up() -> None:
            # client-side queue: at most one task per worker thread is on the cluster, so a worker that dies
            # takes exactly its running case with it, and a timeout measures the run, not time in a queue
            slots = max(1, sum(client.nthreads().values())) - len(pending)
            while slots > 0:
                case = next_case()
                if case is None:
                    break
                fut = client.submit(execute_case, case, run_fn, mcap_dir, key=f"robot3-run-{case.case_id}",
                                    pure=False, priority=-case.index)
                futures[fut.key] = (fut, case)
                pending.add(fut)
                slots -= 1

        top_up()
        while pending:
            try:
                wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished within the poll period
                pass
            done = sorted((f for f in pending if f.done()), key=lambda f: futures[f.key][1].index)
            pending.difference_update(done)
            # the freed workers get their next cases first; fetching, journaling (fsync) and the follow-ups of
            # these results come after. An adaptive study's follow-ups join the end of the feed, so taking the
            # next cases before recording these ones hands out the same cases in the same order
            top_up()
            finished = [f for f in done if f.status == "finished"]
            results = dict(zip((f.key for f in finished), client.gather(finished, errors="skip"))) if finished else {}
            for fut in done:
                case = futures.pop(fut.key)[1]
                if fut.status == "finished":  # (fetched again only if its data was lost since)
                    record(results[fut.key] if fut.key in results else fut.result())
                else:
                    exc = fut.exception()
                    last = getattr(exc, "last_worker", None)
                    worker = str(getattr(last, "name", "") or getattr(last, "address", ""))
                    rec = _killed_record(case, exc, worker)
                    if fut.key in timed_out:
                        rec.reason = f"timed out after {timed_out[fut.key]:.0f} s (worker restarted); " + rec.reason
                    record(rec)
                fut.release()
            top_up()  # follow-up cases of an adaptive study, queued by record()
            if timeout_s is not None and pending:
                _enforce_timeout(client, {f.key for f in pending}, first_seen, timed_out, timeout_s)
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
