"""Numerical routines of the analysis that stand in for library ones, each tested
against the library it replaces.

* :func:`expm_batch`: exp of a stack of small matrices in one vectorised computation
  (``scipy.linalg.expm`` takes stacks too, and is slower on the study's sizes:
  ``benchmarks/bench_expm.py``);
* :class:`NotAKnotSpline` and :func:`solve_tridiagonal`: the cubic spline of
  ``scipy.interpolate.CubicSpline`` with its default end conditions, written here so
  that the warm path does not import :mod:`scipy.interpolate` (about 0.4 s);
* :func:`integrate_affine`: ż = A(t) z + b(t) by exponential (Magnus) steps, the
  reference motion z*(t) of the zero-dynamics study.

Tests: ``tests/test_numerics.py`` compares each with scipy (``expm``,
``CubicSpline``, ``solve_banded``, DOP853).
"""

from __future__ import annotations

import math

import numpy as np

from zerodyn.errors import ZeroDynamicsError

__all__ = ["expm_batch", "NotAKnotSpline", "solve_tridiagonal", "integrate_affine"]


#: Taylor degree and norm bound of :func:`expm_batch`: after scaling every matrix to
#: ‖X‖₁ ≤ 1/2 the truncated series has relative error below 0.5¹⁴/14! ≈ 7e-16.
_TAYLOR_DEGREE, _TAYLOR_NORM = 13, 0.5


def expm_batch(A) -> np.ndarray:
    """exp(A) of a stack of small matrices in one vectorised computation.

    Scaling and squaring with a Taylor polynomial: each matrix is divided by 2^s so
    that ‖A/2^s‖₁ ≤ 1/2, the degree-13 Taylor polynomial is evaluated for the whole
    stack at once by the Paterson–Stockmeyer scheme (6 matrix products instead of
    Horner's 13), and each result is squared s times (its own s). The truncation error is below the rounding of double precision; the result
    agrees with ``scipy.linalg.expm`` to rounding (a test compares them). Meant for
    the many small exponentials of the zero-dynamics study, where one call per
    matrix would cost far more than the arithmetic.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        A stack of square matrices.

    Returns
    -------
    ndarray, shape (..., n, n)
        exp of each matrix of the stack.

    Raises
    ------
    ValueError
        If ``A`` is not a stack of square matrices.
    """
    A = np.asarray(A, float)
    shape = A.shape
    if A.ndim < 2 or shape[-1] != shape[-2]:
        raise ValueError(f"A must be a stack of square matrices, got shape {shape}")
    X = A.reshape((-1,) + shape[-2:])
    norms = np.abs(X).sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        s = np.maximum(0, np.ceil(np.log2(np.maximum(norms, 1e-300) / _TAYLOR_NORM)))
    s = np.where(np.isfinite(s), s, 0).astype(int)
    X = X / np.exp2(s)[:, None, None]
    # Paterson–Stockmeyer: with X², X³, X⁴ the polynomial is B0 + X⁴(B1 + X⁴(B2 + X⁴B3)),
    # B_j = Σ_{i<4} c_{4j+i} Xⁱ: 6 products per matrix instead of Horner's 13
    c = [1.0 / math.factorial(k) for k in range(_TAYLOR_DEGREE + 1)]
    X2 = X @ X
    powers = (X, X2, X2 @ X)
    X4 = X2 @ X2
    diagonal = np.arange(shape[-1])

    def block(j):                       # B_j, its identity term added on the diagonal
        B = c[4 * j + 1] * powers[0]
        for i in (2, 3):
            if 4 * j + i <= _TAYLOR_DEGREE:
                B += c[4 * j + i] * powers[i - 1]
        B[:, diagonal, diagonal] += c[4 * j]
        return B

    E = block(3)
    for j in (2, 1, 0):
        E = X4 @ E
        E += block(j)
    for level in range(int(s.max(initial=0))):
        square = s > level
        E[square] = E[square] @ E[square]
    return E.reshape(shape)


#: Exponential steps of the first and of the largest batch of :func:`integrate_affine`
#: (a batch is integrated before the next is computed, so a run-away stops early;
#: each batch is twice the previous one up to the largest).
_FIRST_CHUNK_STEPS, _CHUNK_STEPS = 128, 4096


