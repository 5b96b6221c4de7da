"""Frozen-time poles of the zero dynamics (Fig. 6) as a stability measure.

At each time of the grid, the eigenvalues of Z2(t) of eq (34)
(:func:`zerodyn.analysis.poles.frozen_poles`); the verdict classes their largest real
part along the task (``frozen_verdict``). They describe each instant as if the
configuration stood still, not the passage through the task: the study reports them
beside its verdict, not folded into it.
"""

from __future__ import annotations

from zerodyn.analysis.measures.base import Column, Measure, ReportColumn
from zerodyn.analysis.poles import frozen_poles

__all__ = ["FrozenPolesMeasure", "MEASURE"]


class FrozenPolesMeasure(Measure):
    """The frozen-time poles: result :class:`~zerodyn.analysis.poles.FrozenPoles`,
    rate the largest real part along the task, 1/s."""

    name = "frozen_poles"
    title = "frozen-time poles"
    rate_key = "max_real_part"
    verdict_key = "frozen_verdict"
    verdict_rule = ("largest frozen-time real part along the task: unstable above ε, "
                    "stable below −ε, else marginal")
    summary_keys = ("max_real_part", "frequencies_rad_s_at_t0", "frequency_ranges_rad_s",
                    "poles_at_t0")
    columns = (Column("max_real_part", "1/s", "max Re (frozen, continuous)"),
               Column("frozen_verdict", "", "frozen verdict", kind="verdict"))
    report_columns = (ReportColumn("frozen max Re [1/s]", "max_real_part"),
                      ReportColumn("frozen verdict", "frozen_verdict", "text"))

    def compute(self, inputs, progress=None):
        """:func:`~zerodyn.analysis.poles.frozen_poles` of the linearisation.

        Parameters
        ----------
        inputs : StudyInputs
            The study's linearisation and its case label.
        progress : callable, optional
            Not used (the poles take a blink).

        Returns
        -------
        FrozenPoles
        """
        return frozen_poles(inputs.linearization, label=inputs.label)

    def rate(self, study) -> float:
        """The largest frozen-time real part along the task.

        Parameters
        ----------
        study : ZeroDynamicsStudy
            The study.

        Returns
        -------
        float, 1/s
        """
        return study.results[self.name].max_real_part

    def to_dict(self, study) -> dict:
        """Times, poles, largest real part, frequencies at t = 0 and their ranges.

        Parameters
        ----------
        study : ZeroDynamicsStudy
            The study.

        Returns
        -------
        dict
            ``times_s``, ``poles_real``, ``poles_imag`` (shape (times, poles)),
            ``max_real_part`` (1/s), ``frequencies_rad_s_at_t0``, ``poles_at_t0``
            (``{"real", "imag"}``) and ``frequency_ranges_rad_s``.
        """
        fp = study.results[self.name]
        ranges = fp.frequency_range()
        return {
            "times_s": fp.times.tolist(),
            "poles_real": fp.poles.real.tolist(),
            "poles_imag": fp.poles.imag.tolist(),
            "max_real_part": fp.max_real_part,
            "frequencies_rad_s_at_t0": fp.frequencies_at_t0.tolist(),
            "poles_at_t0": {"real": fp.poles[0].real.tolist(),
                            "imag": fp.poles[0].imag.tolist()},
            "frequency_ranges_rad_s": ranges.tolist(),
        }

    def console_lines(self, d: dict, fmt) -> list[str]:
        """The poles at t = 0, each pair's frequency and range, the largest real part.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles``.
        fmt : object
            The reporting room's formatters (``fmt.pole_pairs``).

        Returns
        -------
        list of str
        """
        out = ["  frozen-time poles at t = 0: "
               + fmt.pole_pairs(d["poles_at_t0"]["real"], d["poles_at_t0"]["imag"])
               + " (real parts 1/s, imaginary parts rad/s)",
               "  frequency |Im p| of each pair at t = 0 (rad/s; pairs ranked by "
               "frequency, a real pair counting as 0): "
               + ", ".join(f"{w:.3f}" for w in d["frequencies_rad_s_at_t0"])]
        out += [f"    range along the task: {lo:.3f} .. {hi:.3f} rad/s"
                for lo, hi in d["frequency_ranges_rad_s"]]
        out.append(f"  largest frozen-time real part : {d['max_real_part']:+.4e} 1/s")
        return out


#: The registered instance.
MEASURE = FrozenPolesMeasure()
