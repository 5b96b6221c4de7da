"""The reproduction study: the paper's task across the readings the text leaves open.

The paper reports one simulation (section 5, Figs 7–10): with the flexible controller
the maximum position error is "about 1×10⁻⁴ m" and the maximum force error "about
0.03 N"; the rigid controller of ref [2] oscillates and is "not stable". The text
leaves open the stiffness model of eq (4), the elbow of the initial pose and how the
controller obtains Ḟ (ERRATA), and the sampling period is worth varying because the
sampled loop moves the zero dynamics. :func:`reproduction_study` runs every
combination with the full nonlinear plant and tabulates each run against the paper.

The runs go through the study runner of the sweeps (:mod:`zerodyn.studies.runner`):
the same backends, the same output folder and resume. The tools that explain the
numbers are analysis modules: the quasi-static errors
(:func:`zerodyn.analysis.quasi_static.quasi_static_error_prediction`), the signals of
a run (:mod:`zerodyn.analysis.signals`: dominant oscillation, exponential modes, loss
of contact) and the poles of the whole sampled loop
(:func:`zerodyn.analysis.loop_poles.sampled_loop_poles`). :func:`servo_pole_table`
and :func:`sampled_zero_dynamics_table` tabulate the poles of the servo of eq (24)
and the zero-dynamics poles of the sampled closed loop with the contact force
exogenous.

References
----------
Paper eqs (10)–(24), section 5, Figs 7–10; ERRATA.md.
"""

from __future__ import annotations

import contextlib
import math
import os
import time as _time
import traceback
from pathlib import Path

import numpy as np

from zerodyn.analysis.loop_poles import sampled_loop_poles
from zerodyn.analysis.quasi_static import quasi_static_error_prediction
from zerodyn.analysis.sampled import servo_poles
from zerodyn.analysis.signals import (contact_loss_time, dominant_oscillation,
                                      exponential_modes)
from zerodyn.files import OutputFolder
from zerodyn.params import Params
from zerodyn.progress import Progress, notify
from zerodyn.studies.backends import Job
from zerodyn.studies.runner import run_jobs
from zerodyn.studies.store import Store

__all__ = ["PAPER_POSITION_ERROR_M", "PAPER_FORCE_ERROR_N", "STUDY_COLUMNS", "LOOP_TIMES",
           "reproduction_study", "servo_pole_table", "sampled_zero_dynamics_table",
           "markdown_table"]

#: Maximum position error of the proposed method, "about 1×10⁻⁴ m" (section 5, Fig. 7).
PAPER_POSITION_ERROR_M = 1e-4
#: Maximum force error of the proposed method, "about 0.03 N" (section 5, Fig. 8).
PAPER_FORCE_ERROR_N = 0.03

#: Columns of :func:`reproduction_study`, in order.
STUDY_COLUMNS = (
    "controller", "stiffness_model", "elbow", "sampling_period_s", "force_rate",
    "completed", "t_end_s", "diverged_reason", "error",
    "max_position_error_m", "max_force_error_n", "rms_position_error_m",
    "rms_force_error_n", "paper_position_error_m", "paper_force_error_n",
    "position_error_ratio", "force_error_ratio",
    "qs_max_position_error_m", "qs_max_force_error_n",
    "position_oscillation_rad_s", "position_growth_per_s",
    "force_oscillation_rad_s", "force_growth_per_s", "force_oscillation_amplitude_n",
    "phi1_oscillation_rad_s", "phi1_growth_per_s", "phi2_oscillation_rad_s",
    "phi2_growth_per_s", "contact_lost_s", "instability_rad_s", "instability_growth_per_s",
    "instability_window_s", "loop_max_real_per_s", "loop_max_real_rad_s", "loop_max_real_t_s",
    "loop_poles", "max_deflection_m", "max_torque_nm", "wall_time_s", "params_digest")


