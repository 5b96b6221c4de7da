"""One case of a parameter sweep: what it computes and the record it leaves.

Each case runs

* :func:`zerodyn.analysis.stability.zero_dynamics_study` (pole frequencies at t = 0
  of the mode of each internal coordinate, and the rate and verdict of every
  registered stability measure, :mod:`zerodyn.analysis.measures`: largest frozen-time
  real part, FTLE and the study's verdict, sampled-data largest real part at
  ``params.sampling_period``), and
* unless ``simulate=False``, :func:`zerodyn.task.simulate_task` with the flexible
  controller (max position and force errors, whether the run completed).

Both use ``params.damping_in``. A case that fails records ``status='failed'`` and
its error message (with the stage, ``zero dynamics`` or ``simulation``, and the
results of the stage that succeeded); :func:`run_case` never raises for an error of
the computation. :func:`accepts` says whether a stored record stands for a case
(same parameters, same settings, written by this version), :func:`records_table`
turns the records into the sweep's table.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from zerodyn.analysis.measures import MEASURES, columns
from zerodyn.analysis.modes import modes_by_coordinate
from zerodyn.errors import ZerodynWarning
from zerodyn.params import Params
from zerodyn.studies.backends import describe_error
from zerodyn.studies.grid import SweepError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["SweepSettings", "run_case", "accepts", "records_table", "mode_column",
           "STATUSES", "RESULT_KEYS", "RATE_COLUMNS", "VERDICT_COLUMNS"]

#: Record statuses of a finished case.
STATUSES = ("ok", "failed")
#: The sweep columns of the registered stability measures
#: (:mod:`zerodyn.analysis.measures`): the rates (floats, 1/s) in registry order, and
#: the verdicts with the study's verdict first.
RATE_COLUMNS = tuple(c.key for c in columns("rate"))
VERDICT_COLUMNS = tuple(c.key for c in columns("verdict"))
#: Keys of a record's ``results``.
RESULT_KEYS = ("mode_frequencies_rad_s", *RATE_COLUMNS, *VERDICT_COLUMNS,
               "poles_wall_time_s",
               "max_position_error_m", "max_force_error_n", "completed", "sim_t_end_s",
               "diverged_reason", "contact_lost_s", "sim_wall_time_s")


@dataclass(frozen=True)
class SweepSettings:
    """How each case is computed; part of every record, so resume never mixes
    settings.

    Attributes
    ----------
    points : int
        Time grid points of the zero-dynamics study (>= 2).
    simulate : bool
        Also run the task with the flexible controller.
    sampled_points : int
        Frozen times of the sampled-data poles (>= 1).
    """

    points: int = 81
    simulate: bool = True
    sampled_points: int = 21

    def __post_init__(self):
        for name, least in (("points", 2), ("sampled_points", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                    or value < least:
                raise SweepError(f"{name} = {value!r} must be an integer >= {least}")
            object.__setattr__(self, name, int(value))
        if not isinstance(self.simulate, (bool, np.bool_)):
            raise SweepError(f"simulate = {self.simulate!r} must be True or False")
        object.__setattr__(self, "simulate", bool(self.simulate))

    def to_dict(self) -> dict:
        """The settings as stored in every record and the manifest.

        Returns
        -------
        dict
            ``{"points": int, "simulate": bool, "sampled_points": int}``.
        """
        return dataclasses.asdict(self)


def _finite(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def run_case(params: Params, settings: SweepSettings) -> dict:
    """Compute one case; never raises for an error of the computation.

    This is what a worker runs; it imports the heavy modules itself.

    Parameters
    ----------
    params : Params
        The parameters of the case.
    settings : SweepSettings
        What the case computes (time grid, simulation, sampled poles).

    Returns
    -------
    dict
        The record (JSON-serialisable): ``digest``, ``status`` (``'ok'`` or
        ``'failed'``), ``error`` (``None`` or ``"<stage>: <Type>: <message>"``, stages
        joined by ``'; '``), ``traceback``, ``settings``, ``params``, ``results``
        (the keys of the table; ``None`` where not computed), ``wall_time_s``,
        ``worker`` (``host/pid``), ``worker_max_rss_mb`` (peak resident memory of the
        process so far, MB), ``finished`` (UTC, ISO 8601), ``warnings`` (the
        messages of the :class:`~zerodyn.errors.ZerodynWarning` of the case, kept in
        the record instead of printed by the worker).
    """
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ZerodynWarning)
        rec = _run_case(params, settings)
    rec["warnings"] = list(dict.fromkeys(str(w.message) for w in caught
                                         if issubclass(w.category, ZerodynWarning)))
    return rec


def mode_column(coordinate: str) -> str:
    """Table column of the zero-dynamics frequency of the mode of ``coordinate``.

    Parameters
    ----------
    coordinate : str
        The flexible coordinate that names the mode (``"phi1"``, ``"phi2"``, ...).

    Returns
    -------
    str
        ``"pole_frequency_<coordinate>_rad_s"`` (the frequency in rad/s).
    """
    return f"pole_frequency_{coordinate}_rad_s"


def _mode_frequencies(lin) -> dict:
    """{internal coordinate: |Im p| at t = 0 of its mode, rad/s} of a linearisation."""
    names = lin.z_names[:len(lin.z_names) // 2]
    modes = modes_by_coordinate(lin.Z2[0], names)
    return {name: _finite(abs(pole.imag)) for name, (pole, _) in modes.items()}


def _run_case(params: Params, settings: SweepSettings) -> dict:
    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.task import Task, simulate_task

    start = time.perf_counter()
    results = dict.fromkeys(RESULT_KEYS)
    errors, tracebacks = [], []
    try:                    # the task's checks run once for both parts of the case
        task = Task.from_params(params)
    except Exception:       # each part then builds it again and records the error
        task = params
    try:
        study = zero_dynamics_study(task, damping_in=params.damping_in,
                                    points=settings.points,
                                    sampled_points=settings.sampled_points)
        values = {k: v for m in MEASURES for k, v in m.to_dict(study).items()}
        results.update(mode_frequencies_rad_s=_mode_frequencies(study.linearization),
                       **{key: _finite(values[key]) for key in RATE_COLUMNS},
                       **study.verdicts, poles_wall_time_s=float(study.wall_time))
    except Exception as exc:
        errors.append(f"zero dynamics: {describe_error(exc)}")
        tracebacks.append(traceback.format_exc())
    if settings.simulate:
        try:
            s = simulate_task(task, controller="flexible",
                              damping_in=params.damping_in).summary()
            results.update(
                max_position_error_m=_finite(s["max_position_error_m"]),
                max_force_error_n=_finite(s["max_force_error_n"]),
                completed=bool(s["completed"]), sim_t_end_s=_finite(s["t_end_s"]),
                diverged_reason=s["diverged_reason"],
                contact_lost_s=_finite(s["contact_lost_s"]),
                sim_wall_time_s=_finite(s["wall_time_s"]))
        except Exception as exc:
            errors.append(f"simulation: {describe_error(exc)}")
            tracebacks.append(traceback.format_exc())
    return {
        "digest": params.digest(),
        "status": "failed" if errors else "ok",
        "error": "; ".join(errors) if errors else None,
        "traceback": "\n".join(tracebacks) if tracebacks else None,
        "settings": settings.to_dict(),
        "params": params.to_dict(),
        "results": results,
        "wall_time_s": time.perf_counter() - start,
        "worker": f"{socket.gethostname()}/{os.getpid()}",
        "worker_max_rss_mb": _max_rss_mb(),
        "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds"),
    }


def _max_rss_mb() -> float | None:
    """Peak resident memory of this process so far, MB (None where unknown)."""
    try:
        import resource
    except ImportError:
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10     # bytes vs KiB


def accepts(rec: dict, params: Params, settings: SweepSettings, *,
            retry_failed: bool = False) -> bool:
    """Whether the stored record ``rec`` stands for the case of ``params`` computed
    with ``settings``: same digest, parameters and settings, a known status, the
    result keys of this version; a failed record only without ``retry_failed``.

    Parameters
    ----------
    rec : dict
        A case record as :meth:`zerodyn.studies.store.Store.load` read it.
    params : Params
        The parameters of the case.
    settings : SweepSettings
        How the case is to be computed.
    retry_failed : bool
        Refuse a record whose status is ``failed`` (so the case runs again).

    Returns
    -------
    bool
        True when the record can be reused instead of computing the case.
    """
    return (rec.get("digest") == params.digest()
            and rec.get("params") == params.to_dict()
            and rec.get("settings") == settings.to_dict()
            and rec.get("status") in STATUSES
            and isinstance(rec.get("results"), dict)
            and set(rec["results"]) == set(RESULT_KEYS)
            and not (rec["status"] == "failed" and retry_failed))


_SIM_COLUMNS = ("max_position_error_m", "max_force_error_n", "completed", "sim_t_end_s",
                "diverged_reason", "contact_lost_s")


def _columns(axes, coordinates) -> list[str]:
    return (["case", *(a.name for a in axes), "status", *VERDICT_COLUMNS,
             *(mode_column(c) for c in coordinates), *RATE_COLUMNS, *_SIM_COLUMNS,
             "wall_time_s", "digest", "error", "worker", "worker_max_rss_mb"])


def records_table(cases, records: dict, axes) -> pd.DataFrame:
    """The table of the finished cases of a sweep, in grid order.

    Parameters
    ----------
    cases : sequence of Case
        The cases of the grid, in grid order.
    records : dict of str to dict
        Records by case digest (cases without one are left out).
    axes : sequence of VaryAxis
        The swept parameters (one column each).

    Returns
    -------
    pandas.DataFrame
        The columns described by :class:`zerodyn.studies.sweep.SweepResult`.
    """
    import pandas as pd

    done = [(c, records[c.digest]) for c in cases if c.digest in records]
    coordinates = list(dict.fromkeys(
        name for _, r in done for name in (r["results"].get("mode_frequencies_rad_s") or {})))
    rows = []
    for case, rec in done:
        res = rec["results"]
        freqs = res.get("mode_frequencies_rad_s") or {}
        row = {"case": case.index, **case.values, "status": rec["status"],
               **{key: res.get(key) for key in VERDICT_COLUMNS}}
        for name in coordinates:
            row[mode_column(name)] = freqs.get(name)
        for key in (*RATE_COLUMNS, *_SIM_COLUMNS):
            row[key] = res.get(key)
        row.update(wall_time_s=rec.get("wall_time_s"), digest=rec["digest"],
                   error=rec.get("error"), worker=rec.get("worker"),
                   worker_max_rss_mb=rec.get("worker_max_rss_mb"))
        rows.append(row)
    columns = _columns(axes, coordinates)
    df = pd.DataFrame(rows, columns=columns)
    floats = [a.name for a in axes] + [c for c in columns if c.endswith(
        ("_rad_s", "_per_s", "_m", "_n", "_s", "_mb")) or c in RATE_COLUMNS]
    for c in floats:
        df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    df["case"] = df["case"].astype("int64")
    df["completed"] = df["completed"].astype("boolean")
    for c in ("status", *VERDICT_COLUMNS, "diverged_reason", "digest", "error", "worker"):
        df[c] = df[c].astype(object).where(df[c].notna(), None)
    return df
