"""The one loop every study runs on: resume, dispatch, record, tabulate.

:func:`run_jobs` takes a study's function and its :class:`~zerodyn.studies.backends.Job`
list, reads back the records a :class:`~zerodyn.studies.store.Store` already holds
(the study decides which it accepts), sends the other jobs to the backend chosen by
:func:`~zerodyn.studies.backends.make_backend`, and writes each record as it comes
back, with the study's table rebuilt now and then and at the end. The parent loads
(or builds, once) the compiled kernels before dispatching, so that workers only load
them, and connects to a Dask cluster before any file is written.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from zerodyn.errors import ClusterError
from zerodyn.files import json_safe
from zerodyn.progress import Progress, notify
from zerodyn.studies.backends import Job, check_workers, make_backend
from zerodyn.studies.store import TABLE_INTERVAL_S, Store

__all__ = ["RunOutcome", "run_jobs"]


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run_jobs` did.

    Attributes
    ----------
    records : dict of str to dict
        The record of every finished job by key: read back or computed.
    n_resumed : int
        Records read back instead of computed.
    unfinished : tuple of (str, str)
        (label, reason) of the jobs lost to the infrastructure; they have no record.
    backend : str
        The backend's name (``'serial'``, ``'loky (N workers)'``, ``'dask <address>'``).
    stopped : str or None
        Why the run stopped before every job was tried (a Dask cluster that lost its
        scheduler or its workers).
    """

    records: dict
    n_resumed: int
    unfinished: tuple
    backend: str
    stopped: str | None


def run_jobs(fn: Callable, jobs: Sequence[Job], *, workers: int | None = None,
             scheduler: str | None = None, store: Store | None = None,
             manifest: dict | None = None, accept: Callable[[Job, dict], bool] | None = None,
             table: Callable[[dict], object] | None = None, n_links: tuple = (2,),
             progress: Progress | None = None) -> RunOutcome:
    """Run ``fn(*job.args)`` for every job not already recorded in ``store``.

    Parameters
    ----------
    fn : callable
        The study's function; returns a record (a dict, JSON-serialisable after
        :func:`zerodyn.files.json_safe`) and records its own errors instead of
        raising. Module-level, so that workers can unpickle it.
    jobs : sequence of Job
        Distinct keys.
    workers : int, optional
        Local worker processes (default: the cores available; 1 runs in this process).
    scheduler : str, optional
        Address of a Dask scheduler (then ``workers`` must be None).
    store : Store, optional
        Where records are read back and written; None keeps them in memory only.
    manifest : dict, optional
        Written to the store before the first job runs.
    accept : callable, optional
        ``accept(job, record)``: whether the stored record stands for the job
        (default: every record).
    table : callable, optional
        ``table(records)`` -> DataFrame, written to the store while jobs finish and
        at the end.
    n_links : tuple of int
        The arms whose compiled kernels the jobs use (loaded by the parent first and
        once by each worker).
    progress : callable, optional
        ``progress(done, total, message=None)`` in jobs (:mod:`zerodyn.progress`);
        read-back records count as done; a cold build of the kernels comes as
        messages.

    Returns
    -------
    RunOutcome

    Raises
    ------
    SweepError
        Bad ``workers`` or ``scheduler``.
    ClusterError
        The scheduler cannot be reached or has no workers; nothing is written.
    """
    n_workers = check_workers(workers, scheduler)
    accept = accept or (lambda job, rec: True)
    records: dict = {}
    if store is not None:
        for job in jobs:
            rec = store.load(job.key, lambda rec, job=job: accept(job, rec))
            if rec is not None:
                records[job.key] = rec
    n_resumed = len(records)
    todo = [job for job in jobs if job.key not in records]
    backend = make_backend(n_workers, scheduler, len(todo), n_links=n_links)
    if todo:
        from zerodyn.model import load_kernels

        for n in n_links:
            load_kernels(progress=None if progress is None else (
                lambda done, total, message=None: notify(progress, n_resumed, len(jobs),
                                                         message)), n_links=n)
    unfinished = []
    last_write = [-math.inf]

    def flush(force=False):
        now = time.perf_counter()
        if (store is not None and table is not None
                and (force or now - last_write[0] >= TABLE_INTERVAL_S)):
            store.write_table(table(records))
            last_write[0] = now

    stopped = None
    with backend if todo else contextlib.nullcontext():
        if store is not None:
            store.prepare(manifest or {})
        notify(progress, len(records), len(jobs))
        try:
            if todo:
                outcomes = backend.run(fn, todo)
                try:
                    for job, rec, lost in outcomes:
                        if lost is not None:
                            unfinished.append((job.label, lost.splitlines()[0]))
                            continue
                        rec = json_safe(rec)[0]
                        records[job.key] = rec
                        if store is not None:
                            store.write(job.key, rec)
                        notify(progress, len(records), len(jobs))
                        flush()
                except ClusterError as exc:
                    stopped = str(exc)
                finally:
                    outcomes.close()
        finally:
            flush(force=True)
    return RunOutcome(records=records, n_resumed=n_resumed, unfinished=tuple(unfinished),
                      backend=backend.name, stopped=stopped)