# ------------------------------------------------------------------------ poles
def servo_pole_table(params: Params | None = None):
    """Closed-loop poles of the servo of eq (24) on the linearised chains of eq (23).

    Parameters
    ----------
    params : Params, optional
        Supplies K_Pt, K_Pa, K_Pv, K_Pp, K_Fv, K_Fp.

    Returns
    -------
    pandas.DataFrame
        One row per pole: ``loop`` ('position': roots of s⁴ + K_Pt s³ + K_Pa s² +
        K_Pv s + K_Pp; 'force': roots of s² + K_Fv s + K_Fp), ``index``, ``real`` and
        ``imag`` (rad/s), ``natural_frequency_rad_s`` = |p|, ``damping_ratio`` =
        −Re p/|p|, ``time_constant_s`` = −1/Re p, ordered by loop and then by
        increasing natural frequency and imaginary part.

    References
    ----------
    Paper eqs (23), (24); :func:`zerodyn.analysis.sampled.servo_poles`.
    """
    import pandas as pd

    params = params or Params()
    rows = []
    for loop, poles in servo_poles(params).items():
        poles = np.asarray(poles, complex)
        poles = poles[np.lexsort((poles.imag, np.round(np.abs(poles), 9)))]
        for i, s in enumerate(poles):
            wn = float(abs(s))
            rows.append(dict(loop=loop, index=i, real=float(s.real), imag=float(s.imag),
                             natural_frequency_rad_s=wn,
                             damping_ratio=float(-s.real / wn) if wn > 0 else math.nan,
                             time_constant_s=float(-1.0 / s.real) if s.real != 0
                             else math.inf))
    return pd.DataFrame(rows)


def sampled_zero_dynamics_table(base: Params | None = None, *,
                                stiffness_models=("decoupled", "cantilever"),
                                elbows=("negative", "positive"),
                                periods=(2e-3, 1e-3, 5e-4), sampled_points: int = 11,
                                progress=None):
    """Largest real part of the sampled-data zero-dynamics poles per configuration.

    Runs :func:`zerodyn.analysis.stability.zero_dynamics_study` for each stiffness
    model and elbow and reports, per sampling period, the pole pair with the largest
    real part over the task (frozen times).

    Parameters
    ----------
    base : Params, optional
        Everything not varied (default: the paper's values).
    stiffness_models, elbows : sequences of str
        The configurations.
    periods : sequence of float, s
        Sampling periods.
    sampled_points : int
        Frozen times of each study's sampled-data poles.
    progress : callable, optional
        ``progress(done, total, message=None)`` in configurations
        (:mod:`zerodyn.progress`).

    Returns
    -------
    pandas.DataFrame
        Columns ``stiffness_model``, ``elbow``, ``sampling_period_s``,
        ``max_real_part_per_s``, ``frequency_rad_s`` (|Im| of that pole),
        ``pair_max_real`` (dict: the largest real part of each zero-dynamics pair,
        keyed by its rounded frequency), ``continuous_max_real_part_per_s`` and
        ``error`` (the message if the study failed).
    """
    import pandas as pd

    from zerodyn.analysis.stability import zero_dynamics_study

    base = base or Params()
    rows = []
    combos = [(s, e) for s in stiffness_models for e in elbows]
    for n, (sm, elbow) in enumerate(combos):
        p = base.replace(stiffness_model=sm, elbow=elbow)
        try:
            st = zero_dynamics_study(p, periods=periods, sampled_points=sampled_points)
        except Exception as exc:  # a configuration the analysis cannot handle
            for T in periods:
                rows.append(dict(stiffness_model=sm, elbow=elbow, sampling_period_s=T,
                                 max_real_part_per_s=math.nan, frequency_rad_s=math.nan,
                                 pair_max_real={},
                                 continuous_max_real_part_per_s=math.nan,
                                 error=f"{type(exc).__name__}: {exc}"))
            continue
        cont = float(st.sampled.continuous.real.max())
        for T in periods:
            P = st.sampled.sampled[float(T)]
            i, j = np.unravel_index(np.argmax(P.real), P.shape)
            pairs = {}
            for k in range(P.shape[1]):
                key = f"{abs(np.median(P[:, k].imag)):.0f}"
                pairs[key] = max(pairs.get(key, -math.inf), float(P[:, k].real.max()))
            rows.append(dict(stiffness_model=sm, elbow=elbow, sampling_period_s=float(T),
                             max_real_part_per_s=float(P[i, j].real),
                             frequency_rad_s=float(abs(P[i, j].imag)),
                             pair_max_real=pairs, continuous_max_real_part_per_s=cont,
                             error=None))
        notify(progress, n + 1, len(combos))
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------ study
def _readings(stiffness_models, elbows, periods, force_rates, include_rigid):
    out = []
    for sm in stiffness_models:
        for elbow in elbows:
            for T in periods:
                for fr in force_rates:
                    out.append(("flexible", sm, elbow, float(T), fr))
                if include_rigid:
                    out.append(("rigid", sm, elbow, float(T), "none"))
    return out


