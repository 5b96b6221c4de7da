"""What a stability measure is: the :class:`Measure` contract, its columns, and the
verdict rule the shipped measures share.

A measure computes one result from the linearised zero dynamics of a study
(:meth:`Measure.compute`) and declares everything the outputs need to show it
without knowing it: its name, title and unit, the rate its verdict classes and the
rule that classes it, the keys it writes into ``zerodyn poles --json``
(:meth:`Measure.to_dict`), the subset ``summary.json`` keeps
(:attr:`Measure.summary_keys`), the columns of the sweep table
(:attr:`Measure.columns`), the columns of the report's zero-dynamics table
(:attr:`Measure.report_columns`) and its lines of the ``zerodyn poles`` table
(:meth:`Measure.console_lines`).

Verdict rule
------------
With the task duration T_task and the growth threshold ε = 1/(10 T_task) (a mode
slower than ε needs more than ten task durations to grow by a factor e; 0.025 /s for
the paper's 4 s task), a growth rate σ is classed ``unstable`` if σ > ε, ``stable``
if σ < −ε, ``marginal`` otherwise (:func:`verdict`). Every shipped measure classes its
rate by this rule; a measure with another rule overrides :meth:`Measure.classify`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Measure", "Column", "ReportColumn", "StudyInputs", "growth_threshold",
           "verdict", "VERDICTS"]

#: The classes of a verdict, from good to bad.
VERDICTS = ("stable", "marginal", "unstable")


def growth_threshold(t_task: float) -> float:
    """ε = 1/(10 T_task), 1/s.

    Parameters
    ----------
    t_task : float, s
        Duration of the task.

    Returns
    -------
    float, 1/s
        The growth rate below which (in magnitude) a mode counts as marginal.
    """
    return 1.0 / (10.0 * t_task)


def verdict(rate: float, eps: float) -> str:
    """Class a growth rate (1/s) by the documented rule (see module docstring).

    Parameters
    ----------
    rate : float, 1/s
        A growth rate (an FTLE or a largest real part).
    eps : float, 1/s
        The threshold ε (:func:`growth_threshold`).

    Returns
    -------
    {'unstable', 'stable', 'marginal'}
        ``'unstable'`` if rate > ε, ``'stable'`` if rate < −ε, else ``'marginal'``.
    """
    if rate > eps:
        return "unstable"
    if rate < -eps:
        return "stable"
    return "marginal"


@dataclass(frozen=True)
class Column:
    """A column of the sweep table that a measure fills.

    Attributes
    ----------
    key : str
        The column (and the key of :meth:`Measure.to_dict` it is taken from).
    unit : str
        Its unit (``"1/s"``; ``""`` for a verdict).
    label : str
        How a plot names it (``"FTLE"``).
    kind : {'rate', 'verdict'}
        A growth rate (a float, drawn on the sweep's growth axis) or a verdict (a
        string).
    mapped : bool
        A verdict drawn on the sweep's verdict map.
    """

    key: str
    unit: str
    label: str
    kind: str = "rate"
    mapped: bool = False


@dataclass(frozen=True)
class ReportColumn:
    """A column of the report's zero-dynamics table, one row per study case.

    Attributes
    ----------
    header : str
        The column's heading, with its unit (``"FTLE [1/s]"``).
    key : str
        The ``summary.json`` key of the case it shows.
    kind : {'number', 'text', 'by_period'}
        How the report writes the value: a number (the report's formatter), as it is,
        or a mapping period → number written ``"<number> (<period> ms)"``.
    """

    header: str
    key: str
    kind: str = "number"


@dataclass(frozen=True)
class StudyInputs:
    """What a measure computes from: the study's linearisation and its settings.

    Attributes
    ----------
    params : Params
        The configuration.
    zdm : ZeroDynamicsModel
        The zero-dynamics model of the paper's controller on the task.
    linearization : LinearizedZeroDynamics
        Eq (34) along the task.
    sampling_period : float, s
        The period of the sampled-data verdict.
    periods : tuple of float, s
        Every sampling period of the study (``sampling_period`` among them).
    sampled_indices : ndarray of int
        Indices of the grid times of the sampled-data poles.
    label : str
        The study case's name for figures (``"no damping"``).
    results : dict
        The results of the measures computed before this one, by name.
    """

    params: object
    zdm: object
    linearization: object
    sampling_period: float
    periods: tuple
    sampled_indices: object
    label: str
    results: dict


class Measure:
    """A stability measure of the zero dynamics (see the module docstring).

    A measure is a subclass with its class attributes set and :meth:`compute`,
    :meth:`rate` and :meth:`to_dict` written, made once at the end of its module as
    ``MEASURE`` and registered by one line in :data:`zerodyn.analysis.measures.MEASURES`.

    Attributes
    ----------
    name : str
        The registry's key, and the key of its result in
        :attr:`zerodyn.analysis.stability.ZeroDynamicsStudy.results`.
    title : str
        What it is, in a few words (the docs' table of measures).
    unit : str
        Unit of its rate.
    rate_key : str
        The key of :meth:`to_dict` that holds the rate its verdict classes.
    verdict_key : str
        The key its verdict is written under.
    verdict_rule : str
        The rule, in words (the docs' table of measures).
    summary_keys : tuple of str
        The keys of :meth:`to_dict` that ``summary.json`` keeps for each study case
        (its verdict is kept as well).
    columns : tuple of Column
        The columns of the sweep table it fills (its rate and its verdict).
    report_columns : tuple of ReportColumn
        Its columns of the report's zero-dynamics table.
    progress_weight : int
        Its share of the study's progress, in grid points per grid time (the
        linearisation along the task counts 4).
    progress_message : str
        The progress message while it is computed.
    """

    name: str = ""
    title: str = ""
    unit: str = "1/s"
    rate_key: str = ""
    verdict_key: str = ""
    verdict_rule: str = "unstable above ε, stable below −ε, else marginal"
    summary_keys: tuple = ()
    columns: tuple = ()
    report_columns: tuple = ()
    progress_weight: int = 0
    progress_message: str = ""

    def compute(self, inputs: StudyInputs, progress=None):
        """The measure's result.

        Parameters
        ----------
        inputs : StudyInputs
            The study's linearisation and settings, and the results of the measures
            registered before this one.
        progress : callable, optional
            ``progress(done, total, message=None)`` of its share of the study.

        Returns
        -------
        object
            A small frozen result (:class:`~zerodyn.analysis.poles.FrozenPoles`, ...).
        """
        raise NotImplementedError

    def rate(self, study) -> float:
        """The growth rate its verdict classes.

        Parameters
        ----------
        study : zerodyn.analysis.stability.ZeroDynamicsStudy
            The study (its result is ``study.results[self.name]``).

        Returns
        -------
        float, 1/s
        """
        raise NotImplementedError

    def classify(self, study) -> str:
        """Its verdict: :func:`verdict` of :meth:`rate` against the study's threshold.

        Parameters
        ----------
        study : zerodyn.analysis.stability.ZeroDynamicsStudy
            The study.

        Returns
        -------
        {'stable', 'marginal', 'unstable'}
        """
        return verdict(self.rate(study), study.threshold)

    def to_dict(self, study) -> dict:
        """Its entries of ``zerodyn poles --json`` (keys carry their units).

        Parameters
        ----------
        study : zerodyn.analysis.stability.ZeroDynamicsStudy
            The study.

        Returns
        -------
        dict
            JSON-serialisable; :attr:`rate_key` among the keys.
        """
        raise NotImplementedError

    def console_lines(self, d: dict, fmt) -> list[str]:
        """Its lines of the ``zerodyn poles`` table.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles`` (its keys among those of the whole study).
        fmt : object
            The formatters of the reporting room: ``fmt.number(x)`` and
            ``fmt.pole_pairs(real, imag)``.

        Returns
        -------
        list of str
            Each indented by two spaces (default: its rate, ``"  <title>: <rate>"``).
        """
        return [f"  {self.title}: {d[self.rate_key]:+.4e} {self.unit}"]

    def verdict_phrase(self, d: dict) -> str:
        """How the verdict line of ``zerodyn poles`` names this measure's verdict.

        Parameters
        ----------
        d : dict
            The JSON of ``zerodyn poles``.

        Returns
        -------
        str
            Default: :attr:`title`.
        """
        return self.title
