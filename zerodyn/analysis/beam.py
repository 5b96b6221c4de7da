"""Frequencies, output zeros and the critical redefined output of beam arms.

At rest at a pose (joint angles θ, no deflection) the model of
:mod:`zerodyn.symbolic.beam` linearises to ``M q̈ + K q = D τ`` with ``M = B(θ, 0)``
(the Coriolis terms are quadratic in q̇ and drop out). From it:

* :func:`natural_frequencies_rad_s`: joints locked (θ̇ ≡ 0), the eigenvalues of
  ``(K_δδ, M_δδ)``;
* :func:`free_frequencies_rad_s`: zero torque (free hubs), the eigenvalues of
  ``(K_δδ, M_δδ − M_δθ M_θθ⁻¹ M_θδ)`` (the n rigid-body modes at 0 removed);
* :func:`output_zeros`: the transmission zeros of ``τ → y`` for the outputs
  ``y_i = θ_i + α w_i(l_i)/l_i`` (``"joint"``: α = 0, ``"tip"``: α = 1, or any
  α), from the finite eigenvalues ``λ = s²`` of the Rosenbrock pencil
  ``[[K + λM, −D], [C, 0]]`` (no damping: the zeros come as ±√λ);
* :func:`critical_alpha`: the largest α for which no zero lies in the open right
  half-plane, and how it is lost (a zero pair through infinity, where the
  high-frequency gain ``C M⁻¹ D`` is singular, a collision of two imaginary pairs,
  or a pair through the origin).

References
----------
A. De Luca and L. Lanari, "Achieving minimum phase behavior in a one-link flexible
arm", Proc. Int. Symp. Intelligent Robotics, Bangalore, 1991 (the redefined output
``θ + α w(l)/l``). R. H. Cannon and E. Schmitz, "Initial experiments on the end-point
control of a flexible one-link robot", Int. J. Robotics Research 3(3), 1984 (the tip
output is non-minimum phase). D. Wang and M. Vidyasagar, "Transfer functions for a
single flexible link", Int. J. Robotics Research 10(5), 1991 (α = −1).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import ComputationError, InputError, InputTypeError
from zerodyn.symbolic.beam import BeamArm

__all__ = ["LinearBeamArm", "linearise", "natural_frequencies_rad_s",
           "free_frequencies_rad_s", "BeamFrequencies", "frequencies", "output_alpha", "output_matrix", "output_zeros",
           "linear_system", "AlphaStar", "critical_alpha", "alpha_star_by_modes"]

#: A zero ``λ = s²`` counts as real (imaginary or real pair of s) when
#: ``|Im λ| ≤ _REAL_TOL · max(|λ|, ω_max²)``, and as in the right half-plane when
#: ``Re λ > _REAL_TOL · max(|λ|, ω_max²)``: the pencil's eigenvalues are accurate to
#: its condition times eps (≈1e-16), far inside this.
_REAL_TOL = 1e-9
#: An eigenvalue of the pencil above this multiple of ω_max² is counted infinite.
_INFINITE = 1e12


@dataclass(frozen=True, eq=False)
class LinearBeamArm:
    """The arm linearised at rest: ``M q̈ + K q = D τ``.

    Attributes
    ----------
    M : ndarray, shape (N, N)
        Mass matrix at the pose.
    K : ndarray, shape (N, N)
        Stiffness matrix.
    D : ndarray, shape (N, n)
        Input matrix.
    n_links : int
    coordinates : tuple of str
        Names of q.
    """

    M: np.ndarray
    K: np.ndarray
    D: np.ndarray
    n_links: int
    coordinates: tuple

    def state_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``A`` and ``B`` of the state ``[q, q̇]``.

        Returns
        -------
        A : ndarray, shape (2N, 2N)
        B : ndarray, shape (2N, n)
        """
        N = len(self.coordinates)
        A = np.zeros((2 * N, 2 * N))
        A[:N, N:] = np.eye(N)
        A[N:, :N] = -np.linalg.solve(self.M, self.K)
        B = np.zeros((2 * N, self.n_links))
        B[N:] = np.linalg.solve(self.M, self.D)
        return A, B


