"""What the commands print: each command's JSON object, and its table as lines.

For every command of :mod:`zerodyn.cli` there is a ``<command>_summary`` that makes the
one JSON object the command prints with ``--json`` (from the result of the library
call the command made) and a ``<command>_lines`` that writes the same object as the
lines of its console table. Nothing here prints; the command prints the lines.

The ``zerodyn poles`` table has the lines of every registered stability measure
(:mod:`zerodyn.analysis.measures`) and one verdict line naming each measure's verdict.

``zerodyn report`` prints the report's own summary
(:meth:`zerodyn.reporting.report.ReportResult.summary_lines`).
"""

from __future__ import annotations

import json
import math

from zerodyn.reporting.format import format_number

__all__ = ["configs_summary", "configs_lines", "model_summary", "model_lines",
           "outputs_summary", "outputs_lines", "poles_summary", "poles_lines",
           "simulate_summary", "simulate_lines", "sweep_summary", "sweep_lines"]


# ------------------------------------------------------------------ configs
def configs_summary() -> dict:
    """The shipped configurations.

    Returns
    -------
    dict
        ``{"configs": [{"name", "path", "n_links", "link_kind", "extra_outputs",
        "description"}, ...]}``; ``link_kind`` is ``"beam"`` or ``"spring-mass"``, the
        description is the first comment line of the file.
    """
    from zerodyn.params import BeamParams, load_config, shipped_configs

    rows = []
    for name, path in shipped_configs().items():
        params = load_config(path)
        first = next((line.lstrip("# ").strip() for line in path.read_text().splitlines()
                      if line.startswith("#")), "")
        beam = isinstance(params, BeamParams)
        rows.append({"name": name, "path": str(path), "n_links": params.n_links,
                     "link_kind": "beam" if beam else "spring-mass",
                     "extra_outputs": [] if beam else list(params.extra_outputs),
                     "description": first})
    return {"configs": rows}


def configs_lines(d: dict) -> list[str]:
    """The ``zerodyn configs`` table.

    Parameters
    ----------
    d : dict
        :func:`configs_summary`.

    Returns
    -------
    list of str
    """
    out = []
    for r in d["configs"]:
        links = f"{r['n_links']} link{'s' if r['n_links'] > 1 else ''}"
        out.append(f"{r['name']:17s} {links:8s} {r['link_kind']:12s}{r['description']}")
        out.append(f"{'':17s} {r['path']}")
    return out


# -------------------------------------------------------------------- model
def model_summary(params, *, progress=None) -> dict:
    """The arm model at its initial state.

    Parameters
    ----------
    params : Params
        The configuration (its elbow chooses the initial pose).
    progress : callable, optional
        ``progress(done, total, message=None)`` of a cold build of the compiled model.

    Returns
    -------
    dict
        ``parameters`` (with ``links``), ``assumed_parameters``, ``state_names``,
        ``x0``, ``elbow_position_m``, ``tip_position_m``, ``mass_matrix``,
        ``stiffness_matrix``, ``natural_frequencies_rad_s`` (joints locked, ascending),
        ``outputs`` and their ``relative_degrees``.
    """
    from zerodyn.control.outputs import extra_outputs, output_structure
    from zerodyn.model import ArmModel

    arm = ArmModel(params, progress=progress)
    x0 = arm.x0
    omega, _ = arm.locked_modes()
    data = {
        "parameters": params.to_dict(),
        "assumed_parameters": [r["name"] for r in params.rows() if r["assumed"]],
        "state_names": list(arm.state_names),
        "x0": x0.tolist(),
        "elbow_position_m": arm.elbow_position(x0).tolist(),
        "tip_position_m": arm.tip_position(x0).tolist(),
        "mass_matrix": arm.mass_matrix(x0).tolist(),
        "stiffness_matrix": arm.K.tolist(),
        "natural_frequencies_rad_s": sorted(omega.tolist()),
    }
    data["parameters"]["links"] = [link.to_dict() for link in params.links]
    structure = output_structure(arm, extra_outputs(params.extra_outputs, arm.n_links), x0)
    data["outputs"] = list(structure.names)
    data["relative_degrees"] = list(structure.relative_degrees)
    return data


