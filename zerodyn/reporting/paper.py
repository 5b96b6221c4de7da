"""The values the paper publishes, which the stability report compares against.

Every number the report holds up against the paper is defined here, once, with the
place it comes from in /work/shared/paper/hybrid-control-flexible-2dof.md (section
5, "Simulation Results", the text beside Fig. 6–10; the transcription has no page numbers)
and the reading notes in ERRATA.md beside it. The paper studies the 2-link arm of
Table 1 only: these values are compared with a report of a 2-link arm, never with
another arm's. :func:`compare` holds a report up against them, row by row.
"""

from __future__ import annotations

from dataclasses import dataclass

from zerodyn.reporting.format import format_number

__all__ = ["PublishedValue", "ComparisonRow", "compare", "MAX_POSITION_ERROR", "MAX_FORCE_ERROR",
           "ZERO_DYNAMICS_FREQUENCIES", "UNDAMPED_ON_STABILITY_BOUNDARY",
           "RIGID_LOSES_STABILITY", "FLEXIBLE_STABLE", "RIGID_FORCE_ERROR_AS_SMALL",
           "PAPER_VALUES"]


@dataclass(frozen=True)
class PublishedValue:
    """One value of the paper, with where it is stated.

    Attributes
    ----------
    value : float, tuple of float or bool
        The value, SI units.
    stated : str
        How the paper states it ("about 1×10⁻⁴ (m)").
    source : str
        Figure, equation or section of the paper (and ERRATA.md where it matters).
    short : str
        The value as the report's comparison table prints it ("≈1e-4").
    """

    value: object
    stated: str
    source: str
    short: str


#: Fig. 7, proposed controller: "Maximum position error is about 1×10⁻⁴ (m)", m.
MAX_POSITION_ERROR = PublishedValue(
    1e-4, "about 1×10⁻⁴ m", "section 5, text on Fig. 7 (position error, proposed method)",
    "≈1e-4")
#: Fig. 8, proposed controller: "Maximum force error is about 0.03 (N)", N.
MAX_FORCE_ERROR = PublishedValue(
    0.03, "about 0.03 N", "section 5, text on Fig. 8 (force error, proposed method)",
    "≈0.03")
#: Fig. 6: the frozen-time poles of eq (34) "exist around ±200i, ±160i", rad/s
#: (ascending; ERRATA.md, "Fig. 6's numbers": on the imaginary axis, no damping).
ZERO_DYNAMICS_FREQUENCIES = PublishedValue(
    (160.0, 200.0), "around ±160i, ±200i rad/s",
    "section 5, text on Fig. 6 (poles of eq 34); ERRATA.md \"Fig. 6's numbers\"",
    "≈ ±160i, ±200i")
#: Fig. 6: without damping "eq.(34) is on the boundary of stability".
UNDAMPED_ON_STABILITY_BOUNDARY = PublishedValue(
    True, "on the boundary of stability", "section 5, text on Fig. 6", "yes")
#: Fig. 9–10: with the rigid controller of ref. [2] "a large oscillation is caused
#: ... the stability is not preserved".
RIGID_LOSES_STABILITY = PublishedValue(
    True, "a large oscillation; stability is not preserved",
    "section 5, text on Fig. 9–10 (hybrid control for rigid manipulators, ref. [2])",
    "yes")

#: Fig. 7–8: the proposed controller's errors are "small enough to show the
#: effectiveness of the proposed method" (it completes the task, stably).
FLEXIBLE_STABLE = PublishedValue(
    True, "errors small enough to show the effectiveness", "section 5, text on Fig. 7–8",
    "yes (stable)")
#: Fig. 10: the rigid controller's force error "is as small as that of the proposed
#: method".
RIGID_FORCE_ERROR_AS_SMALL = PublishedValue(
    True, "as small as that of the proposed method", "section 5, text on Fig. 10", "yes")

#: The same values as a plain dict (``summary.json`` users and the docs read it).
PAPER_VALUES = {
    "max_position_error_m": MAX_POSITION_ERROR.value,
    "max_force_error_n": MAX_FORCE_ERROR.value,
    "zero_dynamics_frequencies_rad_s": list(ZERO_DYNAMICS_FREQUENCIES.value),
    "flexible_stable": FLEXIBLE_STABLE.value,
    "rigid_oscillates": RIGID_LOSES_STABILITY.value,
}


