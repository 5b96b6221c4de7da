"""Parameter sweeps: the zero-dynamics study and the task over a grid of parameters.

A sweep takes base :class:`~zerodyn.params.Params` and one :class:`VaryAxis` per
swept numeric parameter; the cases are the Cartesian product of the axes, the first
axis varying slowest. Each case runs

* :func:`zerodyn.analysis.stability.zero_dynamics_study` (pole frequencies at t = 0,
  largest frozen-time real part, FTLE, verdict, sampled-data largest real part and
  verdict at ``params.sampling_period``), and
* unless ``simulate=False``, :func:`zerodyn.task.simulate_task` with the flexible
  controller (max position and force errors, whether the run completed).

Both use ``params.damping_in``.

Validation first
----------------
:func:`expand_grid` builds every case's ``Params`` before anything runs or any file
is written: an unknown or non-numeric name, a malformed axis or a value that makes a
``Params`` invalid raises :class:`SweepError` or :class:`~zerodyn.params.ParamsError`
(both ``ValueError``), naming the parameter and the value.

Files, resume and failures
--------------------------
With an output folder ``DIR``:

* ``DIR/cases/<digest>.json`` — one record per finished case, named by
  :meth:`Params.digest`, written by the parent process atomically (temporary file and
  :func:`os.replace`) as soon as the case finishes, so an interrupted sweep loses
  nothing that had finished;
* ``DIR/results.parquet`` (``results.csv`` when pyarrow is not installed) — the table
  of the current grid's finished cases in grid order, rebuilt from the records after
  a batch of cases finishes (at most once a second) and at the end;
* ``DIR/sweep.json`` — the base parameters, the axes and the settings of the last run.

Re-running the same sweep resumes: a case whose record exists, matches its
parameters and was computed with the same settings (``points``, ``simulate``,
``sampled_points``) is not run again. **Failed cases are not retried** by default:
a case fails because its own computation raised (an unreachable pose, a
non-converging inverse), which a re-run would repeat; pass ``retry_failed=True`` or
delete ``DIR/cases/<digest>.json`` to run it again. A case that fails records
``status='failed'`` and its error message (with the stage, ``zero dynamics`` or
``simulation``, and the results of the stage that succeeded); the other cases go on.
A case lost to the infrastructure (a worker process died, the scheduler went away) is
*unfinished*: it has no record, so the next run computes it. A local worker that dies
breaks the loky pool, and every case not yet finished is then unfinished (loky cannot
tell which one killed it); Dask's nanny restarts a dead worker and retries its task,
and gives up on that one case alone (``KilledWorker``).

Backends
--------
``workers=1`` runs the cases one after the other in this process. ``workers=N > 1``
(default: the number of cores available to this process) uses joblib's loky process
pool (:func:`joblib.externals.loky.get_reusable_executor`) rather than a local Dask
cluster: it needs no scheduler process, ports or dashboard, starts in well under a
second and is reused by the next sweep of the session, and its futures have the same
submit / wait-for-completed shape as Dask's, so both backends share one loop; a case's
exceptions are caught inside the worker and never break the pool. Workers get
``ZERODYN_CACHE_DIR`` of the parent, which loads (or builds, once) the compiled model
before dispatching, so workers only load it, and one BLAS/OpenMP thread each (the
matrices are small; the parallelism is across cases).

``scheduler='tcp://host:port'`` sends the cases to an existing Dask cluster
(``distributed.Client(address)``, ``client.submit`` and ``as_completed``); the
workers must be able to import ``zerodyn`` and should have ``ZERODYN_CACHE_DIR``
pointing to a warm cache (otherwise each host builds the model once, under a file
lock). Results come back to the parent, which alone writes files, so the workers
need no shared file system.

Command
-------
:func:`run_sweep_command` is ``zerodyn sweep``: it runs :func:`run_sweep`, writes the
figures of :mod:`zerodyn.reporting.sweep_report` to ``DIR`` (imported there, lazily,
so that the analysis room itself never imports matplotlib), prints a summary or JSON
and returns the exit status.

Examples
--------
>>> from zerodyn.params import Params
>>> from zerodyn.analysis.sweep import parse_vary, sweep
>>> axis = parse_vary("Im2=log:1e-5:1e-3:3")
>>> axis.values
(1e-05, 0.0001, 0.001)
>>> table = sweep(Params(t_end=0.2), {"EI2": [30.0, 41.4]}, workers=1,
...               points=11)  # doctest: +SKIP
>>> list(table[["EI2", "verdict"]].itertuples(index=False))  # doctest: +SKIP
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import datetime
import itertools
import json
import math
import os
import socket
import sys
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from zerodyn.errors import (EXIT_COMPLETED, EXIT_DIVERGED, EXIT_FAILURE, ClusterError,
                            InputError, ZerodynError, ZerodynWarning)
from zerodyn.outputs import OutputFolder, dumps, json_safe, write_text_atomic
from zerodyn.params import LINK_FIELDS, Params, ParamsError
from zerodyn.progress import Progress, notify

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["VaryAxis", "Case", "SweepSettings", "SweepResult", "SweepError",
           "NUMERIC_PARAMETERS", "SCALES", "parse_vary", "expand_grid", "run_case",
           "run_sweep", "sweep", "run_sweep_command", "read_table", "modes_by_coordinate",
           "mode_column"]

#: Parameters a sweep can vary (every numeric field of :class:`Params`).
NUMERIC_PARAMETERS = tuple(f.name for f in dataclasses.fields(Params)
                           if not isinstance(f.default, (str, tuple)))
#: Spacing of an axis: how its values were made and how plots draw it.
SCALES = ("linear", "log")
#: Record statuses of a finished case.
STATUSES = ("ok", "failed")
#: Least time between two rewrites of the results table while cases finish, s.
TABLE_INTERVAL_S = 1.0

_VARY_FORM = "NAME=START:STOP:COUNT (or NAME=log:START:STOP:COUNT)"
_RESULT_KEYS = ("mode_frequencies_rad_s", "max_real_part", "ftle_per_s", "verdict",
                "frozen_verdict", "sampled_max_real_part", "sampled_verdict",
                "poles_wall_time_s",
                "max_position_error_m", "max_force_error_n", "completed", "sim_t_end_s",
                "diverged_reason", "contact_lost_s", "sim_wall_time_s")


class SweepError(InputError):
    """An invalid sweep specification (malformed axis, bad option); nothing ran."""


# ---------------------------------------------------------------------- the grid
def _check_name(name: str, where: str) -> None:
    if name in NUMERIC_PARAMETERS:
        return
    parts = name.split(".")
    if (len(parts) == 3 and parts[0] == "links" and parts[1].isdigit()
            and parts[2] in LINK_FIELDS):
        return              # a per-link value; Params.replace checks the link exists
    fields = {f.name: f for f in dataclasses.fields(Params)}
    if name in fields:
        raise SweepError(f"{where}: {name} is not numeric (it takes a name: "
                         f"{fields[name].default!r} by default); only numeric parameters "
                         "can be swept — set it in the config file instead")
    raise SweepError(f"{where}: unknown parameter {name!r} (numeric parameters: "
                     f"{', '.join(NUMERIC_PARAMETERS)})")


@dataclass(frozen=True)
class VaryAxis:
    """One swept parameter and its values.

    Attributes
    ----------
    name : str
        A numeric field of :class:`Params` (see :data:`NUMERIC_PARAMETERS`).
    values : tuple of float
        The grid, in the order the cases run; distinct, finite.
    scale : {'linear', 'log'}
        How the values are spaced; plots use a log axis for ``'log'``.
    """

    name: str
    values: tuple
    scale: str = "linear"

    def __post_init__(self):
        _check_name(self.name, f"axis {self.name!r}")
        if self.scale not in SCALES:
            raise SweepError(f"axis {self.name}: scale = {self.scale!r} is not one of "
                             f"{', '.join(SCALES)}")
        try:
            values = tuple(_as_number(v) for v in np.ravel(np.asarray(self.values,
                                                                      dtype=object)))
        except (TypeError, ValueError) as exc:
            raise SweepError(f"axis {self.name}: {exc}") from None
        if not values:
            raise SweepError(f"axis {self.name}: no values")
        bad = [v for v in values if not math.isfinite(v)]
        if bad:
            raise SweepError(f"axis {self.name}: value {bad[0]!r} is not finite")
        if len(set(values)) != len(values):
            dup = next(v for v in values if values.count(v) > 1)
            raise SweepError(f"axis {self.name}: value {dup!r} appears more than once")
        if self.scale == "log" and min(values) <= 0:
            raise SweepError(f"axis {self.name}: a log axis needs positive values, "
                             f"got {min(values)!r}")
        object.__setattr__(self, "values", values)

    def __len__(self) -> int:
        return len(self.values)

    def to_dict(self) -> dict:
        return {"name": self.name, "values": list(self.values), "scale": self.scale}


def _as_number(v) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer,
                                                             np.floating)):
        raise ValueError(f"value {v!r} is not a number")
    return float(v)


def parse_vary(text: str) -> VaryAxis:
    """Parse one ``--vary`` argument.

    Forms: ``NAME=START:STOP:COUNT`` (``COUNT`` values evenly spaced from ``START`` to
    ``STOP``, both included) and ``NAME=log:START:STOP:COUNT`` (evenly spaced in
    log10; ``START`` and ``STOP`` > 0). ``COUNT`` >= 1; ``COUNT = 1`` needs
    ``START == STOP``. ``START > STOP`` runs the grid downwards.

    Parameters
    ----------
    text : str
        E.g. ``"EI2=20:60:5"``, ``"Im2=log:1e-5:1e-3:5"``.

    Returns
    -------
    VaryAxis

    Raises
    ------
    SweepError
        On a malformed text, an unknown or non-numeric parameter, a bad number or
        count; the message quotes the text.
    """
    where = f"--vary {text!r}"
    name, eq, spec = str(text).partition("=")
    name = name.strip()
    parts = [p.strip() for p in spec.split(":")]
    scale = "linear"
    if parts and parts[0].lower() == "log":
        scale, parts = "log", parts[1:]
    if not eq or not name or len(parts) != 3 or not all(parts):
        raise SweepError(f"{where} must be {_VARY_FORM}")
    _check_name(name, where)
    start_text, stop_text, count_text = parts
    numbers = []
    for label, item in (("START", start_text), ("STOP", stop_text)):
        try:
            value = float(item)
        except ValueError:
            raise SweepError(f"{where}: {label} {item!r} is not a number") from None
        if not math.isfinite(value):
            raise SweepError(f"{where}: {label} {item!r} must be finite")
        numbers.append(value)
    start, stop = numbers
    try:
        count = int(count_text)
    except ValueError:
        raise SweepError(f"{where}: COUNT {count_text!r} must be an integer >= 1") from None
    if count < 1:
        raise SweepError(f"{where}: COUNT {count_text!r} must be an integer >= 1")
    if count == 1 and start != stop:
        raise SweepError(f"{where}: COUNT 1 needs START == STOP (a single value)")
    if count > 1 and start == stop:
        raise SweepError(f"{where}: START == STOP gives {count} equal values; use COUNT 1")
    if scale == "log":
        if start <= 0 or stop <= 0:
            raise SweepError(f"{where}: a log range needs START > 0 and STOP > 0")
        values = np.geomspace(start, stop, count)
    else:
        values = np.linspace(start, stop, count)
    return VaryAxis(name, tuple(float(v) for v in values), scale)


def _infer_scale(values) -> str:
    v = np.asarray(values, dtype=float)
    if len(v) >= 3 and np.all(v > 0):
        ratios, steps = v[1:] / v[:-1], np.diff(v)
        if (np.allclose(ratios, ratios[0], rtol=1e-9)
                and not np.allclose(steps, steps[0], rtol=1e-9)):
            return "log"
    return "linear"


def _axes(grid) -> tuple[VaryAxis, ...]:
    if isinstance(grid, Mapping):
        axes = []
        for name, values in grid.items():
            _check_name(str(name), f"grid[{name!r}]")
            if np.isscalar(values):
                values = [values]
            try:
                scale = _infer_scale(values)
            except (TypeError, ValueError):
                scale = "linear"
            axes.append(VaryAxis(str(name), tuple(np.ravel(np.asarray(values,
                                                                       dtype=object))),
                                 scale))
    elif isinstance(grid, VaryAxis):
        axes = [grid]
    else:
        axes = list(grid)
        for a in axes:
            if not isinstance(a, VaryAxis):
                raise SweepError(f"grid entries must be VaryAxis (see parse_vary), got "
                                 f"{type(a).__name__}")
    if not axes:
        raise SweepError("the grid is empty: give at least one parameter to vary")
    names = [a.name for a in axes]
    for n in names:
        if names.count(n) > 1:
            raise SweepError(f"parameter {n} is varied more than once")
    return tuple(axes)


@dataclass(frozen=True)
class Case:
    """One point of the grid.

    Attributes
    ----------
    index : int
        Position in the grid (first axis slowest), from 0.
    values : dict
        The swept values by parameter name.
    params : Params
        The base parameters with ``values`` applied.
    """

    index: int
    values: dict
    params: Params

    @property
    def digest(self) -> str:
        return self.params.digest()

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v:g}" for k, v in self.values.items())


def expand_grid(base_params: Params, grid) -> list[Case]:
    """Every case of the grid, each ``Params`` built and validated.

    Parameters
    ----------
    base_params : Params
    grid : mapping of str to sequence of float, or sequence of VaryAxis
        ``{"EI2": [20.0, 40.0], ...}`` or ``[parse_vary("EI2=20:40:2"), ...]``.

    Returns
    -------
    list of Case
        In grid order, the first axis varying slowest.

    Raises
    ------
    SweepError
        Malformed grid (empty, unknown or non-numeric name, repeated name or value).
    ParamsError
        A value makes a case's ``Params`` invalid; the message names the case, the
        field and the value.
    """
    if not isinstance(base_params, Params):
        raise SweepError(f"base_params must be Params, got {type(base_params).__name__}")
    axes = _axes(grid)
    cases = []
    total = int(np.prod([len(a) for a in axes]))
    for index, combo in enumerate(itertools.product(*(a.values for a in axes))):
        values = dict(zip((a.name for a in axes), combo))
        try:
            params = base_params.replace(**values)
        except ParamsError as exc:
            label = ", ".join(f"{k}={v:g}" for k, v in values.items())
            raise ParamsError(f"case {index + 1} of {total} ({label}): {exc}") from None
        cases.append(Case(index, values, params))
    return cases


# ---------------------------------------------------------------------- one case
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
        return dataclasses.asdict(self)


def _finite(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _json_safe(value):
    """``value`` with non-finite floats replaced by None (the policy of
    :mod:`zerodyn.outputs`; records are strict JSON)."""
    return json_safe(value)[0]


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_case(params: Params, settings: SweepSettings) -> dict:
    """Compute one case; never raises for an error of the computation.

    This is what a worker runs; it imports the heavy modules itself.

    Parameters
    ----------
    params : Params
    settings : SweepSettings

    Returns
    -------
    dict
        The record (JSON-serialisable): ``digest``, ``status`` (``'ok'`` or
        ``'failed'``), ``error`` (``None`` or ``"<stage>: <Type>: <message>"``, stages
        joined by ``'; '``), ``traceback``, ``settings``, ``params``, ``results``
        (the keys of the table; ``None`` where not computed), ``wall_time_s``,
        ``worker`` (``host/pid``), ``finished`` (UTC, ISO 8601), ``warnings`` (the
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


def modes_by_coordinate(A, coordinates) -> dict:
    """The pole pair of each internal coordinate, told apart by participation factors.

    ``A`` is the first-order form of a second-order system with state ``[q, q̇]``
    (the frozen-time Z2 of eq 34, ``q`` the internal coordinates). The participation
    of coordinate j in mode i is ``|w_ij v_ij| + |w_(m+j)i v_(m+j)i|``, right (v) and
    left (w) eigenvectors normalised to ``wᵢᴴ vᵢ = 1`` (the modal participation
    factors of power-system analysis; they sum to 1 over the states and do not depend
    on how the eigenvectors are scaled). Each coordinate is given the two
    eigenvalues of largest total participation (an assignment, so no mode is given
    twice). Unlike the ascending order, this label follows a mode through a crossing
    of frequencies: the link-2 pair of the paper's arm stays ``phi2`` where it
    passes the link-1 pair.

    Parameters
    ----------
    A : array_like, shape (2m, 2m)
    coordinates : sequence of m str
        Names of ``q`` (e.g. ``('phi1', 'phi2')``).

    Returns
    -------
    dict
        ``{name: (pole, participation)}``: the pole of the pair with the larger
        imaginary part (complex, rad/s) and the coordinate's participation in it
        (between 0 and 1; near 0.5 or below the mode is shared and the label is
        weak). Eigenvalues that coincide (an exact crossing) have no unique
        eigenvectors; the split between them is then arbitrary.

    Raises
    ------
    ValueError
        If ``A`` is not square of size twice the number of coordinates, or not
        finite.
    """
    import scipy.linalg
    from scipy.optimize import linear_sum_assignment

    A = np.asarray(A, float)
    m = len(coordinates)
    if A.shape != (2 * m, 2 * m):
        raise ValueError(f"A has shape {A.shape}; {m} coordinates need ({2 * m}, {2 * m})")
    if not np.all(np.isfinite(A)):
        raise ValueError("A is not finite")
    s, left, right = scipy.linalg.eig(A, left=True, right=True)
    scale = np.einsum("ki,ki->i", left.conj(), right)
    p = np.abs(left.conj() * right / scale)                      # (2m states, 2m modes)
    per_coordinate = p[:m] + p[m:]                               # (m, 2m)
    per_coordinate /= per_coordinate.sum(axis=0, keepdims=True)
    slots, modes = linear_sum_assignment(-np.repeat(per_coordinate, 2, axis=0))
    out = {}
    for j, name in enumerate(coordinates):
        mine = modes[slots // 2 == j]
        k = mine[np.argmax(s[mine].imag)]
        out[name] = (complex(s[k]), float(per_coordinate[j, mine].mean()))
    return out


def mode_column(coordinate: str) -> str:
    """Table column of the zero-dynamics frequency of the mode of ``coordinate``."""
    return f"pole_frequency_{coordinate}_rad_s"


def _mode_frequencies(lin) -> dict:
    """{internal coordinate: |Im p| at t = 0 of its mode, rad/s} of a linearisation."""
    names = lin.z_names[:len(lin.z_names) // 2]
    modes = modes_by_coordinate(lin.Z2[0], names)
    return {name: _finite(abs(pole.imag)) for name, (pole, _) in modes.items()}


def _run_case(params: Params, settings: SweepSettings) -> dict:
    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.task import simulate_task

    start = time.perf_counter()
    results = dict.fromkeys(_RESULT_KEYS)
    errors, tracebacks = [], []
    try:
        study = zero_dynamics_study(params, damping_in=params.damping_in,
                                    points=settings.points,
                                    sampled_points=settings.sampled_points)
        results.update(
            mode_frequencies_rad_s=_mode_frequencies(study.linearization),
            max_real_part=_finite(study.frozen.max_real_part),
            ftle_per_s=_finite(study.growth.ftle),
            verdict=study.verdict,
            frozen_verdict=study.frozen_verdict,
            sampled_max_real_part=_finite(study.sampled_max_real_part),
            sampled_verdict=study.sampled_verdict,
            poles_wall_time_s=float(study.wall_time))
    except Exception as exc:
        errors.append(f"zero dynamics: {_describe(exc)}")
        tracebacks.append(traceback.format_exc())
    if settings.simulate:
        try:
            s = simulate_task(params, controller="flexible",
                              damping_in=params.damping_in).summary()
            results.update(
                max_position_error_m=_finite(s["max_position_error_m"]),
                max_force_error_n=_finite(s["max_force_error_n"]),
                completed=bool(s["completed"]), sim_t_end_s=_finite(s["t_end_s"]),
                diverged_reason=s["diverged_reason"],
                contact_lost_s=_finite(s["contact_lost_s"]),
                sim_wall_time_s=_finite(s["wall_time_s"]))
        except Exception as exc:
            errors.append(f"simulation: {_describe(exc)}")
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
        "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec="seconds"),
    }


# ---------------------------------------------------------------------- the table
_SIM_COLUMNS = ("max_position_error_m", "max_force_error_n", "completed", "sim_t_end_s",
                "diverged_reason", "contact_lost_s")


def _columns(axes, coordinates) -> list[str]:
    return (["case", *(a.name for a in axes), "status", "verdict", "frozen_verdict",
             "sampled_verdict", *(mode_column(c) for c in coordinates),
             "max_real_part", "ftle_per_s", "sampled_max_real_part", *_SIM_COLUMNS,
             "wall_time_s", "digest", "error", "worker"])


def _table(cases, records: dict, axes) -> pd.DataFrame:
    import pandas as pd

    done = [(c, records[c.digest]) for c in cases if c.digest in records]
    coordinates = list(dict.fromkeys(
        name for _, r in done for name in (r["results"].get("mode_frequencies_rad_s") or {})))
    rows = []
    for case, rec in done:
        res = rec["results"]
        freqs = res.get("mode_frequencies_rad_s") or {}
        row = {"case": case.index, **case.values, "status": rec["status"],
               "verdict": res.get("verdict"), "frozen_verdict": res.get("frozen_verdict"),
               "sampled_verdict": res.get("sampled_verdict")}
        for name in coordinates:
            row[mode_column(name)] = freqs.get(name)
        for key in ("max_real_part", "ftle_per_s", "sampled_max_real_part", *_SIM_COLUMNS):
            row[key] = res.get(key)
        row.update(wall_time_s=rec.get("wall_time_s"), digest=rec["digest"],
                   error=rec.get("error"), worker=rec.get("worker"))
        rows.append(row)
    columns = _columns(axes, coordinates)
    df = pd.DataFrame(rows, columns=columns)
    floats = [a.name for a in axes] + [c for c in columns if c.endswith(
        ("_rad_s", "_per_s", "_m", "_n", "_s")) or c in ("max_real_part",
                                                            "sampled_max_real_part")]
    for c in floats:
        df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    df["case"] = df["case"].astype("int64")
    df["completed"] = df["completed"].astype("boolean")
    for c in ("status", "verdict", "frozen_verdict", "sampled_verdict", "diverged_reason",
              "digest", "error", "worker"):
        df[c] = df[c].astype(object).where(df[c].notna(), None)
    return df


def _table_format() -> str:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return "csv"
    return "parquet"


def read_table(path) -> pd.DataFrame:
    """Read a sweep table written by :func:`run_sweep` (Parquet or CSV)."""
    import pandas as pd

    path = Path(path)
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    df = pd.read_csv(path)
    if "completed" in df:
        df["completed"] = df["completed"].astype("boolean")
    return df


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class _Store:
    """The output folder: case records, the table, the manifest."""

    def __init__(self, out: Path):
        self.out = out
        self.cases = out / "cases"
        self.format = _table_format()
        self.table_path = out / f"results.{self.format}"

    def load(self, case: Case, settings: SweepSettings, retry_failed: bool):
        path = self.cases / f"{case.digest}.json"
        try:
            rec = json.loads(path.read_text())
        except OSError:
            return None
        except ValueError:
            import warnings

            warnings.warn(f"case record {str(path)!r} is not valid JSON; computing the case "
                          "again", ZerodynWarning, stacklevel=2)
            return None
        if not isinstance(rec, dict) or rec.get("digest") != case.digest:
            return None
        if rec.get("params") != case.params.to_dict():
            return None
        if rec.get("settings") != settings.to_dict():
            return None
        if rec.get("status") not in STATUSES or not isinstance(rec.get("results"), dict):
            return None
        if set(rec["results"]) != set(_RESULT_KEYS):     # written by another version
            return None
        if rec["status"] == "failed" and retry_failed:
            return None
        return rec

    def prepare(self, manifest: dict) -> None:
        self.cases.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.out / "sweep.json", dumps(manifest) + "\n")

    def write_case(self, rec: dict) -> None:
        write_text_atomic(self.cases / f"{rec['digest']}.json", dumps(rec) + "\n")

    def write_table(self, df: pd.DataFrame) -> Path:
        if self.format == "parquet":
            _atomic_write(self.table_path, lambda p: df.to_parquet(p, index=False))
        else:
            _atomic_write(self.table_path, lambda p: df.to_csv(p, index=False))
        return self.table_path


# ---------------------------------------------------------------------- running
@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per finished case of the grid, in grid order: ``case``, the swept
        parameters, ``status``, ``verdict``, ``sampled_verdict``,
        ``pole_frequency_<q>_rad_s`` (the frequency |Im p| at t = 0 of the mode of
        each internal coordinate q, e.g. ``pole_frequency_phi2_rad_s`` for the
        link-2 mode of the paper's arm: told apart by :func:`modes_by_coordinate`,
        so that a column follows one mode across a crossing of frequencies),
        ``max_real_part`` and ``sampled_max_real_part`` (1/s), ``ftle_per_s``,
        ``max_position_error_m``, ``max_force_error_n``, ``completed``,
        ``sim_t_end_s``, ``diverged_reason``, ``contact_lost_s`` (s, or NaN),
        ``wall_time_s``, ``digest``, ``error``, ``worker``.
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


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _resolve_workers(workers, scheduler) -> int | None:
    if scheduler is not None:
        if workers is not None:
            raise SweepError("workers does not apply with a scheduler: the Dask "
                             "cluster's workers run the cases")
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise SweepError(f"scheduler = {scheduler!r} must be an address like "
                             "tcp://host:port")
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise SweepError("a scheduler address needs dask[distributed] "
                             "(pip install 'dask[distributed]')") from None
        return None
    if workers is None:
        return _available_cores()
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) \
            or workers < 1:
        raise SweepError(f"workers = {workers!r} must be an integer >= 1")
    return int(workers)


