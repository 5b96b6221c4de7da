"""The stability report of one configuration: ``zerodyn report``.

:func:`build_report` runs the zero-dynamics study without damping, with damping in
the plant and with damping in the plant and the controller's model, the paper's
controller and the rigid comparison controller on the task, the cross-check of the
linearised zero dynamics against the simulation, and writes

* ``report.html`` — self-contained (figures embedded as data URIs, no network),
* ``report.md`` — the same text, figures referenced beside it,
* the figures as PNG,
* ``summary.json`` — every number the report states.

In ``summary.json`` the cross-check's ``"coordinates"`` names the two internal
coordinates compared (the first two of the study's ``internal_coordinates``: φ1, φ2
for the 2-link arm, e.g. δ2, φ1 for three links); ``"relative_error_phi"``,
``"relative_error_phi_first_75_percent"`` and ``"max_phi_simulated_rad"`` keep their
2-link names and hold the values of those two coordinates, in that order.

Work already written to the folder is not deleted when a later step fails; the
error is recorded in ``summary.json`` under ``"errors"``.
"""

from __future__ import annotations

import base64
import html
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zerodyn import __version__
from zerodyn.outputs import OutputFolder, write_json
from zerodyn.params import Params
from zerodyn.progress import notify, stage

__all__ = ["build_report", "ReportResult", "PAPER_VALUES", "versions", "closed_form_pairs"]

#: What the paper reports (section 5, Fig. 6–10).
PAPER_VALUES = {
    "max_position_error_m": 1e-4,
    "max_force_error_n": 0.03,
    "zero_dynamics_frequencies_rad_s": [160.0, 200.0],
    "flexible_stable": True,
    "rigid_oscillates": True,
}
#: Damping ratio of the damped cases when the configuration has none.
DEFAULT_STUDY_DAMPING = 0.02

#: Units of the report's progress (its stages share them).
_UNITS = 1000


def versions() -> dict:
    """Versions of Python, zerodyn and its dependencies."""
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
    """Where the report went and its summary."""

    out_dir: Path
    html: Path
    markdown: Path
    summary_path: Path
    summary: dict


_GREEK = {"phi": "φ", "delta": "δ", "theta": "θ"}


def _symbol(name: str) -> str:
    """'phi1' -> 'φ1', 'delta2_dot' -> 'δ2_dot': a coordinate name as the report prints it."""
    for word, letter in _GREEK.items():
        if name.startswith(word):
            return letter + name[len(word):]
    return name


def _values(values) -> str:
    """The distinct values of a rank over the states, plainly: '1', or '1–2'."""
    values = sorted(int(v) for v in values)
    return (str(values[0]) if values[0] == values[-1] else f"{values[0]}–{values[-1]}")


def _fmt(v, digits=3):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v == 0 or not math.isfinite(v):
            return f"{v:g}"
        return f"{v:.{digits}g}" if 1e-3 <= abs(v) < 1e4 else f"{v:.{digits}e}"
    return str(v)


def build_report(params: Params | None = None, out_dir="report", *, points: int = 201,
                 progress=None) -> ReportResult:
    """Run every study of the report and write it to ``out_dir``.

    Parameters
    ----------
    params : Params, optional
        The configuration (default: the paper's). The damped cases use
        ``params.damping_ratio`` or, when it is 0, 0.02.
    out_dir : str or Path
    points : int
        Time-grid points of the zero-dynamics studies.
    progress : callable, optional
        ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`): the
        studies, simulations and cross-check are stages of one total of 1000 units.

    Raises
    ------
    ModelError, InfeasibleTaskError
        The start pose is out of reach, or the task cannot be carried out (checked
        before anything is written).
    OutputPathError, OutputBusyError
        ``out_dir`` cannot be written, or another run is writing it (checked before
        anything runs; the folder is held for the length of the run).
    """
    _check_inputs(params or Params())
    with OutputFolder(out_dir, option="out_dir"):
        return _build_report(params, Path(out_dir), points=points, progress=progress)


def _check_inputs(params) -> None:
    """Refuse a configuration whose task cannot be carried out, before the output
    folder is touched (a bad input leaves nothing behind): building the task runs its
    checks (:meth:`zerodyn.task.Task.from_params`)."""
    from zerodyn.task import Task

    Task.from_params(params)