@dataclass(frozen=True)
class ComparisonRow:
    """One row of the comparison with the paper.

    Attributes
    ----------
    quantity : str
    paper : str
        What the paper states.
    zerodyn : str
        What zerodyn computed.
    agrees : bool
    """

    quantity: str
    paper: str
    zerodyn: str
    agrees: bool


def compare(rep) -> list[ComparisonRow]:
    """The rows comparing a report with the paper's values; the agreement bands are
    zerodyn's: a factor 2 on the errors, 8 and 10 rad/s on the pole frequencies.

    Parameters
    ----------
    rep : zerodyn.reporting.stability_report.StabilityReport
        The report of the paper's 2-link arm.

    Returns
    -------
    list of ComparisonRow
        Empty until the zero dynamics, the structure and the tracking are in.
    """
    if not (rep.zero_dynamics.complete and rep.at_rest and rep.tracking):
        return []
    fl, rg = rep.tracking.flexible, rep.tracking.rigid
    f, r = fl.run, rg.run
    nd, dp = rep.zero_dynamics.no_damping, rep.zero_dynamics.damping_plant
    closed = rep.at_rest.closed_form
    real = bool(closed and closed.real_poles_per_s)
    w = sorted(nd.frequencies_rad_s_at_t0)
    w_paper = ZERO_DYNAMICS_FREQUENCIES.value
    eP, eF = MAX_POSITION_ERROR.value, MAX_FORCE_ERROR.value
    fmt = format_number
    rigid = (("diverged at " + fmt(r["t_end_s"]) + " s, oscillation "
              + fmt(rg.oscillation.frequency_rad_s if rg.oscillation else None)
              + " rad/s growing at "
              + fmt(rg.oscillation.growth_per_s if rg.oscillation else None) + " 1/s")
             if not rg.completed else "completed")
    return [
        ComparisonRow("flexible controller completes the task", FLEXIBLE_STABLE.short,
                      fmt(fl.completed), fl.completed),
        ComparisonRow("largest position error (flexible) [m]", MAX_POSITION_ERROR.short,
                      fmt(f["max_position_error_m"]),
                      f["max_position_error_m"] is not None
                      and 0.5 <= f["max_position_error_m"] / eP <= 2.0),
        ComparisonRow("largest force error (flexible) [N]", MAX_FORCE_ERROR.short,
                      fmt(f["max_force_error_n"]),
                      f["max_force_error_n"] is not None
                      and 0.5 <= f["max_force_error_n"] / eF <= 2.0),
        ComparisonRow("undamped zero-dynamics poles [rad/s]",
                      ZERO_DYNAMICS_FREQUENCIES.short,
                      (", ".join(f"±{x:.1f}i" for x in w) if not real else
                       closed.pairs() + " (closed form; a real pair: unstable)"),
                      not real and len(w) == 2 and abs(w[0] - w_paper[0]) < 8
                      and abs(w[1] - w_paper[1]) < 10),
        ComparisonRow("undamped zero dynamics on the stability boundary",
                      UNDAMPED_ON_STABILITY_BOUNDARY.short,
                      nd.verdict, nd.verdict == "marginal"),
        ComparisonRow("damping moves the poles left", "expected",
                      fmt(dp.max_real_part) + " 1/s", dp.max_real_part < 0),
        ComparisonRow("rigid controller: large oscillation, stability lost",
                      RIGID_LOSES_STABILITY.short,
                      rigid, not rg.completed),
        ComparisonRow("rigid force error as small as the proposed method's [N]",
                      RIGID_FORCE_ERROR_AS_SMALL.short,
                      fmt(r["max_force_error_n"]) + " vs " + fmt(f["max_force_error_n"])
                      + (" (until it stopped)" if not rg.completed else ""),
                      r["max_force_error_n"] is not None
                      and f["max_force_error_n"] is not None
                      and r["max_force_error_n"] <= 2.0 * f["max_force_error_n"]),
        ComparisonRow("flexible controller keeps the contact", "yes (implied)",
                      "yes" if fl.contact_lost_s is None
                      else f"lost at {fmt(fl.contact_lost_s)} s",
                      fl.contact_lost_s is None),
    ]
