"""Renderings of a :class:`~zerodyn.reporting.stability_report.StabilityReport`:
Markdown (one function per section) and the command's console summary; the
self-contained HTML page is made from the Markdown by
:mod:`zerodyn.reporting.html_page`.

Figure numbers of the paper ("Fig. 6"), its controllers' names ("flexible (paper)",
"rigid (ref. [2])") and the paper-specific paragraphs appear only in the report of a
2-link arm, the arm the paper studies
(:attr:`~zerodyn.reporting.stability_report.Configuration.is_paper_arm`).
"""

from __future__ import annotations

from zerodyn.reporting.format import format_number as _fmt
from zerodyn.reporting.format import table
from zerodyn.reporting.stability_report import COMPLETED_MEANS

__all__ = ["markdown", "summary_lines", "symbol", "tracking_labels",
           "pole_pairs", "measure_columns", "measure_cell"]

_GREEK = {"phi": "φ", "delta": "δ", "theta": "θ"}


def symbol(name: str) -> str:
    """A coordinate name as the report prints it.

    Parameters
    ----------
    name : str
        A state or internal-coordinate name (``"phi1"``, ``"delta2_dot"``).

    Returns
    -------
    str
        ``"φ1"``, ``"δ2_dot"``; a name without a Greek prefix unchanged.
    """
    for word, letter in _GREEK.items():
        if name.startswith(word):
            return letter + name[len(word):]
    return name


def _values(values) -> str:
    """The distinct values of a rank over the states, plainly: '1', or '1–2'."""
    values = sorted(int(v) for v in values)
    return str(values[0]) if values[0] == values[-1] else f"{values[0]}–{values[-1]}"


def pole_pairs(real, imag, *, digits: int = 3) -> str:
    """Poles written by pairs: ``±21.409`` (a real pair), ``±52.928i``, ``±10.258 ±
    276.446i`` (a quartet), ``0.427 ± 431.017i``; a pole alone as its value.

    A real or imaginary part below 1e-8 of the pole's modulus (rounding of a pole on
    an axis) counts as zero; two parts within 1e-6 relative count as equal.

    Parameters
    ----------
    real, imag : sequence of float
        The poles' real parts (1/s) and imaginary parts (rad/s).
    digits : int
        Decimals.

    Returns
    -------
    str
        The pairs by increasing modulus, comma-separated.
    """
    poles = [complex(r, i) for r, i in zip(real, imag)]
    scale = max([abs(p) for p in poles] + [1.0])
    clean = [complex(0.0 if abs(p.real) <= 1e-8 * max(abs(p), 1.0) else p.real,
                     0.0 if abs(p.imag) <= 1e-8 * max(abs(p), 1.0) else p.imag)
             for p in poles]
    same = lambda a, b: abs(a - b) <= 1e-6 * max(abs(a), abs(b), 1e-6 * scale)  # noqa: E731
    f = lambda x: f"{x:.{digits}f}"  # noqa: E731
    items = []
    upper = sorted((p for p in clean if p.imag > 0), key=lambda p: (p.imag, p.real))
    reals = sorted((p.real for p in clean if p.imag == 0), key=abs)
    while upper:
        p = upper.pop(0)
        mirror = next((q for q in upper if same(q.imag, p.imag) and p.real != 0
                       and same(q.real, -p.real)), None)
        if mirror is not None:
            upper.remove(mirror)
            items.append((abs(p), f"±{f(abs(p.real))} ± {f(p.imag)}i"))
        elif p.real == 0:
            items.append((abs(p), f"±{f(p.imag)}i"))
        else:
            items.append((abs(p), f"{f(p.real)} ± {f(p.imag)}i"))
    while reals:
        r = reals.pop(0)
        mirror = next((x for x in reals if r != 0 and same(x, -r)), None)
        if mirror is not None:
            reals.remove(mirror)
            items.append((abs(r), f"±{f(abs(r))}"))
        else:
            items.append((abs(r), f(r)))
    return ", ".join(text for _, text in sorted(items, key=lambda item: item[0]))


def _figure(alt: str, name: str | None) -> str | None:
    """The Markdown image of a figure, or None (skipped) when it was not drawn (the
    error is listed under "Steps that failed")."""
    return None if name is None else f"![{alt}]({name})"