def _build_report(params, out, *, points, progress) -> ReportResult:
    from zerodyn.reporting import figures

    start = time.perf_counter()
    params = params or Params()
    zeta = params.damping_ratio or DEFAULT_STUDY_DAMPING
    undamped = params.replace(damping_ratio=0.0)
    damped = params.replace(damping_ratio=zeta)
    summary: dict = {"zerodyn_version": __version__, "versions": versions(),
                     "parameters": params.to_dict(), "parameters_digest": params.digest(),
                     "assumed_parameters": [r["name"] for r in Params.describe()
                                            if r["assumed"]],
                     "study_damping_ratio": zeta, "errors": []}
    figs: dict[str, str] = {}

    done: list[str] = []

    def step(fraction, message):
        notify(progress, round(_UNITS * fraction), _UNITS, message)

    def checkpoint(name):
        done.append(name)
        summary["completed_steps"] = list(done)
        write_json(out / "summary.json", summary)

    try:
        studies, flex, rigid = _run_studies(params, undamped, damped, points, summary, figs,
                                            out, step, checkpoint, progress=progress)
    except Exception as exc:
        summary["errors"].append(f"{type(exc).__name__}: {exc}")
        summary["wall_time_s"] = time.perf_counter() - start
        write_json(out / "summary.json", summary)
        text = ("# zerodyn stability report (incomplete)\n\n"
                f"A step failed: {summary['errors'][-1]}\n\n"
                f"Finished steps, kept in summary.json: {', '.join(done) or 'none'}.\n")
        (out / "report.md").write_text(text)
        (out / "report.html").write_text(_html(text, out))
        raise
    nd = studies["no_damping"]

    # ----------------------------------------------------------------- figures
    step(0.88, "drawing figures")
    figs["pole_map"] = _save(out, "pole_map.png", _pole_map_figure, studies)
    figs["poles_vs_time"] = _save(out, "poles_vs_time.png", _poles_time_figure, studies, flex)
    figs["transition"] = _save(out, "transition_growth.png", _growth_figure, studies)
    figs["flexible_errors"] = _save(out, "flexible_errors.png", figures.save_tracking_figure,
                                    flex, direct=True)
    figs["rigid_errors"] = _save(out, "rigid_errors.png", figures.save_tracking_figure,
                                 rigid, direct=True)
    summary["figures"] = figs

    # -------------------------------------------------------------- comparison
    summary["comparison"] = _comparison(summary, nd)
    summary["wall_time_s"] = time.perf_counter() - start
    write_json(out / "summary.json", summary)
    md = _markdown(summary, params, figs)
    (out / "report.md").write_text(md)
    (out / "report.html").write_text(_html(md, out))
    step(1.0, "done")
    return ReportResult(out, out / "report.html", out / "report.md", out / "summary.json",
                        summary)