def model_lines(d: dict, params) -> list[str]:
    """The ``zerodyn model`` table.

    Parameters
    ----------
    d : dict
        :func:`model_summary`.
    params : Params
        The configuration it was made of (its parameter table is printed).

    Returns
    -------
    list of str
    """
    out = [f"zerodyn model: {params.n_links}-link flexible arm (spring-mass model, eq 7)",
           f"  stiffness model : {params.stiffness_model}",
           f"  elbow           : {params.elbow}",
           f"  x0 [{' '.join(d['state_names'])}] = "
           + " ".join(f"{v:+.6f}" for v in d["x0"]),
           "  outputs (relative degree): " + ", ".join(
               f"{o} ({r})" for o, r in zip(d["outputs"], d["relative_degrees"])),
           "  tip r2(x0)      = ({:.6f}, {:.6f}) m".format(*d["tip_position_m"]),
           "  elbow r1(x0)    = ({:.6f}, {:.6f}) m".format(*d["elbow_position_m"]),
           "  natural frequencies, joints locked (rad/s): "
           + ", ".join(f"{w:.3f}" for w in d["natural_frequencies_rad_s"])]
    for title, key in (("M(x0)", "mass_matrix"), ("K", "stiffness_matrix")):
        out.append(f"  {title}:")
        for row in d[key]:
            out.append("    " + " ".join(f"{v:11.4e}" for v in row))
    out.append("  parameters (* zerodyn's assumption, not in the paper; a value the config "
               "changed is not marked):")
    for r in params.rows():
        mark = "*" if r["assumed"] else " "
        out.append(f"   {mark} {r['name']:16s} = {r['value']!s:>10} {r['unit']}")
    return out


# ------------------------------------------------------------------ outputs
def outputs_summary(params, choices) -> dict:
    """The extra-output choices of an n-link arm.

    Parameters
    ----------
    params : Params
        The configuration.
    choices : sequence of OutputChoice
        :func:`zerodyn.analysis.output_choices.output_choices` of it.

    Returns
    -------
    dict
        ``n_links``, ``configured`` (the config's extra outputs),
        ``growth_threshold_per_s`` and ``choices`` (each choice's ``to_dict()``).
    """
    from zerodyn.analysis.measures.base import growth_threshold

    return {"n_links": params.n_links, "configured": list(params.extra_outputs),
            "growth_threshold_per_s": growth_threshold(params.t_end),
            "choices": [c.to_dict() for c in choices]}


def outputs_lines(d: dict) -> list[str]:
    """The ``zerodyn outputs`` table.

    Parameters
    ----------
    d : dict
        :func:`outputs_summary`.

    Returns
    -------
    list of str
    """
    out = [f"zerodyn outputs: the {d['n_links'] - 2} extra output"
           f"{'s' if d['n_links'] > 3 else ''} of a {d['n_links']}-link arm "
           f"(configured: {', '.join(d['configured']) or 'none'})",
           "  sigma_min: smallest singular value of the row-normalised decoupling "
           "matrix along the task (singular below 1e-3)",
           f"  {'outputs':22s} {'sigma_min':>10s}  at rest (Z2, t = 0)"]
    for c in d["choices"]:
        name = ", ".join(c["outputs"])
        sigma = format_number(c["sigma_min"]) if c["sigma_min"] is not None else "-"
        if c["regular"]:
            w = ", ".join(f"{x:.1f}" for x in c["frequencies_at_rest_rad_s"])
            out.append(f"  {name:22s} {sigma:>10s}  {c['verdict_at_rest']} (max Re "
                       f"{format_number(c['max_real_part_at_rest_per_s'])} 1/s; "
                       f"{w} rad/s)")
        else:
            out.append(f"  {name:22s} {sigma:>10s}  refused: {c['reason']}")
    return out


# -------------------------------------------------------------------- poles
def poles_summary(study) -> dict:
    """The zero-dynamics study with the modes above the Nyquist frequency.

    Parameters
    ----------
    study : zerodyn.analysis.stability.ZeroDynamicsStudy
        The study.

    Returns
    -------
    dict
        :meth:`~zerodyn.analysis.stability.ZeroDynamicsStudy.to_dict` with
        ``nyquist_rad_s`` (π/T of the study's sampling period),
        ``zero_dynamics_modes_above_nyquist_rad_s`` (frozen-time pole frequencies
        above it) and ``elastic_modes_above_nyquist_rad_s`` (the arm's, joints locked).
    """
    from zerodyn.model import ArmModel
    from zerodyn.preflight import modes_above_nyquist

    data = study.to_dict()
    T = study.sampling_period
    data["nyquist_rad_s"] = math.pi / T
    data["zero_dynamics_modes_above_nyquist_rad_s"] = modes_above_nyquist(
        abs(study.frozen.poles.imag).max(axis=0), T)
    data["elastic_modes_above_nyquist_rad_s"] = modes_above_nyquist(
        ArmModel(study.params).locked_modes()[0], T)
    return data