def _paragraphs(*blocks) -> list[str]:
    """Lines of the given paragraphs (None skipped), each followed by a blank line."""
    out = []
    for block in blocks:
        if block is None:
            continue
        out.extend(block if isinstance(block, list) else [block])
        out.append("")
    return out


# ------------------------------------------------------------------ sections
def _header(rep) -> list[str]:
    c = rep.configuration
    return _paragraphs("# zerodyn stability report",
                       f"Configuration digest `{c.params.digest()}` · zerodyn "
                       f"{rep.versions.get('zerodyn')} · generated in {rep.wall_time_s:.1f} s")


def _verdict(rep) -> list[str]:
    p, zeta = rep.params, rep.configuration.study_damping_ratio
    nd, dp, db = (rep.zero_dynamics.no_damping, rep.zero_dynamics.damping_plant,
                  rep.zero_dynamics.damping_both)
    f, r = rep.tracking.flexible, rep.tracking.rigid
    closed = rep.at_rest.closed_form
    out = ["## Verdict", ""]
    if closed is not None and closed.real_poles_per_s:
        out += _paragraphs(
            "**The zero dynamics is unstable**: at rest it has the real pole pair "
            + ", ".join(f"±{x:.4g} 1/s" for x in closed.real_poles_per_s)
            + f" ((N₂ − 1)·I_m2 = {(p.N2 - 1) * p.Im2:.3g} kg m² exceeds "
            f"I₁ = {p.I1:.3g} kg m², so the link-1 pair leaves the imaginary "
            "axis); a motion of the internal coordinates grows by a factor e every "
            f"{1e3 / max(closed.real_poles_per_s):.3g} ms.")
    elif closed is None and nd.poles_at_t0 is not None:
        re, im = nd.poles_at_t0["real"], nd.poles_at_t0["imag"]
        grow = [(x, y) for x, y in zip(re, im) if x > nd.growth_threshold_per_s]
        if grow:
            rate = max(x for x, _ in grow)
            mirrored = [(x, y) for x, y in zip(re, im)
                        if any(abs(abs(x) - a) <= 1e-6 * max(abs(a), 1.0)
                               and abs(abs(y) - abs(b)) <= 1e-6 * max(abs(b), 1.0)
                               for a, b in grow)]
            out += _paragraphs(
                "**The zero dynamics is unstable already at rest**: among its frozen "
                f"poles at t = 0 are {pole_pairs(*zip(*mirrored))} (largest real part "
                f"{_fmt(rate)} 1/s); a motion of the internal coordinates grows by a "
                f"factor e every {_fmt(1e3 / rate)} ms.")
    for note in rep.at_rest.aliasing.notes:
        out += _paragraphs(f"**Aliasing**: {note}.")
    T = p.sampling_period
    samp = nd.sampled_max_real_part_by_period
    out += [
        f"* **Zero dynamics of eq (34), no damping: {nd.verdict}** — finite-time "
        f"Lyapunov exponent of the transition matrix {_fmt(nd.ftle_per_s)} 1/s; "
        f"beside it the largest frozen-time real part {_fmt(nd.max_real_part)} 1/s "
        f"({nd.frozen_verdict}); threshold ±{_fmt(nd.growth_threshold_per_s)} 1/s.",
        f"* **Sampled every {T * 1e3:g} ms: {nd.sampled_verdict}** — the "
        "zero-dynamics poles of the sampled-data closed loop have largest real part "
        + ", ".join(f"{_fmt(v)} 1/s at {float(k) * 1e3:g} ms" for k, v in samp.items())
        + ".",
        f"* With damping ratio {zeta:g} in the plant: **{dp.verdict}** (sampled: "
        f"{dp.sampled_verdict}); in the plant and the controller's model: "
        f"**{db.verdict}** (sampled: {db.sampled_verdict}).",
        _run_line("Flexible controller on the task", f),
        _run_line("Rigid controller", r),
        "",
        f"Completed means: {COMPLETED_MEANS}.",
        ""]
    return out


