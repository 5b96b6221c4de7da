"""The stability report of one configuration: ``zerodyn report``.

:func:`build_report` runs the zero-dynamics study without damping, with damping in
the plant and with damping in the plant and the controller's model, the structure
and closed form at rest, the paper's controller and the rigid comparison controller
on the task, and the cross-check of the linearised zero dynamics against the
simulation. Each study is one small function that fills its own part of a
:class:`~zerodyn.reporting.stability_report.StabilityReport`; the report writes

* ``report.html`` — self-contained (figures embedded as data URIs, no network),
* ``report.md`` — the same text, figures referenced beside it,
* the figures as PNG (queued as soon as their data exists and drawn by a helper
  process while the next study runs, :mod:`zerodyn.reporting.drawing`; a figure
  that cannot be drawn is named under ``"errors"`` and left out),
* ``summary.json`` — every number the report states
  (:meth:`~zerodyn.reporting.stability_report.StabilityReport.to_dict`; the keys are
  described in :mod:`zerodyn.reporting.stability_report`).

Complete or marked incomplete
-----------------------------
The report is built in a hidden folder ``DIR/.partial`` (``summary.json`` rewritten
there after each step, every file written atomically) and moved into ``DIR`` only
when it is complete: its files replace those of an earlier report, and an earlier
report's files that this one does not write (a figure it could not draw) are
removed, so ``DIR`` never mixes two runs. A report that stops early (an interrupt,
a failed step; a failed cross-check is recorded under ``"errors"`` and the report
goes on) is written as far as it got to ``DIR/incomplete/``, its ``summary.json``
saying ``"complete": false`` and why under ``"incomplete"``, and an earlier report
in ``DIR`` is left as it was. A later complete report removes ``incomplete/``.
"""

from __future__ import annotations

import math
import os
import platform
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from zerodyn import __version__
from zerodyn.files import OutputFolder, write_json, write_text_atomic
from zerodyn.params import Params
from zerodyn.progress import notify, stage
from zerodyn.reporting.render import symbol
from zerodyn.reporting.stability_report import (CASES, PER_LINK_RTOL, AtRest, Aliasing,
                                                ClosedForm, Configuration, CrossCheck,
                                                Oscillation, StabilityReport, Structure,
                                                Tracking, TrackingResult, ZeroDynamicsCase)

__all__ = ["build_report", "ReportResult", "versions", "DEFAULT_STUDY_DAMPING"]

#: Damping ratio of the damped cases when the configuration has none.
DEFAULT_STUDY_DAMPING = 0.02

#: Units of the report's progress (its stages share them).
_UNITS = 1000