def _pose(arm: BeamArm, theta) -> np.ndarray:
    if not isinstance(arm, BeamArm):
        raise InputTypeError(f"arm = {arm!r} must be a BeamArm")
    q = np.zeros(arm.n_coordinates)
    if theta is not None:
        theta = np.asarray(theta, float)
        if theta.shape != (arm.n_links,) or not np.all(np.isfinite(theta)):
            raise InputError(f"theta = {theta!r} must be {arm.n_links} finite joint angles")
        q[:arm.n_links] = theta
    return q


def linearise(arm: BeamArm, theta=None) -> LinearBeamArm:
    """The arm linearised at rest at the joint angles ``theta`` (no deflection).

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    theta : array_like, shape (n,), rad, optional
        Joint angles (default: the straight arm, all zero).

    Returns
    -------
    LinearBeamArm
    """
    q = _pose(arm, theta)
    return LinearBeamArm(arm.mass_matrix(q), arm.stiffness, arm.input_matrix,
                         arm.n_links, arm.coordinates)


def _sqrt_eig(K, M) -> np.ndarray:
    import scipy.linalg
    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    return np.sqrt(np.clip(lam, 0.0, None))


def natural_frequencies_rad_s(arm: BeamArm, theta=None) -> np.ndarray:
    """Frequencies of the arm with its joints locked, at rest at ``theta``.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    theta : array_like, shape (n,), rad, optional
        Joint angles (default zero).

    Returns
    -------
    ndarray, shape (Σ k_i,)
        Ascending, rad/s.
    """
    lin = linearise(arm, theta)
    n = lin.n_links
    return _sqrt_eig(lin.K[n:, n:], lin.M[n:, n:])


def free_frequencies_rad_s(arm: BeamArm, theta=None) -> np.ndarray:
    """Elastic frequencies of the arm with zero joint torque, at rest at ``theta``.

    The n rigid-body modes (at 0 rad/s) are removed by condensing the joints out.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    theta : array_like, shape (n,), rad, optional
        Joint angles (default zero).

    Returns
    -------
    ndarray, shape (Σ k_i,)
        Ascending, rad/s.
    """
    lin = linearise(arm, theta)
    n, M = lin.n_links, lin.M
    Ms = M[n:, n:] - M[n:, :n] @ np.linalg.solve(M[:n, :n], M[:n, n:])
    return _sqrt_eig(lin.K[n:, n:], (Ms + Ms.T) / 2)


@dataclass(frozen=True, eq=False)
class BeamFrequencies:
    """The frequencies of a beam arm at a rest pose, rad/s.

    Attributes
    ----------
    link_mode_frequencies_rad_s : tuple of ndarray, shape (k_i,) each
        Per link, its clamped modes with its tip load.
    natural_frequencies_rad_s : ndarray, shape (Σ k_i,)
        Joints locked.
    free_frequencies_rad_s : ndarray, shape (Σ k_i,)
        Zero torque (rigid-body modes removed).
    theta : ndarray, shape (n,), rad
        The pose.
    """

    link_mode_frequencies_rad_s: tuple
    natural_frequencies_rad_s: np.ndarray
    free_frequencies_rad_s: np.ndarray
    theta: np.ndarray

    def to_dict(self) -> dict:
        """Plain lists under the names of the attributes (for JSON).

        Returns
        -------
        dict
        """
        return {"link_mode_frequencies_rad_s": [list(map(float, f))
                                                for f in self.link_mode_frequencies_rad_s],
                "natural_frequencies_rad_s": list(map(float, self.natural_frequencies_rad_s)),
                "free_frequencies_rad_s": list(map(float, self.free_frequencies_rad_s)),
                "theta": list(map(float, self.theta))}