def _mode_phrase(t) -> str:
    """How the force error of a run oscillates: in its last second (a completed run)
    or in the second before it stopped or lost the contact."""
    if t.completed:
        late = t.late_oscillation
        if late is None:
            return ""
        return (f"; in the last second the force error oscillates at "
                f"{_fmt(late.frequency_rad_s)} rad/s, growing at "
                f"{_fmt(late.growth_per_s)} 1/s")
    osc = t.oscillation
    if osc is None:
        return ""
    before = ("the contact was lost" if t.contact_lost_s is not None
              and t.contact_lost_s < t.run["t_end_s"] else "it stopped")
    span = (f" ({osc.span_s[0]:.3g}–{osc.span_s[1]:.3g} s)" if osc.span_s else "")
    if osc.frequency_rad_s is None:
        return f"; in the second before {before}{span} no oscillation was fitted"
    return (f"; in the second before {before}{span} the force error's largest mode "
            f"oscillates at {_fmt(osc.frequency_rad_s)} rad/s, growing at "
            f"{_fmt(osc.growth_per_s)} 1/s")


def _run_line(name: str, t) -> str:
    """The verdict's bullet of one controller's run: completed or where and why it
    stopped, its largest errors and how its force error oscillates."""
    d = t.run
    errors = (f"max |e_P| = {_fmt(d['max_position_error_m'])} m, max |e_F| = "
              f"{_fmt(d['max_force_error_n'])} N")
    if t.completed:
        lost = d.get("contact_lost_s")
        return (f"* {name}: completed **yes**, {errors}"
                + (f"; the contact was lost at {_fmt(lost, 4)} s" if lost is not None
                   else "") + _mode_phrase(t) + ".")
    return (f"* {name}: completed **no**, stopped at {_fmt(d['t_end_s'], 4)} s: "
            f"{d['diverged_reason']}; until then {errors}{_mode_phrase(t)}.")


def _against_the_paper(rep) -> list[str]:
    p, nd = rep.params, rep.zero_dynamics.no_damping
    out = ["## Against the paper", ""]
    if not rep.configuration.is_paper_arm:
        out += _paragraphs(
            f"The paper studies a 2-link arm; this arm has {p.n_links} links (extra "
            f"outputs {', '.join(p.extra_outputs)}), so its numbers are not compared "
            "with the paper's. Internal coordinates of the zero dynamics, chosen by "
            "zerodyn where eq (26) is invertible: "
            + ", ".join(nd.internal_coordinates or []) + ".")
    else:
        rows = [(row.quantity, row.paper, row.zerodyn, "yes" if row.agrees else "**no**")
                for row in rep.comparison()]
        other = rep.at_rest.other_stiffness_model
        out += [table(("quantity", "paper", "zerodyn", "agrees"), rows).rstrip("\n"), ""]
        out += _paragraphs(
            "Where the numbers differ, the model is not bent to match. Where they "
            "agree, note what the agreement rests on: the zero-dynamics frequencies "
            f"follow from the {p.stiffness_model} reading of eq (4) (the "
            f"{other.stiffness_model} reading gives {other.pairs()} rad/s) and, for the "
            "higher pair, from the motor data the paper omits "
            f"((N₂ − 1)·I_m2 = {(p.N2 - 1) * p.Im2:.3g} kg m² enters ω₁).")
        out.append(
            "For the paper's configuration the reproduction study "
            "(docs/reproduction_notes.md) found the quasi-static tracking errors "
            "(largest at the force peak, independent of the sampling period and of the "
            "Ḟ estimate) to come from approximation 5: the controller evaluates M and J "
            "at zero deflection, so at the pose deflected by the load its prediction of "
            "r2⁽⁴⁾ (eq 15) is off — mostly in how the contact force maps to elastic "
            "accelerations, −J̃_P(M⁻¹Jᵀ − M0⁻¹J0ᵀ)F — and by the term J M⁻¹ D τ dropped "
            "from eq (10).")
    if nd.sampled_verdict == "unstable":
        out += ["", _sampled_sentence(rep)]
    out.append("")
    return out