def versions() -> dict:
    """Versions of Python, zerodyn and its dependencies.

    Returns
    -------
    dict of str to str or None
        ``None`` for a package that is not installed.
    """
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "zerodyn": __version__}
    for name in ("numpy", "scipy", "sympy", "control", "matplotlib", "pandas"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


@dataclass(frozen=True)
class ReportResult:
    """Where the report went, and the report.

    Attributes
    ----------
    out_dir : Path
    html, markdown, summary_path : Path
        ``report.html``, ``report.md`` and ``summary.json`` in ``out_dir``.
    report : StabilityReport
    """

    out_dir: Path
    html: Path
    markdown: Path
    summary_path: Path
    report: StabilityReport

    @property
    def summary(self) -> dict:
        """The contents of ``summary.json`` (:meth:`StabilityReport.to_dict`)."""
        return self.report.to_dict()

    def summary_lines(self) -> list[str]:
        """The command's console summary: where the report went and what it found.

        Returns
        -------
        list of str
        """
        return ([f"zerodyn report written to {self.html}"] + self.report.summary_lines()
                + [f"  also: {self.markdown}, {self.summary_path}"])


def build_report(params: Params | None = None, out_dir="report", *, points: int = 201,
                 progress=None) -> ReportResult:
    """Run every study of the report and write it to ``out_dir``.

    Parameters
    ----------
    params : Params, optional
        The configuration (default: the paper's). The damped cases use
        ``params.damping_ratio`` or, when it is 0, :data:`DEFAULT_STUDY_DAMPING`.
    out_dir : str or Path
        The output folder (created; files of an earlier report are overwritten).
    points : int
        Time-grid points of the zero-dynamics studies.
    progress : callable, optional
        ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`): the
        studies, simulations and cross-check are stages of one total of 1000 units.

    Returns
    -------
    ReportResult

    Raises
    ------
    ModelError, InfeasibleTaskError
        The start pose is out of reach, or the task cannot be carried out (checked
        before anything is written).
    OutputPathError, OutputBusyError
        ``out_dir`` cannot be written, or another run is writing it (checked before
        anything runs; the folder is held for the length of the run).
    """
    params = params or Params()
    _check_inputs(params)
    with OutputFolder(out_dir, option="out_dir"):
        out = Path(out_dir)
        stage = out / STAGE
        shutil.rmtree(stage, ignore_errors=True)     # a run killed outright left it
        stage.mkdir()
        try:
            result = _build_report(params, stage, points=points, progress=progress)
        except BaseException:
            _keep_incomplete(out, stage)
            raise
        return _publish(out, stage, result)


#: The hidden folder a report is built in, inside its output folder.
STAGE = ".partial"
#: The folder an incomplete report is left in, inside its output folder.
INCOMPLETE = "incomplete"
#: Every file a report writes (so that an earlier report's leftovers are known).
REPORT_FILES = ("report.html", "report.md", "summary.json", "crosscheck.png",
                "pole_map.png", "poles_vs_time.png", "transition_growth.png",
                "flexible_errors.png", "rigid_errors.png")


def _keep_incomplete(out: Path, stage: Path) -> None:
    """Move the stage of a report that stopped early to ``out/incomplete``."""
    target = out / INCOMPLETE
    shutil.rmtree(target, ignore_errors=True)
    if any(stage.iterdir()):
        os.replace(stage, target)
    else:
        stage.rmdir()


def _publish(out: Path, stage: Path, result) -> "ReportResult":
    """Move a complete report from its stage into ``out`` (Ctrl-C held off meanwhile,
    so that the folder never holds half of it)."""
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()
    if main:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        written = {p.name for p in stage.iterdir()}
        for name in sorted(written):
            os.replace(stage / name, out / name)
        for name in REPORT_FILES:
            if name not in written and (out / name).is_file():
                (out / name).unlink()
        shutil.rmtree(out / INCOMPLETE, ignore_errors=True)
        stage.rmdir()
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    return ReportResult(out, out / "report.html", out / "report.md", out / "summary.json",
                        result.report)


def _check_inputs(params) -> None:
    """Refuse a configuration whose task cannot be carried out, before the output
    folder is touched (a bad input leaves nothing behind): building the task runs its
    checks (:meth:`zerodyn.task.Task.from_params`)."""
    from zerodyn.task import Task

    Task.from_params(params)


class _Progress:
    """The report's progress (:mod:`zerodyn.progress`): its steps share
    :data:`_UNITS` units of one total; each study gets the callback of its share."""

    def __init__(self, progress):
        self.progress = progress

    def at(self, fraction: float, message: str) -> None:
        notify(self.progress, round(_UNITS * fraction), _UNITS, message)

    def share(self, start: float, stop: float, message: str):
        return stage(self.progress, round(_UNITS * start), round(_UNITS * stop), _UNITS,
                     message)


class _Run:
    """One report being built: its folder, the studies' objects the figures need,
    and the report so far (written to ``summary.json`` after each step)."""

    def __init__(self, params, out: Path, points: int, progress):
        self.out, self.points, self.progress = out, points, _Progress(progress)
        self.start = time.perf_counter()
        zeta = params.damping_ratio or DEFAULT_STUDY_DAMPING
        self.undamped = params.replace(damping_ratio=0.0)
        self.damped = params.replace(damping_ratio=zeta)
        self.report = StabilityReport(Configuration(params, zeta), versions())
        self.studies: dict = {}
        self.flex = self.rigid = self.check = None

    def finish(self, name: str, report: StabilityReport, started: float) -> None:
        self.report = replace(report, completed_steps=(*report.completed_steps, name),
                              timings_s={**report.timings_s,
                                         name: time.perf_counter() - started})
        self.write_summary()

    def write_summary(self) -> None:
        write_json(self.out / "summary.json", self.report.to_dict())

    def write_documents(self) -> None:
        self.write_summary()
        write_text_atomic(self.out / "report.md", self.report.to_markdown())
        write_text_atomic(self.out / "report.html", self.report.to_html(self.out))


def _build_report(params, out, *, points, progress) -> ReportResult:
    from zerodyn.reporting.drawing import FigureQueue

    run = _Run(params, out, points, progress)
    try:
        with FigureQueue() as queue:
            for k, (key, where, damped) in enumerate(CASES):
                _zero_dynamics_step(run, k, key, where, damped)
            _queue_study_figures(run, queue)
            _at_rest_step(run)
            _tracking_step(run)
            _queue_tracking_figures(run, queue)
            _crosscheck_step(run, queue)
            run.progress.at(0.88, "drawing figures")
            _collect_figures(run, queue)
        run.report = replace(run.report, wall_time_s=time.perf_counter() - run.start)
        run.write_documents()
    except BaseException as exc:
        interrupted = isinstance(exc, KeyboardInterrupt)
        reason = "interrupted" if interrupted else f"failed: {type(exc).__name__}: {exc}"
        errors = run.report.errors if interrupted else (*run.report.errors,
                                                        f"{type(exc).__name__}: {exc}")
        run.report = replace(run.report, errors=errors, incomplete=reason,
                             wall_time_s=time.perf_counter() - run.start)
        try:
            run.write_documents()
        except Exception:        # noqa: BLE001 — the first error is the one to report
            pass
        raise
    run.progress.at(1.0, "done")
    return ReportResult(out, out / "report.html", out / "report.md", out / "summary.json",
                        run.report)


# --------------------------------------------------------------------- steps
def _zero_dynamics_step(run, k, key, where, damped) -> None:
    """One zero-dynamics study case (frozen, FTLE, sampled) of :data:`CASES`."""
    from zerodyn.analysis.stability import zero_dynamics_study

    started = time.perf_counter()
    run.progress.at(0.05 + 0.15 * k, f"zero dynamics ({key})")
    study = zero_dynamics_study(
        run.damped if damped else run.undamped, damping_in=where, points=run.points,
        sampled_points=21,
        progress=run.progress.share(0.05 + 0.15 * k, 0.2 + 0.15 * k,
                                    f"zero dynamics ({key})"))
    run.studies[key] = study
    cases = replace(run.report.zero_dynamics, **{key: ZeroDynamicsCase.from_study(study)})
    run.finish(f"zero dynamics ({key})", replace(run.report, zero_dynamics=cases), started)


def _closed_form(params) -> ClosedForm:
    """The closed-form zero-dynamics poles at rest: the frequencies of the oscillatory
    pairs ±iω and the rates of the real pairs ±σ (an unstable zero dynamics)."""
    from zerodyn.analysis.closed_form import zero_dynamics_poles

    poles = zero_dynamics_poles(params)[::2]
    return ClosedForm(params.stiffness_model,
                      sorted(float(abs(p.imag)) for p in poles if p.imag != 0),
                      sorted(float(abs(p.real)) for p in poles if p.imag == 0))


def _aliasing(params, arm, study) -> Aliasing:
    """Modes above the Nyquist frequency π/T of the controller's sampling period."""
    from zerodyn.preflight import modes_above_nyquist

    T = params.sampling_period
    elastic = modes_above_nyquist(arm.locked_modes()[0], T)
    zd = modes_above_nyquist(np.abs(study.frozen.poles.imag).max(axis=0), T)
    notes = []
    if elastic:
        notes.append("elastic modes (joints locked) above π/T = "
                     f"{math.pi / T:.4g} rad/s: " + ", ".join(f"{w:.4g}" for w in elastic)
                     + " rad/s; the simulation's controller cannot resolve them")
    if zd:
        notes.append(f"zero-dynamics poles above π/T = {math.pi / T:.4g} rad/s: "
                     + ", ".join(f"{w:.4g}" for w in zd) + " rad/s; the "
                     "sampled-data analysis is dominated by aliasing")
    return Aliasing(math.pi / T, elastic, zd, notes)


def _at_rest_step(run) -> None:
    """Closed form (2 links), the per-link law of the n-link closed form and the
    per-link estimates, structure and aliasing at rest."""
    from zerodyn.analysis.closed_form import link_mode_omega_squared, per_link_estimates
    from zerodyn.analysis.structure import input_output_structure, linear_zero_dynamics_poles
    from zerodyn.control.outputs import extra_outputs, output_structure
    from zerodyn.model import ArmModel

    started = time.perf_counter()
    params, undamped = run.report.params, run.undamped
    two_links = params.n_links == 2          # the full closed form is the 2-link arm's
    arm0 = ArmModel(undamped)
    facts = input_output_structure(arm0).to_dict()
    task = output_structure(arm0, extra_outputs(undamped.extra_outputs, arm0.n_links),
                            arm0.x0)
    zeros = linear_zero_dynamics_poles(arm0)
    structure = Structure(
        **{k: facts[k] for k in ("rank_JMinvD", "max_norm_JMinvD", "max_norm_J0M0invD",
                                 "min_decoupling_singular_value", "rank_decoupling",
                                 "rank_damped_third_derivative", "relative_degree",
                                 "relative_degree_with_model_damping")},
        outputs=list(task.names), relative_degrees=list(task.relative_degrees),
        invariant_zeros_at_rest_rad_s=sorted({round(abs(z.imag), 6) for z in zeros}),
        invariant_zeros_at_rest={"real": zeros.real.tolist(), "imag": zeros.imag.tolist()})
    other = "cantilever" if params.stiffness_model == "decoupled" else "decoupled"
    law = link_mode_omega_squared(undamped)
    at_t0 = run.studies["no_damping"].frozen.poles[0]
    at_rest = AtRest(
        closed_form=_closed_form(undamped) if two_links else None,
        other_stiffness_model=(_closed_form(undamped.replace(stiffness_model=other))
                               if two_links else None),
        per_link_estimates_rad_s={k: [float(x) for x in v]
                                  for k, v in per_link_estimates(undamped).items()},
        structure=structure,
        aliasing=_aliasing(params, arm0, run.studies["no_damping"]),
        per_link_law_omega_squared=[float(w2) if math.isfinite(w2) else None for w2 in law],
        per_link_law_at_rest=[_among(w2, at_t0) for w2 in law])
    run.finish("closed form and structure", replace(run.report, at_rest=at_rest), started)


def _among(omega_squared, poles) -> bool:
    """The per-link pair ±sqrt(−ω²) is among ``poles`` (to :data:`PER_LINK_RTOL`)."""
    if not math.isfinite(omega_squared):
        return False
    pair = np.sqrt(complex(-omega_squared))
    scale = max(abs(pair), 1.0)
    return bool(min(abs(poles - pair)) <= PER_LINK_RTOL * scale
                and min(abs(poles + pair)) <= PER_LINK_RTOL * scale)


def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _before_the_stop(result):
    """The largest mode of the force error in the second before a run that did not
    complete stopped, or lost the contact if it did so first (None for a completed
    run; frequency and rate None when no mode is found)."""
    from zerodyn.analysis.signals import contact_loss_time, exponential_modes

    if result.completed:
        return None
    t_lost = contact_loss_time(result)
    t_lin = result.t_end if math.isnan(t_lost) else t_lost
    span = (max(0.0, t_lin - 1.0), t_lin)
    modes = exponential_modes(result.time, result.force_error, span=span)
    if not modes:
        return Oscillation(None, None, [float(x) for x in span])
    return Oscillation(_finite_or_none(modes[0].frequency),
                       _finite_or_none(modes[0].growth_rate), [float(x) for x in span])


def _tracking_step(run) -> None:
    """Both controllers on the task, with the oscillations the report measures."""
    from zerodyn.analysis.signals import contact_loss_time, dominant_oscillation
    from zerodyn.task import simulate_task

    started = time.perf_counter()
    params = run.report.params
    run.progress.at(0.5, "simulating the flexible controller")
    flex = simulate_task(params, controller="flexible",
                         progress=run.progress.share(0.5, 0.65, "flexible controller"))
    run.progress.at(0.65, "simulating the rigid controller")
    rigid = simulate_task(params, controller="rigid",
                          progress=run.progress.share(0.65, 0.7, "rigid controller"))
    run.flex, run.rigid = flex, rigid
    flex_run = flex.summary()
    late = None
    if flex.completed:
        fit = dominant_oscillation(flex.time, flex.force_error)
        late = Oscillation(_finite_or_none(fit.frequency), _finite_or_none(fit.growth_rate))
    flexible = TrackingResult(
        flex_run, contact_lost_s=_finite_or_none(contact_loss_time(flex)),
        late_oscillation=late, oscillation=_before_the_stop(flex))
    rigid_run = rigid.summary()
    rigid_result = TrackingResult(rigid_run, contact_lost_s=rigid_run["contact_lost_s"],
                                  oscillation=_before_the_stop(rigid))
    run.finish("simulations", replace(run.report, tracking=Tracking(flexible, rigid_result)),
               started)


def _crosscheck_step(run, queue) -> None:
    """eq (34) linearised along the task and driven by the flexible run, against it
    (its figure queued on ``queue``); a failure is recorded in the report's errors and
    the report goes on."""
    from zerodyn.analysis.crosscheck import predict_internal_motion
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.model import ArmModel
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    started = time.perf_counter()
    params = run.report.params
    run.progress.at(0.7, "cross-checking the linearised zero dynamics")
    report = run.report
    try:
        arm = ArmModel(params)
        ctl = FlexibleHybridController(arm, paper_position_trajectory(),
                                       paper_force_trajectory())
        zdm = ZeroDynamicsModel(ctl)
        lin = zdm.along_task(np.linspace(0.0, params.t_end, 101),
                             progress=run.progress.share(0.7, 0.85, "cross-check"))
        check = predict_internal_motion(lin, run.flex, ctl, zdm=zdm)
        window = check.time <= 0.75 * params.t_end
        err = np.abs(check.predicted[:, :2] - check.simulated[:, :2])
        scale = np.max(np.abs(check.simulated[:, :2]), axis=0)
        figure = "crosscheck.png"
        queue.submit("crosscheck", run.out / figure, _crosscheck_figure, check)
        report = replace(report, crosscheck=CrossCheck(
            coordinates=list(check.names[:2]),
            relative_error=check.relative_error.tolist(),
            relative_error_first_75_percent=(
                np.max(err[window], axis=0) / np.where(scale > 0, scale, 1)).tolist(),
            max_simulated_rad=scale.tolist(), figure=figure, z_reference=lin.z_reference))
    except Exception as exc:  # the rest of the report is still worth writing
        report = replace(report, errors=(*report.errors,
                                         f"cross-check: {type(exc).__name__}: {exc}"))
    run.finish("cross-check", report, started)


# ------------------------------------------------------------------- figures
#: The report's figures by role, in the order the report shows them.
FIGURES = ("crosscheck", "pole_map", "poles_vs_time", "transition", "flexible_errors",
           "rigid_errors")


def _queue_study_figures(run, queue) -> None:
    """The figures of the three zero-dynamics studies alone, queued once they ran."""
    queue.submit("pole_map", run.out / "pole_map.png", _pole_map_figure, run.studies)
    queue.submit("transition", run.out / "transition_growth.png", _growth_figure,
                 run.studies)


def _queue_tracking_figures(run, queue) -> None:
    """The figures that also show the runs of the two controllers."""
    queue.submit("poles_vs_time", run.out / "poles_vs_time.png", _poles_time_figure,
                 run.studies, run.flex)
    queue.submit("flexible_errors", run.out / "flexible_errors.png", _tracking_figure,
                 run.flex)
    queue.submit("rigid_errors", run.out / "rigid_errors.png", _tracking_figure, run.rigid)


def _collect_figures(run, queue) -> None:
    """Wait for the queued figures; a figure that could not be drawn is recorded in
    the report's errors and left out of it."""
    started = time.perf_counter()
    drawn, errors = queue.wait(run.progress.share(0.88, 1.0, "figures"))
    report = run.report
    if report.crosscheck is not None and "crosscheck" not in drawn:
        report = replace(report, crosscheck=replace(report.crosscheck, figure=None))
    report = replace(report, figures={k: drawn[k] for k in FIGURES if k in drawn},
                     errors=(*report.errors, *errors))
    run.finish("figures", report, started)


def _pole_map_figure(studies):
    from zerodyn.reporting.figures import new_subplots, plot_pole_map, upper_half_poles

    fig, axes = new_subplots(1, 3, figsize=(16, 5))
    nd = studies["no_damping"]
    plot_pole_map(nd.frozen, axes[0], sampled=nd.sampled)
    axes[0].set_title("no damping: frozen-time (dots) and sampled-data (rings)")
    plot_pole_map([studies["damping_plant"].frozen, studies["damping_both"].frozen],
                  axes[1], colorbar=False)
    axes[1].set_title("with damping (frozen-time)")
    two_link = nd.frozen.poles.shape[1] == 4      # the paper's arm: zoom on its lower pair
    for ax, (lo, hi) in zip(axes[2:], [(150.0, 210.0) if two_link else (0.0, None)]):
        for j, (key, s) in enumerate(studies.items()):
            P = upper_half_poles(s.frozen.poles)
            ax.plot(P.real.ravel(), P.imag.ravel(), ".", ms=2, color=f"C{j}",
                    label=s.frozen.label)
        ax.set_ylim(lo, hi)
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel("real part [1/s]")
        ax.set_ylabel("imaginary part [rad/s]")
        ax.set_title("upper half-plane, all cases")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def _poles_time_figure(studies, flex):
    from zerodyn.reporting.figures import new_subplots, plot_poles_vs_time

    fig, axes = new_subplots(3, 1, figsize=(9, 8), sharex=True)
    plot_poles_vs_time([s.frozen for s in studies.values()], axes=axes[:2],
                       sampled=studies["no_damping"].sampled)
    axes[2].plot(flex.time, flex.position_error * 1e3, lw=0.8)
    axes[2].set_ylabel("e_P [mm] (flexible)")
    axes[2].set_xlabel("time [s]")
    axes[2].grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    return fig


def _growth_figure(studies):
    from zerodyn.reporting.figures import new_subplots, plot_transition_growth

    fig, ax = new_subplots(figsize=(8, 3.2))
    plot_transition_growth([s.growth for s in studies.values()], ax,
                           labels=[f"{s.frozen.label}: FTLE {s.growth.ftle:+.3g} 1/s"
                                   for s in studies.values()])
    return fig


def _tracking_figure(result):
    from zerodyn.reporting.figures import tracking_figure

    return tracking_figure(result)


def _crosscheck_figure(check):
    from zerodyn.reporting.figures import new_subplots

    fig, axes = new_subplots(2, 1, figsize=(9, 5), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(check.time, check.simulated[:, i] * 1e3, lw=1.0, label="nonlinear simulation")
        ax.plot(check.time, check.predicted[:, i] * 1e3, lw=0.8, ls="--",
                label="linearised zero dynamics (eq 34) driven by the run")
        ax.set_ylabel(f"{symbol(check.names[i])} [mrad]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time [s]")
    return fig
