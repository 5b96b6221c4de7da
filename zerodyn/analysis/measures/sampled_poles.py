"""Zero-dynamics poles of the sampled-data closed loop as a stability measure.

The closed loop linearised at frozen times of the task, continuous and with the
controller sampled every T behind a zero-order hold, for each of the study's
periods (:func:`zerodyn.analysis.sampled.sampled_zero_dynamics_poles`); the verdict
(``sampled_verdict``) classes the largest real part at the study's sampling period.
"""

from __future__ import annotations

from zerodyn.analysis.measures.base import Column, Measure, ReportColumn
from zerodyn.analysis.sampled import sampled_zero_dynamics_poles

__all__ = ["SampledPolesMeasure", "MEASURE"]


class SampledPolesMeasure(Measure):
    """The sampled-data zero-dynamics poles: result
    :class:`~zerodyn.analysis.sampled.SampledPoles`, rate the largest real part at
    the study's sampling period, 1/s. It matches them to the frozen-time poles, so
    it is registered after :mod:`~zerodyn.analysis.measures.frozen_poles`."""

    name = "sampled_poles"
    title = "sampled-data poles"
    rate_key = "sampled_max_real_part"
    verdict_key = "sampled_verdict"
    verdict_rule = ("largest real part of the sampled-data zero-dynamics poles at the "
                    "sampling period: unstable above ε, stable below −ε, else marginal")
    summary_keys = ("sampled_max_real_part_by_period", "continuous_closed_loop_max_real_part")
    columns = (Column("sampled_max_real_part", "1/s", "max Re (sampled-data)"),
               Column("sampled_verdict", "", "sampled verdict", kind="verdict",
                      mapped=True))
    report_columns = (ReportColumn("closed loop max Re [1/s]",
                                   "continuous_closed_loop_max_real_part"),
                      ReportColumn("sampled max Re [1/s] (T)",
                                   "sampled_max_real_part_by_period", "by_period"),
                      ReportColumn("sampled verdict", "sampled_verdict", "text"))
    progress_weight = 1
    progress_message = "sampled-data poles"
    #: The measures whose results it reads.
    requires = ("frozen_poles",)

    def compute(self, inputs, progress=None):
        """:func:`~zerodyn.analysis.sampled.sampled_zero_dynamics_poles` at the study's
        periods and frozen times.

        Parameters
        ----------
        inputs : StudyInputs
            The study's model, linearisation, periods, sampled times and the
            frozen-time poles.
        progress : callable, optional
            ``progress(done, total, message=None)``.

        Returns
        -------
        SampledPoles
        """
        return sampled_zero_dynamics_poles(inputs.zdm, inputs.linearization,
                                           inputs.results["frozen_poles"], inputs.periods,
                                           indices=inputs.sampled_indices,
                                           progress=progress)

    def rate(self, study) -> float:
        """The largest real part at the study's sampling period.

        Parameters
        ----------
        study : ZeroDynamicsStudy
            The study.

        Returns
        -------
        float, 1/s
        """
        return study.results[self.name].max_real_part(study.sampling_period)

    def to_dict(self, study) -> dict:
        """The poles by period and their largest real parts.

        Parameters
        ----------
        study : ZeroDynamicsStudy
            The study.

        Returns
        -------
        dict
            ``sampling_period_s``, ``sampled_max_real_part`` (1/s, at that period),
            ``sampled_times_s``, ``sampled_poles`` (by period ``f"{T:g}"``:
            ``{"real", "imag"}``), ``sampled_max_real_part_by_period`` and
            ``continuous_closed_loop_max_real_part`` (1/s).
        """
        sp = study.results[self.name]
        return {
            "sampling_period_s": study.sampling_period,
            "sampled_max_real_part": self.rate(study),
            "sampled_times_s": sp.times.tolist(),
            "sampled_poles": {f"{T:g}": {"real": P.real.tolist(), "imag": P.imag.tolist()}
                              for T, P in sp.sampled.items()},
            "sampled_max_real_part_by_period": {f"{T:g}": float(P.real.max())
                                                for T, P in sp.sampled.items()},
            "continuous_closed_loop_max_real_part": float(sp.continuous.real.max()),
        }

    def console_lines(self, d: dict, fmt) -> list[str]:
        """The largest real part at each period.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles``.
        fmt : object
            The reporting room's formatters (not used).

        Returns
        -------
        list of str
        """
        return [f"  sampled-data (T = {float(T) * 1e3:g} ms) largest real part: "
                f"{v:+.4e} 1/s" for T, v in d["sampled_max_real_part_by_period"].items()]

    def verdict_phrase(self, d: dict) -> str:
        """``"sampled at <T> ms"``.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles``.

        Returns
        -------
        str
        """
        return f"sampled at {d['sampling_period_s'] * 1e3:g} ms"


#: The registered instance.
MEASURE = SampledPolesMeasure()
