"""Clamped-with-tip-load mode shapes of an Euler–Bernoulli link, computed.

A uniform beam of length ``l`` (m), mass per length ``rho`` (kg/m) and bending
rigidity ``EI`` (N m²), clamped at ``x = 0`` (the hub) and carrying at ``x = l`` a
point mass ``m_t`` (kg) and a rotary inertia ``J_t`` (kg m², about the tip point),
vibrates in the modes ``w(x, t) = φ(x) sin ωt`` with::

    EI φ'''' = ρ ω² φ,   φ(0) = φ'(0) = 0,
    EI φ''(l) = ω² J_t φ'(l),   EI φ'''(l) = −ω² m_t φ(l).

With ``β⁴ = ρω²/EI``, ``b = βl``, ``μ = m_t/(ρl)`` and ``ι = J_t/(ρl³)`` the shapes
are written in the basis ``sin βx, cos βx, e^{β(x−l)}, e^{−βx}`` (all bounded by 1 on
[0, l], so the 4×4 boundary matrix and the shapes stay well conditioned for any
number of modes, unlike the textbook ``sinh, cosh`` form that cancels ``e^{βl}``
against itself). The frequency equation is the determinant of that matrix; its roots
``b`` are bracketed on a fine grid and refined with :func:`scipy.optimize.brentq`,
the coefficients are its null vector, and each shape is scaled to the mass
normalisation ``∫ρφ² dx + m_t φ(l)² + J_t φ'(l)² = 1`` of this clamped problem
(so that ``∫EI φ_i'' φ_j'' dx = ω_i² δ_ij``). For ``μ = ι = 0`` the equation is the
cantilever's ``1 + cos b cosh b = 0``.

The assumed-mode arm of :mod:`zerodyn.symbolic.beam` uses these shapes with, as its
tip load, everything beyond the link's tip lumped at the straight pose
(De Luca & Siciliano 1991); the modal integrals it needs are
:attr:`ClampedModes.integrals`.

References
----------
A. De Luca and B. Siciliano, "Closed-form dynamic model of planar multilink
lightweight robots", IEEE Trans. Systems, Man, and Cybernetics 21(4), 826–839, 1991
(the clamped-with-tip-load eigenfunctions of section III). L. Meirovitch, Principles
and Techniques of Vibrations, 1997, section 7.5 (the tip-mass boundary conditions).
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import ComputationError, InputError, InputTypeError

__all__ = ["BeamLink", "ClampedModes", "ModalIntegrals", "clamped_modes",
           "cantilever_beta_l"]

#: Grid points per π of ``b = βl`` above b = 1 on which roots of the frequency
#: equation are bracketed (below 1 the grid is geometric, 600 points from 1e-6). A
#: sweep of 300 random loads (μ from 1e-4 to 1e6, ι from 1e-5 to 1e6) found
#: consecutive roots at least 0.03 apart, the closest being the two lowest roots of
#: heavy loads; the step π/400 ≈ 0.008 is below that, and no root was missed
#: (tests/test_beam_modes.py repeats this against a finite-element model).
_GRID_PER_PI = 400
#: Gauss–Legendre nodes per panel and panels per mode of the modal integrals: the
#: integrands are smooth (exponentials of at most βl over a panel of length ~l/k),
#: so 24 nodes integrate them to rounding.
_NODES = 24
#: Largest tip load, as a multiple of the beam's mass (ρl) or of ρl³: the first
#: root then stays above b ≈ 1e-3, inside the scan that starts at b = 1e-6 (where
#: the determinant's sign is still clean).
_LOAD_LIMIT = 1e12


def _check_positive(name: str, value, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputTypeError(f"{name} = {value!r} must be a real number")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name} = {value!r} must be finite")
    if value < 0.0 or (value == 0.0 and not allow_zero):
        need = "non-negative" if allow_zero else "positive"
        raise InputError(f"{name} = {value!r} must be {need}")
    return value


def _check_modes(value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputTypeError(f"modes = {value!r} must be an integer")
    if value < 1:
        raise InputError(f"modes = {value!r} must be at least 1")
    return int(value)


@dataclass(frozen=True)
class BeamLink:
    """One Euler–Bernoulli link of a planar arm (SI units).

    Attributes
    ----------
    l : float, m
        Length (positive).
    rho : float, kg/m
        Mass per unit length (positive).
    EI : float, N m²
        Bending rigidity (positive).
    modes : int
        Number of assumed modes (at least 1).
    hub : float, kg m²
        Inertia of the hub about the joint axis; it turns with the link's base
        (non-negative, default 0).
    m : float, kg
        Mass carried at the link's tip: the next joint's hub, or the payload of the
        last link (non-negative, default 0).
    I : float, kg m²
        Inertia carried at the tip, turning with the tip's slope (non-negative,
        default 0). A hub that turns with the next link belongs to that link's
        ``hub``.
    Im : float, kg m²
        Rotor inertia of the motor of the joint (non-negative, default 0).
    N : float
        Reduction ratio of the joint (positive, default 1); the reflected inertia
        ``N² Im`` adds to the hub (:attr:`hub_inertia`).

    Raises
    ------
    zerodyn.errors.InputError
        A value out of its range or not finite; the message names the field.
    zerodyn.errors.InputTypeError
        A value that is not a number (``modes``: not an integer).
    """

    l: float  # noqa: E741 - the usual symbol
    rho: float
    EI: float
    modes: int
    hub: float = 0.0
    m: float = 0.0
    I: float = 0.0  # noqa: E741 - the usual symbol
    Im: float = 0.0
    N: float = 1.0

    def __post_init__(self):
        for key in ("l", "rho", "EI", "N"):
            object.__setattr__(self, key, _check_positive(key, getattr(self, key)))
        for key in ("hub", "m", "I", "Im"):
            object.__setattr__(self, key, _check_positive(key, getattr(self, key),
                                                          allow_zero=True))
        object.__setattr__(self, "modes", _check_modes(self.modes))

    @property
    def mass(self) -> float:
        """Mass of the beam itself, ``ρ l`` (kg).

        Returns
        -------
        float
        """
        return self.rho * self.l

    @property
    def hub_inertia(self) -> float:
        """Inertia turning with the link's base: ``hub + N² Im`` (kg m²).

        Returns
        -------
        float
        """
        return self.hub + self.N ** 2 * self.Im


@dataclass(frozen=True, eq=False)
class ModalIntegrals:
    """The integrals of the assumed-mode Lagrangian for one link (SI units).

    Attributes
    ----------
    mass : float, kg
        ``∫ρ dx``.
    first_moment : float, kg m
        ``∫ρ x dx``.
    inertia : float, kg m²
        ``∫ρ x² dx`` (about the hub).
    v : ndarray, shape (k,), kg
        ``∫ρ φ_j dx``.
    w : ndarray, shape (k,), kg m
        ``∫ρ x φ_j dx``.
    mass_matrix : ndarray, shape (k, k), kg
        ``∫ρ φ_i φ_j dx`` (the beam only; without the tip load).
    stiffness : ndarray, shape (k, k), N/m
        ``∫EI φ_i'' φ_j'' dx``.
    tip_values : ndarray, shape (k,)
        ``φ_j(l)``.
    tip_slopes : ndarray, shape (k,), 1/m
        ``φ_j'(l)``.
    """

    mass: float
    first_moment: float
    inertia: float
    v: np.ndarray
    w: np.ndarray
    mass_matrix: np.ndarray
    stiffness: np.ndarray
    tip_values: np.ndarray
    tip_slopes: np.ndarray


@dataclass(frozen=True, eq=False)
class ClampedModes:
    """The first k modes of a clamped Euler–Bernoulli beam with a tip load.

    Built by :func:`clamped_modes`; shapes are mass-normalised with the tip load
    (see the module docstring): shapes in kg^-1/2, modal coordinates in
    m kg^1/2, ``w(x) = Σ φ_j(x) δ_j`` in m.

    Attributes
    ----------
    l, rho, EI : float
        The beam (m, kg/m, N m²).
    tip_mass, tip_inertia : float
        The tip load ``m_t`` (kg) and ``J_t`` (kg m², about the tip point).
    beta_l : ndarray, shape (k,)
        Roots ``b = βl`` of the frequency equation, ascending.
    coefficients : ndarray, shape (k, 4)
        Coefficients of ``sin βx, cos βx, e^{β(x−l)}, e^{−βx}`` of each shape.
    """

    l: float  # noqa: E741 - the usual symbol
    rho: float
    EI: float
    tip_mass: float
    tip_inertia: float
    beta_l: np.ndarray
    coefficients: np.ndarray

    @property
    def modes(self) -> int:
        """Number of modes k.

        Returns
        -------
        int
        """
        return len(self.beta_l)

    @property
    def frequencies_rad_s(self) -> np.ndarray:
        """Natural frequencies ``ω = b² √(EI/(ρ l⁴))`` of the clamped beam, rad/s.

        Returns
        -------
        ndarray, shape (k,)
        """
        return self.beta_l ** 2 * math.sqrt(self.EI / (self.rho * self.l ** 4))

    def shape(self, x, derivative: int = 0) -> np.ndarray:
        """The shapes or one of their derivatives at the points ``x``.

        Parameters
        ----------
        x : array_like, shape (p,), m
            Points of [0, l].
        derivative : int, optional
            Order of the derivative with respect to x (0 … 4).

        Returns
        -------
        ndarray, shape (k, p)
            ``d^n φ_j/dx^n (x)``, in m^(1−n) kg^−1/2.

        Raises
        ------
        zerodyn.errors.InputError
            ``derivative`` outside 0 … 4.
        """
        if isinstance(derivative, bool) or derivative not in range(5):
            raise InputError(f"derivative = {derivative!r} must be one of 0 … 4")
        x = np.atleast_1d(np.asarray(x, float))
        beta = self.beta_l[:, None] / self.l
        bx = beta * x[None, :]
        n = derivative
        # the n-th derivative of sin/cos is a shift by nπ/2
        sin_n = np.sin(bx + n * np.pi / 2)
        cos_n = np.cos(bx + n * np.pi / 2)
        grow = np.exp(beta * (x[None, :] - self.l))
        decay = (-1) ** n * np.exp(-bx)
        a = self.coefficients
        return beta ** n * (a[:, 0:1] * sin_n + a[:, 1:2] * cos_n
                            + a[:, 2:3] * grow + a[:, 3:4] * decay)

    @property
    def tip_values(self) -> np.ndarray:
        """``φ_j(l)``, shape (k,).

        Returns
        -------
        ndarray, shape (k,)
        """
        return self.shape([self.l])[:, 0]

    @property
    def tip_slopes(self) -> np.ndarray:
        """``φ_j'(l)``, shape (k,), 1/m.

        Returns
        -------
        ndarray, shape (k,)
        """
        return self.shape([self.l], 1)[:, 0]

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """Gauss–Legendre nodes and weights on [0, l] that integrate the products
        of two shapes (or their derivatives) to rounding.

        Returns
        -------
        nodes, weights : ndarray, shape (p,) each
        """
        panels = self.modes + 2
        t, wt = np.polynomial.legendre.leggauss(_NODES)
        edges = np.linspace(0.0, self.l, panels + 1)
        half = np.diff(edges) / 2
        mid = (edges[:-1] + edges[1:]) / 2
        nodes = (mid[:, None] + half[:, None] * t[None, :]).ravel()
        weights = (half[:, None] * wt[None, :]).ravel()
        return nodes, weights

    @functools.cached_property
    def integrals(self) -> ModalIntegrals:
        """The modal integrals of the assumed-mode Lagrangian (computed once).

        Returns
        -------
        ModalIntegrals
        """
        x, wq = self.quadrature()
        phi = self.shape(x)
        curv = self.shape(x, 2)
        rho, l = self.rho, self.l
        out = ModalIntegrals(
            mass=rho * l, first_moment=rho * l ** 2 / 2, inertia=rho * l ** 3 / 3,
            v=rho * phi @ wq, w=rho * phi @ (wq * x),
            mass_matrix=rho * (phi * wq) @ phi.T,
            stiffness=self.EI * (curv * wq) @ curv.T,
            tip_values=self.tip_values, tip_slopes=self.tip_slopes)
        return out


def _boundary_matrix(b, mu, iota):
    """The 4×4 boundary matrices at the grid ``b`` (shape (p,)), rows scaled to
    entries of order one (a positive scale: the sign of the determinant is kept)."""
    b = np.asarray(b, float)
    s, c, e = np.sin(b), np.cos(b), np.exp(-b)
    one, zero = np.ones_like(b), np.zeros_like(b)
    phi = np.stack([s, c, one, e], -1)
    d1 = np.stack([c, -s, one, -e], -1)
    d2 = np.stack([-s, -c, one, e], -1)
    d3 = np.stack([-c, s, one, -e], -1)
    r1 = np.stack([zero, one, e, one], -1)
    r2 = np.stack([one, zero, e, -one], -1)
    # φ''(l)/β² − b³ι φ'(l)/β = 0 and φ'''(l)/β³ + bμ φ(l) = 0
    r3 = (d2 - (b ** 3 * iota)[..., None] * d1) / (1 + b ** 3 * iota)[..., None]
    r4 = (d3 + (b * mu)[..., None] * phi) / (1 + b * mu)[..., None]
    return np.stack([r1, r2, r3, r4], -2)


def _determinant(b, mu, iota):
    b = np.atleast_1d(np.asarray(b, float))
    return np.linalg.det(_boundary_matrix(b, np.full(b.shape, mu), np.full(b.shape, iota)))


def clamped_modes(l, rho, EI, modes, *, tip_mass=0.0, tip_inertia=0.0) -> ClampedModes:
    """The first ``modes`` clamped-with-tip-load modes of a uniform beam.

    Parameters
    ----------
    l : float, m
        Length (positive).
    rho : float, kg/m
        Mass per unit length (positive).
    EI : float, N m²
        Bending rigidity (positive).
    modes : int
        Number of modes (at least 1).
    tip_mass : float, kg, optional
        Point mass at the tip (non-negative).
    tip_inertia : float, kg m², optional
        Rotary inertia at the tip, about the tip point (non-negative).

    Returns
    -------
    ClampedModes

    Raises
    ------
    zerodyn.errors.InputError
        A value out of its range or not finite, or a tip load over 1e12 times the
        beam's (``ρl``, ``ρl³``); the message names it.
    zerodyn.errors.InputTypeError
        A value that is not a number.
    zerodyn.errors.ComputationError
        Fewer than ``modes`` roots found in the scan (not expected for loads within
        the limit).

    Examples
    --------
    >>> from zerodyn.symbolic.beam_modes import clamped_modes
    >>> m = clamped_modes(1.0, 1.0, 1.0, 2)
    >>> [round(float(b * b), 4) for b in m.beta_l]
    [3.516, 22.0345]
    """
    l = _check_positive("l", l)  # noqa: E741
    rho = _check_positive("rho", rho)
    EI = _check_positive("EI", EI)
    modes = _check_modes(modes)
    m_t = _check_positive("tip_mass", tip_mass, allow_zero=True)
    j_t = _check_positive("tip_inertia", tip_inertia, allow_zero=True)
    mu, iota = m_t / (rho * l), j_t / (rho * l ** 3)
    if mu > _LOAD_LIMIT:
        raise InputError(f"tip_mass = {m_t!r} is over {_LOAD_LIMIT:.0e} times the beam's "
                         f"mass {rho * l!r} kg: its first root would fall below the scan")
    if iota > _LOAD_LIMIT:
        raise InputError(f"tip_inertia = {j_t!r} is over {_LOAD_LIMIT:.0e} times the beam's "
                         f"ρl³ = {rho * l ** 3!r} kg m²: its first root would fall below "
                         "the scan")

    # roots: a tip load only lowers them, so the k-th lies below the cantilever's
    # (k − 1/2)π + 0.31; scan to (k + 1)π.
    top = (modes + 1) * np.pi
    grid = np.concatenate([np.geomspace(1e-6, 1.0, 600, endpoint=False),
                           np.linspace(1.0, top, int(_GRID_PER_PI * top / np.pi))])
    det = _determinant(grid, mu, iota)
    change = np.nonzero(np.sign(det[:-1]) * np.sign(det[1:]) < 0)[0]
    if len(change) < modes:
        raise ComputationError(
            f"clamped modes: found {len(change)} of {modes} roots of the frequency "
            f"equation below βl = {top:.3g} (tip_mass = {m_t}, tip_inertia = {j_t})")
    from scipy.optimize import brentq

    def f(b):
        return float(_determinant(b, mu, iota)[0])

    roots = np.array([brentq(f, grid[i], grid[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
                      for i in change[:modes]])
    coeffs = np.empty((modes, 4))
    for j, b in enumerate(roots):
        _, _, vt = np.linalg.svd(_boundary_matrix(np.array([b]), np.array([mu]),
                                                  np.array([iota]))[0])
        coeffs[j] = vt[-1]
    raw = ClampedModes(l, rho, EI, m_t, j_t, roots, coeffs)
    x, wq = raw.quadrature()
    phi = raw.shape(x)
    norm2 = rho * (phi ** 2) @ wq + m_t * raw.tip_values ** 2 + j_t * raw.tip_slopes ** 2
    # sign: the larger of φ(l) and l φ'(l) is positive
    tip = np.stack([raw.tip_values, l * raw.tip_slopes])
    sign = np.sign(tip[np.argmax(np.abs(tip), 0), np.arange(modes)])
    coeffs = coeffs * (sign / np.sqrt(norm2))[:, None]
    return ClampedModes(l, rho, EI, m_t, j_t, roots, coeffs)


def cantilever_beta_l(modes: int) -> np.ndarray:
    """Roots of the cantilever's ``1 + cos b cosh b = 0``, computed.

    Parameters
    ----------
    modes : int
        Number of roots (at least 1).

    Returns
    -------
    ndarray, shape (modes,)
        ``b = βl``: 1.8751, 4.6941, 7.8548, 10.9955, …
    """
    return clamped_modes(1.0, 1.0, 1.0, modes).beta_l
