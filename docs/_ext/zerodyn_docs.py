"""Sphinx extension of the zerodyn docs: generated pages, lanes, local MathJax.

* ``zerodyn_docs_lane`` (``-D zerodyn_docs_lane=fast``): ``full`` (default) executes
  every gallery example; ``fast`` executes only :data:`FAST_LANE_PATTERN` and renders
  the other examples as code.
* At ``builder-inited`` the pages that are computed, not written, are generated into
  ``docs/_generated/``: the results against the paper (from
  :func:`zerodyn.reporting.report.build_report` with the paper's parameters) and the
  ``--help`` of every command.
* At ``build-finished`` the MathJax files the pages load are copied from
  ``zerodyn_mathjax_dir`` (set in ``conf.py``) into ``_static/mathjax``.
* Docstrings are read as zerodyn writes them: ``|x|`` (an absolute value or a norm)
  is text, not a reStructuredText substitution. numpydoc's docstring warnings (a
  wrong underline, a repeated section) are reported as Sphinx warnings, so ``-W``
  turns them into errors; its validation (``numpydoc_validation_checks`` in
  ``conf.py``) reports through Sphinx itself. A docstring section numpydoc does not
  know is refused by ``tests/test_docstrings.py`` (fold it into Notes).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import time
import warnings
from pathlib import Path

from sphinx.errors import ConfigError, ExtensionError
from sphinx.util import logging

logger = logging.getLogger(__name__)

LANES = ("full", "fast")
#: Gallery examples executed in the fast lane (a regular expression on the path).
FAST_LANE_PATTERN = r"/plot_closed_form_poles\.py$"

#: Order of the gallery: the paper's figures first, then the studies around them.
GALLERY_ORDER = ("plot_pole_map.py", "plot_flexible_tracking.py", "plot_rigid_tracking.py",
                 "plot_closed_form_poles.py", "plot_damping_study.py",
                 "plot_stiffness_sweep.py", "plot_payload_sweep.py",
                 "plot_inclined_constraint.py", "plot_iosys_closed_loop.py",
                 "plot_sweep_dask.py")


def gallery_order(filename: str):
    """Sort key of the gallery (``within_subsection_order``); new examples go last."""
    name = Path(filename).name
    return (GALLERY_ORDER.index(name) if name in GALLERY_ORDER else len(GALLERY_ORDER),
            name)


#: MathJax 2 files loaded by ``MathJax.js?config=TeX-AMS_CHTML`` (TeX input,
#: CommonHTML output, the menu and zoom extensions and the TeX web fonts).
MATHJAX_FILES = ("MathJax.js", "config/TeX-AMS_CHTML.js", "extensions", "jax/input/TeX",
                 "jax/output/CommonHTML", "jax/element", "fonts/HTML-CSS/TeX/woff",
                 "localization/en")


# ---------------------------------------------------------------------- lanes
def _configure_lane(app, config):
    lane = config.zerodyn_docs_lane
    if lane not in LANES:
        raise ConfigError(f"zerodyn_docs_lane = {lane!r} is not one of {', '.join(LANES)}")
    if lane == "fast":
        config.sphinx_gallery_conf["filename_pattern"] = FAST_LANE_PATTERN
    logger.info(f"zerodyn docs: {lane} lane (gallery examples executed: "
                f"{config.sphinx_gallery_conf['filename_pattern']})")


# ------------------------------------------------------------ numpydoc warnings
def _route_numpydoc_warnings():
    """Report numpydoc's docstring warnings through Sphinx (so ``-W`` sees them)."""
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if issubclass(category, UserWarning) and (
                "potentially wrong underline" in text or "appears twice" in text):
            logger.warning(f"numpydoc: {text}", type="zerodyn", subtype="numpydoc")
            return
        previous(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    warnings.filterwarnings("always", message="potentially wrong underline",
                            category=UserWarning)


# ------------------------------------------------------------ docstring hygiene
_TICKS = re.compile(r"(``.+?``|`[^`]*`)")


def _escape_bars(line: str) -> str:
    """Escape ``|`` outside backtick spans: zerodyn's docstrings write |x| for an
    absolute value or a norm, which reStructuredText reads as a substitution."""
    return "".join(part if part.startswith("`") else part.replace("|", "\\|")
                   for part in _TICKS.split(line))


def _plain_bars(lines: list[str]) -> None:
    protect = None          # indentation of the line that opened a literal context
    doctest = False
    for i, line in enumerate(lines):
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if not stripped:
            doctest = False
            continue
        if protect is not None:
            if indent > protect:
                continue
            protect = None
        if stripped.startswith(">>>") or doctest:
            doctest = True
            continue
        if stripped.startswith(".. ") or stripped.startswith(("|", "+-", "+=")):
            # a directive (math, code, ...) with its content, a table or a line block
            protect = indent if stripped.startswith(".. ") else protect
            continue
        if "|" in line:
            lines[i] = _escape_bars(line)
        if stripped.endswith("::"):
            protect = indent


def _docstring_hygiene(app, what, name, obj, options, lines):
    _plain_bars(lines)


# ------------------------------------------------------------ generated pages
def _write(path: Path, text: str) -> None:
    """Write only when the text changed, so incremental builds stay incremental."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _cli_help(out: Path) -> None:
    from zerodyn.cli import build_parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "88"
    try:
        parser = build_parser()
        _write(out / "zerodyn.txt", parser.format_help())
        sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        for name, p in sub.choices.items():
            _write(out / f"{name}.txt", p.format_help())
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


def _num(value) -> str:
    """A number on the results page: the report's formatter, powers of ten typeset."""
    from zerodyn.reporting.format import format_number

    return format_number(value, exponent="unicode")


def _rst_table(header, rows, widths=None) -> str:
    from zerodyn.reporting.format import table

    return table(header, rows, style="rst", widths=widths)


def _measure_cell(case, column) -> str:
    """A cell of the results page's zero-dynamics table (the report's, with the page's
    numbers)."""
    value = case.value(column.key)
    if value is None:
        return "—"
    if column.kind == "by_period":
        return ", ".join(f"{_num(v)} ({float(k) * 1e3:g} ms)"
                         for k, v in sorted(value.items(), key=lambda kv: float(kv[0])))
    return str(value) if column.kind == "text" else _num(value)


def _measures_table(out: Path) -> None:
    """The registered stability measures (:mod:`zerodyn.analysis.measures`): what each
    computes, the rate its verdict classes and where its values go."""
    from zerodyn.analysis.measures import MEASURES, PRIMARY

    def keys(names):
        return ", ".join(f"``{k}``" for k in names)

    rows = [(f"``{m.name}``" + (" (the verdict)" if m.name == PRIMARY else ""), m.title,
             f"``{m.rate_key}`` [{m.unit}]", f"``{m.verdict_key}``", m.verdict_rule,
             keys(c.key for c in m.columns), keys((*m.summary_keys, m.verdict_key)))
            for m in MEASURES]
    _write(out / "measures.rst", _rst_table(
        ("measure", "what", "rate", "verdict key", "verdict rule (ε = 1/(10 t_end))",
         "sweep columns", "summary.json keys"), rows))


def _source_digest() -> str:
    """SHA-256 of zerodyn's source files and this extension: what the results page
    depends on."""
    import hashlib

    import zerodyn

    h = hashlib.sha256()
    files = sorted(Path(zerodyn.__file__).parent.rglob("*.py")) + [Path(__file__)]
    for path in files:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _results(out: Path) -> None:
    """The report of the paper's configuration, and the tables of the results page,
    rendered from its :class:`~zerodyn.reporting.stability_report.StabilityReport`.

    The report is rebuilt whenever zerodyn's source changed since the last build in
    this folder (a fresh checkout always builds it); otherwise it is read back from
    its ``summary.json``.
    """
    from zerodyn.params import Params
    from zerodyn.reporting.report import build_report
    from zerodyn.reporting.stability_report import StabilityReport

    start = time.perf_counter()
    report_dir = out / "report"
    digest = _source_digest()
    stamp = out / "source.sha256"
    summary_path = report_dir / "summary.json"
    if stamp.is_file() and stamp.read_text() == digest and summary_path.is_file():
        logger.info("zerodyn docs: zerodyn is unchanged, reusing the report of the "
                    "last build")
        rep = StabilityReport.from_dict(json.loads(summary_path.read_text()))
    else:
        logger.info("zerodyn docs: building the stability report for the results "
                    "page ...")
        stamp.unlink(missing_ok=True)
        with contextlib.redirect_stdout(io.StringIO()):
            rep = build_report(Params(), report_dir).report
    if rep.errors:
        raise ExtensionError("the report had failing steps: " + "; ".join(rep.errors))
    qs_path = out / "quasi_static.json"
    if not (stamp.is_file() and stamp.read_text() == digest and qs_path.is_file()):
        _write(qs_path, json.dumps(_quasi_static(), indent=1))
    quasi_static = json.loads(qs_path.read_text())

    _write(out / "comparison.rst", _rst_table(
        ("quantity", "paper", "zerodyn", "agrees"),
        [(r.quantity, r.paper, r.zerodyn, "yes" if r.agrees else "**no**")
         for r in rep.comparison()], widths=(40, 18, 30, 8)))

    zeta = rep.configuration.study_damping_ratio
    names = {"no_damping": "no damping", "damping_plant": f"ζ = {zeta:g} in the plant",
             "damping_both": f"ζ = {zeta:g} in the plant and the controller"}
    from zerodyn.reporting.render import measure_columns

    columns = measure_columns()
    _write(out / "zero_dynamics.rst", _rst_table(
        ("case", "pole frequencies at t = 0 [rad/s]", *(c.header for c in columns)),
        [(names[key], ", ".join(f"{w:.2f}" for w in d.frequencies_rad_s_at_t0),
          *(_measure_cell(d, c) for c in columns))
         for key, d in rep.zero_dynamics.items()]))

    rows = []
    for name, t in (("flexible (the paper's, eqs 17–24)", rep.tracking.flexible),
                    ("rigid (ref. [2])", rep.tracking.rigid)):
        d = t.run
        rows.append((name, _num(t.completed) + ("" if t.completed
                                                else f" (stopped at {d['t_end_s']:.3f} s)"),
                     _num(d["max_position_error_m"]), _num(d["rms_position_error_m"]),
                     _num(d["max_force_error_n"]), _num(d["rms_force_error_n"]),
                     _num(d["max_torque_nm"])))
    _write(out / "tracking.rst", _rst_table(
        ("controller", "completed", "max |e_P| [m]", "rms e_P [m]", "max |e_F| [N]",
         "rms e_F [N]", "max |τ| [N m]"), rows))

    _write(out / "zero_dynamics_text.rst", _zero_dynamics_text(rep))
    _write(out / "tracking_text.rst", _tracking_text(rep, quasi_static))
    _write(out / "numbers.rst", "".join(
        f".. |{k}| replace:: {v}\n" for k, v in (
            ("digest", rep.params.digest()),
            ("report_seconds", f"{rep.wall_time_s:.0f}"))))
    _write(stamp, digest)
    logger.info(f"zerodyn docs: results generated in {time.perf_counter() - start:.1f} s")


def _quasi_static() -> dict:
    """Largest tracking errors of the paper's run and their quasi-static prediction."""
    import numpy as np

    from zerodyn.analysis.quasi_static import quasi_static_error_prediction
    from zerodyn.model import ArmModel
    from zerodyn.params import Params
    from zerodyn.task import simulate_task

    params = Params()
    run = simulate_task(params)
    qs = quasi_static_error_prediction(run, ArmModel(params))
    return {"max_position_error_m": float(np.max(np.abs(run.position_error))),
            "max_force_error_n": float(np.max(np.abs(run.force_error))),
            "predicted_max_position_error_m": float(np.max(np.abs(qs.position_error))),
            "predicted_max_force_error_n": float(np.max(np.abs(qs.force_error)))}


def _pm(values, digits=2) -> str:
    return " and ".join(f":math:`\\pm{w:.{digits}f}i`" for w in values)


def _zero_dynamics_text(rep) -> str:
    """The paragraphs of the results page on the zero dynamics, from the report."""
    from zerodyn.reporting import paper

    nd, dp, db = (rep.zero_dynamics.no_damping, rep.zero_dynamics.damping_plant,
                  rep.zero_dynamics.damping_both)
    eps = nd.growth_threshold_per_s
    T = rep.params.sampling_period
    closed, other = rep.at_rest.closed_form, rep.at_rest.other_stiffness_model
    ranges = "; ".join(f"{lo:.2f}–{hi:.2f}" for lo, hi in nd.frequency_ranges_rad_s)
    published = " and ".join(f":math:`\\pm {w:g}i`"
                             for w in paper.ZERO_DYNAMICS_FREQUENCIES.value)
    paragraphs = [
        f"Without damping the frozen-time poles of eq (34) are "
        f"{_pm(nd.frequencies_rad_s_at_t0)} rad/s at the start of the task (Fig. 6: "
        f"near {published}) and range over {ranges} rad/s "
        f"along it. The closed form at rest (:doc:`theory/closed_form`) gives "
        + ", ".join(f"{w:.3f}" for w in closed.frequencies_rad_s)
        + f" rad/s; the {other.stiffness_model} stiffness reading would give "
        + ", ".join(f"{w:.1f}" for w in other.frequencies_rad_s)
        + " rad/s."]
    worst = max(nd.max_real_part, nd.ftle_per_s)
    verdict = (f"The verdict is **{nd.verdict}**: the largest frozen-time real part is "
               f"{_num(nd.max_real_part)} 1/s and the FTLE of the transition matrix "
               f"{_num(nd.ftle_per_s)} 1/s")
    if nd.verdict == "marginal":
        verdict += (f", both within ±{_num(eps)} 1/s: the paper's \"boundary of "
                    "stability\", measured on the time-varying system as well as at "
                    "frozen times.")
    else:
        verdict += f" (threshold ±{_num(eps)} 1/s; the larger of the two is {_num(worst)})."
    paragraphs.append(verdict)
    by_period = sorted(nd.sampled_max_real_part_by_period.items(),
                       key=lambda kv: -float(kv[0]))
    sampled = (f"With the controller sampled every {T * 1e3:g} ms and the torque held, "
               f"the zero-dynamics poles of the closed loop have largest real part "
               f"{_num(nd.sampled_max_real_part_by_period[f'{T:g}'])} 1/s: sampled "
               f"verdict **{nd.sampled_verdict}**. For the sampling periods "
               + ", ".join(f"{float(k) * 1e3:g} ms: {_num(v)} 1/s" for k, v in by_period)
               + ".")
    if nd.sampled_verdict != nd.verdict:
        sampled += (" The difference is the zero-order hold, which the paper's "
                    "continuous analysis does not see.")
    paragraphs.append(sampled)
    zeta = rep.configuration.study_damping_ratio
    paragraphs.append(
        f"With damping ratio {zeta:g} in the plant the largest frozen-time real part is "
        f"{_num(dp.max_real_part)} 1/s (verdict **{dp.verdict}**, sampled "
        f"**{dp.sampled_verdict}**)"
        + ("; the poles move left, as the paper expects" if dp.max_real_part < 0 else "")
        + f". With the damping in the controller's model as well: "
        f"{_num(db.max_real_part)} 1/s (verdict **{db.verdict}**, sampled "
        f"**{db.sampled_verdict}**).")
    return "\n\n".join(paragraphs) + "\n"


def _tracking_text(rep, q) -> str:
    """The paragraphs of the results page on tracking, from the report and the
    quasi-static prediction ``q`` of :func:`_quasi_static`."""
    from zerodyn.reporting import paper

    fl, rg = rep.tracking.flexible, rep.tracking.rigid
    f, r = fl.run, rg.run
    out = []
    if fl.completed:
        eP, eF = f["max_position_error_m"], f["max_force_error_n"]
        out.append(
            f"The paper's controller completes the task. Its largest position error is "
            f"{_num(eP)} m, {eP / paper.MAX_POSITION_ERROR.value:.1f} times the paper's "
            f"\"about :math:`1\\times10^{{-4}}` m\", and its largest force error "
            f"{_num(eF)} N, {eF / paper.MAX_FORCE_ERROR.value:.1f} times the paper's "
            f"\"about {paper.MAX_FORCE_ERROR.value:g} N\"; the links deflect by up to "
            f"{_num(f['max_deflection_m'])} m. zerodyn does not tune the model to the "
            "paper's numbers. The controller evaluates :math:`M` and :math:`J` at zero "
            "deflection and drops :math:`h` (approximations 5 and 6); on the arm "
            "deflected under load this leaves model errors, and the servo's "
            "quasi-static response to them, evaluated along the same run "
            "(:func:`zerodyn.analysis.quasi_static.quasi_static_error_prediction`), "
            f"predicts max \\|e_P\\| = {_num(q['predicted_max_position_error_m'])} m "
            f"and max \\|e_F\\| = {_num(q['predicted_max_force_error_n'])} N. "
            ":func:`zerodyn.studies.reproduction.reproduction_study` varies the "
            "readings the text leaves open.")
    else:
        out.append(f"The paper's controller does **not** complete the task: it stopped "
                   f"at {f['t_end_s']:.3f} s ({f['diverged_reason']}).")
    if rg.completed:
        out.append("The rigid controller completes the task, unlike in Fig. 9–10.")
    else:
        osc = rg.oscillation.frequency_rad_s if rg.oscillation else None
        out.append(
            f"The rigid controller loses stability, as in Fig. 9–10: it stops at "
            f"{r['t_end_s']:.3f} s ({r['diverged_reason']})"
            + ("; the report measures a dominant frequency of "
               f"{_num(osc)} rad/s in the link-1 deflection" if osc else "")
            + ". :doc:`reproduction` follows the growing mode.")
    c = rep.crosscheck
    if c:
        out.append(
            "Driven by the output jet, the servo inputs and the force error of the "
            "flexible run, eq (34) predicts the internal coordinates φ1, φ2 of the "
            "nonlinear simulation with relative errors of "
            + " and ".join(_num(x) for x in c.relative_error_first_75_percent)
            + " over the first 75 % of the task ("
            + " and ".join(_num(x) for x in c.relative_error)
            + " over all of it).")
    return "\n\n".join(out) + "\n"


def _params_table(out: Path) -> None:
    """Every parameter with its default, unit and whether the paper gives it."""
    from zerodyn.params import Params

    rows = [(f"``{r['name']}``", f"[{r['section']}]", f"``{r['default']!s}``",
             r["unit"] or "—", r["doc"], "**assumed**" if r["assumed"] else "paper")
            for r in Params.describe()]
    _write(out / "parameters.rst", _rst_table(
        ("name", "section", "default", "unit", "meaning", "source"), rows,
        widths=(14, 14, 12, 10, 38, 12)))


def _generate(app):
    if app.builder.format != "html":
        return
    out = Path(app.srcdir) / "_generated"
    _cli_help(out / "cli")
    _params_table(out)
    _measures_table(out)
    _results(out / "results")


# -------------------------------------------------------------------- MathJax
def _copy_mathjax(app, exception):
    if exception is not None or app.builder.format != "html":
        return
    source = Path(app.config.zerodyn_mathjax_dir)
    target = Path(app.outdir) / "_static" / "mathjax"
    for rel in MATHJAX_FILES:
        src = source / rel
        if not src.exists():
            raise ExtensionError(f"MathJax file {src} is missing (the MathJax folder "
                                 f"{source} is incomplete)")
        dst = target / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst, dirs_exist_ok=True)
        else:
            shutil.copy2(src, dst)


def setup(app):
    app.add_config_value("zerodyn_docs_lane", "full", "env", types=frozenset({str}))
    app.add_config_value("zerodyn_mathjax_dir", "", "html", types=frozenset({str}))
    # before sphinx-gallery fills in its configuration (priority 10)
    app.connect("config-inited", _configure_lane, priority=5)
    app.connect("builder-inited", _generate)
    # before numpydoc reshapes the docstrings (default priority 500)
    app.connect("autodoc-process-docstring", _docstring_hygiene, priority=400)
    app.connect("build-finished", _copy_mathjax)
    _route_numpydoc_warnings()
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