def _key(reading, digest):
    """The record name of a reading of the study of the base ``digest``."""
    controller, sm, elbow, T, fr = reading
    return f"{controller}-{sm}-{elbow}-T{T * 1e3:.6g}ms-{fr}-{digest}"


def _nan_row(reading, digest):
    controller, sm, elbow, T, fr = reading
    row = {c: math.nan for c in STUDY_COLUMNS}
    row.update(controller=controller, stiffness_model=sm, elbow=elbow, sampling_period_s=T,
               force_rate=fr, completed=False, diverged_reason=None, error=None,
               params_digest=digest)
    if controller == "flexible":
        row.update(paper_position_error_m=PAPER_POSITION_ERROR_M,
                   paper_force_error_n=PAPER_FORCE_ERROR_N)
    return row



#: Frozen times of the full-loop poles reported by :func:`reproduction_study`, s.
LOOP_TIMES = (0.4, 1.0, 2.0, 3.0, 3.6)


def _loop_summary(res) -> dict:
    """The most unstable oscillatory full-loop pole at :data:`LOOP_TIMES` (in contact)."""
    T = res.params.sampling_period
    times = [t for t in LOOP_TIMES if t < res.t_end - 0.05
             and res.normal_force[int(round(t / T))] > 0.2]
    out = dict(loop_max_real_per_s=math.nan, loop_max_real_rad_s=math.nan,
               loop_max_real_t_s=math.nan, loop_poles=None)
    if not times:
        return out
    lp = sampled_loop_poles(res, times)
    nyquist = math.pi / T
    best, texts = None, []
    for t, row in zip(lp.times, lp.poles):
        osc = row[(row.imag >= 10.0) & (row.imag < 0.9 * nyquist) & np.isfinite(row)]
        if len(osc) == 0:
            continue
        top = osc[np.argmax(osc.real)]
        texts.append(f"{t:g}: {top.real:+.2f}±{top.imag:.0f}j")
        if best is None or top.real > best[0].real:
            best = (top, t)
    if best is not None:
        out.update(loop_max_real_per_s=float(best[0].real),
                   loop_max_real_rad_s=float(best[0].imag), loop_max_real_t_s=float(best[1]),
                   loop_poles="; ".join(texts))
    return out