def _sampled_sentence(rep) -> str:
    """What the unstable sampled-data verdict adds to the continuous analysis: a pole
    from the zero-order hold where the continuous zero dynamics is not unstable,
    nothing new where it is."""
    p, nd = rep.params, rep.zero_dynamics.no_damping
    f = rep.tracking.flexible
    T = f"{p.sampling_period * 1e3:g} ms"
    sampled = nd.sampled_max_real_part_by_period.get(f"{p.sampling_period:g}")
    continuous = "unstable" in (nd.frozen_verdict, nd.verdict) or (
        nd.continuous_closed_loop_max_real_part > nd.growth_threshold_per_s)
    cont = nd.continuous_closed_loop_max_real_part
    if continuous and sampled is not None and sampled > cont + nd.growth_threshold_per_s:
        text = (f"The continuous zero dynamics is unstable already; sampled every {T} it "
                f"grows faster: largest real part {_fmt(sampled)} 1/s sampled against "
                f"{_fmt(cont)} 1/s in the continuous closed loop, the difference coming "
                "from the zero-order hold.")
    elif continuous:
        text = (f"Sampled every {T} the zero dynamics is unstable as the continuous one "
                f"is already (largest real part {_fmt(sampled)} 1/s sampled, "
                f"{_fmt(cont)} 1/s in the continuous closed loop): the zero-order hold "
                "adds no faster growth.")
    else:
        seen_by = ("the paper's continuous analysis" if rep.configuration.is_paper_arm
                   else "the continuous frozen-time analysis")
        text = (f"Sampled every {T} the zero dynamics has a pole in the right half-plane "
                f"that {seen_by} does not see: it comes from the zero-order hold.")
    phrase = _mode_phrase(f)
    if phrase:
        text += " In this run," + phrase[1:] + "."
    return text


def _zero_dynamics(rep) -> list[str]:
    paper_arm = rep.configuration.is_paper_arm
    zeta = rep.configuration.study_damping_ratio
    nd = rep.zero_dynamics.no_damping
    rest = rep.at_rest
    out = ["## Zero dynamics (Fig. 6)" if paper_arm else "## Zero dynamics", ""]
    w = nd.frequencies_rad_s_at_t0
    ranges = "; ".join(f"{lo:.3f}–{hi:.3f}" for lo, hi in nd.frequency_ranges_rad_s)
    if nd.poles_at_t0 is not None:
        re, im = nd.poles_at_t0["real"], nd.poles_at_t0["imag"]
        axis = all(abs(x) <= 1e-8 * max(abs(complex(x, y)), 1.0) for x, y in zip(re, im))
        at_t0 = (f"Undamped frozen-time poles at t = 0: {pole_pairs(re, im)} "
                 + ("rad/s" if axis else "(real parts 1/s, imaginary parts rad/s)"))
    else:
        at_t0 = ("Undamped pole frequencies at t = 0: "
                 + ", ".join(f"±{x:.3f}i" for x in w) + " rad/s")
    along = (f"; along the task the frequency |Im p| of each pair (pairs ranked by "
             f"frequency at each time, a real pair counting as 0) ranges over {ranges} "
             "rad/s." if not paper_arm else f"; along the task {ranges} rad/s.")
    if rest.closed_form is None:
        out.append(at_t0 + along)
    else:
        out.append(at_t0 + along + " Closed form (ω₁² = (EI₁/l₁)/(I₁ − (N₂−1)I_m2), "
                   "ω₂² = (EI₂/l₂)/I₂ for the decoupled stiffness): "
                   f"{rest.closed_form.pairs()} rad/s. With the "
                   f"{rest.other_stiffness_model.stiffness_model} stiffness model: "
                   f"{rest.other_stiffness_model.pairs()} rad/s.")
    st = rest.structure
    tip, task = "", ""
    if not paper_arm:
        tip = " of the tip outputs"
        task = ("; relative degrees of all task outputs at rest: " + ", ".join(
            f"{o} {r}" for o, r in zip(st.outputs, st.relative_degrees)))
    out += ["", f"Structure (computed at 50 task-like states): rank(J M⁻¹ D) = "
            f"{_values(st.rank_JMinvD)} when deflected (largest singular value "
            f"{_fmt(st.max_norm_JMinvD)}), {_fmt(st.max_norm_J0M0invD)} at zero "
            "deflection; the decoupling matrix J̃_P M0⁻¹ D has rank "
            f"{_values(st.rank_decoupling)} (smallest singular value "
            f"{_fmt(st.min_decoupling_singular_value)}): relative degree{tip} "
            f"{tuple(st.relative_degree)}; with damping in eq (11) it would be "
            f"{tuple(st.relative_degree_with_model_damping)}{task}. Invariant zeros "
            "of the linearised model at rest (independent check): "
            + _invariant_zeros(st) + "."]
    out += ["", *_per_link(rep), ""]
    names = {"no_damping": "no damping", "damping_plant": f"ζ = {zeta:g}, plant",
             "damping_both": f"ζ = {zeta:g}, plant + controller"}
    columns = measure_columns()
    rows = [(names[key], *(measure_cell(d, c) for c in columns))
            for key, d in rep.zero_dynamics.items()]
    out.append(table(("case", *(c.header for c in columns)), rows).rstrip("\n"))
    out.append("")
    figs = rep.figures
    out += _paragraphs(_figure("pole map", figs.get("pole_map")),
                       _figure("poles against time", figs.get("poles_vs_time")),
                       _figure("transition growth", figs.get("transition")))
    return out