def frequencies(arm: BeamArm, theta=None) -> BeamFrequencies:
    """Per-link, locked-joint and zero-torque frequencies at the rest pose ``theta``.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    theta : array_like, shape (n,), rad, optional
        Joint angles (default zero).

    Returns
    -------
    BeamFrequencies
    """
    q = _pose(arm, theta)
    return BeamFrequencies(arm.link_mode_frequencies_rad_s,
                           natural_frequencies_rad_s(arm, theta),
                           free_frequencies_rad_s(arm, theta), q[:arm.n_links].copy())


_ALPHA = re.compile(r"^alpha=([-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?)$")


def output_alpha(output) -> float:
    """The α of an output choice: ``"joint"`` (0), ``"tip"`` (1), ``"alpha=A"`` or a
    number.

    Parameters
    ----------
    output : str or float
        The choice.

    Returns
    -------
    float

    Raises
    ------
    zerodyn.errors.InputError
        An unknown name or a non-finite α.
    zerodyn.errors.InputTypeError
        Neither a string nor a real number.
    """
    if isinstance(output, str):
        if output == "joint":
            return 0.0
        if output == "tip":
            return 1.0
        match = _ALPHA.match(output.strip())
        if not match:
            raise InputError(f"output = {output!r} must be 'joint', 'tip' or 'alpha=A'")
        value = float(match.group(1))
    elif isinstance(output, numbers.Real) and not isinstance(output, bool):
        value = float(output)
    else:
        raise InputTypeError(f"output = {output!r} must be a name or a number")
    if not math.isfinite(value):
        raise InputError(f"output = {output!r}: α must be finite")
    return value


def output_matrix(arm: BeamArm, output, *, link=None) -> np.ndarray:
    """Rows ``C`` of the outputs ``y_i = θ_i + α_i w_i(l_i)/l_i``, ``y = C q``.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    output : str or float
        See :func:`output_alpha`.
    link : int, optional
        Only this link's output (1-based) is redefined; the others stay joint
        angles. Default: every link's.

    Returns
    -------
    ndarray, shape (n, N)
    """
    alpha = output_alpha(output)
    n = arm.n_links
    if link is not None and (isinstance(link, bool) or link not in range(1, n + 1)):
        raise InputError(f"link = {link!r} must be one of 1 … {n}")
    C = np.zeros((n, arm.n_coordinates))
    C[:, :n] = np.eye(n)
    start = n
    for i, (lk, sh) in enumerate(zip(arm.links, arm.link_modes)):
        a = alpha if link is None or link == i + 1 else 0.0
        C[i, start:start + lk.modes] = a * sh.tip_values / lk.l
        start += lk.modes
    return C


def _pencil_lambdas(lin: LinearBeamArm, C) -> np.ndarray:
    """Finite eigenvalues λ = s² of the Rosenbrock pencil."""
    import scipy.linalg
    N, n = lin.M.shape[0], lin.n_links
    A = np.block([[lin.K, -lin.D], [C, np.zeros((n, n))]])
    E = np.block([[-lin.M, np.zeros((N, n))], [np.zeros((n, N + n))]])
    ab = scipy.linalg.eigvals(A, E, homogeneous_eigvals=True)
    a, b = ab
    scale = _scale(lin)
    finite = np.abs(b) * _INFINITE * scale > np.abs(a)
    return a[finite] / b[finite]


def _scale(lin) -> float:
    import scipy.linalg
    n = lin.n_links
    return float(scipy.linalg.eigh(lin.K[n:, n:], lin.M[n:, n:], eigvals_only=True).max())


