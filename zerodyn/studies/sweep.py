"""Parameter sweeps: the zero-dynamics study and the task over a grid of parameters.

:func:`run_sweep` (and :func:`sweep`, its table) runs one case
(:mod:`zerodyn.studies.case`) for every point of a grid (:mod:`zerodyn.studies.grid`)
on the study runner (:mod:`zerodyn.studies.runner`): serially, on a local process
pool or on a Dask cluster (:mod:`zerodyn.studies.backends`), with the records, the
table and the manifest in an output folder (:mod:`zerodyn.studies.store`). Invalid
input is refused before anything runs or is written.

Re-running the same sweep resumes: a case whose record exists, matches its
parameters and was computed with the same settings (``points``, ``simulate``,
``sampled_points``) is not run again. **Failed cases are not retried** by default:
a case fails because its own computation raised (an unreachable pose, a
non-converging inverse), which a re-run would repeat; pass ``retry_failed=True`` or
delete ``DIR/cases/<digest>.json`` to run it again. A case lost to the
infrastructure (a worker process died, the scheduler went away) is *unfinished*: it
has no record, so the next run computes it.

Examples
--------
>>> from zerodyn.params import Params
>>> from zerodyn.studies.sweep import sweep
>>> table = sweep(Params(t_end=0.2), {"EI2": [30.0, 41.4]}, workers=1,
...               points=11)  # doctest: +SKIP
>>> list(table[["EI2", "verdict"]].itertuples(index=False))  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from zerodyn.files import OutputFolder
from zerodyn.params import Params
from zerodyn.progress import Progress
from zerodyn.studies.backends import Job, check_workers
from zerodyn.studies.case import SweepSettings, accepts, records_table, run_case
from zerodyn.studies.grid import SweepError, expand_grid, grid_axes
from zerodyn.studies.runner import run_jobs
from zerodyn.studies.store import Store

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["SweepResult", "run_sweep", "sweep"]


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per finished case of the grid, in grid order: ``case``, the swept
        parameters, ``status``, the verdict of every registered stability measure
        (:data:`zerodyn.studies.case.VERDICT_COLUMNS`: ``verdict``,
        ``frozen_verdict``, ``sampled_verdict``),
        ``pole_frequency_<q>_rad_s`` (the frequency |Im p| at t = 0 of the mode of
        each internal coordinate q, e.g. ``pole_frequency_phi2_rad_s`` for the
        link-2 mode of the paper's arm: told apart by :func:`~zerodyn.analysis.modes.modes_by_coordinate`,
        so that a column follows one mode across a crossing of frequencies), the
        rate of every measure (:data:`zerodyn.studies.case.RATE_COLUMNS`, 1/s:
        ``max_real_part``, ``ftle_per_s``, ``sampled_max_real_part``),
        ``max_position_error_m``, ``max_force_error_n``, ``completed``,
        ``sim_t_end_s``, ``diverged_reason``, ``contact_lost_s`` (s, or NaN),
        ``wall_time_s``, ``digest``, ``error``, ``worker`` (``host/pid``),
        ``worker_max_rss_mb`` (peak resident memory of that process when the case
        finished, MB).
    axes : tuple of VaryAxis
    settings : SweepSettings
    n_cases : int
        Cases in the grid.
    n_computed : int
        Cases computed by this run (ok or failed).
    n_skipped : int
        Cases whose records were reused (resumed).
    unfinished : tuple of (str, str)
        (case label, reason) of cases lost to the infrastructure; they have no record.
    out : Path or None
    table_path : Path or None
    backend : str
        ``'serial'``, ``'loky (N workers)'`` or ``'dask <address>'``.
    wall_time : float, s
    stopped : str or None
        Why the run stopped before every case was tried (a Dask cluster that lost
        its scheduler or its workers).
    """

    table: pd.DataFrame
    axes: tuple
    settings: SweepSettings
    n_cases: int
    n_computed: int
    n_skipped: int
    unfinished: tuple
    out: Path | None
    table_path: Path | None
    backend: str
    wall_time: float
    stopped: str | None = None

    @property
    def n_ok(self) -> int:
        return int((self.table["status"] == "ok").sum())

    @property
    def n_failed(self) -> int:
        return int((self.table["status"] == "failed").sum())

    @property
    def n_unfinished(self) -> int:
        return len(self.unfinished)


