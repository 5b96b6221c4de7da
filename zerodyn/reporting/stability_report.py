"""The stability report of one configuration as one typed, frozen object: its schema.

:class:`StabilityReport` holds every number ``zerodyn report`` states, part by part:
the configuration, the zero dynamics of the three study cases (the values of every
registered stability measure, :mod:`zerodyn.analysis.measures`: frozen-time poles,
FTLE, sampled-data poles; undamped and damped), the structure and closed form at
rest, the tracking of both controllers, the cross-check of the linearised zero
dynamics against the simulation, the steps that failed, timings and versions.
:func:`zerodyn.reporting.report.build_report` fills it study by study; each part is
``None`` until its study has run. Every view of the report renders this one object:

* :meth:`StabilityReport.to_dict` — ``summary.json``, written and read back
  (:meth:`~StabilityReport.from_dict`, every version zerodyn has written) by
  :mod:`zerodyn.reporting.summary_json`,
* :meth:`~StabilityReport.comparison` — the rows against the paper
  (:func:`zerodyn.reporting.paper.compare`),
* :meth:`~StabilityReport.to_markdown`, :meth:`~StabilityReport.to_html` — the report
  (:mod:`zerodyn.reporting.render`, :mod:`zerodyn.reporting.html_page`),
* :meth:`~StabilityReport.summary_lines` — the command's console summary,
* :meth:`~StabilityReport.to_pandas` — every number in one table,
* the docs' results page (``docs/_ext/zerodyn_docs.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

from zerodyn.params import Params

if TYPE_CHECKING:
    from zerodyn.reporting.paper import ComparisonRow

__all__ = ["StabilityReport", "Configuration", "ZeroDynamicsCase", "ZeroDynamicsCases",
           "ClosedForm", "Structure", "Aliasing", "AtRest", "Oscillation",
           "TrackingResult", "Tracking", "CrossCheck", "CASES", "STEPS",
           "COMPLETED_MEANS", "PER_LINK_RTOL"]

#: What ``completed`` says of a run (the report, ``summary.json`` and
#: ``zerodyn simulate`` state it beside the value).
COMPLETED_MEANS = ("every controller sample of the task ran, to the last one not after "
                   "t_end, without the integration failing or the state leaving its "
                   "bounds; a contact loss does not stop a run (see contact_lost_s)")

#: Relative tolerance within which a per-link pair of the n-link closed form counts
#: as a frozen zero-dynamics pole at t = 0 (both are eigenvalues of well-conditioned
#: matrices of the arm at rest, equal to about 1e-12 when they are the same pole; the
#: nearest other pole of the shipped arms is more than 1 % away).
PER_LINK_RTOL = 1e-6

#: The zero-dynamics study cases: key, where the damping is, and whether it is damped.
CASES = (("no_damping", "plant", False), ("damping_plant", "plant", True),
         ("damping_both", "both", True))
#: The computing steps, in order, as ``completed_steps`` names them.
STEPS = ("zero dynamics (no_damping)", "zero dynamics (damping_plant)",
         "zero dynamics (damping_both)", "closed form and structure", "simulations",
         "cross-check", "figures")


@dataclass(frozen=True)
class Configuration:
    """What the report was run on.

    Attributes
    ----------
    params : Params
        The configuration.
    study_damping_ratio : float
        Damping ratio of the damped study cases (``params.damping_ratio``, or
        :data:`zerodyn.reporting.report.DEFAULT_STUDY_DAMPING` when that is 0).
    """

    params: Params
    study_damping_ratio: float

    @property
    def is_paper_arm(self) -> bool:
        """True for a 2-link arm, the only arm the paper studies: paper-specific prose,
        figure numbers and the comparison with :mod:`zerodyn.reporting.paper` apply."""
        return self.params.n_links == 2


@dataclass(frozen=True)
class ZeroDynamicsCase:
    """The zero dynamics of one study case (the keys of
    :meth:`zerodyn.analysis.stability.ZeroDynamicsStudy.to_dict` the report keeps).

    Attributes
    ----------
    max_real_part : float
        Largest frozen-time real part along the task, 1/s.
    frequencies_rad_s_at_t0 : list of float
        Frozen-time pole frequencies at t = 0 (upper half-plane), rad/s.
    frequency_ranges_rad_s : list of [float, float]
        Range of each frequency along the task, rad/s.
    ftle_per_s : float
        Finite-time Lyapunov exponent of the transition matrix, 1/s.
    transition_max_norm : float
        Largest ‖Φ(t, 0)‖ in modal coordinates.
    sampled_max_real_part_by_period : dict of str to float
        Largest real part of the sampled-data zero-dynamics poles by sampling period
        (key: the period in s, ``f"{T:g}"``), 1/s.
    continuous_closed_loop_max_real_part : float
        Largest real part of the continuous closed loop's zero-dynamics poles, 1/s.
    transform_min_singular_value : float
        Smallest singular value of the normal-form transformation along the task.
    verdict, frozen_verdict, sampled_verdict : str
        ``"stable"``, ``"marginal"`` or ``"unstable"`` of the FTLE, of the frozen-time
        real part and of the sampled-data poles.
    damping_ratio : float
        Damping ratio of the case.
    damping_in : str
        Where the damping is modelled (``"plant"`` or ``"both"``).
    growth_threshold_per_s : float
        The ± band of a marginal verdict, 1/s.
    servo_poles : dict
        Poles of the servo compensators, ``{name: {"real": [...], "imag": [...]}}``.
    wall_time_s : float
        Time the study took, s.
    internal_coordinates : list of str
        Names of the internal coordinates of the zero dynamics.
    poles_at_t0 : dict or None
        The frozen-time poles at t = 0, ``{"real": [...], "imag": [...]}`` (1/s, rad/s;
        None in a summary written before it was kept).
    measures : dict
        The values of a registered stability measure
        (:mod:`zerodyn.analysis.measures`) that the fields above do not name, by key
        (empty for the shipped measures, whose values are all fields).
    """

    max_real_part: float
    frequencies_rad_s_at_t0: list
    frequency_ranges_rad_s: list
    ftle_per_s: float
    transition_max_norm: float
    sampled_max_real_part_by_period: dict
    continuous_closed_loop_max_real_part: float
    transform_min_singular_value: float
    verdict: str
    frozen_verdict: str
    sampled_verdict: str
    damping_ratio: float
    damping_in: str
    growth_threshold_per_s: float
    servo_poles: dict
    wall_time_s: float
    internal_coordinates: list
    poles_at_t0: dict | None = None
    measures: dict = field(default_factory=dict)

    @classmethod
    def from_study(cls, study) -> "ZeroDynamicsCase":
        """The report's part of a study: the fields above from its
        :meth:`~zerodyn.analysis.stability.ZeroDynamicsStudy.to_dict`, and under
        ``measures`` the ``summary_keys`` (and verdict) of every registered measure
        that no field names.

        Parameters
        ----------
        study : zerodyn.analysis.stability.ZeroDynamicsStudy
            The zero-dynamics study of one case.

        Returns
        -------
        ZeroDynamicsCase
        """
        from zerodyn.analysis.measures import MEASURES

        data = study.to_dict()
        named = {f.name for f in fields(cls)}
        more = {k: data[k] for m in MEASURES for k in (*m.summary_keys, m.verdict_key)
                if k not in named}
        return cls(**{k: data[k] for k in named if k in data}, measures=more)

    def value(self, key: str):
        """A value of the case by its ``summary.json`` key: a field, or an entry of
        :attr:`measures`.

        Parameters
        ----------
        key : str
            The key (``"ftle_per_s"``).

        Returns
        -------
        object
            The value (``None`` when the case does not hold it: a summary written
            before its measure existed).
        """
        if key != "measures" and key in {f.name for f in fields(self)}:
            return getattr(self, key)
        return self.measures.get(key)


@dataclass(frozen=True)
class ZeroDynamicsCases:
    """The three study cases of :data:`CASES` (``None`` until studied).

    Attributes
    ----------
    no_damping, damping_plant, damping_both : ZeroDynamicsCase or None
    """

    no_damping: ZeroDynamicsCase | None = None
    damping_plant: ZeroDynamicsCase | None = None
    damping_both: ZeroDynamicsCase | None = None

    def items(self):
        """``(key, case)`` of the studied cases, in the order of :data:`CASES`.

        Returns
        -------
        list of (str, ZeroDynamicsCase)
        """
        return [(k, getattr(self, k)) for k, _, _ in CASES if getattr(self, k) is not None]

    @property
    def complete(self) -> bool:
        """Every case was studied."""
        return len(self.items()) == len(CASES)


@dataclass(frozen=True)
class ClosedForm:
    """The closed-form zero-dynamics poles of a 2-link arm at rest.

    Attributes
    ----------
    stiffness_model : str
        The reading of eq (4) they are computed with.
    frequencies_rad_s : list of float
        Frequencies ω of the oscillatory pairs ±iω, ascending, rad/s.
    real_poles_per_s : list of float
        Rates σ of the real pairs ±σ (an unstable zero dynamics), ascending, 1/s.
    """

    stiffness_model: str
    frequencies_rad_s: list
    real_poles_per_s: list

    def pairs(self) -> str:
        """The poles as ``'±160.4i, ±285.0'`` (rad/s and 1/s).

        Returns
        -------
        str
        """
        return ", ".join([f"±{x:.1f}i" for x in self.frequencies_rad_s]
                         + [f"±{x:.1f}" for x in self.real_poles_per_s])


@dataclass(frozen=True)
class Structure:
    """Ranks, singular values and relative degrees at task-like states and at rest
    (:func:`zerodyn.analysis.structure.input_output_structure`).

    Attributes
    ----------
    rank_JMinvD : list of int
        Distinct ranks of J M⁻¹ D at the deflected states.
    max_norm_JMinvD, max_norm_J0M0invD : float
        Largest singular value of J M⁻¹ D (deflected) and of J0 M0⁻¹ D (zero
        deflection, rounding level).
    min_decoupling_singular_value : float
        Smallest singular value of the decoupling matrix J̃_P M0⁻¹ D.
    rank_decoupling, rank_damped_third_derivative : list of int
        Distinct ranks of J̃_P M0⁻¹ D and of J0 M0⁻¹ C_d M0⁻¹ D.
    relative_degree, relative_degree_with_model_damping : list of int
        Relative degree of the tip outputs, without and with damping in eq (11).
    outputs : list of str
        Names of all task outputs.
    relative_degrees : list of int
        Relative degree of each task output at rest.
    invariant_zeros_at_rest_rad_s : list of float
        Distinct |Im| of the invariant zeros of the linearised model at rest, rad/s.
    invariant_zeros_at_rest : dict or None
        Those zeros, ``{"real": [...], "imag": [...]}`` (1/s, rad/s; None in a
        summary written before they were kept).
    """

    rank_JMinvD: list
    max_norm_JMinvD: float
    max_norm_J0M0invD: float
    min_decoupling_singular_value: float
    rank_decoupling: list
    rank_damped_third_derivative: list
    relative_degree: list
    relative_degree_with_model_damping: list
    outputs: list
    relative_degrees: list
    invariant_zeros_at_rest_rad_s: list
    invariant_zeros_at_rest: dict | None = None


@dataclass(frozen=True)
class Aliasing:
    """Modes above the Nyquist frequency π/T of the controller's sampling period.

    Attributes
    ----------
    nyquist_rad_s : float
        π/T, rad/s.
    elastic_modes_above_nyquist_rad_s : list of float
        Elastic modes with the joints locked above π/T, rad/s.
    zero_dynamics_modes_above_nyquist_rad_s : list of float
        Zero-dynamics frequencies above π/T, rad/s.
    notes : list of str
        One sentence per kind of mode above π/T.
    """

    nyquist_rad_s: float
    elastic_modes_above_nyquist_rad_s: list
    zero_dynamics_modes_above_nyquist_rad_s: list
    notes: list


@dataclass(frozen=True)
class AtRest:
    """The step "closed form and structure": what holds at rest.

    Attributes
    ----------
    closed_form : ClosedForm or None
        The closed-form poles (``None``: the arm has not 2 links; the closed form
        is the 2-link arm's).
    other_stiffness_model : ClosedForm or None
        The closed form with the other reading of eq (4) (2 links only).
    per_link_estimates_rad_s : dict of str to list of float
        Per-link frequency estimates without the next motor's rotor
        (:func:`zerodyn.analysis.closed_form.per_link_estimates`), rad/s.
    structure : Structure
    aliasing : Aliasing
    per_link_law_omega_squared : list of float or None
        ω_i² = k_i / I_i* of each link, the n-link closed form
        (:func:`zerodyn.analysis.closed_form.link_mode_omega_squared`), rad²/s²
        (negative: a real pair ±sqrt(−ω_i²); None: I_i* = 0).
    per_link_law_at_rest : list of bool or None
        Whether each link's pair is a zero-dynamics pole at rest: equal to a frozen
        pole at t = 0 to :data:`PER_LINK_RTOL`.
    """

    closed_form: ClosedForm | None
    other_stiffness_model: ClosedForm | None
    per_link_estimates_rad_s: dict
    structure: Structure
    aliasing: Aliasing
    per_link_law_omega_squared: list | None = None
    per_link_law_at_rest: list | None = None


@dataclass(frozen=True)
class Oscillation:
    """A dominant oscillation measured in a run's force error.

    Attributes
    ----------
    frequency_rad_s : float or None
        rad/s (``None``: not finite, or no mode was found).
    growth_per_s : float or None
        Exponential growth rate, 1/s (``None``: not finite, or no mode was found).
    span_s : list of float or None
        The time span [start, end] the oscillation was measured in, s.
    """

    frequency_rad_s: float | None
    growth_per_s: float | None
    span_s: list | None = None


@dataclass(frozen=True)
class TrackingResult:
    """One controller on the task.

    Attributes
    ----------
    run : dict
        :meth:`zerodyn.task.SimResult.summary` of the run (SI units).
    contact_lost_s : float or None
        When the tip left the surface, s (``None``: it did not; measured for the
        paper's controller, which must keep the contact).
    late_oscillation : Oscillation or None
        The dominant oscillation of the force error in the last second (measured for
        the paper's controller when its run completed).
    oscillation : Oscillation or None
        The largest mode of the force error in the second before a run stopped or,
        when it lost the contact first, before the contact was lost (measured for a
        run that did not complete; :func:`zerodyn.analysis.signals.exponential_modes`).
    """

    run: dict
    contact_lost_s: float | None = None
    late_oscillation: Oscillation | None = None
    oscillation: Oscillation | None = None

    @property
    def completed(self) -> bool:
        """The run reached the end of the task."""
        return bool(self.run["completed"])


@dataclass(frozen=True)
class Tracking:
    """The step "simulations": the paper's controller and the rigid one.

    Attributes
    ----------
    flexible, rigid : TrackingResult
    """

    flexible: TrackingResult
    rigid: TrackingResult


@dataclass(frozen=True)
class CrossCheck:
    """The linearised zero dynamics (eq 34) driven by the flexible run, against it.

    Attributes
    ----------
    coordinates : list of str
        The two internal coordinates compared.
    relative_error : list of float
        Largest error of each over the task, relative to its largest simulated value.
    relative_error_first_75_percent : list of float
        The same over the first 75 % of the task.
    max_simulated_rad : list of float
        Largest simulated value of each, rad or m.
    figure : str or None
        File name of its figure.
    z_reference : str or None
        About which z eq (34) was linearised: ``"integrated"`` (z*(t)) or ``"zero"``
        (z*(t) ran away; see
        :attr:`zerodyn.analysis.zero_dynamics.LinearizedZeroDynamics.z_reference`).
    """

    coordinates: list
    relative_error: list
    relative_error_first_75_percent: list
    max_simulated_rad: list
    figure: str | None = None
    z_reference: str | None = None


@dataclass(frozen=True)
class StabilityReport:
    """Every number of the stability report of one configuration (see the module
    docstring); parts are ``None`` until their study has run.

    Attributes
    ----------
    configuration : Configuration
    versions : dict of str to str or None
        Versions of Python, zerodyn and its dependencies.
    zero_dynamics : ZeroDynamicsCases
    at_rest : AtRest or None
    tracking : Tracking or None
    crosscheck : CrossCheck or None
        ``None`` until run, or when it failed (see ``errors``).
    errors : tuple of str
        The steps that failed, ``"<step>: <Error>: <message>"``.
    completed_steps : tuple of str
        The steps of :data:`STEPS` that finished (a failed cross-check included).
    figures : dict of str to str or None
        The figures' file names by role, once drawn (the report is complete).
    timings_s : dict of str to float
        Wall time of each finished step, s.
    wall_time_s : float or None
        Wall time of the whole report, s.
    incomplete : str or None
        Why the report stopped before its end (``"interrupted"``, ``"failed: …"``),
        ``None`` while it runs to its end; a report with a reason is written to the
        folder ``incomplete/`` of its output folder, never over a finished report.
    """

    configuration: Configuration
    versions: dict
    zero_dynamics: ZeroDynamicsCases = ZeroDynamicsCases()
    at_rest: AtRest | None = None
    tracking: Tracking | None = None
    crosscheck: CrossCheck | None = None
    errors: tuple = ()
    completed_steps: tuple = ()
    figures: dict | None = None
    timings_s: dict = field(default_factory=dict)
    wall_time_s: float | None = None
    incomplete: str | None = None

    @property
    def params(self) -> Params:
        """The configuration's parameters."""
        return self.configuration.params

    @property
    def complete(self) -> bool:
        """Every study ran and the figures are drawn."""
        return (self.zero_dynamics.complete and self.at_rest is not None
                and self.tracking is not None and self.figures is not None)

    def comparison(self) -> list[ComparisonRow]:
        """The rows comparing the report with the paper's values
        (:func:`zerodyn.reporting.paper.compare`).

        Returns
        -------
        list of ComparisonRow
            Empty until the zero dynamics, the structure and the tracking are in.
        """
        from zerodyn.reporting.paper import compare

        return compare(self)

    # ------------------------------------------------------------ summary.json
    def to_dict(self) -> dict:
        """``summary.json`` (:func:`zerodyn.reporting.summary_json.to_summary`).

        Returns
        -------
        dict
        """
        from zerodyn.reporting.summary_json import to_summary

        return to_summary(self)

    @classmethod
    def from_dict(cls, data: dict) -> "StabilityReport":
        """Read a ``summary.json`` of any version back
        (:func:`zerodyn.reporting.summary_json.from_summary`).

        Parameters
        ----------
        data : dict
            A mapping written by :meth:`to_dict`, now or by an earlier zerodyn.

        Returns
        -------
        StabilityReport

        Raises
        ------
        ValueError
            The parameters are missing or do not match their digest.
        """
        from zerodyn.reporting.summary_json import from_summary

        return from_summary(data)

    def to_pandas(self):
        """Every number of :meth:`to_dict` in one long table.

        Returns
        -------
        pandas.DataFrame
            Columns ``part`` (``"zero_dynamics_no_damping"``, ``"flexible"``, …),
            ``quantity`` (the key, nested keys joined by ``.``, list items by
            ``[i]``) and ``value``; one row per number, bool or string.
        """
        import pandas as pd

        rows = []

        def walk(part, name, v):
            if isinstance(v, dict):
                for k, x in v.items():
                    walk(part, f"{name}.{k}" if name else str(k), x)
            elif isinstance(v, (list, tuple)):
                for i, x in enumerate(v):
                    walk(part, f"{name}[{i}]", x)
            else:
                rows.append((part, name, v))

        for part, v in self.to_dict().items():
            walk(part, "", v) if isinstance(v, (dict, list)) else rows.append((part, "", v))
        return pd.DataFrame(rows, columns=["part", "quantity", "value"])

    # ------------------------------------------------------------ renderings
    def to_markdown(self) -> str:
        """The report as Markdown, figures referenced by file name beside it.

        Returns
        -------
        str
        """
        from zerodyn.reporting.render import markdown

        return markdown(self)

    def to_html(self, figure_dir: str | Path) -> str:
        """The report as one self-contained HTML page (figures embedded).

        Parameters
        ----------
        figure_dir : str or Path
            The folder holding the figures named in :attr:`figures`.

        Returns
        -------
        str
        """
        from zerodyn.reporting.html_page import html_page

        return html_page(self.to_markdown(), Path(figure_dir))

    def summary_lines(self) -> list[str]:
        """The command's console summary of the report.

        Returns
        -------
        list of str
            One line per finding: the zero dynamics, both controllers, aliasing.
        """
        from zerodyn.reporting.render import summary_lines

        return summary_lines(self)