def output_zeros(arm: BeamArm, output, *, theta=None, link=None) -> np.ndarray:
    """Transmission zeros of ``τ → y`` of the arm linearised at rest.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    output : str or float
        See :func:`output_alpha`.
    theta : array_like, shape (n,), rad, optional
        Pose (default zero).
    link : int, optional
        See :func:`output_matrix`.

    Returns
    -------
    ndarray of complex, shape (2p,)
        ``±√λ`` for each finite zero ``λ = s²`` (rad/s), sorted by imaginary then
        real part.
    """
    lin = linearise(arm, theta)
    lam = _pencil_lambdas(lin, output_matrix(arm, output, link=link))
    s = np.sqrt(lam.astype(complex))
    z = np.concatenate([s, -s])
    return z[np.lexsort((z.real, z.imag))]


def linear_system(arm: BeamArm, output, *, theta=None, link=None):
    """The linearised arm as a :class:`control.StateSpace` with the chosen outputs.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    output : str or float
        See :func:`output_alpha`.
    theta : array_like, shape (n,), rad, optional
        Pose (default zero).
    link : int, optional
        See :func:`output_matrix`.

    Returns
    -------
    control.StateSpace
        States ``q`` then ``q̇`` (named after :attr:`BeamArm.coordinates`), inputs
        ``tau1 …``, outputs ``y1 …``.
    """
    import control
    lin = linearise(arm, theta)
    A, B = lin.state_matrices()
    Cq = output_matrix(arm, output, link=link)
    C = np.hstack([Cq, np.zeros_like(Cq)])
    n = arm.n_links
    states = list(arm.coordinates) + [f"{c}_d" for c in arm.coordinates]
    return control.ss(A, B, C, np.zeros((n, n)), states=states,
                      inputs=[f"tau{i}" for i in range(1, n + 1)],
                      outputs=[f"y{i}" for i in range(1, n + 1)])


@dataclass(frozen=True, eq=False)
class AlphaStar:
    """The critical redefined output of an arm.

    Attributes
    ----------
    alpha_star : float
        The end of the interval ``[0, α*]`` of α on which no zero lies in the open
        right half-plane: the largest α up to which every y_α is minimum phase
        (``alpha_max`` itself if the scan finds none lost; then ``mechanism`` is
        ``"none"``).
    mechanism : str
        How the minimum phase is lost just above α*: ``"infinity"`` (a zero pair
        comes back from infinity on the real axis: the high-frequency gain is
        singular at α*), ``"collision"`` (two imaginary pairs meet and leave the
        axis), ``"origin"`` (a pair passes through s = 0) or ``"none"``.
    alpha_infinity : float
        The α in ``(0, alpha_max]`` nearest 0 where ``det(C M⁻¹ D) = 0`` (a zero at
        infinity), ``nan`` if none.
    zeros_above : ndarray of complex
        The zeros at ``α* (1 + 1e-6)`` in the open right half-plane (rad/s).
    modes : tuple of int
        Modes per link of the arm.
    """

    alpha_star: float
    mechanism: str
    alpha_infinity: float
    zeros_above: np.ndarray
    modes: tuple


def _unstable(lam, scale) -> np.ndarray:
    size = np.maximum(np.abs(lam), scale)
    return (lam.real > _REAL_TOL * size) | (np.abs(lam.imag) > _REAL_TOL * size)


