"""Growth of the transition matrix of the time-varying zero dynamics (its FTLE) as a
stability measure: the study's verdict.

The transition matrix Φ(t, 0) of ż = Z2(t) z over the task
(:func:`zerodyn.analysis.ltv.transition_growth`) and its finite-time Lyapunov
exponent, the rigorous measure of the time-varying zero dynamics of eq (34); its
verdict is the study's ``verdict``.
"""

from __future__ import annotations

from zerodyn.analysis.ltv import transition_growth
from zerodyn.analysis.measures.base import Column, Measure, ReportColumn

__all__ = ["TransitionGrowthMeasure", "MEASURE"]


class TransitionGrowthMeasure(Measure):
    """The FTLE of the transition matrix: result
    :class:`~zerodyn.analysis.ltv.TransitionGrowth`, rate the FTLE, 1/s."""

    name = "transition_growth"
    title = "FTLE of the transition matrix"
    rate_key = "ftle_per_s"
    verdict_key = "verdict"
    verdict_rule = ("FTLE of the transition matrix over the task: unstable above ε, "
                    "stable below −ε, else marginal")
    summary_keys = ("ftle_per_s", "transition_max_norm")
    columns = (Column("ftle_per_s", "1/s", "FTLE"),
               Column("verdict", "", "verdict", kind="verdict", mapped=True))
    report_columns = (ReportColumn("FTLE [1/s]", "ftle_per_s"),
                      ReportColumn("max ‖Φ‖", "transition_max_norm"),
                      ReportColumn("verdict", "verdict", "text"))

    def compute(self, inputs, progress=None):
        """:func:`~zerodyn.analysis.ltv.transition_growth` of Z2 along the task.

        Parameters
        ----------
        inputs : StudyInputs
            The study's linearisation.
        progress : callable, optional
            Not used.

        Returns
        -------
        TransitionGrowth
        """
        lin = inputs.linearization
        return transition_growth(lin.times, lin.Z2)

    def rate(self, study) -> float:
        """The FTLE.

        Parameters
        ----------
        study : ZeroDynamicsStudy
            The study.

        Returns
        -------
        float, 1/s
        """
        return study.results[self.name].ftle

    def to_dict(self, study) -> dict:
        """The FTLE and the largest norm of Φ.

        Parameters
        ----------
        study : ZeroDynamicsStudy
            The study.

        Returns
        -------
        dict
            ``ftle_per_s`` (1/s) and ``transition_max_norm`` (largest ‖Φ(t, 0)‖ in
            modal coordinates).
        """
        growth = study.results[self.name]
        return {"ftle_per_s": growth.ftle, "transition_max_norm": growth.max_norm}

    def console_lines(self, d: dict, fmt) -> list[str]:
        """The FTLE with the largest ‖Φ‖.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles``.
        fmt : object
            The reporting room's formatters (``fmt.number``).

        Returns
        -------
        list of str
        """
        return [f"  FTLE of the transition matrix : {d['ftle_per_s']:+.4e} 1/s "
                f"(max ||Phi|| = {fmt.number(d['transition_max_norm'])})"]

    def verdict_phrase(self, d: dict) -> str:
        """``"transition matrix, eq 34"``.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles``.

        Returns
        -------
        str
        """
        return "transition matrix, eq 34"


#: The registered instance.
MEASURE = TransitionGrowthMeasure()
