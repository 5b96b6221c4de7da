r"""Zeros of a plant sampled through a zero-order hold: intrinsic and sampling zeros.

A continuous plant ẋ = A x + B u, y = C x + D u whose input is held constant over
each period T is, at the sampling instants, the discrete plant

.. math::

    x_{k+1} = \Phi x_k + \Gamma u_k, \quad y_k = C x_k + D u_k, \qquad
    \begin{pmatrix} \Phi & \Gamma \\ 0 & I \end{pmatrix}
    = \exp\!\left(\begin{pmatrix} A & B \\ 0 & 0 \end{pmatrix} T\right).

Its zeros (:func:`zerodyn.symbolic.zeros.linear_zeros` of (Φ, Γ, C, D)) come in two
kinds (Åström, Hagander and Sternby 1984):

* **intrinsic** zeros, one for each finite zero z of the continuous plant, tending to
  e^{zT} as T → 0 (so a minimum-phase continuous zero gives a stable one);
* **sampling** zeros, created by the hold: for a square plant with vector relative
  degree (r_1, …, r_m) there are Σ (r_i − 1) of them, tending as T → 0 to the roots
  of the Euler–Fröbenius polynomials B_{r_i} (:func:`euler_frobenius_roots`):
  −1 for r = 2, −2 ± √3 for r = 3, −9.899, −1, −0.101 for r = 4. For r ≥ 3 one of
  them lies outside the unit circle: the sampled plant is non-minimum phase, and an
  inverse of it (a deadbeat or exact-model-matching controller) is unstable, however
  well-behaved the continuous zeros are.

Each sampled zero is labelled by a minimum-distance assignment (``scipy.optimize.
linear_sum_assignment`` on |z − ℓ| / (1 + |ℓ|)) to the predicted small-T limits ℓ
(the e^{zT} and the Euler–Fröbenius roots); a zero left without a prediction is a
sampling zero with an unknown limit (NaN), as are all sampling zeros when the
relative degree of the linear plant is not defined. The labels are meant for small
T (T much shorter than the plant's time constants); for long periods the zeros move
far from their limits and the assignment says only which prediction is nearest.

References
----------
K. J. Åström, P. Hagander, J. Sternby, "Zeros of sampled systems", Automatica 20(1),
1984, 31–38 (the ZOH zeros, the limits, the Euler–Fröbenius polynomials).
T. Hagiwara, T. Yuasa, M. Araki, "Stability of the limiting zeros of sampled-data
systems with zero- and first-order holds", Int. J. Control 58(6), 1993 (MIMO plants
with a vector relative degree: the limits per output).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import InputError
from zerodyn.symbolic.zeros import LinearZeros, linear_zeros, system_matrices

__all__ = ["SampledZeros", "SAMPLED_KINDS", "euler_frobenius_polynomial",
           "euler_frobenius_roots", "linear_relative_degree", "sampled_zeros"]

#: The kinds of a sampled zero (``SampledZeros.kinds``).
SAMPLED_KINDS = {
    "intrinsic": "the image of a continuous zero z, tending to e^{zT} as T -> 0",
    "sampling": "created by the zero-order hold, tending to a root of an "
                "Euler-Frobenius polynomial as T -> 0",
}

_EPS = np.finfo(float).eps


def euler_frobenius_polynomial(r: int) -> np.ndarray:
    """Coefficients of the Euler–Fröbenius polynomial B_r, highest power first.

    B_r(z) = Σ_{k=1}^{r} A(r, k) z^(r−k) with the Eulerian numbers
    A(r, k) = Σ_{j=0}^{k} (−1)^j C(r+1, j) (k − j)^r: B_1 = 1, B_2 = z + 1,
    B_3 = z² + 4z + 1, B_4 = z³ + 11z² + 11z + 1. The polynomial is palindromic, so
    its roots come in pairs z, 1/z.

    Parameters
    ----------
    r : int
        The relative degree, r ≥ 1.

    Returns
    -------
    ndarray of int, shape (r,)
        The r coefficients (exact integers).

    Raises
    ------
    InputError
        ``r`` is not an integer ≥ 1.
    """
    if isinstance(r, bool) or not isinstance(r, numbers.Integral) or r < 1:
        raise InputError(f"r must be an integer ≥ 1 (a relative degree), got {r!r}")
    r = int(r)
    coeffs = [sum((-1) ** j * math.comb(r + 1, j) * (k - j) ** r for j in range(k + 1))
              for k in range(1, r + 1)]
    return np.array(coeffs, dtype=object if r > 20 else np.int64)


def euler_frobenius_roots(r: int) -> np.ndarray:
    """The roots of B_r: the T → 0 limits of the r − 1 sampling zeros of relative degree r.

    Parameters
    ----------
    r : int
        The relative degree, r ≥ 1.

    Returns
    -------
    ndarray, shape (r − 1,)
        Real, negative, in increasing order (B_r has only real negative simple roots).

    Examples
    --------
    >>> np.round(euler_frobenius_roots(4), 3)
    array([-9.899, -1.   , -0.101])
    """
    coeffs = np.asarray(euler_frobenius_polynomial(r), dtype=float)
    if coeffs.size == 1:
        return np.zeros(0)
    return np.sort(np.roots(coeffs).real)


def linear_relative_degree(A, B, C, D) -> tuple:
    """Per output, the relative degree of a linear system and its decoupling matrix.

    Parameters
    ----------
    A, B, C, D : ndarray
        Shapes (n, n), (n, m), (p, n), (p, m).

    Returns
    -------
    orders : tuple of int, length p
        r_i = 0 when row i of D is nonzero, else 1 + the first k with
        c_i A^k B ≠ 0 (None for an output the input never reaches), a row counting as
        zero when its norm is at most 100 n ε ‖c_i‖ ‖A‖^k ‖B‖.
    decoupling : ndarray, shape (p, m)
        Row i = c_i A^(r_i − 1) B (or d_i for r_i = 0); zero rows for outputs never
        reached.
    """
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    nA, nB = np.linalg.norm(A, 2) if n else 0.0, np.linalg.norm(B, 2) if n else 0.0
    orders, rows = [], []
    for i in range(p):
        if np.linalg.norm(D[i]) > 100 * max(n, 1) * _EPS * np.linalg.norm(
                np.concatenate([C[i], D[i]])):
            orders.append(0)
            rows.append(D[i])
            continue
        row, found = C[i], None
        for k in range(n):
            val = row @ B
            if np.linalg.norm(val) > 100 * n * _EPS * np.linalg.norm(C[i]) * nA ** k * nB:
                found = (k + 1, val)
                break
            row = row @ A
        orders.append(None if found is None else found[0])
        rows.append(np.zeros(m) if found is None else found[1])
    return tuple(orders), np.array(rows).reshape(p, m)


@dataclass(frozen=True)
class SampledZeros:
    """The zeros of a plant sampled through a zero-order hold, each with its kind.

    Attributes
    ----------
    zeros : ndarray of complex, shape (q,)
        The z-plane zeros of the sampled plant (a set: compare by matching).
    kinds : tuple of str, length q
        ``"intrinsic"`` or ``"sampling"`` (:data:`SAMPLED_KINDS`).
    limits : ndarray of complex, shape (q,)
        The predicted small-T value of each zero: e^{zT} of its continuous zero z for an
        intrinsic zero, the Euler–Fröbenius root for a sampling zero (NaN when unknown).
    continuous_zeros : ndarray of complex, shape (q,), 1/s
        For an intrinsic zero its continuous zero z, NaN for a sampling zero.
    error_bounds : ndarray, shape (q,)
        ε κ of each zero (see :class:`zerodyn.symbolic.zeros.LinearZeros`).
    sampling_period : float, s
        T.
    orders : tuple
        The relative degree of each output of the linear plant (None: never reached).
    has_vector_relative_degree : bool
        Square with a nonsingular decoupling matrix: the sampling zeros' limits are
        known.
    discrete : control.StateSpace
        (Φ, Γ, C, D) with ``dt = T`` and the plant's signal names.
    continuous : LinearZeros
        The zeros of the continuous plant.
    point : ndarray, shape (n,), or None
        The state of the linearisation (None for a linear plant).
    message : str
        One line: the zeros by kind and whether the sampled inverse is stable.
    """

    zeros: np.ndarray
    kinds: tuple
    limits: np.ndarray
    continuous_zeros: np.ndarray
    error_bounds: np.ndarray
    sampling_period: float
    orders: tuple
    has_vector_relative_degree: bool
    discrete: object
    continuous: LinearZeros
    point: np.ndarray | None
    message: str

    @property
    def intrinsic_zeros(self) -> np.ndarray:
        """The zeros labelled intrinsic, shape (q_i,), complex."""
        return self.zeros[[k == "intrinsic" for k in self.kinds]]

    @property
    def sampling_zeros(self) -> np.ndarray:
        """The zeros labelled sampling, shape (q_s,), complex."""
        return self.zeros[[k == "sampling" for k in self.kinds]]

    @property
    def inverse_is_stable(self) -> bool:
        """Every zero lies strictly inside the unit circle (the sampled plant is
        minimum phase, so its inverse is stable)."""
        return bool(np.all(np.abs(self.zeros) < 1.0))

    def __str__(self) -> str:
        return self.message

    def to_pandas(self):
        """One row per zero: real, imag, modulus, kind, limit (real, imag), continuous zero.

        Returns
        -------
        pandas.DataFrame
            Columns ``real``, ``imag``, ``modulus``, ``kind``, ``limit_real``,
            ``limit_imag``, ``continuous_real``, ``continuous_imag`` (1/s),
            ``error_bound``.
        """
        import pandas as pd

        return pd.DataFrame(dict(real=self.zeros.real, imag=self.zeros.imag,
                                 modulus=np.abs(self.zeros), kind=list(self.kinds),
                                 limit_real=self.limits.real, limit_imag=self.limits.imag,
                                 continuous_real=self.continuous_zeros.real,
                                 continuous_imag=self.continuous_zeros.imag,
                                 error_bound=self.error_bounds))


def _period(value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
            not (np.isfinite(float(value)) and float(value) > 0):
        raise InputError(f"sampling_period must be a positive finite number of seconds, "
                         f"got {value!r}")
    return float(value)


def _plant(system, point, input, params):
    """(A, B, C, D, names, point) of a linear plant or of a system's linearisation."""
    if hasattr(system, "linear_matrices") and hasattr(system, "states"):
        if point is None:
            raise InputError("point: a nonlinear system is sampled at its linearisation; "
                             f"give point (n = {system.nstates} values, e.g. an "
                             "equilibrium)")
        A, B, C, D, _ = system.linear_matrices(point, input=input, params=params)
        names = dict(states=[str(s) for s in system.states], inputs=list(system.inputs),
                     outputs=list(system.outputs))
        return A, B, C, D, names, system._point(point)
    if point is not None or input is not None or params is not None:
        raise InputError("point: a linear plant has no point, input or params to "
                         "linearise at; pass them only with a ControlAffineSystem")
    dt = getattr(system, "dt", 0)
    if dt not in (0, None):
        raise InputError(f"system: expected a continuous-time plant (dt = 0), got dt = "
                         f"{dt!r}")
    A, B, C, D = system_matrices(system)
    names = {}
    for key, attr, size in (("states", "state_labels", A.shape[0]),
                            ("inputs", "input_labels", B.shape[1]),
                            ("outputs", "output_labels", C.shape[0])):
        labels = list(getattr(system, attr, None) or [])
        if len(labels) == size:          # a transfer function has no state names
            names[key] = labels
    return A, B, C, D, names, None