def critical_alpha(arm: BeamArm, *, link=None, theta=None, alpha_max=4.0,
                   grid=401) -> AlphaStar:
    """The critical α* of the redefined outputs ``θ + α w(l)/l``.

    Scans ``α`` over ``[0, alpha_max]`` (``grid`` points) for the first α with a
    zero in the open right half-plane, then bisects between it and the grid point
    before to 1e-12 relative (an excursion into the right half-plane shorter than
    the grid step would be missed). α = 0 (the joint output) is minimum phase: its
    zeros are ±j times the locked-joint frequencies. The zeros, hence α*, do not
    depend on the hub inertias: τ enters the joint rows only, which y ≡ 0 leaves
    to fix τ.

    Parameters
    ----------
    arm : BeamArm
        The arm (:class:`~zerodyn.symbolic.beam.BeamArm`).
    link : int, optional
        Redefine only this link's output (see :func:`output_matrix`).
    theta : array_like, shape (n,), rad, optional
        Pose (default zero).
    alpha_max : float, optional
        End of the scan (positive).
    grid : int, optional
        Points of the scan (at least 2).

    Returns
    -------
    AlphaStar

    Raises
    ------
    zerodyn.errors.InputError
        ``alpha_max`` not positive and finite, ``grid`` below 2, a bad ``link`` or
        ``theta``.
    """
    if not (isinstance(alpha_max, numbers.Real) and math.isfinite(alpha_max) and alpha_max > 0):
        raise InputError(f"alpha_max = {alpha_max!r} must be positive and finite")
    if isinstance(grid, bool) or not isinstance(grid, numbers.Integral) or grid < 2:
        raise InputError(f"grid = {grid!r} must be an integer ≥ 2")
    lin = linearise(arm, theta)
    scale = _scale(lin)
    Minv_D = np.linalg.solve(lin.M, lin.D)

    def bad(alpha):
        lam = _pencil_lambdas(lin, output_matrix(arm, alpha, link=link))
        return bool(np.any(_unstable(lam, scale)))

    def gain(alpha):
        return float(np.linalg.det(output_matrix(arm, alpha, link=link) @ Minv_D))

    alphas = np.linspace(0.0, float(alpha_max), int(grid))
    gains = np.array([gain(a) for a in alphas])
    flips = np.nonzero(np.sign(gains[:-1]) * np.sign(gains[1:]) <= 0)[0]
    if len(flips):
        from scipy.optimize import brentq
        i = flips[0]
        a_inf = alphas[i + 1] if gains[i + 1] == 0 else brentq(gain, alphas[i], alphas[i + 1],
                                                                 xtol=1e-15)
    else:
        a_inf = float("nan")
    if bad(0.0):
        raise ComputationError("critical_alpha: the joint output (α = 0) has a zero off the "
                               "imaginary axis; the linearisation is not that of a beam arm")
    lo, hi = 0.0, None
    for a in alphas[1:]:
        if bad(a):
            hi = a
            break
        lo = a
    if hi is None:
        return AlphaStar(float(alpha_max), "none", a_inf, np.zeros(0, complex), arm.modes)
    while hi - lo > 1e-12 * max(hi, 1e-300):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if bad(mid) else (mid, hi)
    above = output_zeros(arm, hi * (1 + 1e-6), theta=theta, link=link)
    above = above[above.real > 1e-9 * math.sqrt(scale)]
    if math.isfinite(a_inf) and abs(a_inf - lo) <= 1e-6 * max(abs(lo), 1.0):
        mechanism = "infinity"
    elif np.any(np.abs(above.imag) > 1e-6 * np.abs(above)):
        mechanism = "collision"
    else:
        mechanism = "origin"
    return AlphaStar(float(lo), mechanism, a_inf, above, arm.modes)


def alpha_star_by_modes(links, max_modes: int, *, link=None, alpha_max=4.0) -> list[AlphaStar]:
    """α* of the arm of ``links`` with 1, 2, …, ``max_modes`` modes on every link.

    Parameters
    ----------
    links : sequence of BeamLink
        The arm (their own ``modes`` are replaced).
    max_modes : int
        Largest number of modes (at least 1).
    link : int, optional
        See :func:`critical_alpha`.
    alpha_max : float, optional
        See :func:`critical_alpha`.

    Returns
    -------
    list of AlphaStar
        One per number of modes, 1 first.
    """
    if isinstance(max_modes, bool) or not isinstance(max_modes, numbers.Integral) or max_modes < 1:
        raise InputError(f"max_modes = {max_modes!r} must be an integer ≥ 1")
    out = []
    for k in range(1, int(max_modes) + 1):
        arm = BeamArm.from_links([dataclasses.replace(lk, modes=k) for lk in links])
        out.append(critical_alpha(arm, link=link, alpha_max=alpha_max))
    return out
