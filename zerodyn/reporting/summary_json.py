"""``summary.json``: the stability report written as JSON, and read back.

:func:`to_summary` writes a :class:`~zerodyn.reporting.stability_report.StabilityReport`
as the mapping ``summary.json`` holds; :func:`from_summary` reads any
``summary.json`` zerodyn has written back into one.

Versions
--------
``schema_version`` (an integer, the first key) says how the file is laid out:

* version 1 — every ``summary.json`` written before the key existed (none of them
  carries it). Within it, later writers added entries that earlier ones lack
  (``poles_at_t0``, ``invariant_zeros_at_rest``, ``per_link_law_*``,
  ``oscillation_span_s``, ``z_reference``); each reads as ``None``.
* version 2 (:data:`SCHEMA_VERSION`) — version 1 with ``schema_version``, and
  ``measures`` in a zero-dynamics case for the values of a registered stability
  measure that the report's schema does not name
  (:mod:`zerodyn.analysis.measures`; the shipped measures are all named, so the
  entry is absent).

Reading is tolerant both ways: an entry the reader does not know (a newer writer's)
is ignored, an entry a part expects but the file lacks (an older writer's) reads as
``None``. Only what names the configuration is required: ``parameters`` and
``parameters_digest``, whose mismatch is an error. A file of a version newer than
:data:`SCHEMA_VERSION` is read the same way, with a
:class:`~zerodyn.errors.ZerodynWarning`.

In the cross-check entry, ``"coordinates"`` names the two internal coordinates
compared (the first two of the study's ``internal_coordinates``: φ1, φ2 for the
2-link arm, e.g. δ2, φ1 for three links); ``"relative_error_phi"``,
``"relative_error_phi_first_75_percent"`` and ``"max_phi_simulated_rad"`` keep their
2-link names and hold the values of those two coordinates, in that order.
"""

from __future__ import annotations

import warnings
from dataclasses import MISSING, fields

from zerodyn.errors import ZerodynWarning
from zerodyn.params import Link, Params
from zerodyn.reporting.stability_report import (CASES, COMPLETED_MEANS, Aliasing, AtRest,
                                                ClosedForm, Configuration, CrossCheck, Oscillation,
                                                StabilityReport, Structure, Tracking,
                                                TrackingResult, ZeroDynamicsCase,
                                                ZeroDynamicsCases)

__all__ = ["SCHEMA_VERSION", "to_summary", "from_summary", "summary_version"]

#: The layout :func:`to_summary` writes (see the module docstring for each version).
SCHEMA_VERSION = 2

#: Entries of a run (:meth:`zerodyn.task.SimResult.summary`) that the report adds or
#: measures beside it; the rest of a ``flexible`` or ``rigid`` entry is the run.
_RUN_EXTRAS = ("late_oscillation_rad_s", "late_oscillation_growth_per_s",
               "oscillation_rad_s", "oscillation_growth_per_s", "oscillation_span_s",
               "completed_means")


