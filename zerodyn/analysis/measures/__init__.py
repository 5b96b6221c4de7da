"""The registry of stability measures of the zero dynamics.

A measure is one module of this package: a :class:`~zerodyn.analysis.measures.base.Measure`
subclass that computes its result from the study's linearisation of eq (34) and
declares its name, unit, verdict rule and columns, made once as ``MEASURE``.
:data:`MEASURES` lists them; :func:`zerodyn.analysis.stability.zero_dynamics_study`
computes each in this order, and every output takes them from here: the JSON of
``zerodyn poles --json`` and its table, the zero-dynamics cases of ``summary.json``
and the report's zero-dynamics table, the sweep's table, its growth plot and verdict
map, and the docs' table of measures.

========================  ===================  ===================================
measure                   verdict key          rate
========================  ===================  ===================================
``frozen_poles``          ``frozen_verdict``   largest frozen-time real part, 1/s
``transition_growth``     ``verdict``          FTLE of the transition matrix, 1/s
``sampled_poles``         ``sampled_verdict``  largest sampled-data real part, 1/s
========================  ===================  ===================================

The FTLE's verdict is the study's ``verdict`` (:data:`PRIMARY`); the others are
reported beside it. A new measure is a module here and one line of :data:`MEASURES`.
"""

from __future__ import annotations

from zerodyn.analysis.measures import frozen_poles, sampled_poles, transition_growth
from zerodyn.analysis.measures.base import (Column, Measure, ReportColumn, StudyInputs,
                                            growth_threshold, verdict)

__all__ = ["MEASURES", "PRIMARY", "primary", "by_name", "verdict_keys", "columns", "Measure",
           "Column", "ReportColumn", "StudyInputs", "growth_threshold", "verdict"]

#: The registered measures, in the order they are computed and shown (a measure that
#: reads another's result comes after it).
MEASURES = (
    frozen_poles.MEASURE,
    transition_growth.MEASURE,
    sampled_poles.MEASURE,
)

#: The measure whose verdict is the study's verdict.
PRIMARY = "transition_growth"


def by_name(name: str) -> Measure:
    """The registered measure called ``name``.

    Parameters
    ----------
    name : str
        A measure's :attr:`~zerodyn.analysis.measures.base.Measure.name`.

    Returns
    -------
    Measure

    Raises
    ------
    KeyError
        No measure of that name is registered (the message lists them).
    """
    for m in MEASURES:
        if m.name == name:
            return m
    raise KeyError(f"no stability measure {name!r}; registered: "
                   + ", ".join(m.name for m in MEASURES))


def primary() -> Measure:
    """The measure of :data:`PRIMARY`.

    Returns
    -------
    Measure
    """
    return by_name(PRIMARY)


def verdict_keys() -> tuple[str, ...]:
    """The verdict keys of the registered measures, the study's verdict first, then the
    others in registry order (the order of every output's verdicts).

    Returns
    -------
    tuple of str
    """
    first = primary()
    return (first.verdict_key, *(m.verdict_key for m in MEASURES if m is not first))


def columns(kind: str, *, mapped: bool = False) -> list[Column]:
    """The sweep columns of the registered measures of one kind.

    Parameters
    ----------
    kind : {'rate', 'verdict'}
        The growth rates (registry order) or the verdicts (the study's verdict first,
        then registry order).
    mapped : bool, keyword-only
        Only the verdicts drawn on the sweep's verdict map.

    Returns
    -------
    list of Column
    """
    cols = [c for m in MEASURES for c in m.columns
            if c.kind == kind and (c.mapped or not mapped)]
    if kind == "verdict":
        order = verdict_keys()
        cols.sort(key=lambda c: order.index(c.key))
    return cols


#: Keys of ``zerodyn poles --json`` that the study writes itself (no measure may
#: declare them).
STUDY_KEYS = ("transform_min_singular_value", "internal_coordinates",
              "growth_threshold_per_s", "damping_ratio", "damping_in", "stiffness_model",
              "servo_poles", "wall_time_s")


def _check(measures) -> None:
    """Names and keys unique, every measure after those it reads."""
    seen, keys = [], set(STUDY_KEYS)
    for m in measures:
        missing = [r for r in getattr(m, "requires", ()) if r not in seen]
        if not m.name or m.name in seen or missing:
            raise RuntimeError(f"stability measure {m.name!r}: "
                               + (f"registered before {missing}" if missing else
                                  "its name is empty or taken"))
        own = {m.verdict_key, *m.summary_keys, *(c.key for c in m.columns)}
        if own & keys:
            raise RuntimeError(f"stability measure {m.name!r} reuses keys {sorted(own & keys)}")
        seen.append(m.name)
        keys |= own


_check(MEASURES)