def _run_studies(params, undamped, damped, points, summary, figs, out, step, checkpoint, *,
                 progress):
    """The computing steps of :func:`build_report`: numbers go into ``summary``
    (checkpointed to summary.json after each step); returns the study objects and
    the two runs for the figures."""
    from zerodyn.analysis.closed_form import per_link_estimates
    from zerodyn.analysis.crosscheck import predict_internal_motion
    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.analysis.structure import input_output_structure, linear_zero_dynamics_poles
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.control.outputs import extra_outputs, output_structure
    from zerodyn.model import ArmModel
    from zerodyn.task import simulate_task
    from zerodyn.trajectories import paper_force_trajectory, paper_position_trajectory

    # ------------------------------------------------------------ zero dynamics
    step(0.0, "zero dynamics, no damping")
    studies = {}
    cases = (("no_damping", undamped, "plant"), ("damping_plant", damped, "plant"),
             ("damping_both", damped, "both"))
    for k, (key, p, where) in enumerate(cases):
        studies[key] = zero_dynamics_study(
            p, damping_in=where, points=points, sampled_points=21,
            progress=stage(progress, 50 + 150 * k, 200 + 150 * k, _UNITS,
                           f"zero dynamics ({key})"))
        summary[f"zero_dynamics_{key}"] = _study_summary(studies[key])
        checkpoint(f"zero dynamics ({key})")
    two_links = params.n_links == 2          # the closed form is the 2-link arm's
    summary.update(_closed_form(undamped) if two_links else
                   {"closed_form_frequencies_rad_s": None,
                    "closed_form_real_poles_per_s": None})
    summary["per_link_estimates_rad_s"] = {k: [float(x) for x in v] for k, v in
                                           per_link_estimates(undamped).items()}
    arm0 = ArmModel(undamped)
    summary["structure"] = input_output_structure(arm0).to_dict()
    task = output_structure(arm0, extra_outputs(undamped.extra_outputs, arm0.n_links),
                            arm0.x0)
    summary["structure"]["outputs"] = list(task.names)
    summary["structure"]["relative_degrees"] = list(task.relative_degrees)
    summary["structure"]["invariant_zeros_at_rest_rad_s"] = sorted(
        {round(abs(z.imag), 6) for z in linear_zero_dynamics_poles(arm0)})
    other = "cantilever" if params.stiffness_model == "decoupled" else "decoupled"
    summary["other_stiffness_model"] = {
        "stiffness_model": other, **_closed_form(undamped.replace(stiffness_model=other))
    } if two_links else None
    summary["aliasing"] = _aliasing(params, arm0, studies["no_damping"])
    checkpoint("closed form and structure")

    # -------------------------------------------------------------- simulations
    step(0.5, "simulating the flexible controller")
    flex = simulate_task(params, controller="flexible",
                         progress=stage(progress, 500, 650, _UNITS, "flexible controller"))
    step(0.65, "simulating the rigid controller")
    rigid = simulate_task(params, controller="rigid",
                          progress=stage(progress, 650, 700, _UNITS, "rigid controller"))
    summary["flexible"] = flex.summary()
    summary["rigid"] = rigid.summary()
    from zerodyn.analysis.signals import (contact_loss_time, dominant_oscillation,
                                          exponential_modes)

    t_lost_flex = contact_loss_time(flex)
    summary["flexible"]["contact_lost_s"] = _finite_or_none(t_lost_flex)
    late = dominant_oscillation(flex.time, flex.force_error)
    summary["flexible"]["late_oscillation_rad_s"] = _finite_or_none(late.frequency)
    summary["flexible"]["late_oscillation_growth_per_s"] = _finite_or_none(late.growth_rate)
    if not rigid.completed:
        t_lost = contact_loss_time(rigid)
        t_lin = rigid.t_end if math.isnan(t_lost) else t_lost
        modes = exponential_modes(rigid.time, rigid.force_error,
                                  span=(max(0.0, t_lin - 1.0), t_lin))
        if modes:
            summary["rigid"]["oscillation_rad_s"] = _finite_or_none(modes[0].frequency)
            summary["rigid"]["oscillation_growth_per_s"] = _finite_or_none(
                modes[0].growth_rate)
    checkpoint("simulations")

    # ------------------------------------------------------------- cross-check
    step(0.7, "cross-checking the linearised zero dynamics")
    try:
        arm = ArmModel(params)
        ctl = FlexibleHybridController(arm, paper_position_trajectory(),
                                       paper_force_trajectory())
        zdm = ZeroDynamicsModel(ctl)
        lin = zdm.along_task(np.linspace(0.0, params.t_end, 101),
                             progress=stage(progress, 700, 850, _UNITS, "cross-check"))
        check = predict_internal_motion(lin, flex, ctl, zdm=zdm)
        window = check.time <= 0.75 * params.t_end
        err = np.abs(check.predicted[:, :2] - check.simulated[:, :2])
        scale = np.max(np.abs(check.simulated[:, :2]), axis=0)
        # the keys say phi after the 2-link arm, whose first two internal coordinates
        # are φ1, φ2; for any arm they hold the first two of "coordinates"
        summary["crosscheck"] = {
            "coordinates": list(check.names[:2]),
            "relative_error_phi": check.relative_error.tolist(),
            "relative_error_phi_first_75_percent": (
                np.max(err[window], axis=0) / np.where(scale > 0, scale, 1)).tolist(),
            "max_phi_simulated_rad": scale.tolist()}
        figs["crosscheck"] = _save(out, "crosscheck.png", _crosscheck_figure, check)
    except Exception as exc:  # the rest of the report is still worth writing
        summary["errors"].append(f"cross-check: {type(exc).__name__}: {exc}")
    checkpoint("cross-check")
    return studies, flex, rigid


