"""The grid of a parameter study: swept parameters, their values, the cases.

A study takes base :class:`~zerodyn.params.Params` and one :class:`VaryAxis` per
swept numeric parameter; the cases are the Cartesian product of the axes, the first
axis varying slowest. :func:`expand_grid` builds every case's ``Params`` before
anything runs or any file is written: an unknown or non-numeric name, a malformed
axis or a value that makes a ``Params`` invalid raises :class:`SweepError` or
:class:`~zerodyn.params.ParamsError` (both ``ValueError``), naming the parameter and
the value.

Examples
--------
>>> from zerodyn.studies.grid import parse_vary
>>> parse_vary("Im2=log:1e-5:1e-3:3").values
(1e-05, 0.0001, 0.001)
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import InputError
from zerodyn.params import LINK_FIELDS, Params, ParamsError

__all__ = ["VaryAxis", "Case", "SweepError", "NUMERIC_PARAMETERS", "SCALES", "parse_vary",
           "expand_grid", "grid_axes"]

#: Parameters a sweep can vary (every numeric field of :class:`Params`).
NUMERIC_PARAMETERS = tuple(f.name for f in dataclasses.fields(Params)
                           if not isinstance(f.default, (str, tuple)))
#: Spacing of an axis: how its values were made and how plots draw it.
SCALES = ("linear", "log")

_VARY_FORM = "NAME=START:STOP:COUNT (or NAME=log:START:STOP:COUNT)"


class SweepError(InputError):
    """An invalid sweep specification (malformed axis, bad option); nothing ran."""


def _check_name(name: str, where: str) -> None:
    if name in NUMERIC_PARAMETERS:
        return
    parts = name.split(".")
    if (len(parts) == 3 and parts[0] == "links" and parts[1].isdigit()
            and parts[2] in LINK_FIELDS):
        return              # a per-link value; Params.replace checks the link exists
    fields = {f.name: f for f in dataclasses.fields(Params)}
    if name in fields:
        raise SweepError(f"{where}: {name} is not numeric (it takes a name: "
                         f"{fields[name].default!r} by default); only numeric parameters "
                         "can be swept — set it in the config file instead")
    raise SweepError(f"{where}: unknown parameter {name!r} (numeric parameters: "
                     f"{', '.join(NUMERIC_PARAMETERS)})")


@dataclass(frozen=True)
class VaryAxis:
    """One swept parameter and its values.

    Attributes
    ----------
    name : str
        A numeric field of :class:`Params` (see :data:`NUMERIC_PARAMETERS`).
    values : tuple of float
        The grid, in the order the cases run; distinct, finite.
    scale : {'linear', 'log'}
        How the values are spaced; plots use a log axis for ``'log'``.
    """

    name: str
    values: tuple
    scale: str = "linear"

    def __post_init__(self):
        _check_name(self.name, f"axis {self.name!r}")
        if self.scale not in SCALES:
            raise SweepError(f"axis {self.name}: scale = {self.scale!r} is not one of "
                             f"{', '.join(SCALES)}")
        try:
            values = tuple(_as_number(v) for v in np.ravel(np.asarray(self.values,
                                                                      dtype=object)))
        except (TypeError, ValueError) as exc:
            raise SweepError(f"axis {self.name}: {exc}") from None
        if not values:
            raise SweepError(f"axis {self.name}: no values")
        bad = [v for v in values if not math.isfinite(v)]
        if bad:
            raise SweepError(f"axis {self.name}: value {bad[0]!r} is not finite")
        if len(set(values)) != len(values):
            dup = next(v for v in values if values.count(v) > 1)
            raise SweepError(f"axis {self.name}: value {dup!r} appears more than once")
        if self.scale == "log" and min(values) <= 0:
            raise SweepError(f"axis {self.name}: a log axis needs positive values, "
                             f"got {min(values)!r}")
        object.__setattr__(self, "values", values)

    def __len__(self) -> int:
        return len(self.values)

    def to_dict(self) -> dict:
        """The axis as the sweep's manifest stores it.

        Returns
        -------
        dict
            ``{"name": str, "values": list of float, "scale": str}``.
        """
        return {"name": self.name, "values": list(self.values), "scale": self.scale}


def _as_number(v) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer,
                                                             np.floating)):
        raise ValueError(f"value {v!r} is not a number")
    return float(v)


def parse_vary(text: str) -> VaryAxis:
    """Parse one ``--vary`` argument.

    Forms: ``NAME=START:STOP:COUNT`` (``COUNT`` values evenly spaced from ``START`` to
    ``STOP``, both included) and ``NAME=log:START:STOP:COUNT`` (evenly spaced in
    log10; ``START`` and ``STOP`` > 0). ``COUNT`` >= 1; ``COUNT = 1`` needs
    ``START == STOP``. ``START > STOP`` runs the grid downwards.

    Parameters
    ----------
    text : str
        E.g. ``"EI2=20:60:5"``, ``"Im2=log:1e-5:1e-3:5"``.

    Returns
    -------
    VaryAxis

    Raises
    ------
    SweepError
        On a malformed text, an unknown or non-numeric parameter, a bad number or
        count; the message quotes the text.
    """
    where = f"--vary {text!r}"
    name, eq, spec = str(text).partition("=")
    name = name.strip()
    parts = [p.strip() for p in spec.split(":")]
    scale = "linear"
    if parts and parts[0].lower() == "log":
        scale, parts = "log", parts[1:]
    if not eq or not name or len(parts) != 3 or not all(parts):
        raise SweepError(f"{where} must be {_VARY_FORM}")
    _check_name(name, where)
    start_text, stop_text, count_text = parts
    numbers = []
    for label, item in (("START", start_text), ("STOP", stop_text)):
        try:
            value = float(item)
        except ValueError:
            raise SweepError(f"{where}: {label} {item!r} is not a number") from None
        if not math.isfinite(value):
            raise SweepError(f"{where}: {label} {item!r} must be finite")
        numbers.append(value)
    start, stop = numbers
    try:
        count = int(count_text)
    except ValueError:
        raise SweepError(f"{where}: COUNT {count_text!r} must be an integer >= 1") from None
    if count < 1:
        raise SweepError(f"{where}: COUNT {count_text!r} must be an integer >= 1")
    if count == 1 and start != stop:
        raise SweepError(f"{where}: COUNT 1 needs START == STOP (a single value)")
    if count > 1 and start == stop:
        raise SweepError(f"{where}: START == STOP gives {count} equal values; use COUNT 1")
    if scale == "log":
        if start <= 0 or stop <= 0:
            raise SweepError(f"{where}: a log range needs START > 0 and STOP > 0")
        values = np.geomspace(start, stop, count)
    else:
        values = np.linspace(start, stop, count)
    return VaryAxis(name, tuple(float(v) for v in values), scale)


def _infer_scale(values) -> str:
    v = np.asarray(values, dtype=float)
    if len(v) >= 3 and np.all(v > 0):
        ratios, steps = v[1:] / v[:-1], np.diff(v)
        if (np.allclose(ratios, ratios[0], rtol=1e-9)
                and not np.allclose(steps, steps[0], rtol=1e-9)):
            return "log"
    return "linear"


def grid_axes(grid) -> tuple[VaryAxis, ...]:
    """The axes of ``grid``, checked.

    Parameters
    ----------
    grid : mapping of str to sequence of float, VaryAxis, or sequence of VaryAxis
        A mapping's axis is ``'log'`` when its (three or more, positive) values are
        evenly spaced in ratio and not in difference.

    Returns
    -------
    tuple of VaryAxis

    Raises
    ------
    SweepError
        Empty grid, unknown or non-numeric name, a name given twice, a bad value.
    """
    if isinstance(grid, Mapping):
        axes = []
        for name, values in grid.items():
            _check_name(str(name), f"grid[{name!r}]")
            if np.isscalar(values):
                values = [values]
            try:
                scale = _infer_scale(values)
            except (TypeError, ValueError):
                scale = "linear"
            axes.append(VaryAxis(str(name), tuple(np.ravel(np.asarray(values,
                                                                       dtype=object))),
                                 scale))
    elif isinstance(grid, VaryAxis):
        axes = [grid]
    else:
        axes = list(grid)
        for a in axes:
            if not isinstance(a, VaryAxis):
                raise SweepError(f"grid entries must be VaryAxis (see parse_vary), got "
                                 f"{type(a).__name__}")
    if not axes:
        raise SweepError("the grid is empty: give at least one parameter to vary")
    names = [a.name for a in axes]
    for n in names:
        if names.count(n) > 1:
            raise SweepError(f"parameter {n} is varied more than once")
    return tuple(axes)


@dataclass(frozen=True)
class Case:
    """One point of the grid.

    Attributes
    ----------
    index : int
        Position in the grid (first axis slowest), from 0.
    values : dict
        The swept values by parameter name.
    params : Params
        The base parameters with ``values`` applied.
    """

    index: int
    values: dict
    params: Params

    @property
    def digest(self) -> str:
        return self.params.digest()

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v:g}" for k, v in self.values.items())


def expand_grid(base_params: Params, grid) -> list[Case]:
    """Every case of the grid, each ``Params`` built and validated.

    Parameters
    ----------
    base_params : Params
        Values of the parameters that are not swept.
    grid : mapping of str to sequence of float, or sequence of VaryAxis
        ``{"EI2": [20.0, 40.0], ...}`` or ``[parse_vary("EI2=20:40:2"), ...]``.

    Returns
    -------
    list of Case
        In grid order, the first axis varying slowest.

    Raises
    ------
    SweepError
        Malformed grid (empty, unknown or non-numeric name, repeated name or value).
    ParamsError
        A value makes a case's ``Params`` invalid; the message names the case, the
        field and the value.
    """
    if not isinstance(base_params, Params):
        raise SweepError(f"base_params must be Params, got {type(base_params).__name__}")
    axes = grid_axes(grid)
    cases = []
    total = int(np.prod([len(a) for a in axes]))
    for index, combo in enumerate(itertools.product(*(a.values for a in axes))):
        values = dict(zip((a.name for a in axes), combo))
        try:
            params = base_params.replace(**values)
        except ParamsError as exc:
            label = ", ".join(f"{k}={v:g}" for k, v in values.items())
            raise ParamsError(f"case {index + 1} of {total} ({label}): {exc}") from None
        cases.append(Case(index, values, params))
    return cases