def _assign(zeros, limits):
    """Index of the limit assigned to each zero (−1: none), least total relative distance."""
    from scipy.optimize import linear_sum_assignment

    out = np.full(zeros.size, -1)
    if zeros.size and limits.size:
        cost = np.abs(zeros[:, None] - limits[None, :]) / (1.0 + np.abs(limits[None, :]))
        rows, cols = linear_sum_assignment(cost)
        out[rows] = cols
    return out


def sampled_zeros(system, sampling_period, point=None, *, input=None, params=None
                  ) -> SampledZeros:
    """The zeros of a plant under a zero-order hold, labelled intrinsic or sampling.

    Parameters
    ----------
    system : control.StateSpace, control.TransferFunction, tuple (A, B, C, D), or
        ControlAffineSystem
        A continuous-time linear plant, or a control-affine system sampled at its
        linearisation at ``point``.
    sampling_period : float, s
        T, the hold period.
    point : array_like, shape (n,), or Mapping, optional
        The state of the linearisation (required for a ControlAffineSystem, refused for
        a linear plant).
    input : array_like, shape (m,), optional, keyword-only
        The input u0 held at the point (default zeros).
    params : Mapping, optional, keyword-only
        Parameter values of a ControlAffineSystem.

    Returns
    -------
    SampledZeros
        ``zeros`` (z-plane), ``kinds``, ``limits`` (T → 0), ``inverse_is_stable``.

    Raises
    ------
    InputError
        A sampling period that is not a positive finite number, a discrete-time
        plant, a point missing or given where none applies.

    References
    ----------
    Åström, Hagander and Sternby (1984); Hagiwara, Yuasa and Araki (1993).

    Examples
    --------
    >>> import control
    >>> res = sampled_zeros(control.tf([1], [1, 3, 3, 1]), 0.01)   # 1/(s + 1)^3
    >>> res.kinds
    ('sampling', 'sampling')
    >>> bool(res.inverse_is_stable)
    False
    """
    import control
    from scipy.linalg import expm

    T = _period(sampling_period)
    A, B, C, D, names, x0 = _plant(system, point, input, params)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A, B
    E = expm(big * T)
    Phi, Gamma = E[:n, :n], E[:n, n:]
    cont = linear_zeros((A, B, C, D))
    disc = linear_zeros((Phi, Gamma, C, D), discrete=True)
    orders, dec = linear_relative_degree(A, B, C, D)
    square = p == m and None not in orders
    vector = bool(square and np.linalg.svd(dec, compute_uv=False)[-1]
                  > 100 * max(n, 1) * _EPS * max(np.linalg.norm(dec, 2), 1e-300))
    intrinsic = np.exp(cont.transmission_zeros * T)
    ef = np.concatenate([euler_frobenius_roots(r) for r in orders if r]) if vector \
        and any(orders) else np.zeros(0)
    limits_all = np.concatenate([intrinsic, ef]).astype(complex)
    which = _assign(disc.zeros, limits_all)
    kinds, limits, czeros = [], [], []
    ctz = cont.transmission_zeros
    for j in which:
        if 0 <= j < intrinsic.size:
            kinds.append("intrinsic")
            limits.append(limits_all[j])
            czeros.append(ctz[j])
        else:
            kinds.append("sampling")
            limits.append(limits_all[j] if j >= 0 else np.nan)
            czeros.append(np.nan)
    predicted = limits_all.size
    inside = bool(np.all(np.abs(disc.zeros) < 1.0))
    counts = f"{kinds.count('intrinsic')} intrinsic, {kinds.count('sampling')} sampling"
    extra = ""
    if disc.zeros.size != predicted:
        extra = (f"; {predicted} predicted from the continuous zeros and the relative "
                 f"degree {orders}" + ("" if vector else " (not a vector relative degree: "
                                       "the sampling zeros' limits are unknown)"))
    unstable = [z for z in disc.zeros if abs(z) >= 1.0]
    message = (f"{disc.zeros.size} zeros of the plant sampled every {T:.6g} s ({counts})"
               + extra + ": " + ("all inside the unit circle, the sampled inverse is stable"
                                 if inside else f"{len(unstable)} on or outside the unit "
                                 "circle, the sampled inverse is unstable"))
    discrete = control.ss(Phi, Gamma, C, D, T, **names)
    return SampledZeros(zeros=disc.zeros, kinds=tuple(kinds),
                        limits=np.array(limits, complex).reshape(-1),
                        continuous_zeros=np.array(czeros, complex).reshape(-1),
                        error_bounds=disc.error_bounds, sampling_period=T,
                        orders=orders, has_vector_relative_degree=vector,
                        discrete=discrete, continuous=cont, point=x0, message=message)