def _run_reading(base: Params, reading, series=None) -> dict:
    """One run of the study; never raises (an exception is recorded in ``error``).
    With ``series`` (a folder) the run's time series are written there."""
    from zerodyn.model import ArmModel
    from zerodyn.task import simulate_task

    controller, sm, elbow, T, fr = reading
    digest = base.digest()
    row = _nan_row(reading, digest)
    start = _time.perf_counter()
    try:
        params = base.replace(stiffness_model=sm, elbow=elbow, sampling_period=T)
        res = simulate_task(params, controller=controller,
                            force_rate=fr if controller == "flexible" else "ideal")
        s = res.summary()
        for k in ("completed", "t_end_s", "diverged_reason", "max_position_error_m",
                  "max_force_error_n", "rms_position_error_m", "rms_force_error_n",
                  "max_deflection_m", "max_torque_nm", "wall_time_s"):
            row[k] = s[k] if s[k] is not None or k == "diverged_reason" else math.nan
        if controller == "flexible":
            row["position_error_ratio"] = row["max_position_error_m"] / PAPER_POSITION_ERROR_M
            row["force_error_ratio"] = row["max_force_error_n"] / PAPER_FORCE_ERROR_N
        op = dominant_oscillation(res.time, res.position_error)
        of = dominant_oscillation(res.time, res.force_error)
        row.update(position_oscillation_rad_s=op.frequency, position_growth_per_s=op.growth_rate,
                   force_oscillation_rad_s=of.frequency, force_growth_per_s=of.growth_rate,
                   force_oscillation_amplitude_n=of.amplitude)
        for i, name in ((4, "phi1"), (5, "phi2")):
            oz = dominant_oscillation(res.time, res.states[:, i])
            row[f"{name}_oscillation_rad_s"] = oz.frequency
            row[f"{name}_growth_per_s"] = oz.growth_rate
        t_lost = contact_loss_time(res)
        row["contact_lost_s"] = t_lost
        if not res.completed:
            # the linear phase of the divergence: up to the first loss of contact,
            # after which the one-sided contact makes the loop nonlinear
            t_lin = res.t_end if math.isnan(t_lost) else t_lost
            modes = exponential_modes(res.time, res.force_error,
                                      span=(max(0.0, t_lin - 1.0), t_lin))
            if modes:
                row["instability_rad_s"] = modes[0].frequency
                row["instability_growth_per_s"] = modes[0].growth_rate
                row["instability_window_s"] = f"{modes[0].window[0]:.3f}-{modes[0].window[1]:.3f}"
        row.update(_loop_summary(res))
        if series is not None:
            series.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(series / f"{_key(reading, digest)}.npz",
                                time=res.time, states=res.states, torques=res.torques,
                                position_error=res.position_error,
                                force_error=res.force_error, normal_force=res.normal_force,
                                force_desired=res.force_desired)
        if controller == "flexible" and res.completed:
            qs = quasi_static_error_prediction(res, ArmModel(params))
            row["qs_max_position_error_m"] = float(np.max(np.abs(qs.position_error)))
            row["qs_max_force_error_n"] = float(np.max(np.abs(qs.force_error)))
    except Exception as exc:  # keep the study going; the row records what happened
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=6)
    row["analysis_wall_time_s"] = _time.perf_counter() - start
    return _json_safe(row)


def _json_safe(row):
    out = {}
    for k, v in row.items():
        if isinstance(v, (np.floating, np.integer)):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            v = None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        out[k] = v
    return out


def _from_json(row):
    for k, v in list(row.items()):
        if v is None and k not in ("diverged_reason", "error", "traceback", "loop_poles",
                                   "instability_window_s"):
            row[k] = math.nan
        elif v in ("inf", "-inf"):
            row[k] = float(v)
    return row