def integrate_affine(times, A, b, *, substeps: int | None = None,
                     bound: float | None = None, bounded: int | None = None):
    """z(t) on the grid of ż = A(t) z + b(t), z(t0) = 0, with A, b cubic-interpolated.

    Exponential steps, ``substeps`` per grid interval (default: enough that
    h·ρ ≤ 1/2 with ρ the largest spectral radius of A on the grid, i.e. a step of
    at most 1/(4π) of the fastest mode's period). On a step of length h from
    t_k, A is replaced by the fourth-order Magnus average
    Ā = (A₁ + A₂)/2 + √3 h/12 [A₂, A₁] (A₁, A₂ at the two Gauss points), and the
    forcing — a cubic polynomial b(t_k + τ) = Σ c_j τʲ on each interval of the spline
    — is integrated exactly: with y = [z; 1; τ; τ²/2; τ³/6], ẏ = M y and
    M = [[Ā, c₀, c₁, 2c₂, 6c₃], [0, shift]], so y(t_k + h) = exp(M h) y(t_k) (Van
    Loan's construction). A frozen oscillation is propagated exactly whatever its
    frequency and a fast-oscillating response to the forcing costs no accuracy; the
    error comes from how A varies within a step, fourth order in h (a test compares
    the result with DOP853 at rtol 1e-12 on the same interpolants: 1e-6 of max |z|
    for the paper's arm with the default steps). The exponentials are computed in
    batches (:func:`expm_batch`) of 128 steps, then twice as many each time up to
    4,096, each batch integrated before the next is computed, so that a ``bound`` stops a run-away without the cost of
    the rest of the grid.

    Parameters
    ----------
    times : ndarray, shape (N,), s
        The grid, increasing; z(times[0]) = 0.
    A : ndarray, shape (N, nz, nz)
        A(t) on the grid.
    b : ndarray, shape (N, nz)
        b(t) on the grid.
    substeps : int, optional, keyword-only
        Exponential steps per grid interval (default: ⌈2 ρ h⌉, at least 1).
    bound : float, optional, keyword-only
        Stop, with :class:`~zerodyn.errors.ZeroDynamicsError`, at the first grid time
        where a component of ``z[:bounded]`` exceeds ``bound`` in magnitude.
    bounded : int, optional, keyword-only
        How many leading components ``bound`` applies to (default all).

    Returns
    -------
    ndarray, shape (N, nz)
        z on the grid.

    Raises
    ------
    ZeroDynamicsError
        If z leaves the floating-point range (a run-away zero dynamics), or exceeds
        ``bound``.
    """
    nz = b.shape[1]
    if substeps is None:
        with np.errstate(invalid="ignore"):
            rho = np.max(np.abs(np.linalg.eigvals(A)), initial=0.0)
        substeps = int(np.clip(np.ceil(2.0 * rho * np.max(np.diff(times))), 1, 10_000)
                       ) if np.isfinite(rho) else 1
    As = NotAKnotSpline(times, A)
    bs = NotAKnotSpline(times, b)
    g = np.sqrt(3.0) / 6.0
    z = np.zeros((times.size, nz))
    y = np.zeros(nz + 1)
    y[nz] = 1.0
    watched = nz if bounded is None else bounded
    first, chunk = 0, min(_FIRST_CHUNK_STEPS, _CHUNK_STEPS)
    while first < times.size - 1:
        per_chunk = max(1, chunk // substeps)        # grid intervals of this batch
        chunk = min(2 * chunk, _CHUNK_STEPS)
        grid = times[first:min(first + per_chunk, times.size - 1) + 1]
        starts = (grid[:-1, None] + np.diff(grid)[:, None]
                  * (np.arange(substeps) / substeps)[None, :]).reshape(-1)
        h = np.repeat(np.diff(grid) / substeps, substeps)
        A1, A2 = As(starts + (0.5 - g) * h), As(starts + (0.5 + g) * h)
        hh = h[:, None, None]
        M = np.zeros((starts.size, nz + 4, nz + 4))
        M[:, :nz, :nz] = 0.5 * (A1 + A2) + (np.sqrt(3.0) / 12.0) * hh * (A2 @ A1 - A1 @ A2)
        for j in range(4):                  # b's Taylor coefficients at the step start
            M[:, :nz, nz + j] = bs(starts, j)
        M[:, nz + np.arange(1, 4), nz + np.arange(3)] = 1.0
        with np.errstate(over="ignore", invalid="ignore"):   # a run-away is reported
            steps = expm_batch(M * hh)[:, :nz + 1, :nz + 1]
            for i in range(grid.size - 1):
                for k in range(substeps):
                    y = steps[i * substeps + k] @ y
                t = grid[i + 1]
                z[first + i + 1] = y[:nz]
                if not np.all(np.isfinite(y)):
                    raise ZeroDynamicsError(f"integrating the zero dynamics failed: z is "
                                            f"not finite at t = {t:.6g} s")
                if bound is not None and np.max(np.abs(y[:watched])) > bound:
                    raise ZeroDynamicsError(
                        f"an internal coordinate of z* exceeds {bound:g} in magnitude at "
                        f"t = {t:.6g} s")
        first += grid.size - 1
    return z


def solve_tridiagonal(lower, diag, upper, rhs):
    """x with T x = rhs for the tridiagonal T (Thomas algorithm, no pivoting).

    Parameters
    ----------
    lower, upper : ndarray, shape (n − 1,)
        T[i + 1, i] and T[i, i + 1].
    diag : ndarray, shape (n,)
        T[i, i].
    rhs : ndarray, shape (n, k)
        The right-hand sides.

    Returns
    -------
    ndarray, shape (n, k)
        The solutions.
    """
    n = diag.size
    c = np.empty(n - 1)
    d = np.empty_like(rhs)
    c[0] = upper[0] / diag[0]
    d[0] = rhs[0] / diag[0]
    for i in range(1, n):
        denom = diag[i] - lower[i - 1] * c[i - 1]
        if i < n - 1:
            c[i] = upper[i] / denom
        d[i] = (rhs[i] - lower[i - 1] * d[i - 1]) / denom
    for i in range(n - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d


class NotAKnotSpline:
    """The cubic interpolating spline with not-a-knot end conditions on a grid.

    The same spline as ``scipy.interpolate.CubicSpline(x, y, axis=0)`` (its default
    boundary condition; a test compares the two), written here so that the study does
    not import :mod:`scipy.interpolate` (about 0.4 s of import, mostly scipy.special and
    scipy.optimize, that the rest of the warm path does not need). The first
    derivatives s at the knots solve the tridiagonal system of C² continuity, closed by
    continuity of the third derivative at the second and the second-to-last knot
    (de Boor, *A Practical Guide to Splines*, ch. IV), solved by elimination without
    pivoting (:func:`solve_tridiagonal`: the inner rows are diagonally dominant, and
    eliminating the first row leaves the second one so); two knots give the line and
    three the parabola through them.

    Calling ``spline(t, nu=0)`` gives the ``nu``-th derivative (0–3) at the times
    ``t`` (shape (M,)), an array of shape (M, ...).

    Parameters
    ----------
    x : ndarray, shape (N,), increasing
        The knots.
    y : ndarray, shape (N, ...)
        The values at the knots (any trailing shape).
    """

    def __init__(self, x, y):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        n = x.size
        shape = y.shape[1:]
        y2 = y.reshape(n, -1)
        dx = np.diff(x)[:, None]
        slope = np.diff(y2, axis=0) / dx
        if n == 2:
            s = np.vstack([slope, slope])
        elif n == 3:                       # the parabola through the three points
            curv = (slope[1] - slope[0]) / (x[2] - x[0])
            s = np.vstack([slope[0] - curv * dx[0], slope[0] + curv * dx[0],
                           slope[1] + curv * dx[1]])
        else:
            d = dx[:, 0]
            A = np.zeros((3, n))            # banded: upper, main, lower diagonal
            rhs = np.empty((n, y2.shape[1]))
            A[1, 1:-1] = 2.0 * (d[:-1] + d[1:])
            A[0, 2:] = d[:-1]
            A[2, :-2] = d[1:]
            rhs[1:-1] = 3.0 * (dx[1:] * slope[:-1] + dx[:-1] * slope[1:])
            first, last = x[2] - x[0], x[-1] - x[-3]
            A[1, 0], A[0, 1] = d[1], first
            rhs[0] = ((d[0] + 2.0 * first) * d[1] * slope[0] + d[0] ** 2 * slope[1]) / first
            A[1, -1], A[2, -2] = d[-2], last
            rhs[-1] = (d[-1] ** 2 * slope[-2] + (2.0 * last + d[-1]) * d[-2] * slope[-1]
                       ) / last
            s = solve_tridiagonal(A[2, :-1], A[1], A[0, 1:], rhs)
        t = (s[:-1] + s[1:] - 2.0 * slope) / dx
        # on [x_i, x_i+1]: y = c0 + c1 τ + c2 τ² + c3 τ³ with τ = t − x_i
        self._c = (y2[:-1], s[:-1], (slope - s[:-1]) / dx - t, t / dx)
        self._x, self._shape = x, shape

    def __call__(self, t, nu: int = 0):
        t = np.asarray(t, float)
        i = np.clip(np.searchsorted(self._x, t, side="right") - 1, 0, self._x.size - 2)
        tau = (t - self._x[i])[:, None]
        c0, c1, c2, c3 = (c[i] for c in self._c)
        if nu == 0:
            v = c0 + tau * (c1 + tau * (c2 + tau * c3))
        elif nu == 1:
            v = c1 + tau * (2.0 * c2 + 3.0 * tau * c3)
        elif nu == 2:
            v = 2.0 * c2 + 6.0 * tau * c3
        elif nu == 3:
            v = 6.0 * c3 + 0.0 * tau
        else:
            raise ValueError(f"nu = {nu} is not one of 0, 1, 2, 3")
        return v.reshape((t.size, *self._shape))