# ----------------------------------------------------------------- helpers
def _closed_form(params) -> dict:
    """The closed-form zero-dynamics poles at rest: the frequencies of the oscillatory
    pairs ±iω and the rates of the real pairs ±σ (an unstable zero dynamics)."""
    from zerodyn.analysis.closed_form import zero_dynamics_poles

    poles = zero_dynamics_poles(params)[::2]
    return {"closed_form_frequencies_rad_s": sorted(float(abs(p.imag)) for p in poles
                                                    if p.imag != 0),
            "closed_form_real_poles_per_s": sorted(float(abs(p.real)) for p in poles
                                                   if p.imag == 0)}


def closed_form_pairs(d) -> str:
    """'±160.4i, ±285.0': the closed-form poles of a report summary (or of its
    ``other_stiffness_model``)."""
    return ", ".join([f"±{x:.1f}i" for x in d["closed_form_frequencies_rad_s"]]
                     + [f"±{x:.1f}" for x in d["closed_form_real_poles_per_s"]])


def _aliasing(params, arm, study) -> dict:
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
    return {"nyquist_rad_s": math.pi / T, "elastic_modes_above_nyquist_rad_s": elastic,
            "zero_dynamics_modes_above_nyquist_rad_s": zd, "notes": notes}


def _study_summary(study) -> dict:
    d = study.to_dict()
    keep = ("max_real_part", "frequencies_rad_s_at_t0", "frequency_ranges_rad_s",
            "ftle_per_s", "transition_max_norm", "sampled_max_real_part_by_period",
            "continuous_closed_loop_max_real_part", "transform_min_singular_value",
            "verdict", "frozen_verdict", "sampled_verdict", "damping_ratio", "damping_in",
            "growth_threshold_per_s", "servo_poles", "wall_time_s", "internal_coordinates")
    return {k: d[k] for k in keep}


def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _save(out, name, fn, *args, direct=False):
    path = out / name
    if direct:
        fn(*args, path)
    else:
        from zerodyn.reporting.figures import save_figure

        save_figure(fn(*args), path)
    return name


def _pole_map_figure(studies):
    from zerodyn.reporting.figures import new_subplots, plot_pole_map, upper_half_poles

    fig, axes = new_subplots(1, 3, figsize=(16, 5), layout="constrained")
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

    fig, axes = new_subplots(3, 1, figsize=(9, 8), sharex=True, layout="constrained")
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


