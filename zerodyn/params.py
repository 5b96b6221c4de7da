"""Parameters of a study: the arm, its environment, the controller gains, sampling.

All values are SI. :class:`Params` is frozen; derive variants with
:meth:`Params.replace`, which validates again. A TOML file lists the values in
sections (``[arm]``, ``[environment]``, ``[gains]``, ``[simulation]``, ``[damping]``);
every key is optional and defaults to the paper's value (Table 1 and section 5 of the
paper) or, for the values the paper omits, to a documented assumption.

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
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from zerodyn.errors import InputError

__all__ = ["Params", "ParamsError", "load_params", "STIFFNESS_MODELS", "ELBOWS"]

#: Names of the link stiffness models of eq (4); see :func:`Params.link_stiffness`.
STIFFNESS_MODELS = ("decoupled", "cantilever")
#: Elbow configurations of the initial pose, named by the sign of θ2.
ELBOWS = ("negative", "positive")
#: Where structural damping is modelled.
DAMPING_PLACES = ("plant", "both")


class ParamsError(InputError):
    """An invalid parameter value; the message names the field and the value."""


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
    paper and are marked *assumed*.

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

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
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

    # ------------------------------------------------------------------ derived
    def link_stiffness(self, link: int) -> tuple[float, float, float]:
        """Spring constants (K_b, K_e, K_d) of eq (4) for link 1 or 2.

        ``decoupled``: K_b = 3EI/l³, K_e = 0, K_d = EI/l (each tip compliance of a
        clamped-free beam taken on its own). ``cantilever``: the inverse of the
        full 2×2 tip compliance of the beam, K_b = 12EI/l³, K_e = −6EI/l²,
        K_d = 4EI/l. The sign of K_e follows eqs (1)–(3): δ is the deflection along
        a_i and φ the rotation of the tip, both positive counter-clockwise, for
        which a tip force f along a_i gives δ = fl³/3EI and φ = +fl²/2EI, so the
        off-diagonal stiffness is negative.

        Returns
        -------
        (K_b, K_e, K_d) : tuple of float, N/m, N, N m
        """
        if link not in (1, 2):
            raise ParamsError(f"link = {link!r} must be 1 or 2")
        EI, length = (self.EI1, self.l1) if link == 1 else (self.EI2, self.l2)
        if self.stiffness_model == "decoupled":
            return 3 * EI / length**3, 0.0, EI / length
        return 12 * EI / length**3, -6 * EI / length**2, 4 * EI / length

    def model_vector(self) -> tuple[float, ...]:
        """Numeric values of the symbolic model's parameters, in the order of
        :data:`zerodyn.symbolic.model.PARAMETER_NAMES`."""
        kb1, ke1, kd1 = self.link_stiffness(1)
        kb2, ke2, kd2 = self.link_stiffness(2)
        return (self.l1, self.l2, self.m1, self.m2, self.I1, self.I2, self.Im1,
                self.Im2, self.N1, self.N2, kb1, ke1, kd1, kb2, ke2, kd2)

    def replace(self, **changes) -> "Params":
        """A copy with ``changes`` applied and validated; unknown names are refused."""
        known = {f.name for f in dataclasses.fields(self)}
        for name in changes:
            if name not in known:
                raise ParamsError(f"unknown parameter {name!r}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """All values by name (SI units)."""
        return dataclasses.asdict(self)

    def to_toml_dict(self) -> dict:
        """All values grouped by TOML section."""
        out: dict = {}
        for f in dataclasses.fields(self):
            out.setdefault(f.metadata["section"], {})[f.name] = getattr(self, f.name)
        return out

    def digest(self) -> str:
        """A short hash of every value, to tie a result to its parameters."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def describe(cls) -> list[dict]:
        """One row per parameter: name, section, default, unit, doc, assumed."""
        return [dict(name=f.name, section=f.metadata["section"], default=f.default,
                     unit=f.metadata["unit"], doc=f.metadata["doc"],
                     assumed=f.metadata["assumed"]) for f in dataclasses.fields(cls)]

    @classmethod
    def from_toml_dict(cls, data: dict, *, source: str = "config") -> "Params":
        """Build from a TOML mapping of sections; unknown sections or keys are
        refused, naming them."""
        sections: dict[str, set[str]] = {}
        for f in dataclasses.fields(cls):
            sections.setdefault(f.metadata["section"], set()).add(f.name)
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
            return cls(**values)
        except ParamsError as exc:
            raise ParamsError(f"{source}: {exc}") from None


def load_params(path: str | Path | None = None) -> Params:
    """Parameters from a TOML file, or the defaults when ``path`` is None.

    Raises
    ------
    ParamsError
        If the file cannot be read or parsed, or holds an unknown key or a bad value.
    """
    if path is None:
        return Params()
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ParamsError(f"cannot read config {str(path)!r}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamsError(f"config {str(path)!r} is not valid TOML: {exc}") from None
    return Params.from_toml_dict(data, source=str(path))