def summary_version(data: dict) -> int:
    """The ``schema_version`` of a ``summary.json`` mapping (1 when it has none).

    Parameters
    ----------
    data : dict
        A ``summary.json`` mapping.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        ``schema_version`` is not a positive integer.
    """
    version = data.get("schema_version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ValueError(f"schema_version = {version!r} is not a positive integer")
    return version


def _pick(cls, data: dict):
    """An instance of the dataclass ``cls`` from the entries of ``data`` it names: a
    field the entries lack is its default, or ``None``; entries it does not name are
    left out."""
    return cls(**{f.name: data.get(f.name, None if f.default is MISSING else f.default)
                  for f in fields(cls)})


def _flat(obj) -> dict:
    """A dataclass's fields by name (one level: nested values as they are)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


def _required(data: dict, key: str):
    if key not in data:
        raise ValueError(f"summary.json has no {key!r}: it does not name its configuration")
    return data[key]


# ------------------------------------------------------------------- writing
def _configuration(c: Configuration) -> dict:
    p = c.params
    return {"parameters": p.to_dict(), "parameters_digest": p.digest(),
            "assumed_parameters": [r["name"] for r in p.rows() if r["assumed"]],
            "study_damping_ratio": c.study_damping_ratio}


def _case(case: ZeroDynamicsCase) -> dict:
    out = _flat(case)
    more = out.pop("measures")
    if more:
        out["measures"] = dict(more)
    return out


def _closed_form(c: ClosedForm | None) -> dict:
    if c is None:
        return {"closed_form_frequencies_rad_s": None, "closed_form_real_poles_per_s": None}
    return {"closed_form_frequencies_rad_s": list(c.frequencies_rad_s),
            "closed_form_real_poles_per_s": list(c.real_poles_per_s)}


def _at_rest(a: AtRest) -> dict:
    other = a.other_stiffness_model
    return {**_closed_form(a.closed_form),
            "per_link_estimates_rad_s": a.per_link_estimates_rad_s,
            "per_link_law_omega_squared": a.per_link_law_omega_squared,
            "per_link_law_at_rest": a.per_link_law_at_rest,
            "structure": _flat(a.structure),
            "other_stiffness_model": (None if other is None else
                                      {"stiffness_model": other.stiffness_model,
                                       **_closed_form(other)}),
            "aliasing": _flat(a.aliasing)}


def _tracking_result(t: TrackingResult, completed_means: str) -> dict:
    out = dict(t.run)
    out["completed_means"] = completed_means
    if t.late_oscillation is not None:
        out["contact_lost_s"] = t.contact_lost_s
        out["late_oscillation_rad_s"] = t.late_oscillation.frequency_rad_s
        out["late_oscillation_growth_per_s"] = t.late_oscillation.growth_per_s
    if t.oscillation is not None:
        out["oscillation_rad_s"] = t.oscillation.frequency_rad_s
        out["oscillation_growth_per_s"] = t.oscillation.growth_per_s
        out["oscillation_span_s"] = t.oscillation.span_s
    return out


def _crosscheck(c: CrossCheck) -> dict:
    return {"coordinates": list(c.coordinates),
            "relative_error_phi": list(c.relative_error),
            "relative_error_phi_first_75_percent": list(c.relative_error_first_75_percent),
            "max_phi_simulated_rad": list(c.max_simulated_rad),
            "z_reference": c.z_reference}


def to_summary(rep: StabilityReport) -> dict:
    """``summary.json``: every number the report states, strict JSON once non-finite
    values are written as ``null`` (:func:`zerodyn.files.write_json`).

    Parameters
    ----------
    rep : StabilityReport
        The report, complete or as far as it got.

    Returns
    -------
    dict
        ``schema_version`` (:data:`SCHEMA_VERSION`) first, then the parts studied so
        far; ``figures`` and ``comparison`` once complete (``comparison`` is empty for
        an arm other than the paper's 2-link arm, whose report compares nothing with
        the paper).
    """
    out = {"schema_version": SCHEMA_VERSION, "zerodyn_version": rep.versions.get("zerodyn"),
           "versions": rep.versions, **_configuration(rep.configuration),
           "errors": list(rep.errors), "complete": rep.complete and rep.incomplete is None,
           "incomplete": rep.incomplete}
    for key, case in rep.zero_dynamics.items():
        out[f"zero_dynamics_{key}"] = _case(case)
    if rep.completed_steps:
        out["completed_steps"] = list(rep.completed_steps)
    if rep.at_rest is not None:
        out.update(_at_rest(rep.at_rest))
    if rep.tracking is not None:
        out["flexible"] = _tracking_result(rep.tracking.flexible, COMPLETED_MEANS)
        out["rigid"] = _tracking_result(rep.tracking.rigid, COMPLETED_MEANS)
    if rep.crosscheck is not None:
        out["crosscheck"] = _crosscheck(rep.crosscheck)
    if rep.figures is not None:
        out["figures"] = dict(rep.figures)
        out["comparison"] = ([_flat(row) for row in rep.comparison()]
                             if rep.configuration.is_paper_arm else [])
    if rep.timings_s:
        out["timings_s"] = dict(rep.timings_s)
    if rep.wall_time_s is not None:
        out["wall_time_s"] = rep.wall_time_s
    return out


# ------------------------------------------------------------------- reading
def _read_configuration(data: dict) -> Configuration:
    values = dict(_required(data, "parameters"))
    digest = _required(data, "parameters_digest")
    links = tuple(Link(**d) for d in values.pop("further_links", ()))
    for name in ("extra_outputs", "extra_changes", "initial_joints", "extra_gains"):
        if name in values:
            values[name] = tuple(values[name])
    params = Params(further_links=links, **values)
    if params.digest() != digest:
        raise ValueError(f"parameters_digest = {digest!r} is not the digest of the "
                         f"parameters ({params.digest()!r})")
    ratio = data.get("study_damping_ratio")
    return Configuration(params, None if ratio is None else float(ratio))


def _read_case(data: dict) -> ZeroDynamicsCase:
    return _pick(ZeroDynamicsCase, {**data, "measures": dict(data.get("measures") or {})})


def _read_closed_form(data: dict, stiffness_model: str) -> ClosedForm | None:
    if data.get("closed_form_frequencies_rad_s") is None:
        return None
    return ClosedForm(stiffness_model, data["closed_form_frequencies_rad_s"],
                      data.get("closed_form_real_poles_per_s") or [])


def _read_at_rest(data: dict, stiffness_model: str) -> AtRest:
    o = data.get("other_stiffness_model")
    other = None if o is None else _read_closed_form(o, o.get("stiffness_model"))
    return AtRest(_read_closed_form(data, stiffness_model), other,
                  data.get("per_link_estimates_rad_s"),
                  _pick(Structure, data["structure"]),
                  _pick(Aliasing, data.get("aliasing") or {}),
                  data.get("per_link_law_omega_squared"), data.get("per_link_law_at_rest"))


def _read_tracking_result(data: dict) -> TrackingResult:
    run = {k: v for k, v in data.items() if k not in _RUN_EXTRAS}
    late = osc = None
    if "late_oscillation_rad_s" in data:
        late = Oscillation(data["late_oscillation_rad_s"],
                           data.get("late_oscillation_growth_per_s"))
    if "oscillation_rad_s" in data:
        osc = Oscillation(data["oscillation_rad_s"], data.get("oscillation_growth_per_s"),
                          data.get("oscillation_span_s"))
    return TrackingResult(run, data.get("contact_lost_s"), late, osc)


def _read_crosscheck(c: dict, figures: dict | None) -> CrossCheck:
    return CrossCheck(c.get("coordinates"), c.get("relative_error_phi"),
                      c.get("relative_error_phi_first_75_percent"),
                      c.get("max_phi_simulated_rad"), (figures or {}).get("crosscheck"),
                      c.get("z_reference"))


def from_summary(data: dict) -> StabilityReport:
    """Read a ``summary.json`` of any version back (the inverse of :func:`to_summary`).

    Parameters
    ----------
    data : dict
        A mapping written by :func:`to_summary`, now or by an earlier zerodyn (see the
        module docstring).

    Returns
    -------
    StabilityReport
        Entries the file lacks are ``None`` (a part the file lacks altogether is
        ``None`` as well: not studied); entries it has beyond the schema are left out.

    Raises
    ------
    ValueError
        ``schema_version`` is not a positive integer, ``parameters`` or
        ``parameters_digest`` is missing, or the parameters do not match their digest.

    Warns
    -----
    ZerodynWarning
        The file is of a newer version than :data:`SCHEMA_VERSION`.
    """
    version = summary_version(data)
    if version > SCHEMA_VERSION:
        warnings.warn(f"summary.json has schema_version {version}, newer than this "
                      f"zerodyn's {SCHEMA_VERSION}: reading the entries it knows",
                      ZerodynWarning, stacklevel=2)
    config = _read_configuration(data)
    cases = ZeroDynamicsCases(**{
        key: _read_case(data[f"zero_dynamics_{key}"])
        for key, _, _ in CASES if f"zero_dynamics_{key}" in data})
    at_rest = (_read_at_rest(data, config.params.stiffness_model)
               if "structure" in data else None)
    tracking = (Tracking(_read_tracking_result(data["flexible"]),
                         _read_tracking_result(data["rigid"]))
                if "flexible" in data and "rigid" in data else None)
    figures = data.get("figures")
    crosscheck = (_read_crosscheck(data["crosscheck"], figures) if "crosscheck" in data
                  else None)
    return StabilityReport(config, dict(data.get("versions") or {}), cases, at_rest,
                           tracking, crosscheck, tuple(data.get("errors") or ()),
                           tuple(data.get("completed_steps") or ()), figures,
                           dict(data.get("timings_s") or {}), data.get("wall_time_s"),
                           data.get("incomplete"))
