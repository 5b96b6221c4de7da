"""The values the paper publishes, which the stability report compares against.

Every number the report holds up against the paper is defined here, once, with the
place it comes from in /work/shared/paper/hybrid-control-flexible-2dof.md (section
5, "Simulation Results", the text beside Fig. 6–10; the transcription has no page numbers)
and the reading notes in ERRATA.md beside it. The paper studies the 2-link arm of
Table 1 only: these values are compared with a report of a 2-link arm, never with
another arm's.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PublishedValue", "MAX_POSITION_ERROR", "MAX_FORCE_ERROR",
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