def measure_columns() -> list:
    """The columns of the zero-dynamics table: those of every registered stability
    measure (:mod:`zerodyn.analysis.measures`), in registry order.

    Returns
    -------
    list of zerodyn.analysis.measures.base.ReportColumn
    """
    from zerodyn.analysis.measures import MEASURES

    return [c for m in MEASURES for c in m.report_columns]


def measure_cell(case, column) -> str:
    """One cell of the zero-dynamics table.

    Parameters
    ----------
    case : ZeroDynamicsCase
        The study case (its row).
    column : zerodyn.analysis.measures.base.ReportColumn
        The column: the key of the value and how it is written.

    Returns
    -------
    str
        A number through the report's formatter, a text as it is, a value by period
        as ``"<number> (<period> ms)"`` joined by commas; ``"—"`` for a value the
        case does not hold.
    """
    value = case.value(column.key)
    if value is None:
        return "—"
    if column.kind == "by_period":
        return ", ".join(f"{_fmt(v)} ({float(k) * 1e3:g} ms)" for k, v in value.items())
    return str(value) if column.kind == "text" else _fmt(value)


def _invariant_zeros(st) -> str:
    if st.invariant_zeros_at_rest is not None:
        z = st.invariant_zeros_at_rest
        return pole_pairs(z["real"], z["imag"])
    return "±" + "i, ±".join(f"{x:.3f}" for x in st.invariant_zeros_at_rest_rad_s) + "i rad/s"


def _links(indices) -> str:
    names = [str(i + 1) for i in indices]
    return ("link " if len(names) == 1 else "links ") + (
        names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1])


def _per_link(rep) -> list[str]:
    """The per-link law of the n-link closed form against the zero-dynamics poles at
    rest, and the per-link estimates that leave the next motor's rotor out."""
    p, rest = rep.params, rep.at_rest
    est = rest.per_link_estimates_rad_s
    bending, spring = est["bending"], est["rotational_spring"]
    naive = ("Without the next motor's rotor (I_i in place of I_i*) the bending estimate "
             "√(EI_i/(l_i I_i)) gives " + ", ".join(f"{x:.2f}" for x in bending))
    if all(abs(a - b) <= 1e-12 * abs(a) for a, b in zip(bending, spring)):
        naive += (" rad/s; the rotational-spring estimate √(K_id/I_i) is the same number "
                  f"in the {p.stiffness_model} stiffness model (K_d = EI/l there)")
    else:
        naive += (" rad/s and the rotational-spring estimate √(K_id/I_i) (the diagonal "
                  "spring of eq (4) alone) " + ", ".join(f"{x:.2f}" for x in spring)
                  + " rad/s")
    law, among = rest.per_link_law_omega_squared, rest.per_link_law_at_rest
    if law is None:                # a summary written before the law was kept
        return ["Per-link estimates: " + "; ".join(
            f"{k}: " + ", ".join(f"{x:.2f}" for x in v) for k, v in est.items())
            + " rad/s."]
    pairs = ", ".join("— (I* = 0)" if w2 is None else
                      f"±{w2 ** 0.5:.2f}i" if w2 > 0 else f"±{(-w2) ** 0.5:.2f}"
                      for w2 in law)
    yes = [i for i, a in enumerate(among) if a]
    no = [i for i, a in enumerate(among) if not a]
    text = ("Per-link law (the n-link closed form, ω_i² = k_i/I_i* with k_i the "
            "rotational stiffness of link i and I_i* = I_i − (N_{i+1} − 1)·I_m,i+1 "
            "carrying the next motor's rotor), "
            + ("links 1 and 2" if p.n_links == 2 else f"links 1 … {p.n_links}")
            + f": {pairs} rad/s. ")
    if not no:
        text += ("Each is a zero-dynamics pole pair at rest (equal to a frozen pole at "
                 "t = 0 to 1e-6).")
    elif not yes:
        text += ("None of them is a zero-dynamics pole at rest (no frozen pole at t = 0 "
                 f"within 1e-6) with the extra outputs {', '.join(p.extra_outputs)}: "
                 "whether they are depends on the choice of extra outputs (docs: the "
                 "theory page on n links).")
    else:
        text += (f"Those of {_links(yes)} are zero-dynamics pole pairs at rest (equal to "
                 f"a frozen pole at t = 0 to 1e-6), those of {_links(no)} are not (with "
                 f"the extra outputs {', '.join(p.extra_outputs)}).")
    matched_naive = [i for i, (x, w2) in enumerate(zip(bending, law))
                     if w2 is not None and w2 > 0 and abs(x - w2 ** 0.5) <= 1e-9 * x]
    return [text + " " + naive + (
        f"; it equals the law for {_links(matched_naive)} (I_i* = I_i)" if matched_naive
        else "") + "."]