def reproduction_study(base: Params | None = None, *,
                       stiffness_models=("decoupled", "cantilever"),
                       elbows=("negative", "positive"), periods=(2e-3, 1e-3, 5e-4),
                       force_rates=("ideal", "difference", "filtered"),
                       include_rigid: bool = True, out: str | os.PathLike | None = None,
                       workers: int = 1, scheduler: str | None = None,
                       progress: Progress | None = None):
    """Run the paper's task for every reading and compare each with the paper.

    For each stiffness model × elbow × sampling period: the flexible controller with
    each force-rate estimator and, with ``include_rigid``, the rigid controller of
    ref [2] (which needs no Ḟ; its ``force_rate`` is ``'none'``). Every run uses the
    full nonlinear plant over the whole task (:func:`zerodyn.task.simulate_task`);
    a run that diverges is kept with the reason and the time it stopped.

    Parameters
    ----------
    base : Params, optional
        Everything not varied (default: the paper's values).
    stiffness_models, elbows, periods, force_rates : sequences
        The readings (sampling periods in s).
    include_rigid : bool
        Also run the rigid controller once per stiffness model × elbow × period.
    out : path, optional
        Output folder (:mod:`zerodyn.studies.store`): one record per finished run in
        ``cases/``, the table in ``results.parquet``, the time series of each run
        (time, states, torques, errors, forces) in ``series/<key>.npz``. A new call
        reads back the runs already recorded (same reading and same ``base``, by
        :meth:`Params.digest`) instead of running them again; runs that ended in an
        exception are run again.
    workers : int
        Local worker processes (1: run in this process), as in a sweep
        (:mod:`zerodyn.studies.backends`).
    scheduler : str, optional
        Address of a Dask scheduler instead (then ``workers`` must be None; the time
        series are written by the workers, so they need the folder).
    progress : callable, optional
        ``progress(done, total, message=None)`` in runs, after each run
        (:mod:`zerodyn.progress`).

    Returns
    -------
    pandas.DataFrame
        One row per run with the columns :data:`STUDY_COLUMNS`: the reading, whether
        it completed and when it stopped (``t_end_s``, ``diverged_reason``), ``error``
        (an exception's message, ``"lost: ..."`` for a run lost with its worker,
        otherwise None), max and RMS of |e_P| (m) and |e_F| (N), the paper's values
        (flexible rows only: the paper gives no number for the rigid controller), the
        ratios zerodyn/paper, the maxima of
        :func:`~zerodyn.analysis.quasi_static.quasi_static_error_prediction`
        (completed flexible runs), the dominant oscillation of e_P and e_F in the last
        second before the run ended
        (:func:`~zerodyn.analysis.signals.dominant_oscillation`: frequency rad/s,
        growth rate 1/s, e_F amplitude N), the same for the elastic rotations φ1, φ2
        (the coordinates z of the zero dynamics, eq 33), the first loss of contact
        (:func:`~zerodyn.analysis.signals.contact_loss_time`), for runs that stopped
        early the dominant exponential of e_F in the linear phase before the
        divergence (:func:`~zerodyn.analysis.signals.exponential_modes` over the
        second before the contact was first lost, or before the stop: frequency,
        growth rate, window), the most unstable oscillatory pole of the whole sampled
        loop (:func:`~zerodyn.analysis.loop_poles.sampled_loop_poles`,
        10 rad/s ≤ Im s < 0.9 π/T) at the frozen times :data:`LOOP_TIMES` at which the
        run is in contact (f_F > 0.2 N): its real part, frequency and time, and the
        list per time (``loop_poles``), the largest deflection and torque, and the
        wall time of the simulation.
    """
    base = base or Params()
    digest = base.digest()
    readings = _readings(stiffness_models, elbows, periods, force_rates, include_rigid)
    store = series = None
    with contextlib.ExitStack() as stack:
        if out is not None:
            out = Path(out)
            stack.enter_context(OutputFolder(out, option="out"))
            store = Store(out, manifest_name="reproduction.json")
            series = out / "series"
        jobs = [Job(_key(r, digest), _key(r, digest), (base, r, series)) for r in readings]

        def frame(records):
            return _frame([_row(records, job, digest) for job in jobs])

        outcome = run_jobs(
            _run_reading, jobs, workers=workers, scheduler=scheduler, store=store,
            manifest={"base_params": base.to_dict(), "readings": [list(r) for r in readings]},
            accept=lambda job, rec: not rec.get("error") and rec.get("params_digest") == digest,
            table=frame, n_links=(base.n_links,), progress=progress)
    lost = dict(outcome.unfinished)
    rows = []
    for job in jobs:
        row = _row(outcome.records, job, digest)
        if job.key in lost:
            row["error"] = f"lost: {lost[job.key]}"
        rows.append(row)
    return _frame(rows)


def _row(records, job, digest) -> dict:
    """The study row of ``job``: its record read from JSON, or NaN if it has none."""
    rec = records.get(job.key)
    return _nan_row(job.args[1], digest) if rec is None else _from_json(dict(rec))