def _worker_env() -> dict:
    from zerodyn.symbolic.codegen import cache_dir

    env = {"ZERODYN_CACHE_DIR": str(cache_dir())}
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = os.environ.get(name, "1")
    return env


def _warm_worker() -> None:
    """Import the modules of a case and load the compiled model, once per worker
    process, so that case timings exclude start-up; an error here is left for the
    cases to record."""
    try:
        import control  # noqa: F401  (imported lazily by the pole computation)

        import zerodyn.analysis.stability  # noqa: F401
        import zerodyn.task  # noqa: F401
        from zerodyn.model import load_kernels

        load_kernels()
    except Exception:
        pass


def _run_serial(todo, settings, done, flush):
    for case in todo:
        done(case, run_case(case.params, settings))
        flush()


def _run_loky(todo, settings, n_workers, done, lost, flush):
    from joblib.externals.loky import get_reusable_executor

    executor = get_reusable_executor(max_workers=min(n_workers, len(todo)),
                                     env=_worker_env(), initializer=_warm_worker)
    futures = {executor.submit(run_case, c.params, settings): c for c in todo}
    pending = set(futures)
    try:
        while pending:
            finished, pending = concurrent.futures.wait(
                pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for fut in finished:
                try:
                    rec = fut.result()
                except Exception as exc:
                    lost(futures[fut], _describe(exc))
                else:
                    done(futures[fut], rec)
            flush()
    except BaseException:
        for fut in pending:
            fut.cancel()
        executor.shutdown(wait=False, kill_workers=True)
        raise


#: Seconds between checks that a Dask cluster still has workers and a scheduler.
HEARTBEAT_S = 2.0
#: A Dask cluster without workers for this long is given up, s.
WORKER_TIMEOUT_S = 30.0
#: Seconds to wait for the first worker of a Dask cluster.
FIRST_WORKER_TIMEOUT_S = 60.0


class _quiet_dask:
    """Silence the distributed, tornado and asyncio loggers while a sweep talks to a
    cluster: a scheduler that dies makes them print tracebacks; the sweep reports it
    in one line instead."""

    names = ("distributed", "tornado", "asyncio")

    def __enter__(self):
        import logging

        loggers = [logging.getLogger(n) for n in self.names] + [
            logging.getLogger(n) for n in list(logging.root.manager.loggerDict)
            if n.split(".")[0] in self.names]
        self._disabled = {lg: lg.disabled for lg in loggers}
        for lg in loggers:
            lg.disabled = True
        return self

    def __exit__(self, *exc):
        for lg, disabled in self._disabled.items():
            lg.disabled = disabled


def _connect(address: str):
    """A ``distributed.Client`` on a scheduler that answers and has a worker; raises
    :class:`ClusterError` fast (before any file is written) otherwise."""
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if parts.scheme not in ("tcp", "tls") or not host or not port:
        raise SweepError(f"scheduler = {address!r} must be an address like "
                         "tcp://host:port")
    try:   # a dead address fails here in well under a second instead of 20 s
        socket.create_connection((host, port), timeout=3.0).close()
    except OSError as exc:
        raise ClusterError(f"cannot connect to the Dask scheduler at {address}: "
                           f"{exc.strerror or _describe(exc)}") from None
    from distributed import Client

    with _quiet_dask():
        try:
            client = Client(address, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot connect to the Dask scheduler at {address}: "
                               f"{_describe(exc)}") from None
        try:
            client.wait_for_workers(1, timeout=FIRST_WORKER_TIMEOUT_S)
        except (TimeoutError, OSError):
            client.close(timeout=5)
            raise ClusterError(f"the Dask scheduler at {address} has no workers "
                               f"(waited {FIRST_WORKER_TIMEOUT_S:g} s)") from None
    return client


def _run_dask(todo, settings, client, done, lost, flush):
    from distributed import as_completed

    address = client.scheduler.address
    futures = {}
    with _quiet_dask():
        try:
            warm = [client.submit(_warm_worker, workers=[w], allow_other_workers=False,
                                  pure=False, key=f"zerodyn-warm-{os.urandom(4).hex()}")
                    for w in client.scheduler_info()["workers"]]
            client.gather(warm, errors="skip")
            del warm
            for c in todo:
                fut = client.submit(run_case, c.params, settings, pure=False,
                                    key=f"zerodyn-case-{c.digest}-{os.urandom(4).hex()}")
                futures[fut.key] = (fut, c)
            no_workers_since = None
            ready = as_completed([f for f, _ in futures.values()], loop=client.loop)
            last_beat = time.monotonic()
            while futures:
                finished = ready.next_batch(block=False) if ready.has_ready() else []
                for fut in finished:
                    case = futures.pop(fut.key)[1]
                    try:
                        # bounded: a result whose worker died before it was fetched is
                        # recomputed by the scheduler, and would be waited for forever
                        rec = fut.result(timeout=WORKER_TIMEOUT_S)
                    except TimeoutError:
                        lost(case, "its result could not be fetched within "
                             f"{WORKER_TIMEOUT_S:g} s (the worker holding it died)")
                        fut.cancel()
                        continue
                    except Exception as exc:
                        if client.status != "running":     # lost with the scheduler
                            futures[fut.key] = (fut, case)
                            raise ClusterError(f"the Dask scheduler at {address} went "
                                               "away") from None
                        lost(case, _describe(exc))
                    else:
                        done(case, rec)
                    fut.release()
                if finished:
                    flush()
                    continue
                time.sleep(0.05)
                if time.monotonic() - last_beat < HEARTBEAT_S:
                    continue
                last_beat = time.monotonic()
                # heartbeat: is the scheduler alive, does it still have workers?
                if client.status != "running":
                    raise ClusterError(f"the Dask scheduler at {address} went away")
                try:
                    n_workers = len(client.nthreads())
                except (OSError, TimeoutError):
                    raise ClusterError(f"the Dask scheduler at {address} went "
                                       "away") from None
                if n_workers:
                    no_workers_since = None
                elif no_workers_since is None:
                    no_workers_since = time.monotonic()
                elif time.monotonic() - no_workers_since > WORKER_TIMEOUT_S:
                    raise ClusterError(f"the Dask cluster at {address} has had no workers "
                                       f"for {WORKER_TIMEOUT_S:g} s")
        except ClusterError as exc:
            for _, case in futures.values():
                lost(case, str(exc))
            futures_left = [f for f, _ in futures.values()]
            futures.clear()
            try:
                client.cancel(futures_left)
            except Exception:
                pass
            raise
        except BaseException:
            if futures:
                client.cancel([f for f, _ in futures.values()])
            raise
        finally:
            try:
                client.close(timeout=5)
            except Exception:
                pass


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
    axes = _axes(grid)
    n_workers = _resolve_workers(workers, scheduler)
    if not isinstance(base_params, Params):
        raise SweepError(f"base_params must be Params, got {type(base_params).__name__}")
    n_cases = math.prod(len(a) for a in axes)
    base_samples = int(base_params.t_end / base_params.sampling_period) + 1
    # a first estimate before the grid's Params are built (a huge grid takes long)
    estimate_run(f"sweep of {n_cases} cases", points=settings.points,
                 samples=base_samples if simulate else 0, cases=n_cases,
                 workers=n_workers or 1).check(allowed=allow_large)
    cases = expand_grid(base_params, axes)
    samples = max(int(c.params.t_end / c.params.sampling_period) + 1 for c in cases)
    estimate_run(f"sweep of {len(cases)} cases", points=settings.points,
                 samples=samples if simulate else 0, cases=len(cases),
                 workers=n_workers or 1).check(allowed=allow_large)
    store = None
    if out is not None:
        out = Path(out)
        stack.enter_context(OutputFolder(out, option="out"))
        store = _Store(out)
    records = {}
    if store is not None:
        for case in cases:
            rec = store.load(case, settings, retry_failed)
            if rec is not None:
                records[case.digest] = rec
    n_skipped = len(records)
    todo = [c for c in cases if c.digest not in records]
    if scheduler is not None:
        backend = f"dask {scheduler}"
    elif n_workers == 1 or len(todo) <= 1:
        backend = "serial"
    else:
        backend = f"loky ({min(n_workers, len(todo))} workers)"
    client = None
    if todo:
        from zerodyn.model import load_kernels

        load_kernels(progress=None if progress is None else (
            lambda done, total, message=None: notify(progress, n_skipped, len(cases),
                                                     message)))
        if scheduler is not None:      # before any file is written
            client = _connect(scheduler)
    if store is not None:
        store.prepare({"base_params": base_params.to_dict(),
                       "axes": [a.to_dict() for a in axes],
                       "settings": settings.to_dict(), "n_cases": len(cases),
                       "table": store.table_path.name})
    unfinished = []
    last_write = [-math.inf]
    count = [n_skipped]
    notify(progress, count[0], len(cases))

    def done(case, rec):
        rec = _json_safe(rec)
        records[case.digest] = rec
        if store is not None:
            store.write_case(rec)
        count[0] += 1
        notify(progress, count[0], len(cases))

    def lost(case, reason):
        unfinished.append((case.label, reason.splitlines()[0]))

    def flush(force=False):
        now = time.perf_counter()
        if store is not None and (force or now - last_write[0] >= TABLE_INTERVAL_S):
            store.write_table(_table(cases, records, axes))
            last_write[0] = now

    stopped = None
    try:
        if todo:
            if backend.startswith("dask"):
                try:
                    _run_dask(todo, settings, client, done, lost, flush)
                except ClusterError as exc:
                    stopped = str(exc)
            elif backend == "serial":
                _run_serial(todo, settings, done, flush)
            else:
                _run_loky(todo, settings, n_workers, done, lost, flush)
    finally:
        flush(force=True)
    return SweepResult(table=_table(cases, records, axes), axes=axes, settings=settings,
                       n_cases=len(cases), n_computed=len(records) - n_skipped,
                       n_skipped=n_skipped, unfinished=tuple(unfinished), out=out,
                       table_path=None if store is None else store.table_path,
                       backend=backend, wall_time=time.perf_counter() - start,
                       stopped=stopped)


def sweep(base_params: Params, grid, *, workers: int | None = None,
          scheduler: str | None = None, out=None, points: int = 81,
          simulate: bool = True, retry_failed: bool = False,
          progress: Progress | None = None, allow_large: bool = False) -> pd.DataFrame:
    """Run a sweep and return its table: ``run_sweep(...).table``.

    Parameters are those of :func:`run_sweep`.

    Returns
    -------
    pandas.DataFrame
        One row per finished case (see :class:`SweepResult`).

    Examples
    --------
    >>> from zerodyn.params import Params
    >>> from zerodyn.analysis.sweep import sweep
    >>> df = sweep(Params(), {"EI2": [20.0, 41.4, 80.0], "m2": [0.5, 1.3]},
    ...            out="sweep-out", workers=2)  # doctest: +SKIP
    >>> df.pivot(index="EI2", columns="m2", values="verdict")  # doctest: +SKIP
    """
    return run_sweep(base_params, grid, workers=workers, scheduler=scheduler, out=out,
                     points=points, simulate=simulate, retry_failed=retry_failed,
                     progress=progress, allow_large=allow_large).table


# ---------------------------------------------------------------------- the command
def _summary(result: SweepResult, plots: list, plot_error: str | None,
             n_warned: int = 0) -> dict:
    t = result.table
    failed = [{"case": int(r.case), "values": {a.name: float(getattr(r, a.name))
                                               for a in result.axes},
               "digest": r.digest, "error": r.error}
              for r in t[t["status"] == "failed"].itertuples(index=False)]
    verdicts = {k: int(v) for k, v in t["verdict"].value_counts().items()}
    sampled = {k: int(v) for k, v in t["sampled_verdict"].value_counts().items()}
    return {
        "out_dir": None if result.out is None else str(result.out),
        "table": None if result.table_path is None else str(result.table_path),
        "parameters": [a.to_dict() for a in result.axes],
        "settings": result.settings.to_dict(),
        "backend": result.backend,
        "n_cases": result.n_cases,
        "n_ok": result.n_ok,
        "n_failed": result.n_failed,
        "n_skipped": result.n_skipped,
        "n_computed": result.n_computed,
        "n_unfinished": result.n_unfinished,
        "verdicts": verdicts,
        "sampled_verdicts": sampled,
        "failed": failed,
        "unfinished": [{"case": label, "reason": why} for label, why in result.unfinished],
        "plots": plots,
        "plot_error": plot_error,
        "stopped": result.stopped,
        "n_diverged": _n_diverged(t),
        "n_warned": n_warned,
        "wall_time_s": result.wall_time,
    }


def _n_warned(result: SweepResult) -> int:
    """Cases of the grid whose record holds warnings."""
    if result.out is None:
        return 0
    n = 0
    for digest in result.table["digest"]:
        try:
            n += bool(json.loads((result.out / "cases" / f"{digest}.json").read_text())
                      .get("warnings"))
        except (OSError, ValueError):
            pass
    return n


def _n_diverged(t: pd.DataFrame) -> int:
    """Cases with an unstable verdict or a simulation that did not complete."""
    bad = t["verdict"] == "unstable"
    if "completed" in t:
        bad |= t["completed"].eq(False)
    return int(bad.sum())


def _print_summary(d: dict) -> None:
    axes = " x ".join(f"{a['name']} ({len(a['values'])} {a['scale']})"
                      for a in d["parameters"])
    print(f"zerodyn sweep: {d['n_cases']} cases over {axes}; {d['backend']}")
    print(f"  computed {d['n_computed']}, resumed {d['n_skipped']}, "
          f"unfinished {d['n_unfinished']}")
    print(f"  ok {d['n_ok']}, failed {d['n_failed']}")
    if d["verdicts"]:
        print("  verdict        : " + ", ".join(f"{k} {v}" for k, v in
                                                sorted(d["verdicts"].items())))
    if d["sampled_verdicts"]:
        print("  sampled verdict: " + ", ".join(f"{k} {v}" for k, v in
                                                sorted(d["sampled_verdicts"].items())))
    for f in d["failed"][:10]:
        label = ", ".join(f"{k}={v:g}" for k, v in f["values"].items())
        print(f"  failed  {label}: {f['error']}")
    if len(d["failed"]) > 10:
        print(f"  ... and {len(d['failed']) - 10} more failed cases (see the table)")
    if d["n_warned"]:
        print(f"  {d['n_warned']} cases computed with warnings (see \"warnings\" in their "
              "records under cases/)")
    if d["stopped"]:
        print(f"  stopped: {d['stopped']}")
    for u in d["unfinished"][:10]:
        print(f"  unfinished {u['case']}: {u['reason']}")
    if len(d["unfinished"]) > 10:
        print(f"  ... and {len(d['unfinished']) - 10} more unfinished cases")
    if d["n_unfinished"]:
        print("  re-run the same command to compute the unfinished cases")
    if d["table"]:
        print(f"  table : {d['table']}")
    for p in d["plots"]:
        print(f"  plot  : {p}")
    if d["plot_error"]:
        print(f"  plots failed: {d['plot_error']}")
    print(f"  wall time: {d['wall_time_s']:.1f} s")


def run_sweep_command(params: Params, grid, *, out, workers: int | None,
                      scheduler: str | None, points: int, simulate: bool,
                      as_json: bool, allow_large: bool = False,
                      fail_on_divergence: bool = False,
                      progress: Progress | None = None) -> int:
    """The ``zerodyn sweep`` command: run, write the table and the plots, report.

    Prints a summary (or, with ``as_json``, one JSON object: ``out_dir``, ``table``,
    ``n_cases``, ``n_ok``, ``n_failed``, ``n_skipped`` (resumed), ``n_computed``,
    ``n_unfinished``, ``verdicts``, ``failed``, ``unfinished``, ``plots``,
    ``stopped`` (why a cluster run stopped, or null), ``n_diverged`` (cases with an
    unstable verdict or a diverged simulation), ``n_warned`` (cases whose record
    holds warnings), ``wall_time_s``, ...). ``progress`` is handed to :func:`run_sweep`.

    Returns
    -------
    int
        Exit status (the contract of :mod:`zerodyn.errors`): 0 when every case of the
        grid finished ok; 1 when a case failed or is unfinished (the table holds the
        others; failed cases keep their message; a cluster that lost its scheduler or
        workers leaves the rest unfinished), or the scheduler cannot be reached, or the
        compiled model cannot be built, or another I/O error stopped the sweep, or the
        plots failed; 2 for invalid input (nothing ran, nothing was written); 3 with
        ``fail_on_divergence`` when every case finished and one has an unstable verdict
        or a diverged simulation; 130 when interrupted (finished cases are kept; re-run
        to resume).
    """
    try:
        result = run_sweep(params, grid, out=out, workers=workers, scheduler=scheduler,
                           points=points, simulate=simulate, progress=progress,
                           allow_large=allow_large)
    except (SweepError, ParamsError) as exc:
        print(f"zerodyn: invalid sweep: {exc}", file=sys.stderr)
        return exc.exit_code
    except ZerodynError as exc:
        print(f"zerodyn: {exc}", file=sys.stderr)
        return exc.exit_code
    except (OSError, RuntimeError) as exc:
        print(f"zerodyn: sweep stopped: {_describe(exc)}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"zerodyn: interrupted; finished cases are kept in {out}; re-run the same "
              "command to resume", file=sys.stderr)
        return 130
    plots, plot_error = [], None
    if result.out is not None:
        try:
            from zerodyn.reporting.sweep_report import save_sweep_plots

            plots = list(save_sweep_plots(result.table, result.axes, result.out,
                                          simulate=result.settings.simulate).values())
        except Exception as exc:
            plot_error = _describe(exc)
    data = _summary(result, plots, plot_error, n_warned=_n_warned(result))
    if as_json:
        sys.stdout.write(dumps(data) + "\n")
    else:
        _print_summary(data)
    if data["stopped"]:
        print(f"zerodyn: sweep stopped: {data['stopped']}; {data['n_unfinished']} cases "
              "unfinished, re-run the same command to resume", file=sys.stderr)
    if data["n_ok"] != data["n_cases"] or plot_error:
        return EXIT_FAILURE
    return EXIT_DIVERGED if fail_on_divergence and data["n_diverged"] else EXIT_COMPLETED