def tracking_labels(paper_arm: bool) -> tuple[str, str]:
    """Names of the two controllers in the report's tables.

    Parameters
    ----------
    paper_arm : bool
        The report is of the paper's 2-link arm.

    Returns
    -------
    tuple of str
        ``("flexible (paper)", "rigid (ref. [2])")`` for the paper's arm,
        ``("flexible", "rigid")`` for any other.
    """
    return ("flexible (paper)", "rigid (ref. [2])") if paper_arm else ("flexible", "rigid")


def _tracking(rep) -> list[str]:
    paper_arm = rep.configuration.is_paper_arm
    out = ["## Tracking (Fig. 7–10)" if paper_arm else "## Tracking", ""]
    rows = []
    for name, t in zip(tracking_labels(paper_arm),
                       (rep.tracking.flexible, rep.tracking.rigid)):
        d = t.run
        rows.append((name, _fmt(t.completed), _fmt(d["max_position_error_m"]),
                     _fmt(d["rms_position_error_m"]), _fmt(d["max_force_error_n"]),
                     _fmt(d["rms_force_error_n"])))
    out += [table(("controller", "completed", "max e_P [m]", "rms e_P [m]", "max e_F [N]",
                   "rms e_F [N]"), rows).rstrip("\n"), ""]
    return out + _paragraphs(
        _figure("flexible controller errors", rep.figures.get("flexible_errors")),
        _figure("rigid controller errors", rep.figures.get("rigid_errors")))


def _crosscheck(rep) -> list[str]:
    c = rep.crosscheck
    if c is None:
        return []
    return _paragraphs(
        "## Cross-check: linearised zero dynamics against the simulation",
        f"Relative error of {', '.join(symbol(n) for n in c.coordinates)} predicted by "
        "eq (34) driven by the run's output jet, servo inputs and force error: "
        + ", ".join(_fmt(x) for x in c.relative_error_first_75_percent)
        + " over the first 75 % of the task, "
        + ", ".join(_fmt(x) for x in c.relative_error) + " over all of it. "
        + _crosscheck_reading(rep),
        _figure("cross-check", c.figure))


#: A cross-check whose relative error stays below this follows the run.
CROSSCHECK_AGREES = 0.1


def _crosscheck_reading(rep) -> str:
    """What the cross-check's errors say, with the facts of this run that a
    linearisation about the task cannot follow."""
    c, f, nd = rep.crosscheck, rep.tracking.flexible, rep.zero_dynamics.no_damping
    early, whole = max(c.relative_error_first_75_percent), max(c.relative_error)
    causes = []
    if not f.completed:
        causes.append(f"it stopped at {_fmt(f.run['t_end_s'], 4)} s")
    if f.contact_lost_s is not None:
        causes.append(f"the contact was lost at {_fmt(f.contact_lost_s, 4)} s (eq (34) "
                      "holds in contact)")
    if nd.verdict == "unstable":
        causes.append(f"the zero dynamics is unstable (FTLE {_fmt(nd.ftle_per_s)} 1/s), "
                      "so a small difference grows")
    if c.z_reference == "zero":
        causes.append("z*(t) ran away and eq (34) was linearised about z = 0 instead")
    why = ("; in this run " + ", ".join(causes)) if causes else (
        "; no cause is identified here")
    limit = f"{100 * CROSSCHECK_AGREES:g} %"
    if whole <= CROSSCHECK_AGREES:
        return f"The prediction follows the run to within {limit} over the whole task."
    if early <= CROSSCHECK_AGREES:
        return (f"The prediction follows the run to within {limit} over the first 75 % "
                f"and departs from it later{why}.")
    return (f"The prediction does not follow the run (errors above {limit} already in the "
            f"first 75 % of the task){why}.")