def _crosscheck_figure(check):
    from zerodyn.reporting.figures import new_subplots

    fig, axes = new_subplots(2, 1, figsize=(9, 5), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(check.time, check.simulated[:, i] * 1e3, lw=1.0, label="nonlinear simulation")
        ax.plot(check.time, check.predicted[:, i] * 1e3, lw=0.8, ls="--",
                label="linearised zero dynamics (eq 34) driven by the run")
        ax.set_ylabel(f"{_symbol(check.names[i])} [mrad]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time [s]")
    return fig


def _comparison(summary, nd) -> list[dict]:
    f, r = summary["flexible"], summary["rigid"]
    w = sorted(summary["zero_dynamics_no_damping"]["frequencies_rad_s_at_t0"])
    rows = [
        dict(quantity="flexible controller completes the task", paper="yes (stable)",
             zerodyn=_fmt(f["completed"]), agrees=f["completed"]),
        dict(quantity="largest position error (flexible) [m]", paper="≈1e-4",
             zerodyn=_fmt(f["max_position_error_m"]),
             agrees=f["max_position_error_m"] is not None
             and 0.5 <= f["max_position_error_m"] / 1e-4 <= 2.0),
        dict(quantity="largest force error (flexible) [N]", paper="≈0.03",
             zerodyn=_fmt(f["max_force_error_n"]),
             agrees=f["max_force_error_n"] is not None
             and 0.5 <= f["max_force_error_n"] / 0.03 <= 2.0),
        dict(quantity="undamped zero-dynamics poles [rad/s]", paper="≈ ±160i, ±200i",
             zerodyn=(", ".join(f"±{x:.1f}i" for x in w)
                      if not summary["closed_form_real_poles_per_s"]
                      else closed_form_pairs(summary)
                      + " (closed form; a real pair: unstable)"),
             agrees=not summary["closed_form_real_poles_per_s"] and len(w) == 2
             and abs(w[0] - 160) < 8 and abs(w[1] - 200) < 10),
        dict(quantity="undamped zero dynamics on the stability boundary", paper="yes",
             zerodyn=summary["zero_dynamics_no_damping"]["verdict"],
             agrees=summary["zero_dynamics_no_damping"]["verdict"] == "marginal"),
        dict(quantity="damping moves the poles left", paper="expected",
             zerodyn=_fmt(summary["zero_dynamics_damping_plant"]["max_real_part"]) + " 1/s",
             agrees=summary["zero_dynamics_damping_plant"]["max_real_part"] < 0),
        dict(quantity="rigid controller: large oscillation, stability lost", paper="yes",
             zerodyn=("diverged at " + _fmt(r["t_end_s"]) + " s, oscillation "
                      + _fmt(r.get("oscillation_rad_s")) + " rad/s growing at "
                      + _fmt(r.get("oscillation_growth_per_s")) + " 1/s")
             if not r["completed"]
             else "completed", agrees=not r["completed"]),
        dict(quantity="rigid force error as small as the proposed method's [N]",
             paper="yes", zerodyn=_fmt(r["max_force_error_n"]) + " vs "
             + _fmt(f["max_force_error_n"]) + (" (until it stopped)" if not r["completed"]
                                              else ""),
             agrees=r["max_force_error_n"] is not None and f["max_force_error_n"] is not None
             and r["max_force_error_n"] <= 2.0 * f["max_force_error_n"]),
        dict(quantity="flexible controller keeps the contact", paper="yes (implied)",
             zerodyn="yes" if f.get("contact_lost_s") is None
             else f"lost at {_fmt(f['contact_lost_s'])} s",
             agrees=f.get("contact_lost_s") is None),
    ]
    return rows


def _markdown(s, params, figs) -> str:
    nd, dp, db = (s["zero_dynamics_no_damping"], s["zero_dynamics_damping_plant"],
                  s["zero_dynamics_damping_both"])
    f, r = s["flexible"], s["rigid"]
    L = []
    L.append("# zerodyn stability report")
    L.append("")
    L.append(f"Configuration digest `{s['parameters_digest']}` · zerodyn {s['zerodyn_version']}"
             f" · generated in {s['wall_time_s']:.1f} s")
    L.append("")
    L.append("## Verdict")
    L.append("")
    if s["closed_form_real_poles_per_s"]:
        L.append(f"**The zero dynamics is unstable**: at rest it has the real pole pair "
                 + ", ".join(f"±{x:.4g} 1/s" for x in s["closed_form_real_poles_per_s"])
                 + f" ((N₂ − 1)·I_m2 = {(params.N2 - 1) * params.Im2:.3g} kg m² exceeds "
                 f"I₁ = {params.I1:.3g} kg m², so the link-1 pair leaves the imaginary "
                 "axis); a motion of the internal coordinates grows by a factor e every "
                 f"{1e3 / max(s['closed_form_real_poles_per_s']):.3g} ms.")
        L.append("")
    for note in s.get("aliasing", {}).get("notes", []):
        L.append(f"**Aliasing**: {note}.")
        L.append("")
    L.append(f"* **Zero dynamics of eq (34), no damping: {nd['verdict']}** — finite-time "
             f"Lyapunov exponent of the transition matrix {_fmt(nd['ftle_per_s'])} 1/s; "
             f"beside it the largest frozen-time real part {_fmt(nd['max_real_part'])} 1/s "
             f"({nd['frozen_verdict']}); threshold ±{_fmt(nd['growth_threshold_per_s'])} "
             "1/s.")
    T = params.sampling_period
    samp = nd["sampled_max_real_part_by_period"]
    L.append(f"* **Sampled every {T * 1e3:g} ms: {nd['sampled_verdict']}** — the "
             "zero-dynamics poles of the sampled-data closed loop have largest real part "
             + ", ".join(f"{_fmt(v)} 1/s at {float(k) * 1e3:g} ms" for k, v in samp.items())
             + ".")
    L.append(f"* With damping ratio {s['study_damping_ratio']:g} in the plant: "
             f"**{dp['verdict']}** (sampled: {dp['sampled_verdict']}); in the plant and the "
             f"controller's model: **{db['verdict']}** (sampled: {db['sampled_verdict']}).")
    L.append(f"* Flexible controller on the task: completed **{_fmt(f['completed'])}**, max "
             f"|e_P| = {_fmt(f['max_position_error_m'])} m, max |e_F| = "
             f"{_fmt(f['max_force_error_n'])} N; in the last second the force error "
             f"oscillates at {_fmt(f.get('late_oscillation_rad_s'))} rad/s, growing at "
             f"{_fmt(f.get('late_oscillation_growth_per_s'))} 1/s.")
    L.append(f"* Rigid controller: completed **{_fmt(r['completed'])}**"
             + (f", stopped at {_fmt(r['t_end_s'])} s: {r['diverged_reason']}"
                if not r["completed"] else "") + ".")
    L.append("")
    L.append("## Against the paper")
    L.append("")
    if params.n_links != 2:
        L.append(f"The paper studies a 2-link arm; this arm has {params.n_links} links "
                 f"(extra outputs {', '.join(params.extra_outputs)}), so its numbers are not "
                 "compared with the paper's. Internal coordinates of the zero dynamics, "
                 "chosen by zerodyn where eq (26) is invertible: "
                 + ", ".join(nd.get("internal_coordinates") or []) + ".")
        L.append("")
    else:
        L.append("| quantity | paper | zerodyn | agrees |")
        L.append("|---|---|---|---|")
        for row in s["comparison"]:
            L.append(f"| {row['quantity']} | {row['paper']} | {row['zerodyn']} | "
                     f"{'yes' if row['agrees'] else '**no**'} |")
        L.append("")
        other = s["other_stiffness_model"]
        L.append("Where the numbers differ, the model is not bent to match. Where they "
                 "agree, note what the agreement rests on: the zero-dynamics frequencies "
                 f"follow from the {params.stiffness_model} reading of eq (4) (the "
                 f"{other['stiffness_model']} reading gives {closed_form_pairs(other)} "
                 "rad/s) and, for the higher pair, from the motor data the paper omits "
                 f"((N₂ − 1)·I_m2 = {(params.N2 - 1) * params.Im2:.3g} kg m² enters ω₁).")
        L.append("")
    if params.n_links == 2:
        L.append("For the paper's configuration the reproduction study "
                 "(docs/reproduction_notes.md) found the quasi-static tracking errors "
                 "(largest at the force peak, independent of the sampling period and of the "
                 "Ḟ estimate) to come from approximation 5: the controller evaluates M and J "
                 "at zero deflection, so at the pose deflected by the load its prediction of "
                 "r2⁽⁴⁾ (eq 15) is off — mostly in how the contact force maps to elastic "
                 "accelerations, −J̃_P(M⁻¹Jᵀ − M0⁻¹J0ᵀ)F — and by the term J M⁻¹ D τ dropped "
                 "from eq (10).")
    if nd["sampled_verdict"] == "unstable":
        seen_by = ("the paper's continuous analysis" if params.n_links == 2 else
                   "the continuous frozen-time analysis")
        L.append("")
        L.append(f"Sampled every {T * 1e3:g} ms the zero dynamics has a pole in the right "
                 "half-plane that "
                 f"{seen_by} does not see: it comes "
                 "from the zero-order hold. In this run the force error oscillates at "
                 f"{_fmt(f.get('late_oscillation_rad_s'))} rad/s in the last second, "
                 f"growing at {_fmt(f.get('late_oscillation_growth_per_s'))} 1/s.")
    L.append("")
    L.append("## Zero dynamics (Fig. 6)")
    L.append("")
    w = nd["frequencies_rad_s_at_t0"]
    if s["closed_form_frequencies_rad_s"] is None:
        L.append("Undamped pole frequencies at t = 0: " + ", ".join(f"±{x:.3f}i" for x in w)
                 + " rad/s; along the task "
                 + "; ".join(f"{lo:.3f}–{hi:.3f}" for lo, hi in nd["frequency_ranges_rad_s"])
                 + " rad/s. The 2-link closed form does not apply to this arm (see "
                 "zerodyn.analysis.closed_form).")
    else:
        L.append("Undamped pole frequencies at t = 0: "
                 + " and ".join(f"±{x:.3f}i" for x in w) + " rad/s; along the task "
                 + "; ".join(f"{lo:.3f}–{hi:.3f}" for lo, hi in nd["frequency_ranges_rad_s"])
                 + " rad/s. Closed form (ω₁² = (EI₁/l₁)/(I₁ − (N₂−1)I_m2), ω₂² = (EI₂/l₂)/I₂ "
                 f"for the decoupled stiffness): {closed_form_pairs(s)} rad/s. With the "
                 f"{s['other_stiffness_model']['stiffness_model']} stiffness model: "
                 f"{closed_form_pairs(s['other_stiffness_model'])} rad/s.")
    st = s["structure"]
    tip, task = "", ""
    if params.n_links != 2:
        tip = " of the tip outputs"
        task = ("; relative degrees of all task outputs at rest: " + ", ".join(
            f"{o} {r}" for o, r in zip(st["outputs"], st["relative_degrees"])))
    L.append("")
    L.append(f"Structure (computed at 50 task-like states): rank(J M⁻¹ D) = "
             f"{_values(st['rank_JMinvD'])} when deflected (largest singular value "
             f"{_fmt(st['max_norm_JMinvD'])}), {_fmt(st['max_norm_J0M0invD'])} at zero "
             "deflection; the decoupling matrix J̃_P M0⁻¹ D has rank "
             f"{_values(st['rank_decoupling'])} (smallest singular value {_fmt(st['min_decoupling_singular_value'])}): "
             f"relative degree{tip} {tuple(st['relative_degree'])}; with damping in eq (11) "
             f"it would be {tuple(st['relative_degree_with_model_damping'])}{task}. "
             "Invariant zeros "
             "of the linearised model at rest (independent check): ±"
             + "i, ±".join(f"{w:.3f}" for w in st["invariant_zeros_at_rest_rad_s"]) + "i rad/s.")
    est = s["per_link_estimates_rad_s"]
    L.append("")
    L.append("Per-link estimates: " + "; ".join(f"{k}: " + ", ".join(f"{x:.2f}" for x in v)
                                                for k, v in est.items()) + " rad/s.")
    L.append("")
    L.append("| case | frozen max Re [1/s] | frozen verdict | FTLE [1/s] | max ‖Φ‖ | verdict "
             "| closed loop max Re [1/s] | sampled max Re [1/s] (T) | sampled verdict |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for name, d in (("no damping", nd), (f"ζ = {s['study_damping_ratio']:g}, plant", dp),
                    (f"ζ = {s['study_damping_ratio']:g}, plant + controller", db)):
        sm = ", ".join(f"{_fmt(v)} ({float(k) * 1e3:g} ms)"
                       for k, v in d["sampled_max_real_part_by_period"].items())
        L.append(f"| {name} | {_fmt(d['max_real_part'])} | {d['frozen_verdict']} | "
                 f"{_fmt(d['ftle_per_s'])} | {_fmt(d['transition_max_norm'])} | "
                 f"{d['verdict']} | {_fmt(d['continuous_closed_loop_max_real_part'])} | "
                 f"{sm} | {d['sampled_verdict']} |")
    L.append("")
    L.append(f"![pole map]({figs['pole_map']})")
    L.append("")
    L.append(f"![poles against time]({figs['poles_vs_time']})")
    L.append("")
    L.append(f"![transition growth]({figs['transition']})")
    L.append("")
    L.append("## Tracking (Fig. 7–10)")
    L.append("")
    L.append("| controller | completed | max e_P [m] | rms e_P [m] | max e_F [N] | "
             "rms e_F [N] |")
    L.append("|---|---|---|---|---|---|")
    for name, d in (("flexible (paper)", f), ("rigid (ref. [2])", r)):
        L.append(f"| {name} | {_fmt(d['completed'])} | {_fmt(d['max_position_error_m'])} | "
                 f"{_fmt(d['rms_position_error_m'])} | {_fmt(d['max_force_error_n'])} | "
                 f"{_fmt(d['rms_force_error_n'])} |")
    L.append("")
    L.append(f"![flexible controller errors]({figs['flexible_errors']})")
    L.append("")
    L.append(f"![rigid controller errors]({figs['rigid_errors']})")
    L.append("")
    if "crosscheck" in figs:
        c = s["crosscheck"]
        L.append("## Cross-check: linearised zero dynamics against the simulation")
        L.append("")
        names = c.get("coordinates") or ["phi1", "phi2"]
        L.append(f"Relative error of {', '.join(_symbol(n) for n in names)} predicted by eq (34) driven by the run's output "
                 "jet, servo inputs and force error: "
                 + ", ".join(_fmt(x) for x in c["relative_error_phi_first_75_percent"])
                 + " over the first 75 % of the task, "
                 + ", ".join(_fmt(x) for x in c["relative_error_phi"]) + " over all of it.")
        L.append("")
        L.append(f"![cross-check]({figs['crosscheck']})")
        L.append("")
    if s["errors"]:
        L.append("## Steps that failed")
        L.append("")
        for e in s["errors"]:
            L.append(f"* {e}")
        L.append("")
    L.append("## Parameters")
    L.append("")
    L.append("Values marked * are not in the paper (assumptions of zerodyn).")
    L.append("")
    L.append("| parameter | value | unit | meaning |")
    L.append("|---|---|---|---|")
    for row in Params.describe():
        mark = "*" if row["assumed"] else ""
        L.append(f"| {row['name']}{mark} | {getattr(params, row['name'])} | {row['unit']} | "
                 f"{row['doc']} |")
    L.append("")
    L.append("## Reproducibility")
    L.append("")
    L.append("| package | version |")
    L.append("|---|---|")
    for k, v in s["versions"].items():
        L.append(f"| {k} | {v} |")
    L.append("")
    L.append(f"Parameter digest `{s['parameters_digest']}` (SHA-256 of the values, first 16 "
             "hex digits); `summary.json` holds every number above.")
    L.append("")
    return "\n".join(L)


def _inline(text: str) -> str:
    out = html.escape(text)
    import re

    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    out = re.sub(r"`(.+?)`", r"<code>\1</code>", out)
    return out


def _html(md: str, out: Path) -> str:
    """A small Markdown-to-HTML rendering with the figures embedded."""
    import re

    body, table, in_list = [], [], False

    def flush_table():
        if not table:
            return
        rows = [r for r in table if not re.match(r"^\|[-| ]+\|$", r)]
        cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
        h = "".join(f"<th>{_inline(c)}</th>" for c in cells[0])
        b = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>"
                    for r in cells[1:])
        body.append(f"<table><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>")
        table.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush_table()
        if line.startswith("* "):
            if not in_list:
                body.append("<ul>")
                in_list = True
            body.append(f"<li>{_inline(line[2:])}</li>")
            continue
        if in_list:
            body.append("</ul>")
            in_list = False
        m = re.match(r"!\[(.*?)\]\((.*?)\)", line)
        if m:
            data = base64.b64encode((out / m.group(2)).read_bytes()).decode()
            body.append(f'<figure><img alt="{html.escape(m.group(1))}" '
                        f'src="data:image/png;base64,{data}"><figcaption>'
                        f'{html.escape(m.group(1))}</figcaption></figure>')
        elif line.startswith("## "):
            body.append(f"<h2>{_inline(line[3:])}</h2>")
        elif line.startswith("# "):
            body.append(f"<h1>{_inline(line[2:])}</h1>")
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
    flush_table()
    if in_list:
        body.append("</ul>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
             "line-height:1.45}table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
             "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}"
             "th{background:#f3f3f3}img{max-width:100%}figure{margin:1em 0}"
             "figcaption{color:#555;font-size:0.85em}code{background:#f5f5f5}")
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>zerodyn stability report</title>"
            f"<style>{style}</style></head><body>" + "\n".join(body) + "</body></html>\n")