def run_sweep(base_params: Params, grid, *, workers: int | None = None,
              scheduler: str | None = None, out=None, points: int = 81,
              simulate: bool = True, retry_failed: bool = False,
              progress: Progress | None = None, allow_large: bool = False) -> SweepResult:
    """Run a sweep and say what was done (see the module docstring for the rules).

    Parameters
    ----------
    base_params : Params
        Values of the parameters that are not swept.
    grid : mapping of str to sequence of float, or sequence of VaryAxis
        The swept parameters (see :func:`expand_grid`).
    workers : int, optional
        Local worker processes (default: the number of cores available; 1 runs in
        this process). Not allowed with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``).
    out : str or Path, optional
        Output folder (records, table, manifest); ``None`` writes nothing and cannot
        resume.
    points : int
        Time grid points of each case's zero-dynamics study.
    simulate : bool
        Also run the task with the flexible controller.
    retry_failed : bool
        Run again the cases whose records say ``failed`` (default: keep them).
    progress : callable, optional
        ``progress(done, total, message=None)`` in cases (:mod:`zerodyn.progress`):
        once at the start (resumed cases count as done) and after each case; the
        steps of a cold build of the compiled model come as messages.
    allow_large : bool
        Run a grid estimated above the limits of :mod:`zerodyn.preflight` (30 min,
        2 GB).

    Returns
    -------
    SweepResult
        With ``stopped`` set when a Dask cluster lost its scheduler or all its
        workers (the cases not finished are then ``unfinished``; a re-run resumes).

    Raises
    ------
    SweepError, ParamsError, SizeLimitError, OutputPathError, OutputBusyError
        Invalid input, before anything runs or is written.
    ClusterError
        The scheduler cannot be reached or has no workers; nothing is written.
    zerodyn.symbolic.codegen.CodegenError
        The compiled model is not cached and cannot be built.
    """
    with contextlib.ExitStack() as stack:
        return _run_sweep(stack, base_params, grid, workers=workers, scheduler=scheduler,
                          out=out, points=points, simulate=simulate,
                          retry_failed=retry_failed, progress=progress,
                          allow_large=allow_large)


def _run_sweep(stack, base_params, grid, *, workers, scheduler, out, points, simulate,
               retry_failed, progress, allow_large) -> SweepResult:
    from zerodyn.preflight import estimate_run

    start = time.perf_counter()
    settings = SweepSettings(points=points, simulate=simulate)
    axes = grid_axes(grid)
    n_workers = check_workers(workers, scheduler)
    if not isinstance(base_params, Params):
        raise SweepError(f"base_params must be Params, got {type(base_params).__name__}")
    n_cases = math.prod(len(a) for a in axes)
    base_samples = int(base_params.t_end / base_params.sampling_period) + 1
    # a first estimate before the grid's Params are built (a huge grid takes long)
    estimate_run(f"sweep of {n_cases} cases", points=settings.points,
                 samples=base_samples if simulate else 0, cases=n_cases,
                 workers=n_workers or 1, n_links=base_params.n_links).check(allowed=allow_large)
    cases = expand_grid(base_params, axes)
    samples = max(int(c.params.t_end / c.params.sampling_period) + 1 for c in cases)
    estimate_run(f"sweep of {len(cases)} cases", points=settings.points,
                 samples=samples if simulate else 0, cases=len(cases),
                 workers=n_workers or 1,
                 n_links=max(c.params.n_links for c in cases)).check(allowed=allow_large)
    store = None
    if out is not None:
        out = Path(out)
        stack.enter_context(OutputFolder(out, option="out"))
        store = Store(out, manifest_name="sweep.json")
    jobs = [Job(c.digest, c.label, (c.params, settings)) for c in cases]
    outcome = run_jobs(
        run_case, jobs, workers=workers, scheduler=scheduler, store=store,
        manifest={"base_params": base_params.to_dict(), "axes": [a.to_dict() for a in axes],
                  "settings": settings.to_dict(), "n_cases": len(cases),
                  "table": None if store is None else store.table_path.name},
        accept=lambda job, rec: accepts(rec, job.args[0], settings,
                                        retry_failed=retry_failed),
        table=lambda records: records_table(cases, records, axes),
        n_links=tuple(sorted({c.params.n_links for c in cases})), progress=progress)
    records = outcome.records
    return SweepResult(table=records_table(cases, records, axes), axes=axes,
                       settings=settings, n_cases=len(cases),
                       n_computed=len(records) - outcome.n_resumed,
                       n_skipped=outcome.n_resumed, unfinished=outcome.unfinished, out=out,
                       table_path=None if store is None else store.table_path,
                       backend=outcome.backend, wall_time=time.perf_counter() - start,
                       stopped=outcome.stopped)


def sweep(base_params: Params, grid, *, workers: int | None = None,
          scheduler: str | None = None, out=None, points: int = 81,
          simulate: bool = True, retry_failed: bool = False,
          progress: Progress | None = None, allow_large: bool = False) -> pd.DataFrame:
    """Run a sweep and return its table: ``run_sweep(...).table``.

    Parameters
    ----------
    base_params, grid
        As for :func:`run_sweep`: the parameters not swept and the swept ones.
    workers, scheduler, out, points, simulate
        As for :func:`run_sweep`: where the cases run, the output folder, what each
        case computes.
    retry_failed, progress, allow_large
        As for :func:`run_sweep`.

    Returns
    -------
    pandas.DataFrame
        One row per finished case (see :class:`SweepResult`).

    Examples
    --------
    >>> from zerodyn.params import Params
    >>> from zerodyn.studies.sweep import sweep
    >>> df = sweep(Params(), {"EI2": [20.0, 41.4, 80.0], "m2": [0.5, 1.3]},
    ...            out="sweep-out", workers=2)  # doctest: +SKIP
    >>> df.pivot(index="EI2", columns="m2", values="verdict")  # doctest: +SKIP
    """
    return run_sweep(base_params, grid, workers=workers, scheduler=scheduler, out=out,
                     points=points, simulate=simulate, retry_failed=retry_failed,
                     progress=progress, allow_large=allow_large).table
