"""Parameters of a study: the arm, its environment, the controller gains, sampling.

All values are SI. :class:`Params` is frozen; derive variants with
:meth:`Params.replace`, which validates again. A TOML file lists the values in
sections (``[arm]``, ``[environment]``, ``[gains]``, ``[simulation]``, ``[damping]``,
``[task]``); every key is optional and defaults to the paper's value (Table 1 and
section 5 of the paper) or, for the values the paper omits, to a documented
assumption.

The arm is a list of links: ``[[arm.links]]`` tables with the keys ``l, m, EI, I,
Im, N`` (all six in every table), link 1 first. The flat keys ``l1 … N2`` of
``[arm]`` are the shorthand of the paper's 2-link arm; a file gives one form or the
other. An arm of n ≥ 3 links needs n − 2 extra task outputs (``[task]
extra_outputs``, joint angles ``theta<i>`` or absolute tip-body angles ``body<i>``).
The configurations shipped with zerodyn (:func:`shipped_configs`) are selected by
name (``paper``, ``three-link``) wherever a file is accepted; a file is named by a
path with a folder separator or a ``.toml`` name (``./paper``, ``arm.toml``), so a
local file or folder can never be mistaken for a shipped name
(:func:`is_config_name`).

Examples
--------
>>> from zerodyn.params import Params
>>> p = Params().replace(EI2=20.0)
>>> p.EI2
20.0
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from zerodyn.errors import InputError

__all__ = ["Params", "ParamsError", "ExtraOutputsError", "Link", "LINK_FIELDS", "load_params",
           "shipped_configs", "resolve_config", "is_config_name", "STIFFNESS_MODELS", "ELBOWS",
           "EXTRA_OUTPUT_KINDS"]

#: Kinds of extra task outputs of an arm of n ≥ 3 links: ``theta<i>`` is the joint
#: angle θi, ``body<i>`` the absolute angle Σ_{j≤i}(θj + φj) of the tip body of link i.
EXTRA_OUTPUT_KINDS = ("theta", "body")

#: Names of the link stiffness models of eq (4); see :func:`Params.link_stiffness`.
STIFFNESS_MODELS = ("decoupled", "cantilever")
#: Elbow configurations of the initial pose, named by the sign of θ2.
ELBOWS = ("negative", "positive")
#: Where structural damping is modelled.
DAMPING_PLACES = ("plant", "both")


#: The whole sampling periods of a run must cover the task to this fraction: a run
#: ends at its last sample not after t_end.
TASK_COVERAGE = 0.01


class ParamsError(InputError):
    """An invalid parameter value; the message names the field and the value."""


class ExtraOutputsError(ParamsError):
    """An invalid ``[task] extra_outputs`` (a wrong count, an unknown or repeated name,
    or names that are not independent); ``zerodyn outputs`` lists the choices that
    work."""


#: Keys of one link of an ``[[arm.links]]`` table, with their units and meaning.
LINK_FIELDS = {
    "l": ("m", "length"),
    "m": ("kg", "tip mass"),
    "EI": ("N m^2", "bending rigidity"),
    "I": ("kg m^2", "inertia of the tip body"),
    "Im": ("kg m^2", "rotor inertia of the motor driving the link"),
    "N": ("-", "reduction ratio of the joint driving the link"),
}


@dataclass(frozen=True)
class Link:
    """The data of one link (SI units): the keys of :data:`LINK_FIELDS`.

    Attributes
    ----------
    l : float, m
    m : float, kg
        Tip mass.
    EI : float, N m²
    I : float, kg m²
        Inertia of the tip body.
    Im : float, kg m²
        Rotor inertia of the motor that drives the link (it sits on the previous
        link's tip body, eq 5).
    N : float
        Reduction ratio of that joint.
    """

    l: float  # noqa: E741 - the paper's symbol
    m: float
    EI: float
    I: float  # noqa: E741 - the paper's symbol
    Im: float
    N: float

    def __post_init__(self):
        for key in LINK_FIELDS:
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamsError(f"link key {key} = {value!r} must be a number")
            if not (math.isfinite(value) and value > 0.0):
                raise ParamsError(f"link key {key} = {value!r} must be positive and finite")
            object.__setattr__(self, key, float(value))

    def to_dict(self) -> dict:
        """The keys of :data:`LINK_FIELDS` and their values.

        Returns
        -------
        dict of str to float
        """
        return {key: getattr(self, key) for key in LINK_FIELDS}


def _dependent_output(names, n: int) -> str | None:
    """The first extra output that is, on the undeflected arm, a combination of the
    ones before it, written as that combination (``"body1 = theta1"``), or None.

    ``theta<i>`` is the joint angle θi and ``body<i>`` the absolute angle Σ_{j≤i}(θj +
    φj) of tip body i: Σ_{j≤i} θj where δ = φ = 0. The undeflected poses along the
    task (:func:`zerodyn.control.outputs.task_poses`) solve for θ with the extra
    outputs at their desired values, which dependent names cannot fix (the Newton
    matrix is singular there, although the decoupling matrix of the deflected arm may
    be regular). Each name is a row of 0s and 1s over θ1 … θn; exact elimination over
    the rationals decides the rank.
    """
    from fractions import Fraction

    def row(name):
        kind = name.rstrip("0123456789")
        i = int(name[len(kind):])
        return [Fraction(int(j == i) if kind == "theta" else int(j <= i))
                for j in range(1, n + 1)]

    basis = []                 # (reduced row, its pivot, its combination of the names)
    for k, name in enumerate(names):
        r = row(name)
        combo = [Fraction(int(j == k)) for j in range(len(names))]
        for b, pivot, bc in basis:
            f = r[pivot]
            if f:
                r = [x - f * y for x, y in zip(r, b)]
                combo = [x - f * y for x, y in zip(combo, bc)]
        pivot = next((j for j, x in enumerate(r) if x), None)
        if pivot is None:      # sum_j combo_j names_j = 0 with combo_k = 1
            terms = sorted(((-c, names[j]) for j, c in enumerate(combo[:k]) if c),
                           key=lambda term: term[0] < 0)
            text = " ".join(("+ " if c > 0 else "- ") + ("" if abs(c) == 1 else f"{abs(c)} ")
                            + m for c, m in terms)
            return f"{name} = {text[2:] if text.startswith('+ ') else text}"
        lead = r[pivot]
        basis.append(([x / lead for x in r], pivot, [x / lead for x in combo]))
    return None


def _f(default, section, doc, *, positive=True, assumed=False, unit="", minimum=None):
    return field(
        default=default,
        metadata=dict(section=section, doc=doc, positive=positive, assumed=assumed,
                      unit=unit, minimum=minimum),
    )


@dataclass(frozen=True)
class Params:
    """All parameters of a study (SI units).

    Attributes are grouped in sections (the TOML sections). The paper's Table 1
    gives the link data; ``Im1``, ``Im2``, ``N1``, ``N2`` (eq 5) are not in the
    paper and are marked *assumed*. Every attribute is also a keyword of the
    constructor; the list below is written from the fields themselves.

    References
    ----------
    Paper Table 1 (link data), section 5 (environment, gains, sampling), eq (4)
    (stiffness), eq (5) (motor terms), eq (24) (servo gains).
    """

    # [arm]
    l1: float = _f(0.724, "arm", "length of link 1", unit="m")
    l2: float = _f(0.725, "arm", "length of link 2", unit="m")
    m1: float = _f(4.10, "arm", "tip mass of link 1", unit="kg")
    m2: float = _f(1.30, "arm", "tip mass of link 2 (payload)", unit="kg")
    EI1: float = _f(288.8, "arm", "bending rigidity of link 1", unit="N m^2")
    EI2: float = _f(41.4, "arm", "bending rigidity of link 2", unit="N m^2")
    I1: float = _f(1.73e-2, "arm", "inertia of the tip body of link 1", unit="kg m^2")
    I2: float = _f(2.22e-3, "arm", "inertia of the tip body of link 2", unit="kg m^2")
    Im1: float = _f(1.0e-4, "arm", "rotor inertia of motor 1", assumed=True, unit="kg m^2")
    Im2: float = _f(1.0e-4, "arm", "rotor inertia of motor 2", assumed=True, unit="kg m^2")
    N1: float = _f(75.0, "arm", "reduction ratio of joint 1", assumed=True, unit="-")
    N2: float = _f(75.0, "arm", "reduction ratio of joint 2", assumed=True, unit="-")
    stiffness_model: str = _f("decoupled", "arm", "link stiffness model of eq (4)",
                              positive=False, assumed=True)
    further_links: tuple = _f((), "arm", "links 3 … n beyond the paper's two (Link records)",
                              positive=False)
    # [environment]
    env_stiffness: float = _f(15000.0, "environment", "environment spring", unit="N/m")
    env_damping: float = _f(2000.0, "environment", "environment damper", unit="N s/m",
                            positive=False, minimum=0.0)
    surface_y: float = _f(-0.3, "environment", "constraint plane y = surface_y", unit="m",
                          positive=False)
    # [gains]
    K_Pt: float = _f(50.0, "gains", "position servo gain on the third derivative")
    K_Pa: float = _f(5.0e3, "gains", "position servo gain on the second derivative")
    K_Pv: float = _f(4.0e4, "gains", "position servo gain on the velocity")
    K_Pp: float = _f(3.0e6, "gains", "position servo gain on the position")
    K_Fv: float = _f(20.0, "gains", "force servo gain on the force rate")
    K_Fp: float = _f(8.0e3, "gains", "force servo gain on the force")
    # [simulation]
    sampling_period: float = _f(2.0e-3, "simulation", "controller sampling period", unit="s")
    t_end: float = _f(4.0, "simulation", "duration of the task", unit="s")
    elbow: str = _f("negative", "simulation", "elbow of the initial pose (sign of θ2)",
                    positive=False, assumed=True)
    # [damping]
    damping_ratio: float = _f(0.0, "damping", "modal damping ratio of the elastic modes",
                              positive=False, minimum=0.0, assumed=True)
    damping_in: str = _f("plant", "damping", "where damping is modelled: plant or both",
                         positive=False, assumed=True)
    # [task]
    extra_outputs: tuple = _f((), "task", "the n − 2 extra outputs of an n-link arm "
                              "(theta<i>, body<i>)", positive=False)
    extra_changes: tuple = _f((), "task", "change of each extra output over the task along "
                              "the profile of eq (31) (0: held)", positive=False, unit="rad")
    initial_joints: tuple = _f((), "task", "joint angles θ3 … θn of the initial pose",
                               positive=False, unit="rad")
    extra_gains: tuple = _f((), "task", "servo gains (K_Ev, K_Ep) of the extra outputs of "
                            "relative degree 2 (default 120, 3600: a double pole at "
                            "−60 rad/s); those of degree 4 use K_Pt … K_Pp",
                            positive=False)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _TUPLE_FIELDS:
                continue
            if f.type == "str" or isinstance(f.default, str):
                choices = {"stiffness_model": STIFFNESS_MODELS, "elbow": ELBOWS,
                           "damping_in": DAMPING_PLACES}[f.name]
                if not isinstance(value, str) or value not in choices:
                    raise ParamsError(
                        f"{f.name} = {value!r} is not one of {', '.join(choices)}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamsError(f"{f.name} = {value!r} must be a number, "
                                  f"not {type(value).__name__}")
            given, value = value, float(value)
            object.__setattr__(self, f.name, value)
            if not math.isfinite(value):
                raise ParamsError(f"{f.name} = {given!r} must be finite")
            if f.metadata["positive"] and value <= 0.0:
                raise ParamsError(f"{f.name} = {given!r} must be positive")
            minimum = f.metadata["minimum"]
            if minimum is not None and value < minimum:
                raise ParamsError(f"{f.name} = {given!r} must be >= {minimum}")
        if self.damping_ratio >= 1.0:
            raise ParamsError(f"damping_ratio = {self.damping_ratio!r} must be below 1 "
                              "(modal damping ratio of lightly damped links)")
        if self.sampling_period >= self.t_end:
            raise ParamsError(f"sampling_period = {self.sampling_period!r} must be "
                              f"shorter than t_end = {self.t_end!r}")
        ratio = self.t_end / self.sampling_period
        whole = math.floor(ratio * (1 + 1e-12)) if ratio < 1e15 else ratio  # sizes: later
        covered = whole * self.sampling_period
        if self.t_end - covered > TASK_COVERAGE * self.t_end:
            raise ParamsError(
                f"t_end = {self.t_end!r} holds {whole} whole sampling period"
                f"{'s' if whole != 1 else ''} of {self.sampling_period!r} s: a run ends "
                f"at the last sample, {covered:.6g} s, {100 * (1 - covered / self.t_end):.3g} "
                f"% short of the task (more than {100 * TASK_COVERAGE:g} %); choose t_end "
                f"near a multiple of the period")
        self._check_task()

    def _check_task(self):
        value = self.further_links
        if not isinstance(value, tuple) or not all(isinstance(v, Link) for v in value):
            raise ParamsError(f"further_links = {value!r} must be a tuple of Link")
        n = self.n_links
        extra = self.extra_outputs
        if isinstance(extra, list):
            extra = tuple(extra)
            object.__setattr__(self, "extra_outputs", extra)
        if not isinstance(extra, tuple) or not all(isinstance(v, str) for v in extra):
            raise ExtraOutputsError(f"extra_outputs = {extra!r} must be a list of names")
        choices = ", ".join(f"{k}{i}" for k in EXTRA_OUTPUT_KINDS for i in range(1, n + 1))
        if len(extra) != n - 2:
            if n == 2:
                raise ExtraOutputsError(f"extra_outputs = {list(extra)!r}: a 2-link arm has "
                                        "no extra outputs (the tip position and the normal "
                                        "force are its two)")
            raise ExtraOutputsError(f"[task] extra_outputs: an arm of {n} links needs "
                                    f"{n - 2} extra output{'s' if n > 3 else ''} beside the "
                                    "tip position and the normal force, got "
                                    f"{len(extra)} (choose from {choices})")
        for name in extra:
            if name not in choices.split(", "):
                raise ExtraOutputsError(f"extra_outputs: {name!r} is not one of {choices}")
        if len(set(extra)) != len(extra):
            raise ExtraOutputsError(f"extra_outputs = {list(extra)!r} names an output twice")
        dependent = _dependent_output(extra, n)
        if dependent:
            raise ExtraOutputsError(
                f"extra_outputs = {list(extra)!r} do not fix a pose: on the undeflected "
                f"arm (delta = phi = 0), from which the task starts and along which it is "
                f"checked, {dependent}")
        for name in ("extra_changes", "initial_joints", "extra_gains"):
            value = getattr(self, name)
            if isinstance(value, list):
                value = tuple(value)
            if not isinstance(value, tuple) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) for v in value):
                raise ParamsError(f"{name} = {value!r} must be a list of finite numbers")
            value = tuple(float(v) for v in value)
            object.__setattr__(self, name, value)
            if name == "extra_gains":
                if value and (len(value) != 2 or min(value) <= 0 or n == 2):
                    raise ParamsError(f"extra_gains = {list(value)!r} must be two positive "
                                      "gains (K_Ev, K_Ep) of an arm with extra outputs")
                continue
            if value and len(value) != n - 2:
                raise ParamsError(f"{name} = {list(value)!r} must give {n - 2} "
                                  f"value{'s' if n != 3 else ''} "
                                  f"(one per {'extra output' if name == 'extra_changes' else 'joint 3 … n'})")

    # ------------------------------------------------------------------ derived
    @property
    def extra_servo_gains(self) -> tuple[float, float]:
        """(K_Ev, K_Ep) of the extra outputs of relative degree 2."""
        return self.extra_gains or DEFAULT_EXTRA_GAINS

    @property
    def n_links(self) -> int:
        """Number of links n (the paper's arm: 2)."""
        return 2 + len(self.further_links)

    @property
    def links(self) -> tuple[Link, ...]:
        """All n links, link 1 first (links 1 and 2 from the flat keys l1 … N2)."""
        first = tuple(Link(l=getattr(self, f"l{i}"), m=getattr(self, f"m{i}"),
                           EI=getattr(self, f"EI{i}"), I=getattr(self, f"I{i}"),
                           Im=getattr(self, f"Im{i}"), N=getattr(self, f"N{i}"))
                      for i in (1, 2))
        return first + self.further_links

    def link_stiffness(self, link: int) -> tuple[float, float, float]:
        """Spring constants (K_b, K_e, K_d) of eq (4) for link 1 … n.

        ``decoupled``: K_b = 3EI/l³, K_e = 0, K_d = EI/l (each tip compliance of a
        clamped-free beam taken on its own). ``cantilever``: the inverse of the
        full 2×2 tip compliance of the beam, K_b = 12EI/l³, K_e = −6EI/l²,
        K_d = 4EI/l. The sign of K_e follows eqs (1)–(3): δ is the deflection along
        a_i and φ the rotation of the tip, both positive counter-clockwise, for
        which a tip force f along a_i gives δ = fl³/3EI and φ = +fl²/2EI, so the
        off-diagonal stiffness is negative.

        Parameters
        ----------
        link : int
            The link, 1 … ``n_links``.

        Returns
        -------
        (K_b, K_e, K_d) : tuple of float, N/m, N, N m
        """
        if isinstance(link, bool) or link not in range(1, self.n_links + 1):
            raise ParamsError(f"link = {link!r} must be one of 1 … {self.n_links}")
        data = self.links[link - 1]
        EI, length = data.EI, data.l
        if self.stiffness_model == "decoupled":
            return 3 * EI / length**3, 0.0, EI / length
        return 12 * EI / length**3, -6 * EI / length**2, 4 * EI / length

    def model_vector(self) -> tuple[float, ...]:
        """Numeric values of the symbolic model's parameters, in the order of
        :func:`zerodyn.symbolic.model.parameter_names` (``l``, ``m``, ``I``, ``Im``,
        ``N`` of every link, then ``Kb, Ke, Kd`` link by link).

        Returns
        -------
        tuple of float
            SI units.
        """
        links = self.links
        values = [getattr(link, key) for key in ("l", "m", "I", "Im", "N") for link in links]
        for i in range(1, self.n_links + 1):
            values += self.link_stiffness(i)
        return tuple(values)

    def replace(self, **changes) -> "Params":
        """A copy with ``changes`` applied and validated; unknown names are refused.

        Parameters
        ----------
        **changes
            New values by name: a field of :class:`Params` (SI units), or a per-link
            value ``links.<i>.<key>`` (``i`` from 1, ``key`` one of
            :data:`LINK_FIELDS`), e.g. ``params.replace(**{"links.3.EI": 10.0})``;
            for links 1 and 2 that is the flat key (``EI2``).

        Returns
        -------
        Params
            The copy, validated as the constructor validates.

        Raises
        ------
        ParamsError
            An unknown name, or a value the constructor refuses (named).
        """
        known = {f.name for f in dataclasses.fields(self)}
        further = list(self.further_links)
        flat = {}
        for name, value in changes.items():
            if name.startswith("links."):
                parts = name.split(".")
                if (len(parts) != 3 or not parts[1].isdigit()
                        or not 1 <= int(parts[1]) <= self.n_links
                        or parts[2] not in LINK_FIELDS):
                    raise ParamsError(f"unknown parameter {name!r} (per-link values are "
                                      f"links.<1 … {self.n_links}>.<"
                                      f"{'|'.join(LINK_FIELDS)}>)")
                i, key = int(parts[1]), parts[2]
                if i <= 2:
                    flat[f"{key}{i}"] = value
                else:
                    try:
                        further[i - 3] = dataclasses.replace(further[i - 3], **{key: value})
                    except ParamsError as exc:
                        raise ParamsError(f"{name}: {exc}") from None
            elif name not in known:
                raise ParamsError(f"unknown parameter {name!r}")
            else:
                flat[name] = value
        if further != list(self.further_links):
            flat["further_links"] = tuple(further)
        return dataclasses.replace(self, **flat)

    def to_dict(self) -> dict:
        """All values by name (SI units); links beyond the second under
        ``further_links`` (absent for a 2-link arm).

        Returns
        -------
        dict
            Tuples as lists, links as dicts of :meth:`Link.to_dict`.
        """
        out = dataclasses.asdict(self)
        for name in _TUPLE_FIELDS:
            if not getattr(self, name):
                del out[name]
            else:
                out[name] = list(out[name])
        return out

    def to_toml_dict(self) -> dict:
        """All values grouped by TOML section.

        Returns
        -------
        dict of str to dict
            What :meth:`from_toml_dict` reads back.
        """
        out: dict = {}
        for f in dataclasses.fields(self):
            if f.name in _TUPLE_FIELDS:
                if f.name != "further_links" and getattr(self, f.name):
                    out.setdefault(f.metadata["section"], {})[f.name] = list(
                        getattr(self, f.name))
                continue
            out.setdefault(f.metadata["section"], {})[f.name] = getattr(self, f.name)
        if self.further_links:
            out["arm"] = {k: v for k, v in out["arm"].items()
                          if not any(k == f"{key}{i}" for key in LINK_FIELDS for i in (1, 2))}
            out["arm"]["links"] = [link.to_dict() for link in self.links]
        return out

    def digest(self) -> str:
        """A short hash of every value, to tie a result to its parameters.

        Returns
        -------
        str
            The first 16 hex digits of the SHA-256 of :meth:`to_dict` as sorted JSON.
        """
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def describe(cls) -> list[dict]:
        """One row per parameter: name, section, default, unit, doc, assumed."""
        return [dict(name=f.name, section=f.metadata["section"], default=f.default,
                     unit=f.metadata["unit"], doc=f.metadata["doc"],
                     assumed=f.metadata["assumed"]) for f in dataclasses.fields(cls)
                if f.name not in _TUPLE_FIELDS]

    def rows(self) -> list[dict]:
        """Every value of these parameters, one row each, for tables: every link's
        keys (``l1`` … ``N2`` for links 1 and 2, ``links.<i>.<key>`` beyond), the other
        fields in :meth:`describe`'s order, and the ``[task]`` lists of an n-link arm.

        ``assumed`` marks a value that is zerodyn's documented assumption (not in the
        paper) and in force: the field is one of the assumed ones and its value is
        the default; a value a configuration changed is the configuration's, not
        marked. The link keys of an arm of n ≥ 3 links are never marked: such an arm
        is described link by link (``[[arm.links]]`` tables, :meth:`with_links`),
        and every link gives all of :data:`LINK_FIELDS`, so its rotor inertias and
        reduction ratios are the description's, not zerodyn's paper-arm assumptions.

        Returns
        -------
        list of dict
            ``name``, ``value``, ``unit``, ``doc``, ``assumed``.
        """
        rows = []
        meta = {r["name"]: r for r in self.describe()}
        link_names = {f"{key}{i}" for key in LINK_FIELDS for i in (1, 2)}
        for r in self.describe():
            name = r["name"]
            if name == "l1":                  # every link's keys, where the arm's start
                for i, link in enumerate(self.links, start=1):
                    for key, (unit, doc) in LINK_FIELDS.items():
                        flat = f"{key}{i}"
                        m = meta.get(flat)
                        value = getattr(link, key)
                        rows.append(dict(
                            name=flat if m else f"links.{i}.{key}", value=value,
                            unit=unit, doc=m["doc"] if m else (
                                doc[:-len("the link")] + f"link {i}"
                                if doc.endswith("the link") else f"{doc} of link {i}"),
                            assumed=bool(m and m["assumed"] and value == m["default"]
                                         and self.n_links == 2)))
                continue
            if name in link_names:
                continue
            value = getattr(self, name)
            rows.append(dict(name=name, value=value, unit=r["unit"], doc=r["doc"],
                             assumed=bool(r["assumed"] and value == r["default"])))
        if self.n_links > 2:
            fields_ = {f.name: f for f in dataclasses.fields(self)}
            for name in _TUPLE_FIELDS[1:]:
                value = list(getattr(self, name))
                if name == "extra_gains" and not value:
                    value = f"default {list(DEFAULT_EXTRA_GAINS)}"
                elif not value:
                    value = "default"
                md = fields_[name].metadata
                rows.append(dict(name=name, value=value, unit=md["unit"], doc=md["doc"],
                                 assumed=False))
        return rows

    @classmethod
    def with_links(cls, links, **values) -> "Params":
        """Parameters of the arm ``links`` and the other values by name.

        Parameters
        ----------
        links : sequence of Link
            The links, link 1 first, at least two; links 1 and 2 give the flat keys
            (``l1`` … ``N2``), the others ``further_links``.
        **values
            Any other field of :class:`Params` by name (not a key of links 1, 2).

        Returns
        -------
        Params

        Raises
        ------
        ParamsError
            Fewer than two links, a link-1/2 key given twice, or an invalid value.
        """
        links = tuple(links)
        if not links:
            raise ParamsError("the arm has no links: hybrid position/force control needs "
                              "at least two")
        if len(links) == 1:
            raise ParamsError("the arm has 1 link: hybrid position/force control needs at "
                              "least two (one for the tip position, one for the normal "
                              "force)")
        for i, link in enumerate(links[:2], start=1):
            for key in LINK_FIELDS:
                if f"{key}{i}" in values:
                    raise ParamsError(f"{key}{i} is given twice: by the links and by name")
                values[f"{key}{i}"] = getattr(link, key)
        return cls(further_links=links[2:], **values)

    @classmethod
    def from_toml_dict(cls, data: dict, *, source: str = "config") -> "Params":
        """Build from a TOML mapping of sections; unknown sections or keys are
        refused, naming them.

        Parameters
        ----------
        data : dict of str to dict
            The TOML document as :func:`tomllib.load` reads it: one table per section
            (``[arm]``, ``[environment]``, …), the links of an n-link arm as
            ``[[arm.links]]``.
        source : str
            What the error messages name as the origin (a file name).

        Returns
        -------
        Params

        Raises
        ------
        ParamsError
            An unknown section or key, both ``[[arm.links]]`` and the 2-link keys,
            or an invalid value; the message starts with ``source``.
        """
        sections: dict[str, set[str]] = {}
        for f in dataclasses.fields(cls):
            if f.name != "further_links":
                sections.setdefault(f.metadata["section"], set()).add(f.name)
        sections["arm"].add("links")
        values = {}
        for section, entries in data.items():
            if section not in sections:
                raise ParamsError(f"{source}: unknown section [{section}] "
                                  f"(known: {', '.join(sections)})")
            if not isinstance(entries, dict):
                raise ParamsError(f"{source}: [{section}] must be a table")
            for key, value in entries.items():
                if key not in sections[section]:
                    raise ParamsError(f"{source}: unknown key {key!r} in [{section}] "
                                      f"(known: {', '.join(sorted(sections[section]))})")
                values[key] = value
        try:
            if "links" not in values:
                return cls(**values)
            flat = sorted(k for k in values
                          if any(k == f"{key}{i}" for key in LINK_FIELDS for i in (1, 2)))
            if flat:
                raise ParamsError(f"[[arm.links]] and the 2-link keys {', '.join(flat)} are "
                                  "both given: describe the links one way")
            return cls.with_links(_links_from_toml(values.pop("links")), **values)
        except ParamsError as exc:
            raise type(exc)(f"{source}: {exc}") from None


def _attributes_section(cls) -> str:
    """The numpydoc Attributes section of ``cls`` from its fields' metadata."""
    lines = ["Attributes", "----------"]
    for f in dataclasses.fields(cls):
        meta = f.metadata
        unit = f", {meta['unit']}" if meta["unit"] not in ("", "-") else ""
        default = f"default {f.default!r}" if f.default != () else "default empty"
        assumed = "; assumed, not in the paper" if meta["assumed"] else ""
        lines += [f"{f.name} : {f.type}",
                  f"    [{meta['section']}] {meta['doc']}{unit} ({default}{assumed})."]
    return "\n".join("    " + line for line in lines)


Params.__doc__ = Params.__doc__.replace(
    "\n    References\n", "\n" + _attributes_section(Params) + "\n\n    References\n", 1)


_TUPLE_FIELDS = ("further_links", "extra_outputs", "extra_changes", "initial_joints",
                 "extra_gains")
#: Servo gains (K_Ev, K_Ep) of the extra outputs of relative degree 2 by default.
DEFAULT_EXTRA_GAINS = (120.0, 3600.0)


def _links_from_toml(tables) -> tuple[Link, ...]:
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ParamsError("[arm] links must be a list of [[arm.links]] tables")
    links = []
    keys = ", ".join(LINK_FIELDS)
    for i, table in enumerate(tables, start=1):
        unknown = sorted(set(table) - set(LINK_FIELDS))
        if unknown:
            raise ParamsError(f"[[arm.links]] link {i}: unknown key {unknown[0]!r} "
                              f"(known: {keys})")
        missing = [k for k in LINK_FIELDS if k not in table]
        if missing:
            raise ParamsError(f"[[arm.links]] link {i}: missing key {missing[0]!r} "
                              f"(every link gives {keys})")
        try:
            links.append(Link(**table))
        except ParamsError as exc:
            raise ParamsError(f"[[arm.links]] link {i}: {exc}") from None
    return tuple(links)


def shipped_configs() -> dict[str, Path]:
    """The configurations shipped with zerodyn (``zerodyn/configs``).

    Returns
    -------
    dict of str to Path
        Name -> TOML file, by name.
    """
    folder = Path(__file__).parent / "configs"
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def _shown(path, limit: int = 80) -> str:
    text = str(path)
    if len(text) > limit:
        text = f"{text[:limit // 2]}...{text[-limit // 2:]} ({len(text)} characters)"
    return repr(text)


def is_config_name(config: str | Path) -> bool:
    """Whether ``config`` is read as the name of a shipped configuration.

    A name is a plain string with no folder separator that does not end in
    ``.toml``; anything else (a :class:`~pathlib.Path`, ``./three-link``,
    ``configs/arm.toml``, ``arm.toml``) is a file. So a local file or folder that
    happens to be called ``paper`` or ``three-link`` can never stand in for the
    shipped configuration of that name: write ``./paper`` to mean the file.

    Parameters
    ----------
    config : str or Path
        What ``--config`` was given.

    Returns
    -------
    bool
    """
    if isinstance(config, Path):
        return False
    text = str(config)
    seps = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return not any(sep in text for sep in seps) and not text.lower().endswith(".toml")


def resolve_config(config: str | Path) -> Path:
    """The file of a configuration given by name (see :func:`shipped_configs`) or path
    (:func:`is_config_name` tells them apart).

    Parameters
    ----------
    config : str or Path
        A TOML file (a path with a folder separator or a ``.toml`` name), or the name
        of a shipped configuration (``"three-link"``).

    Returns
    -------
    Path
        The file (not checked for a path: reading it reports a missing one).

    Raises
    ------
    ParamsError
        If ``config`` is a name that is not shipped.
    """
    if not is_config_name(config):
        return Path(config)
    shipped = shipped_configs()
    if str(config) in shipped:
        return shipped[str(config)]
    raise ParamsError(f"config {_shown(config)} is not a shipped configuration (shipped: "
                      f"{', '.join(shipped)}); a file is named by a path with a folder "
                      f"or a .toml name, e.g. ./{config}")


def load_params(path: str | Path | None = None) -> Params:
    """Parameters from a TOML file or a shipped configuration's name, or the defaults
    when ``path`` is None.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file, or the name of a shipped configuration (``"paper"``,
        ``"three-link"``; see :func:`shipped_configs`).

    Returns
    -------
    Params

    Raises
    ------
    ParamsError
        If the file cannot be read or parsed, or holds an unknown key or a bad value.
    """
    if path is None:
        return Params()
    path = resolve_config(path)
    import tomllib

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamsError(f"cannot read config {_shown(path)}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ParamsError(f"config {_shown(path)} is not UTF-8 text (byte "
                          f"0x{exc.object[exc.start]:02x} at offset {exc.start}); TOML "
                          "files are UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamsError(f"config {str(path)!r} is not valid TOML: {exc}") from None
    return Params.from_toml_dict(data, source=str(path))