def poles_lines(d: dict) -> list[str]:
    """The ``zerodyn poles`` table: a heading, the lines of each registered stability
    measure (:mod:`zerodyn.analysis.measures`, in registry order) and one line with
    every measure's verdict, the study's verdict first.

    Parameters
    ----------
    d : dict
        :func:`poles_summary`.

    Returns
    -------
    list of str
    """
    from types import SimpleNamespace

    from zerodyn.analysis.measures import MEASURES, primary
    from zerodyn.reporting.render import pole_pairs

    fmt = SimpleNamespace(number=format_number, pole_pairs=pole_pairs)
    out = [f"zerodyn poles: zero dynamics of eq (34) along the task "
           f"({d['stiffness_model']} stiffness, damping ratio {d['damping_ratio']:g} "
           f"in {d['damping_in']})"]
    for m in MEASURES:
        out += m.console_lines(d, fmt)
    first = primary()
    verdicts = [f"verdict ({first.verdict_phrase(d)}): {d[first.verdict_key]}"]
    verdicts += [f"{m.verdict_phrase(d)}: {d[m.verdict_key]}" for m in MEASURES
                 if m is not first]
    out.append("  " + "; ".join(verdicts)
               + f" (threshold ±{d['growth_threshold_per_s']:g} 1/s)")
    return out


# ----------------------------------------------------------------- simulate
def simulate_summary(result, params) -> dict:
    """One run on the task, with the elastic modes above the Nyquist frequency.

    Parameters
    ----------
    result : zerodyn.task.SimResult
        The run.
    params : Params
        Its configuration.

    Returns
    -------
    dict
        :meth:`~zerodyn.task.SimResult.summary` with ``completed_means``,
        ``nyquist_rad_s`` and ``elastic_modes_above_nyquist_rad_s``.
    """
    from zerodyn.model import ArmModel
    from zerodyn.preflight import modes_above_nyquist
    from zerodyn.reporting.stability_report import COMPLETED_MEANS

    data = result.summary()
    data["completed_means"] = COMPLETED_MEANS
    data["nyquist_rad_s"] = math.pi / params.sampling_period
    data["elastic_modes_above_nyquist_rad_s"] = modes_above_nyquist(
        ArmModel(params).locked_modes()[0], params.sampling_period)
    return data


def simulate_lines(d: dict) -> list[str]:
    """The ``zerodyn simulate`` table.

    Parameters
    ----------
    d : dict
        :func:`simulate_summary`.

    Returns
    -------
    list of str
    """
    out = [f"zerodyn simulate: {d['controller']} controller, T = "
           f"{d['sampling_period_s'] * 1e3:g} ms, force rate {d['force_rate']}"]
    if d["completed"]:
        out.append(f"  completed           : yes, every sample ran to t = "
                   f"{d['t_end_s']:.4f} s without the state leaving its bounds")
    else:
        out.append(f"  completed           : no, stopped at t = {d['t_end_s']:.4f} s")
    if d["diverged_reason"]:
        out.append(f"  reason              : {d['diverged_reason']}")
    out.append(f"  max |position error|: {format_number(d['max_position_error_m'])} m "
               f"(rms {format_number(d['rms_position_error_m'])})")
    out.append(f"  max |force error|   : {format_number(d['max_force_error_n'])} N "
               f"(rms {format_number(d['rms_force_error_n'])})")
    if d["contact_lost_s"] is not None:
        out.append(f"  contact lost        : at t = {d['contact_lost_s']:.4g} s")
    out.append(f"  wall time           : {d['wall_time_s']:.2f} s")
    return out


# -------------------------------------------------------------------- sweep
def _n_warned(result) -> int:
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


def _simulation_counts(t) -> dict:
    """Cases whose simulation completed, stopped early, or was not run (failed or
    ``--no-simulation``), and cases with an unstable zero-dynamics verdict."""
    ok = t["status"] == "ok"
    done = t["completed"].eq(True) & ok if "completed" in t else ok & False
    stopped = t["completed"].eq(False) & ok if "completed" in t else ok & False
    return {"n_simulations_completed": int(done.sum()),
            "n_simulations_stopped": int(stopped.sum()),
            "n_unstable_verdicts": int((t["verdict"] == "unstable").sum())}


def _n_diverged(t) -> int:
    """Cases with an unstable verdict or a simulation that did not complete."""
    bad = t["verdict"] == "unstable"
    if "completed" in t:
        bad |= t["completed"].eq(False)
    return int(bad.sum())