def _frame(rows):
    import pandas as pd

    df = pd.DataFrame(rows)
    extra = [c for c in df.columns if c not in STUDY_COLUMNS]
    return df[list(STUDY_COLUMNS) + extra]


# --------------------------------------------------------------------- reporting
def _fmt(v, spec):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def markdown_table(df) -> str:
    """A Markdown table of a :func:`reproduction_study` frame: paper vs zerodyn per run.

    Columns: the reading (controller, stiffness, elbow, T in ms, Ḟ); the outcome
    (completed, or the time it diverged; the first loss of contact); max |e_P| and
    max |e_F| beside the paper's values and their ratios (the paper gives no number
    for the rigid controller, only that its position error is much larger and that it
    oscillates); the quasi-static prediction; the dominant oscillation of e_F —
    for a completed run in its last second (spectrum and envelope), for a diverged
    run in the linear phase before it (matrix pencil, marked "pre"); and the most
    unstable oscillatory pole of the linearised sampled loop with its frozen time.

    Parameters
    ----------
    df : pandas.DataFrame
        The frame :func:`reproduction_study` returned (one row per reading).

    Returns
    -------
    str
        The Markdown table, one row per reading; a value that was not measured (or
        is not finite) prints as ``–``.
    """
    head = ("| controller | stiffness | elbow | T (ms) | Ḟ | outcome | max e_P (m) | paper | "
            "ratio | max e_F (N) | paper | ratio | quasi-static e_P / e_F | "
            "e_F oscillation ω (rad/s), σ (1/s) | loop pole σ ± jω (at t) |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for _, r in df.iterrows():
        lost = r.get("contact_lost_s", math.nan)
        lost_txt = "" if lost is None or not np.isfinite(lost) else f"; contact lost {lost:.2f} s"
        if isinstance(r.get("error"), str) and r["error"]:
            outcome = f"error: {r['error'][:60]}"
        elif bool(r["completed"]):
            outcome = f"completed{lost_txt}"
        else:
            outcome = f"diverged at {_fmt(r['t_end_s'], '.2f')} s{lost_txt}"
        paper_p = _fmt(r["paper_position_error_m"], ".0e")
        paper_f = _fmt(r["paper_force_error_n"], ".2f")
        if r["controller"] == "rigid":
            paper_p = "≫ flexible"
            paper_f = "oscillates"
        qs = (f"{_fmt(r['qs_max_position_error_m'], '.2e')} / "
              f"{_fmt(r['qs_max_force_error_n'], '.3f')}")
        if qs == "– / –":
            qs = "–"
        if bool(r["completed"]) or not np.isfinite(r.get("instability_rad_s", math.nan)):
            osc = (f"{_fmt(r['force_oscillation_rad_s'], '.0f')}, "
                   f"{_fmt(r['force_growth_per_s'], '+.1f')}")
        else:
            osc = (f"{_fmt(r['instability_rad_s'], '.0f')}, "
                   f"{_fmt(r['instability_growth_per_s'], '+.1f')} (pre)")
        loop = r.get("loop_max_real_per_s", math.nan)
        loop_txt = ("–" if loop is None or not np.isfinite(loop) else
                    f"{loop:+.1f} ± {r['loop_max_real_rad_s']:.0f}j ({r['loop_max_real_t_s']:g} s)")
        lines.append(
            f"| {r['controller']} | {r['stiffness_model']} | {r['elbow']} | "
            f"{r['sampling_period_s'] * 1e3:g} | {r['force_rate']} | {outcome} | "
            f"{_fmt(r['max_position_error_m'], '.2e')} | {paper_p} | "
            f"{_fmt(r['position_error_ratio'], '.1f')} | "
            f"{_fmt(r['max_force_error_n'], '.3g')} | {paper_f} | "
            f"{_fmt(r['force_error_ratio'], '.1f')} | {qs} | {osc} | {loop_txt} |")
    return "\n".join(lines) + "\n"