def _failures(rep) -> list[str]:
    if not rep.errors:
        return []
    return ["## Steps that failed", "", *(f"* {e}" for e in rep.errors), ""]


def _parameters(rep) -> list[str]:
    p = rep.params
    rows = [(row["name"] + ("*" if row["assumed"] else ""), row["value"], row["unit"],
             row["doc"]) for row in p.rows()]
    return _paragraphs("## Parameters",
                       "Values marked * are zerodyn's assumptions, not in the paper (a "
                       "value the configuration changed is not marked).",
                       table(("parameter", "value", "unit", "meaning"), rows).rstrip("\n"))


def _reproducibility(rep) -> list[str]:
    return _paragraphs(
        "## Reproducibility",
        table(("package", "version"), list(rep.versions.items())).rstrip("\n"),
        f"Parameter digest `{rep.params.digest()}` (SHA-256 of the values, first 16 hex "
        "digits); `summary.json` holds every number above.")


def _incomplete(rep) -> str:
    done = ", ".join(rep.completed_steps) or "none"
    why = ("The run was interrupted before the report was finished."
           if rep.incomplete == "interrupted" else
           f"A step failed: {rep.errors[-1] if rep.errors else 'unknown'}")
    return ("# zerodyn stability report (incomplete)\n\n"
            f"{why}\n\n"
            f"Finished steps, kept in summary.json: {done}.\n")


def markdown(rep) -> str:
    """The report as Markdown.

    Parameters
    ----------
    rep : StabilityReport
        The report (:func:`zerodyn.reporting.report.build_report`).

    Returns
    -------
    str
        The full report when :attr:`~StabilityReport.complete`; otherwise a short page
        naming the failed step and the finished ones.
    """
    if not rep.complete or rep.incomplete is not None:
        return _incomplete(rep)
    lines = []
    for section in (_header, _verdict, _against_the_paper, _zero_dynamics, _tracking,
                    _crosscheck, _failures, _parameters, _reproducibility):
        lines += section(rep)
    return "\n".join(lines)


# ------------------------------------------------------------------- console
def summary_lines(rep) -> list[str]:
    """The command's console summary of a report.

    Parameters
    ----------
    rep : StabilityReport
        The report (:func:`zerodyn.reporting.report.build_report`).

    Returns
    -------
    list of str
        The zero dynamics (verdict, poles at rest: the closed form for 2 links, the
        frozen poles at t = 0 otherwise, sampled verdict), both controllers and the
        aliasing notes, each indented by two spaces; the parts not yet studied are
        left out.
    """
    p = rep.params
    out = []
    nd = rep.zero_dynamics.no_damping
    if nd is not None and rep.at_rest is not None:
        closed = rep.at_rest.closed_form
        if closed is not None:
            at_rest = f"{closed.pairs()} rad/s (closed form)"
        elif nd.poles_at_t0 is not None:
            at_rest = (pole_pairs(nd.poles_at_t0["real"], nd.poles_at_t0["imag"], digits=1)
                       + " (frozen, t = 0)")
        else:
            at_rest = (", ".join(f"±{w:.1f}i" for w in nd.frequencies_rad_s_at_t0)
                       + " rad/s (frozen, t = 0)")
        out.append(f"  zero dynamics (no damping): {nd.verdict}, poles at rest {at_rest}; "
                   f"sampled at {p.sampling_period * 1e3:g} ms: {nd.sampled_verdict}")
    if rep.tracking is not None:
        f, r = rep.tracking.flexible, rep.tracking.rigid
        out.append(f"  flexible controller: completed {f.completed}"
                   + (f" (stopped at {f.run['t_end_s']:.3f} s)" if not f.completed else "")
                   + f", max |e_P| {_fmt(f.run['max_position_error_m'])} m, max |e_F| "
                   f"{_fmt(f.run['max_force_error_n'])} N")
        out.append(f"  rigid controller: completed {r.completed}"
                   + (f" (stopped at {r.run['t_end_s']:.3f} s)" if not r.completed else ""))
    if rep.at_rest is not None:
        out += [f"  aliasing: {note}" for note in rep.at_rest.aliasing.notes]
    out += [f"  failed: {e}" for e in rep.errors]
    return out