def sweep_summary(result, plots: list, plot_error: str | None) -> dict:
    """A finished (or stopped) sweep.

    Parameters
    ----------
    result : zerodyn.studies.sweep.SweepResult
        The sweep.
    plots : list of str
        The figures written.
    plot_error : str or None
        Why the figures failed.

    Returns
    -------
    dict
        ``out_dir``, ``table``, ``parameters``, ``settings``, ``backend``, the counts
        (``n_cases``, ``n_ok``, ``n_failed``, ``n_skipped`` (resumed), ``n_computed``,
        ``n_unfinished``, ``n_diverged``, ``n_simulations_completed``,
        ``n_simulations_stopped``, ``n_unstable_verdicts``, ``n_warned``: cases whose
        record holds warnings), ``verdicts`` and ``sampled_verdicts`` (counts by
        verdict of the study and of the sampled-data loop; ``verdict_counts``: of every
        registered measure's verdict, by its column), ``failed``, ``unfinished``,
        ``plots``, ``plot_error``, ``stopped``
        (why a cluster run stopped, or None) and ``wall_time_s``.
    """
    t = result.table
    failed = [{"case": int(r.case), "values": {a.name: float(getattr(r, a.name))
                                               for a in result.axes},
               "digest": r.digest, "error": r.error}
              for r in t[t["status"] == "failed"].itertuples(index=False)]
    from zerodyn.analysis.measures import columns

    counts = {c.key: {k: int(v) for k, v in t[c.key].value_counts().items()}
              for c in columns("verdict")}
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
        "verdicts": counts["verdict"],
        "sampled_verdicts": counts["sampled_verdict"],
        "verdict_counts": counts,
        "failed": failed,
        "unfinished": [{"case": label, "reason": why} for label, why in result.unfinished],
        "plots": plots,
        "plot_error": plot_error,
        "stopped": result.stopped,
        "n_diverged": _n_diverged(t),
        **_simulation_counts(t),
        "n_warned": _n_warned(result),
        "wall_time_s": result.wall_time,
    }


def sweep_lines(d: dict) -> list[str]:
    """The ``zerodyn sweep`` summary.

    Parameters
    ----------
    d : dict
        :func:`sweep_summary`.

    Returns
    -------
    list of str
    """
    axes = " x ".join(f"{a['name']} ({len(a['values'])} {a['scale']})"
                      for a in d["parameters"])
    out = [f"zerodyn sweep: {d['n_cases']} cases over {axes}; {d['backend']}",
           f"  computed {d['n_computed']}, resumed {d['n_skipped']}, "
           f"unfinished {d['n_unfinished']}",
           f"  ok {d['n_ok']}, failed {d['n_failed']} (ok: the case was computed; its "
           "results follow)"]
    if d["settings"].get("simulate", True):
        out.append(f"  simulations    : completed {d['n_simulations_completed']}, stopped "
                   f"early (diverged) {d['n_simulations_stopped']}")
    out.append(f"  diverged       : {d['n_diverged']} (unstable verdict or stopped "
               "simulation)")
    from zerodyn.analysis.measures import columns

    for c in columns("verdict", mapped=True):      # those of the verdict map
        counts = d["verdict_counts"].get(c.key)
        if counts:
            out.append(f"  {c.label:15s}: " + ", ".join(f"{k} {v}" for k, v in
                                                        sorted(counts.items())))
    for f in d["failed"][:10]:
        label = ", ".join(f"{k}={v:g}" for k, v in f["values"].items())
        out.append(f"  failed  {label}: {f['error']}")
    if len(d["failed"]) > 10:
        out.append(f"  ... and {len(d['failed']) - 10} more failed cases (see the table)")
    if d["n_warned"]:
        out.append(f"  {d['n_warned']} cases computed with warnings (see \"warnings\" in "
                   "their records under cases/)")
    if d["stopped"]:
        out.append(f"  stopped: {d['stopped']}")
    for u in d["unfinished"][:10]:
        out.append(f"  unfinished {u['case']}: {u['reason']}")
    if len(d["unfinished"]) > 10:
        out.append(f"  ... and {len(d['unfinished']) - 10} more unfinished cases")
    if d["n_unfinished"]:
        out.append("  re-run the same command to compute the unfinished cases")
    if d["table"]:
        out.append(f"  table : {d['table']}")
    for p in d["plots"]:
        out.append(f"  plot  : {p}")
    if d["plot_error"]:
        out.append(f"  plots failed: {d['plot_error']}")
    out.append(f"  wall time: {d['wall_time_s']:.1f} s")
    return out
