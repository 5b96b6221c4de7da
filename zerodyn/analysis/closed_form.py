"""Closed-form zero-dynamics poles of the arm at rest under zero contact force.

Linearised about a rest configuration with F = 0, the zero dynamics of the paper's
hybrid controller (eq 34) is the motion of

    M0 ẍ + K x = D τ                                           (eq 7, linearised)

that keeps the output jet zero: the tip at rest, J0 x = 0, and the controller's model
tip acceleration of eq (11) zero, J0 M0⁻¹ K x = 0, with τ free. For a harmonic motion
x e^{iωt} the second condition follows from the first (J0 M0⁻¹ D = 0, the structural
fact behind eq 11), so with λ = ω² the characteristic polynomial is the 6×6
determinant obtained by dropping the two θ rows (they only fix τ):

    p(λ) = det [ (K − λ M0)[δ1 δ2 φ1 φ2 rows] ; J0 ]
         = sin θ2 · P1(λ) · P2(λ),

    P_i(λ) = λ I_i* (K_ib l_i + K_ie) − l_i (K_ib K_id − K_ie²),
    I_1* = I1 − (N2 − 1) Im2,      I_2* = I2.

Each factor is one link: ω_i² = k_i / I_i* with the *effective rotational stiffness*

    k_i = l_i (K_ib K_id − K_ie²) / (K_ib l_i + K_ie)

(EI/l for the decoupled stiffness model, 2EI/l for the cantilever one). Physically,
the tip held fixed (sin θ2 ≠ 0) pins the joint-2 point and the chord of link 2; the
tip masses stay at rest, so both links carry no shear, only a moment; the tip body of
link 2 then rotates against link 2 alone, and the tip body of link 1 against link 1,
carrying the rotor of motor 2, which is geared to the (still) link 2 and spins at
(1 − N2) times the body's rate. p(λ) does not depend on θ1, on θ2 (apart from the
singular configurations sin θ2 = 0), on m1, m2, Im1 or N1. See
``docs/theory_zero_dynamics_poles.md`` for the derivation.

For n links the per-link law reads ω_i² = k_i / I_i* with I_i* = I_i − (N_{i+1} − 1)
Im_{i+1} (the rotor of the next motor sits on tip body i) and I_n* = I_n
(:func:`link_mode_omega_squared`). With n − 2 extra outputs the zero dynamics has
n − 1 pairs, and whether the per-link pairs are among them depends on the choice.
Computed for the three-link arm (tests/test_closed_form_nlink.py): with the
decoupled stiffness model and the shoulder joint θ1 as the extra output, the n
per-link pairs are zero-dynamics poles exactly, and the remaining pair depends on the
pose; with the elbow θ2 held, or with the cantilever stiffness model, none of them is.
:func:`zero_dynamics_poles` therefore gives the closed form for n = 2 only.

References
----------
Paper eqs (4)–(7) model, (11) model tip acceleration, (25)–(34) zero dynamics,
Fig. 6 (poles near ±200i, ±160i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from zerodyn.params import Params

__all__ = ["effective_rotational_stiffness", "effective_tip_inertia",
           "link_mode_omega_squared", "zero_dynamics_poles", "zero_dynamics_frequencies",
           "per_link_estimates", "characteristic_polynomial", "CharacteristicPolynomial",
           "POLYNOMIAL_METHODS"]

#: How :func:`characteristic_polynomial` obtains p(λ).
POLYNOMIAL_METHODS = ("closed_form", "model")

# |sin θ2| below this is treated as the singular (stretched or folded) configuration.
_SINGULAR_SIN = 1e-9


def _check_params(params: Any) -> Params:
    if not isinstance(params, Params):
        raise TypeError(f"params must be a zerodyn.params.Params, not "
                        f"{type(params).__name__}")
    return params


def _check_theta(theta) -> None:
    """Reject a malformed or singular configuration; the poles do not depend on it."""
    if theta is None:
        return
    th = np.asarray(theta, dtype=float)
    if th.shape != (2,) or not np.all(np.isfinite(th)):
        raise ValueError(f"theta must be a finite array of shape (2,) [θ1, θ2] in rad, "
                         f"got {theta!r}")
    if abs(math.sin(th[1])) < _SINGULAR_SIN:
        raise ValueError(f"theta2 = {th[1]!r} rad is a singular configuration "
                         "(sin θ2 = 0): the tip Jacobian loses rank, p(λ) vanishes "
                         "identically and the zero dynamics is not defined")


def effective_rotational_stiffness(params: Params) -> np.ndarray:
    """Rotational stiffness k_i of each link against the rotation of its tip body.

    With both ends of link i held in place and no shear force in it (the state the
    zero dynamics imposes at rest), the moment n_i = K_ie δ_i + K_id φ_i of eq (4) and
    the absolute rotation ψ_i of the tip body obey n_i = k_i ψ_i with

        k_i = l_i (K_ib K_id − K_ie²) / (K_ib l_i + K_ie).

    Parameters
    ----------
    params : Params
        The arm (link data and stiffness model; SI units).

    Returns
    -------
    k : ndarray, shape (n,), N m/rad
        [k_1 … k_n]. ``decoupled``: EI_i/l_i. ``cantilever``: 2 EI_i/l_i (a beam under a
        uniform moment with its chord fixed turns each end by half the relative
        rotation M l/EI).

    References
    ----------
    Paper eq (4).
    """
    params = _check_params(params)
    out = np.empty(params.n_links)
    for i, link in enumerate(params.links):
        length = link.l
        kb, ke, kd = params.link_stiffness(i + 1)
        out[i] = length * (kb * kd - ke * ke) / (kb * length + ke)
    return out


def effective_tip_inertia(params: Params) -> np.ndarray:
    """Inertia I_i* each tip body presents in its zero-dynamics mode.

    Parameters
    ----------
    params : Params
        The arm (n links; the link data ``I``, ``Im``, ``N`` are used).

    Returns
    -------
    inertia : ndarray, shape (n,), kg m²
        [I1 − (N2 − 1) Im2, …, I_{n−1} − (N_n − 1) Im_n, I_n]. In the link-1 mode link 2 keeps its orientation, so
        the rotor of motor 2 turns at (1 − N2) times the rate of tip body 1; its
        angular momentum Im2 (1 − N2) ψ̇1 adds to I1 ψ̇1 in the moment balance about
        the (fixed) joint-2 point, where the joint torque τ2 is internal. The value
        can be zero or negative (see :func:`zero_dynamics_poles`).

    References
    ----------
    Paper eq (5) (the rotor term Im2 (θ̇1 + φ̇1 + N2 θ̇2)²).
    """
    params = _check_params(params)
    links = params.links
    return np.array([link.I - ((links[i + 1].N - 1.0) * links[i + 1].Im
                               if i + 1 < len(links) else 0.0)
                     for i, link in enumerate(links)])


def link_mode_omega_squared(params: Params, theta=None) -> np.ndarray:
    """Roots λ_i = ω_i² of the two factors of p(λ), by link.

    Parameters
    ----------
    params : Params
        The arm (link data and stiffness model; SI units).
    theta : array_like, shape (2,), rad, optional
        Joint angles [θ1, θ2] of the rest configuration. The roots do not depend on
        them; when given they are only checked against the singular configurations
        sin θ2 = 0.

    Returns
    -------
    omega_squared : ndarray, shape (n,), rad²/s²
        [link-1 mode, link-2 mode, …], k_i / I_i*. Negative (or infinite) when
        I_1* ≤ 0.

    Raises
    ------
    ValueError
        If ``theta`` is malformed or singular.

    References
    ----------
    Paper eqs (7), (11), (34).
    """
    _check_theta(theta)
    k = effective_rotational_stiffness(params)
    inertia = effective_tip_inertia(params)
    with np.errstate(divide="ignore"):
        return k / inertia


def zero_dynamics_poles(params: Params, theta=None) -> np.ndarray:
    """The four frozen-time zero-dynamics poles at rest with F = 0.

    Parameters
    ----------
    params : Params
        The arm (link data and stiffness model; SI units).
    theta : array_like, shape (2,), rad, optional
        See :func:`link_mode_omega_squared`.

    Returns
    -------
    poles : ndarray, shape (4,), complex, 1/s
        [+s_1, −s_1, +s_2, −s_2] with s_i = sqrt(−ω_i²) (link 1 first): ±iω_i when
        ω_i² > 0. When (N2 − 1) Im2 > I1 the link-1 pair is real, ±sqrt(k_1/|I_1*|),
        and the zero dynamics is unstable.

    Raises
    ------
    ValueError
        If ``theta`` is singular, or if I_1* = 0 exactly (the link-1 pair is at
        infinity: p(λ) drops a degree).

    References
    ----------
    Paper eq (34), Fig. 6.
    """
    if _check_params(params).n_links != 2:
        raise ValueError(f"the closed form of the zero-dynamics poles is that of the 2-link "
                         f"arm; for {params.n_links} links the per-link pairs "
                         "(link_mode_omega_squared) are zero-dynamics poles only for some "
                         "choices of extra outputs (see the module notes)")
    w2 = link_mode_omega_squared(params, theta)
    if not np.all(np.isfinite(w2)):
        raise ValueError("I1 = (N2 - 1) Im2 exactly: the link-1 factor of p(λ) has no "
                         "root (its pole pair is at infinity)")
    root = np.sqrt(np.abs(w2))
    s = np.where(w2 > 0.0, 1j * root, root + 0j)
    return np.array([s[0], -s[0], s[1], -s[1]])


def zero_dynamics_frequencies(params: Params, theta=None) -> np.ndarray:
    """Frequencies ω of the zero-dynamics pole pairs ±iω at rest with F = 0.

    ω_1² = l1 (K_1b K_1d − K_1e²) / ((I1 − (N2 − 1) Im2)(K_1b l1 + K_1e)),
    ω_2² = l2 (K_2b K_2d − K_2e²) / (I2 (K_2b l2 + K_2e)).

    Decoupled stiffness: ω_1² = (EI1/l1)/(I1 − (N2 − 1) Im2), ω_2² = (EI2/l2)/I2.
    Cantilever stiffness: twice those.

    Parameters
    ----------
    params : Params
        The arm (link data and stiffness model; SI units).
    theta : array_like, shape (2,), rad, optional
        See :func:`link_mode_omega_squared`.

    Returns
    -------
    omega : ndarray, shape (2,), rad/s, ascending

    Raises
    ------
    ValueError
        If a pair is not on the imaginary axis ((N2 − 1) Im2 ≥ I1; use
        :func:`zero_dynamics_poles`), or ``theta`` is singular.

    References
    ----------
    Paper eqs (4)–(7), (11), (25)–(34), Fig. 6.

    Examples
    --------
    >>> from zerodyn.params import Params
    >>> zero_dynamics_frequencies(Params()).round(3)
    array([160.382, 200.73 ])
    """
    if _check_params(params).n_links != 2:
        raise ValueError("the closed form of the zero-dynamics frequencies is that of the "
                         f"2-link arm, not of {params.n_links} links (see the module notes)")
    w2 = link_mode_omega_squared(params, theta)
    if not np.all((w2 > 0.0) & np.isfinite(w2)):
        raise ValueError(f"the link-1 pair is not oscillatory: I1 - (N2 - 1) Im2 = "
                         f"{effective_tip_inertia(params)[0]:.6g} kg m^2 is not positive "
                         "(use zero_dynamics_poles for the real pole pair)")
    return np.sort(np.sqrt(w2))


def per_link_estimates(params: Params) -> dict:
    """Simple per-link frequency estimates, to compare with the closed form.

    Parameters
    ----------
    params : Params
        The arm (link data and stiffness model; SI units).

    Returns
    -------
    dict
        ``'bending'`` : ndarray, shape (2,), rad/s
            sqrt((EI_i/l_i)/I_i): the tip body on the rotational spring of a beam
            under a pure end moment.
        ``'rotational_spring'`` : ndarray, shape (2,), rad/s
            sqrt(K_id/I_i): the tip body on the diagonal spring constant of eq (4)
            (equal to ``'bending'`` for the decoupled model, 2× ``'bending'`` for the
            cantilever model, since K_d = 4EI/l).

        Both indexed [link 1, link 2]. The link-2 zero-dynamics pair equals
        sqrt(k_2/I2): exactly ``'bending'`` (decoupled) or sqrt(2) × ``'bending'`` =
        ``'rotational_spring'``/sqrt(2) (cantilever). The link-1 pair differs from
        the estimates by the factor sqrt(I1/(I1 − (N2 − 1) Im2)) as well.

    References
    ----------
    Paper eq (4), Table 1.
    """
    params = _check_params(params)
    links = params.links
    lengths = np.array([link.l for link in links])
    rigidity = np.array([link.EI for link in links])
    inertia = np.array([link.I for link in links])
    kd = np.array([params.link_stiffness(i + 1)[2] for i in range(len(links))])
    return {"bending": np.sqrt(rigidity / lengths / inertia),
            "rotational_spring": np.sqrt(kd / inertia)}


@dataclass(frozen=True)
class CharacteristicPolynomial:
    """Symbolic characteristic polynomial of the zero dynamics at rest, F = 0.

    Attributes
    ----------
    variable : sympy.Symbol
        λ = ω² (the poles are ±sqrt(−λ) at its roots).
    polynomial : sympy.Expr
        p(λ) = det[(K − λ M0) elastic rows; J0], factored; in the parameter symbols
        of :data:`zerodyn.symbolic.model.PARAMETER_NAMES` and θ2.
    link_factors : tuple of sympy.Expr
        (P1, P2), linear in λ, with p = sin θ2 · P1 · P2.
    theta2 : sympy.Symbol
    symbols : dict
        Parameter name -> symbol.
    method : str
        One of :data:`POLYNOMIAL_METHODS`.
    """

    variable: Any
    polynomial: Any
    link_factors: tuple
    theta2: Any
    symbols: dict
    method: str


def characteristic_polynomial(*, method: str = "closed_form") -> CharacteristicPolynomial:
    """p(λ) of the zero dynamics at rest with F = 0, as a sympy expression.

    Parameters
    ----------
    method : {'closed_form', 'model'}
        ``'closed_form'`` writes p(λ) = sin θ2 · P1(λ) · P2(λ) directly;
        ``'model'`` evaluates the determinant from the symbolic model of
        :func:`zerodyn.symbolic.model.derive` (about a second) and factors it. The
        derivation sets θ1 = 0: M0 does not depend on θ1 and J0(θ1, θ2) =
        R(θ1) J0(0, θ2) with det R = 1, so the determinant does not either.

    Returns
    -------
    CharacteristicPolynomial

    References
    ----------
    Paper eqs (5)–(7), (11), (34).
    """
    if method not in POLYNOMIAL_METHODS:
        raise ValueError(f"method = {method!r} is not one of "
                         f"{', '.join(POLYNOMIAL_METHODS)}")
    import sympy as sp

    from zerodyn.symbolic.model import PARAMETER_NAMES

    lam = sp.Symbol("lambda")
    if method == "closed_form":
        syms = dict(zip(PARAMETER_NAMES, sp.symbols(" ".join(PARAMETER_NAMES), real=True)))
        theta2 = sp.Symbol("theta2", real=True)
        factors = []
        for i, inertia in ((1, syms["I1"] - (syms["N2"] - 1) * syms["Im2"]),
                           (2, syms["I2"])):
            l, kb, ke, kd = (syms[f"l{i}"], syms[f"Kb{i}"], syms[f"Ke{i}"], syms[f"Kd{i}"])
            factors.append(sp.expand(lam * inertia * (kb * l + ke) - l * (kb * kd - ke**2)))
        poly = sp.sin(theta2) * factors[0] * factors[1]
        return CharacteristicPolynomial(lam, poly, tuple(factors), theta2, syms, method)

    from sympy.polys.matrices import DomainMatrix

    from zerodyn.symbolic.model import derive

    model = derive()
    syms = {name: model.parameter(name) for name in PARAMETER_NAMES}
    theta1, theta2 = model.q[0], model.q[1]
    at_rest = {v: 0 for v in model.q[2:]}
    at_rest[theta1] = 0
    M0 = model.M.subs(at_rest)
    J0 = model.J.subs(at_rest)
    c, s = sp.Dummy("c"), sp.Dummy("s")
    trig = {sp.cos(theta2): c, sp.sin(theta2): s}
    A = sp.Matrix.vstack((model.K - lam * M0)[2:, :], J0).subs(trig).applyfunc(sp.expand)
    dm = DomainMatrix.from_Matrix(A)
    det = sp.factor(dm.domain.to_sympy(dm.det()))
    if det.has(c):
        raise RuntimeError("p(λ) depends on cos θ2; the closed form does not hold")
    poly = det.subs(s, sp.sin(theta2))
    factors = tuple(sorted((sp.expand(f) for f in sp.Mul.make_args(det) if f.has(lam)),
                           key=lambda f: 0 if f.has(syms["I1"]) else 1))
    return CharacteristicPolynomial(lam, poly, factors, theta2, syms, method)
