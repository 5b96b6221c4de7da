r"""Relative degree, normal form and zero dynamics of control-affine systems.

The systems handled here are control-affine,

.. math::

    \dot x = f(x) + G(x)\,u, \qquad y = h(x),

with state ``x`` of length n, input ``u`` of length m and output ``y`` of
length p (p = m, the square case, for the zero dynamics).

Conventions shared by every function of this module
---------------------------------------------------
``f`` : sympy column, shape (n, 1)
    Drift vector field. A plain sequence of n expressions is accepted.
``G`` : sympy Matrix, shape (n, m)
    Input matrix; column j is the input vector field g_j.
``h`` : sympy column, shape (p, 1)
    Outputs. A single expression counts as one output.
``x`` : sequence of n sympy symbols
    The states, in the order used by ``f`` and ``G``. Functions of time
    (``dynamicsymbols``) work as well.

Every other free symbol is a constant parameter. Generic properties ("this
expression is identically zero", "this matrix has full rank") are decided
numerically at seeded random points, never by :func:`sympy.simplify`: the
expressions are compiled with common-subexpression elimination and evaluated
with :mod:`mpmath` at ``dps`` significant digits, so exact cancellations leave
residues near ``10**-dps`` while genuinely nonzero values stay of order one.
States are drawn from U(-1, 1) and parameters from U(0.5, 1.5) unless fixed
through ``params``. Coefficients should be exact (integers, ``Rational``):
a float such as ``0.1`` that is meant to cancel against ``1/10`` leaves a
residue of 1e-17, which is rightly reported as nonzero.

No function here simplifies large expressions; results are plain
``ImmutableMatrix`` objects ready for :func:`sympy.cse` and code generation.
Only :func:`zero_dynamics` has an opt-in ``simplify`` flag, meant for small
systems.

References
----------
The docstrings below cite these two books by author and year.

* A. Isidori, *Nonlinear Control Systems*, 3rd ed., Springer, 1995:
  Sec. 4.1 (relative degree, normal form), Sec. 4.3 (zero dynamics),
  Sec. 4.5 (output tracking), Sec. 5.1 (vector relative degree, decoupling
  matrix and normal form of multivariable systems).
* H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall, 2002,
  Sec. 13.2 (input-output linearisation, zero dynamics).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import mpmath
import numpy as np
import sympy as sp
from sympy.matrices import MatrixBase

from zerodyn.errors import InputError

__all__ = [
    "DiffeomorphismCheck",
    "GenericPoints",
    "NormalFormCoordinates",
    "RelativeDegree",
    "ZeroDynamics",
    "ZeroDynamicsLinearization",
    "check_local_diffeomorphism",
    "decoupling_matrix",
    "evaluate_at_points",
    "lie_derivative",
    "lie_row",
    "linearize_zero_dynamics",
    "normal_form_coordinates",
    "numeric_singular_values",
    "rank_at_points",
    "real_if_close",
    "relative_degree",
    "solve_linear",
    "zero_dynamics",
    "zero_dynamics_jacobian",
]

_STATE_RANGE = (-1.0, 1.0)
_PARAMETER_RANGE = (0.5, 1.5)
# Singular values below this fraction of the largest one count as zero when a
# rank is estimated; entries are evaluated in extended precision, so an exact
# rank drop shows up near 1e-16 (float rounding of the entries), far below it.
_RANK_RTOL = 1e-9
_COORDINATES = ("eta", "state")


# --------------------------------------------------------------------------
# Result objects
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class RelativeDegree:
    """Vector relative degree of ``y = h(x)`` for ``x' = f(x) + G(x) u``.

    Attributes
    ----------
    orders : tuple of int, length p
        r_i, the smallest k such that the row L_G L_f^(k-1) h_i is not
        identically zero.
    decoupling_matrix : sympy.ImmutableMatrix, shape (p, m)
        A(x); row i is L_G L_f^(r_i - 1) h_i.
    drift : sympy.ImmutableMatrix, shape (p, 1)
        b(x); entry i is L_f^(r_i) h_i, so that y_i^(r_i) = b_i + A_i u.
    output_derivatives : tuple of tuple of sympy.Expr
        Entry i is (h_i, L_f h_i, ..., L_f^(r_i - 1) h_i), the normal-form
        coordinates belonging to output i.
    generic_rank : int
        Rank of A(x) at random points (its rank on an open dense set).
    rank_at_point : int or None
        Rank of A at the ``point`` given to :func:`relative_degree`, or None.

    References
    ----------
    Isidori (1995), Sec. 4.1 (SISO) and Sec. 5.1 (vector relative degree).
    """

    orders: tuple[int, ...]
    decoupling_matrix: sp.ImmutableMatrix
    drift: sp.ImmutableMatrix
    output_derivatives: tuple[tuple[sp.Expr, ...], ...]
    generic_rank: int
    rank_at_point: int | None

    @property
    def total(self) -> int:
        """Sum of the orders, the dimension of the output coordinates ξ."""
        return sum(self.orders)

    @property
    def is_well_defined(self) -> bool:
        """True when A has full row rank generically and at the given point.

        Only then is the vector relative degree defined in the sense of
        Isidori (1995, Sec. 5.1) and the zero dynamics unique.
        """
        p = len(self.orders)
        return self.generic_rank == p and self.rank_at_point in (None, p)


@dataclass(frozen=True)
class NormalFormCoordinates:
    """Coordinates (ξ, η) of the normal form.

    Attributes
    ----------
    states : tuple of sympy.Symbol, length n
    orders : tuple of int, length p
    xi : sympy.ImmutableMatrix, shape (sum(orders), 1)
        [h_1, L_f h_1, ..., L_f^(r_1-1) h_1, h_2, ...].
    eta : sympy.ImmutableMatrix, shape (n - sum(orders), 1) or (0, 1)
        The user-supplied complement η(x).

    References
    ----------
    Isidori (1995), Sec. 4.1 and Sec. 5.1.
    """

    states: tuple[sp.Symbol, ...]
    orders: tuple[int, ...]
    xi: sp.ImmutableMatrix
    eta: sp.ImmutableMatrix

    @property
    def mapping(self) -> sp.ImmutableMatrix:
        """The stacked map x ↦ (ξ, η), shape (sum(orders) + len(eta), 1)."""
        return sp.ImmutableMatrix.vstack(self.xi, self.eta)


@dataclass(frozen=True)
class DiffeomorphismCheck:
    """Numerical test that a coordinate map is a local diffeomorphism.

    Attributes
    ----------
    jacobian : ndarray, shape (n, n)
        ∂Φ/∂x at the point.
    singular_values : ndarray, shape (n,)
        In decreasing order.
    smallest_singular_value : float
    condition_number : float
        Largest over smallest singular value (inf when singular).
    is_local_diffeomorphism : bool
        smallest_singular_value > tol * largest singular value.
    """

    jacobian: np.ndarray
    singular_values: np.ndarray
    smallest_singular_value: float
    condition_number: float
    is_local_diffeomorphism: bool


@dataclass(frozen=True)
class ZeroDynamics:
    """Zero dynamics (or tracking dynamics) of a square control-affine system.

    The input ``input`` keeps the state on the manifold ξ(x) = ξ_d; along
    it the complement η evolves as ``rhs`` = L_f η + L_G η · u*.

    Attributes
    ----------
    states : tuple of sympy.Symbol, length n
    orders : tuple of int, length m
    xi : sympy.ImmutableMatrix, shape (sum(orders), 1)
        Output coordinates ξ(x).
    xi_reference : sympy.ImmutableMatrix, shape (sum(orders), 1)
        ξ_d: zeros for the zero dynamics, (y_d, ..., y_d^(r_i - 1)) stacked
        per output when tracking.
    eta : sympy.ImmutableMatrix, shape (k, 1), k = n - sum(orders)
        Complement coordinates η(x).
    input : sympy.ImmutableMatrix, shape (m, 1)
        u*(x) = A(x)^-1 (v - b(x)), v = (y_d,1^(r_1), ..., y_d,m^(r_m))
        (v = 0 for the zero dynamics).
    rhs : sympy.ImmutableMatrix, shape (k, 1)
        η' = L_f η + L_G η · u*, as a function of x (meaningful on the
        manifold ξ(x) = ξ_d).
    decoupling_matrix : sympy.ImmutableMatrix, shape (m, m)
        A(x).
    drift : sympy.ImmutableMatrix, shape (m, 1)
        b(x).
    reference : sympy.ImmutableMatrix, shape (m, 1)
        v, the highest derivatives of the desired outputs.
    eta_symbols : tuple of sympy.Symbol or None
        Names of the η coordinates, when an inverse map is known.
    inverse : Mapping or None
        x_j ↦ expression in ``eta_symbols`` (and reference symbols) that
        parametrises the manifold.
    input_eta : sympy.ImmutableMatrix, shape (m, 1), or None
        u* on the manifold, in η.
    rhs_eta : sympy.ImmutableMatrix, shape (k, 1), or None
        The zero dynamics η' = q(ξ_d, η) in η.

    References
    ----------
    Isidori (1995), Sec. 4.3 (zero dynamics) and Sec. 4.5 (tracking).
    """

    states: tuple[sp.Symbol, ...]
    orders: tuple[int, ...]
    xi: sp.ImmutableMatrix
    xi_reference: sp.ImmutableMatrix
    eta: sp.ImmutableMatrix
    input: sp.ImmutableMatrix
    rhs: sp.ImmutableMatrix
    decoupling_matrix: sp.ImmutableMatrix
    drift: sp.ImmutableMatrix
    reference: sp.ImmutableMatrix
    eta_symbols: tuple[sp.Symbol, ...] | None
    inverse: Mapping[sp.Symbol, sp.Expr] | None
    input_eta: sp.ImmutableMatrix | None
    rhs_eta: sp.ImmutableMatrix | None

    @property
    def dimension(self) -> int:
        """k = n - sum(orders), the order of the zero dynamics."""
        return self.eta.rows

    @property
    def manifold(self) -> sp.ImmutableMatrix:
        """ξ(x) - ξ_d, shape (sum(orders), 1); zero on the manifold."""
        return self.xi - self.xi_reference


@dataclass(frozen=True)
class ZeroDynamicsLinearization:
    """Jacobian of the zero dynamics with respect to η at one point.

    Attributes
    ----------
    coordinates : {"eta", "state"}
        How the point was given and the Jacobian obtained.
    matrix : ndarray, shape (k, k)
        ∂q/∂η at the point (real when the imaginary part vanishes).
    eigenvalues : ndarray of complex, shape (k,)
    rhs_value : ndarray, shape (k,)
        η' at the point; zero at an equilibrium.
    manifold_residual : float
        max |ξ(x) - ξ_d| at the point: how well it lies on the manifold.
    """

    coordinates: str
    matrix: np.ndarray
    eigenvalues: np.ndarray
    rhs_value: np.ndarray
    manifold_residual: float


# --------------------------------------------------------------------------
# Input normalisation and numerical evaluation
# --------------------------------------------------------------------------


def _states(x) -> tuple:
    states = tuple(sp.sympify(s) for s in x)
    if len(set(states)) != len(states):
        raise InputError(f"the states {states} contain duplicates")
    return states


def _column(v, name: str) -> sp.ImmutableMatrix:
    if isinstance(v, MatrixBase):
        if v.rows > 1 and v.cols > 1:
            raise InputError(f"{name} must be a vector, got shape {v.shape}")
        return sp.ImmutableMatrix(len(v), 1, list(v))
    if isinstance(v, (list, tuple)):
        return sp.ImmutableMatrix(len(v), 1, [sp.sympify(e) for e in v])
    return sp.ImmutableMatrix([[sp.sympify(v)]])


def _fields(v, n: int, name: str) -> sp.ImmutableMatrix:
    matrix = sp.ImmutableMatrix(v)
    if matrix.rows != n:
        raise InputError(f"{name} must have n = {n} rows, got shape {matrix.shape}")
    return matrix


def lie_row(phi, fields: sp.ImmutableMatrix, states) -> list:
    """The Lie derivatives of a scalar along each column of a matrix of fields.

    Parameters
    ----------
    phi : sympy.Expr
        The scalar function φ of ``states``.
    fields : sympy.ImmutableMatrix, shape (n, k)
        Vector fields f_1 … f_k as columns, in the coordinates ``states``.
    states : sequence of n sympy.Symbol
        The coordinates.

    Returns
    -------
    list of k sympy.Expr
        [L_{f_j} φ], the gradient of φ taken once for all columns.
    """
    grad = [phi.diff(s) for s in states]
    return [
        sp.Add(*[g * c for g, c in zip(grad, fields.col(j)) if g != 0 and c != 0])
        for j in range(fields.cols)
    ]


def _params(params) -> dict:
    return {} if params is None else {sp.sympify(k): float(v) for k, v in params.items()}


def _other_symbols(exprs, states) -> set:
    """Free symbols of ``exprs`` other than the states (and their arguments)."""
    dummies = {s: sp.Dummy() for s in states}
    found = set()
    for e in exprs:
        found |= sp.sympify(e).xreplace(dummies).free_symbols
    return found - set(dummies.values())


def evaluate_at_points(exprs, variables, rows, dps: int) -> np.ndarray:
    """Values of expressions at points, in extended precision; NaN where undefined.

    Parameters
    ----------
    exprs : sequence of sympy.Expr
        The expressions to evaluate.
    variables : sequence of sympy.Symbol
        The symbols the columns of ``rows`` give values to.
    rows : array_like, shape (P, len(variables))
        One point per row.
    dps : int
        Decimal digits of the mpmath evaluation.

    Returns
    -------
    ndarray of complex, shape (P, len(exprs))

    Raises
    ------
    ValueError
        A free symbol of ``exprs`` is not among ``variables``.
    """
    exprs = list(exprs)
    out = np.full((len(rows), len(exprs)), np.nan + 0j)
    if not exprs:
        return out
    fn = sp.lambdify(list(variables), exprs, modules="mpmath", cse=True)
    with mpmath.workdps(dps):
        for i, row in enumerate(rows):
            try:
                values = fn(*[mpmath.mpf(float(v)) for v in row])
            except NameError as err:
                raise InputError(f"no numeric value given for a symbol ({err})") from None
            except (ZeroDivisionError, ValueError, OverflowError):
                continue
            out[i] = [complex(v) for v in values]
    return out


def real_if_close(a: np.ndarray) -> np.ndarray:
    """The real part of a complex array whose imaginary parts are rounding
    (≤ 1e-12 of 1 + |real|), else the array unchanged.

    Parameters
    ----------
    a : ndarray
        A complex (or real) array.

    Returns
    -------
    ndarray
        Real and contiguous when every imaginary part is rounding (or ``a`` is
        empty); otherwise ``a`` itself.
    """
    if a.size == 0 or np.all(np.abs(a.imag) <= 1e-12 * (1.0 + np.abs(a.real))):
        return np.ascontiguousarray(a.real)
    return a


def _rank(singular_values: np.ndarray, tol: float, atol: float) -> int:
    """Number of singular values above max(atol, tol * largest)."""
    if singular_values.size == 0:
        return 0
    return int(np.sum(singular_values > max(atol, tol * singular_values[0])))


def _point_values(point, order, params) -> tuple[tuple, list]:
    """(variables, values) from a mapping or an array aligned with ``order``."""
    if isinstance(point, Mapping):
        values = {sp.sympify(k): float(v) for k, v in point.items()}
    else:
        array = np.asarray(point, dtype=float).reshape(-1)
        if array.size != len(order):
            raise InputError(f"point must have {len(order)} entries, got {array.size}")
        values = dict(zip(order, array.tolist()))
    for key, value in _params(params).items():
        if key in values and values[key] != value:
            raise InputError(f"{key} is given both in point and in params")
        values[key] = value
    return tuple(values), list(values.values())


class GenericPoints:
    """Seeded random points at which generic properties are decided.

    States are drawn from [−1, 1], free parameters without values from [0.5, 1.5];
    an expression is generically zero if it is below ``zero_tol`` at every point
    (:meth:`is_zero`), a matrix has the largest rank found at the points (:meth:`rank`).

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state symbols, drawn from [−1, 1].
    exprs : sequence of sympy.Expr
        Their free symbols other than the states become random parameters.
    params : Mapping, optional, keyword-only
        Values that fix parameters instead.
    n_points, seed, dps : int, keyword-only
        Number of random points, the seed of their generator, and the decimal digits
        of the mpmath evaluation.
    zero_tol : float, keyword-only
        At least 10**(5 − dps).
    """

    def __init__(self, states, exprs, *, params, n_points, seed, dps, zero_tol):
        if n_points < 1:
            raise InputError(f"n_points must be >= 1, got {n_points}")
        # Exact cancellations leave residues near 10**-dps times the size of
        # the terms; the threshold must sit well above them.
        if not zero_tol >= 10.0 ** (5 - dps):
            raise InputError(f"zero_tol = {zero_tol} is too small for dps = {dps}; "
                             f"use zero_tol >= 1e{5 - dps} or raise dps")
        fixed = _params(params)
        if set(fixed) & set(states):
            raise InputError("params may not fix states; use point instead")
        others = sorted(_other_symbols(exprs, states) | set(fixed), key=str)
        rng = np.random.default_rng(seed)
        columns = [rng.uniform(*_STATE_RANGE, n_points) for _ in states]
        for s in others:
            random = rng.uniform(*_PARAMETER_RANGE, n_points)
            columns.append(np.full(n_points, fixed[s]) if s in fixed else random)
        self.variables = tuple(states) + tuple(others)
        self.rows = np.column_stack(columns) if columns else np.zeros((n_points, 0))
        self.dps = dps
        self.zero_tol = zero_tol

    def values(self, exprs) -> np.ndarray:
        """Values of ``exprs`` at the points where all of them are defined.

        Parameters
        ----------
        exprs : sequence of sympy.Expr
            Expressions in :attr:`variables`.

        Returns
        -------
        ndarray of complex, shape (P', len(exprs))
            One row per point at which every expression is finite (P' ≤ n_points).

        Raises
        ------
        ValueError
            The expressions are undefined at every point.
        """
        values = evaluate_at_points(exprs, self.variables, self.rows, self.dps)
        valid = np.all(np.isfinite(values), axis=1)
        if not np.any(valid):
            raise InputError("the expressions are undefined at every random point")
        return values[valid]

    def is_zero(self, exprs) -> list[bool]:
        """Whether each expression is generically zero.

        Parameters
        ----------
        exprs : iterable of sympy.Expr
            The expressions; one that is structurally ``0`` is not evaluated.

        Returns
        -------
        list of bool
            Per expression: True when it is ``0`` or below ``zero_tol`` in absolute
            value at every point where the expressions are defined.
        """
        exprs = list(exprs)
        result = [e == 0 for e in exprs]
        pending = [i for i, z in enumerate(result) if not z]
        if pending:
            values = self.values([exprs[i] for i in pending])
            for j, i in enumerate(pending):
                result[i] = bool(np.all(np.abs(values[:, j]) <= self.zero_tol))
        return result

    def rank(self, matrix: sp.ImmutableMatrix) -> int:
        """Generic rank of a symbolic matrix: the largest numeric rank at the points.

        Parameters
        ----------
        matrix : sympy.ImmutableMatrix
            The matrix (any shape).

        Returns
        -------
        int
            The largest number, over the points, of singular values above
            max(``zero_tol``, a relative tolerance × the largest); 0 for an empty
            matrix.
        """
        if 0 in matrix.shape:
            return 0
        values = self.values(list(matrix)).reshape(-1, *matrix.shape)
        return max(_rank(np.linalg.svd(v, compute_uv=False), _RANK_RTOL, self.zero_tol)
                   for v in values)


def _orders(orders, p: int) -> tuple[int, ...]:
    orders = tuple(int(r) for r in orders)
    if len(orders) != p or any(r < 1 for r in orders):
        raise InputError(f"orders must be {p} integers >= 1, got {orders}")
    return orders


def _chain(phi, f, states, r: int) -> tuple:
    """(phi, L_f phi, ..., L_f^(r-1) phi)."""
    chain = [phi]
    for _ in range(r - 1):
        chain.append(lie_row(chain[-1], f, states)[0])
    return tuple(chain)


def _structure(f, G, h, states, orders):
    """Output chains, A(x) and b(x) for given orders."""
    chains = tuple(_chain(hi, f, states, r) for hi, r in zip(h, orders))
    rows = [lie_row(c[-1], f.row_join(G), states) for c in chains]
    A = sp.ImmutableMatrix([row[1:] for row in rows]) if rows else sp.ImmutableMatrix(0, G.cols, [])
    b = sp.ImmutableMatrix(len(rows), 1, [row[0] for row in rows])
    return chains, A, b


# --------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------


def lie_derivative(h, f, x, *, order=1):
    """Lie derivative L_f^k h of a scalar or vector function.

    Parameters
    ----------
    h : sympy.Expr, or sympy column / sequence of p expressions
        Function(s) of the states.
    f : sympy Matrix, shape (n, 1) or (n, c)
        A vector field, or c vector fields as columns (e.g. G).
    x : sequence of n sympy symbols
        The states.
    order : int, keyword-only
        k >= 0, the number of repetitions; k > 1 needs a single vector field.

    Returns
    -------
    sympy.Expr or sympy.ImmutableMatrix
        For scalar ``h`` and one vector field: an expression. Otherwise an
        ImmutableMatrix of shape (p, c) (p = 1 for scalar ``h``) whose entry
        (i, j) is L_{f_j}^k h_i; for ``f = G`` and k = 1 this is the row
        L_G h.

    References
    ----------
    Isidori (1995), Sec. 4.1.
    """
    states = _states(x)
    fields = _fields(f, len(states), "f")
    if not isinstance(order, int) or order < 0:
        raise InputError(f"order must be an integer >= 0, got {order!r}")
    if order > 1 and fields.cols != 1:
        raise InputError("a repeated Lie derivative needs a single vector field")
    scalar = not isinstance(h, (MatrixBase, list, tuple))
    column = _column(h, "h")
    if order == 0:
        result = sp.ImmutableMatrix.hstack(*[column] * fields.cols)
    else:
        rows = []
        for hi in column:
            phi = hi
            for _ in range(order - 1):
                phi = lie_row(phi, fields, states)[0]
            rows.append(lie_row(phi, fields, states))
        result = sp.ImmutableMatrix(column.rows, fields.cols, sum(rows, []))
    if scalar and fields.cols == 1:
        return result[0, 0]
    return result


def relative_degree(
    f, G, h, x, *, point=None, params=None, max_order=None, n_points=4, seed=0,
    dps=30, zero_tol=1e-20,
) -> RelativeDegree:
    """Vector relative degree and decoupling matrix.

    r_i is the smallest k such that the row L_G L_f^(k-1) h_i is not
    identically zero. Zero-ness is decided numerically at ``n_points``
    seeded random points (see the module notes), which is robust for
    expressions far too large to simplify.

    Parameters
    ----------
    f, G, h, x
        The system, see the module conventions.
    point : Mapping or array_like of shape (n,), optional, keyword-only
        A state at which the rank of A is also evaluated
        (``rank_at_point``); parameters come from ``params``.
    params : Mapping[Symbol, float], optional
        Numeric values of parameters; the others are sampled at random.
    max_order : int, optional
        Largest order searched, default n.
    n_points : int
        Number of random points.
    seed : int
        Seed of the random points.
    dps : int
        Decimal digits of the evaluation.
    zero_tol : float
        Values with modulus at most ``zero_tol`` at every point count as zero.

    Returns
    -------
    RelativeDegree

    Raises
    ------
    ValueError
        If an output has no relative degree up to ``max_order`` (for instance
        when the input does not reach it at all).

    References
    ----------
    Isidori (1995), Sec. 4.1 and Sec. 5.1; Khalil (2002), Sec. 13.2.
    """
    states = _states(x)
    n = len(states)
    f = _fields(f, n, "f")
    G = _fields(G, n, "G")
    h = _column(h, "h")
    if f.cols != 1:
        raise InputError(f"f must be a single vector field, got shape {f.shape}")
    max_order = n if max_order is None else int(max_order)
    sampler = GenericPoints(states, [*f, *G, *h], params=params, n_points=n_points,
                       seed=seed, dps=dps, zero_tol=zero_tol)
    orders, chains, rows, drift = [], [], [], []
    for i, hi in enumerate(h):
        chain = [hi]
        while True:
            row = lie_row(chain[-1], G, states)
            if not all(sampler.is_zero(row)):
                break
            if len(chain) == max_order:
                raise InputError(
                    f"output {i} ({hi}) has no relative degree <= {max_order}: "
                    f"L_G L_f^k h_{i} vanishes identically for k < {max_order}"
                )
            chain.append(lie_row(chain[-1], f, states)[0])
        orders.append(len(chain))
        chains.append(tuple(chain))
        rows.append(row)
        drift.append(lie_row(chain[-1], f, states)[0])
    A = sp.ImmutableMatrix(rows)
    rank_at_point = None
    if point is not None:
        variables, values = _point_values(point, states, params)
        entries = evaluate_at_points(list(A), variables, [values], dps)[0]
        if not np.all(np.isfinite(entries)):
            raise InputError("the decoupling matrix is undefined at the given point")
        rank_at_point = _rank(np.linalg.svd(entries.reshape(A.shape), compute_uv=False),
                              _RANK_RTOL, zero_tol)
    return RelativeDegree(
        orders=tuple(orders),
        decoupling_matrix=A,
        drift=sp.ImmutableMatrix(len(drift), 1, drift),
        output_derivatives=tuple(chains),
        generic_rank=sampler.rank(A),
        rank_at_point=rank_at_point,
    )


def decoupling_matrix(f, G, h, x, orders) -> sp.ImmutableMatrix:
    """Decoupling matrix A(x) for known orders.

    Parameters
    ----------
    f, G, h, x
        The system, see the module conventions.
    orders : sequence of p int
        Relative degrees r_i (not checked; see :func:`relative_degree`).

    Returns
    -------
    sympy.ImmutableMatrix, shape (p, m)
        Row i is L_G L_f^(r_i - 1) h_i.

    References
    ----------
    Isidori (1995), Sec. 5.1.
    """
    states = _states(x)
    f, G = _fields(f, len(states), "f"), _fields(G, len(states), "G")
    h = _column(h, "h")
    return _structure(f, G, h, states, _orders(orders, h.rows))[1]


def numeric_singular_values(matrix, symbols, points, *, params=None, dps=30) -> np.ndarray:
    """Singular values of a symbolic matrix at numeric points.

    Parameters
    ----------
    matrix : sympy Matrix, shape (a, b)
        The matrix to evaluate.
    symbols : sequence of s sympy symbols
        The symbols whose values ``points`` lists.
    points : array_like, shape (n_points, s) or (s,)
        One point per row; a 1-D array is one point.
    params : Mapping[Symbol, float], optional
        Values of the remaining free symbols.
    dps : int
        Decimal digits of the evaluation of the entries.

    Returns
    -------
    ndarray, shape (n_points, min(a, b))
        Decreasing singular values at each point.
    """
    matrix = sp.ImmutableMatrix(matrix)
    symbols = _states(symbols)
    rows = np.atleast_2d(np.asarray(points, dtype=float))
    if rows.shape[1] != len(symbols):
        raise InputError(f"points must have {len(symbols)} columns, got shape {rows.shape}")
    fixed = _params(params)
    variables = symbols + tuple(fixed)
    rows = np.column_stack([rows, np.tile(list(fixed.values()), (len(rows), 1))])
    values = evaluate_at_points(list(matrix), variables, rows, dps)
    if not np.all(np.isfinite(values)):
        bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1)).tolist()
        raise InputError(f"the matrix is undefined at the points with index {bad}")
    values = real_if_close(values).reshape(len(rows), *matrix.shape)
    return np.array([np.linalg.svd(v, compute_uv=False) for v in values]).reshape(
        len(rows), min(matrix.shape))


def rank_at_points(
    matrix, symbols, points, *, params=None, tol=1e-9, atol=1e-20, dps=30,
) -> np.ndarray:
    """Numerical rank of a symbolic matrix at given points, via the SVD.

    Parameters
    ----------
    matrix, symbols, points, params, dps
        As for :func:`numeric_singular_values`.
    tol : float
        Singular values at most ``tol`` times the largest one count as zero.
    atol : float
        So do singular values at most ``atol`` (a matrix whose entries all
        cancel exactly has rank 0, not 1).

    Returns
    -------
    ndarray of int, shape (n_points,)

    Examples
    --------
    A rank statement checked at two states, without simplifying the matrix:

    >>> import sympy as sp
    >>> a, b = sp.symbols("a b")
    >>> M = sp.Matrix([[sp.sin(a) ** 2, b], [1 - sp.cos(a) ** 2, b]])
    >>> rank_at_points(M, [a, b], [[0.3, -0.7], [1.0, 2.0]])
    array([1, 1])
    """
    singular_values = numeric_singular_values(matrix, symbols, points, params=params, dps=dps)
    return np.array([_rank(s, tol, atol) for s in singular_values], dtype=int)


def normal_form_coordinates(f, h, x, orders, *, eta=None) -> NormalFormCoordinates:
    """Normal-form coordinates ξ (from the outputs) and a complement η.

    Parameters
    ----------
    f, h, x
        The drift, outputs and states, see the module conventions.
    orders : sequence of p int, or RelativeDegree
        The relative degrees; a RelativeDegree result reuses its Lie
        derivatives.
    eta : sequence of sympy.Expr, optional, keyword-only
        The complement η(x), n - sum(orders) functions chosen by the user
        (ideally with L_G η = 0). Default: none.

    Returns
    -------
    NormalFormCoordinates

    References
    ----------
    Isidori (1995), Sec. 4.1 and Sec. 5.1.
    """
    states = _states(x)
    h = _column(h, "h")
    if isinstance(orders, RelativeDegree):
        chains, orders = orders.output_derivatives, orders.orders
    else:
        orders = _orders(orders, h.rows)
        f = _fields(f, len(states), "f")
        chains = tuple(_chain(hi, f, states, r) for hi, r in zip(h, orders))
    xi = [e for chain in chains for e in chain]
    eta = sp.ImmutableMatrix(0, 1, []) if eta is None else _column(eta, "eta")
    if len(eta) and len(xi) + len(eta) != len(states):
        raise InputError(f"eta must have n - sum(orders) = {len(states) - len(xi)} entries, "
                         f"got {len(eta)}")
    return NormalFormCoordinates(states=states, orders=tuple(orders),
                                 xi=sp.ImmutableMatrix(len(xi), 1, xi), eta=eta)


def check_local_diffeomorphism(
    mapping, x, point, *, params=None, tol=1e-9, dps=30,
) -> DiffeomorphismCheck:
    """Check that x ↦ Φ(x) is a local diffeomorphism at a point.

    Parameters
    ----------
    mapping : NormalFormCoordinates, or sympy column of n expressions
        The map Φ (for NormalFormCoordinates, its ``mapping``).
    x : sequence of n sympy symbols
        The coordinates Φ is a function of.
    point : Mapping or array_like of shape (n,)
        The state; parameters come from ``params``.
    params : Mapping[Symbol, float], optional
        Values of the free parameters of Φ.
    tol : float
        Relative threshold on the smallest singular value.
    dps : int
        Decimal digits of the evaluation.

    Returns
    -------
    DiffeomorphismCheck

    References
    ----------
    Isidori (1995), Sec. 4.1 (the inverse function theorem argument).
    """
    states = _states(x)
    if isinstance(mapping, NormalFormCoordinates):
        mapping = mapping.mapping
    mapping = _column(mapping, "mapping")
    if mapping.rows != len(states):
        raise InputError(f"the map has {mapping.rows} components for {len(states)} states")
    jacobian = mapping.jacobian(states)
    variables, values = _point_values(point, states, params)
    numeric = real_if_close(evaluate_at_points(list(jacobian), variables, [values], dps)[0])
    if not np.all(np.isfinite(numeric)):
        raise InputError("the Jacobian is undefined at the given point")
    numeric = numeric.reshape(jacobian.shape)
    s = np.linalg.svd(numeric, compute_uv=False)
    smallest = float(s[-1]) if s.size else 0.0
    largest = float(s[0]) if s.size else 0.0
    return DiffeomorphismCheck(
        jacobian=numeric,
        singular_values=s,
        smallest_singular_value=smallest,
        condition_number=largest / smallest if smallest > 0 else np.inf,
        is_local_diffeomorphism=bool(s.size) and smallest > tol * largest,
    )


def solve_linear(A, rhs, sampler) -> sp.ImmutableMatrix:
    """A⁻¹ rhs of symbolic matrices, pivots chosen by a numeric zero test.

    Parameters
    ----------
    A : sympy.Matrix, shape (m, m)
        The matrix of the system (invertible).
    rhs : sympy.Matrix, shape (m, k)
        The right-hand sides, one per column.
    sampler : callable
        ``sampler()`` returns the :class:`GenericPoints` whose ``is_zero`` decides
        whether a candidate pivot vanishes.

    Returns
    -------
    sympy.ImmutableMatrix, shape (m, k)
        The solution X of A X = rhs (LU with those pivots).
    """
    if A.shape == (1, 1):
        return sp.ImmutableMatrix([[rhs[0] / A[0, 0]]])
    # Pivots are chosen by the numeric zero test; the default test could take
    # a hidden zero for a pivot or spend long in assumptions on big entries.
    return sp.ImmutableMatrix(A.LUsolve(rhs, iszerofunc=lambda e: sampler().is_zero([e])[0]))


def _solve_inverse(manifold, eta, eta_symbols, states) -> dict:
    dummies = [sp.Dummy(str(s)) for s in eta_symbols]
    equations = list(manifold) + [e - d for e, d in zip(eta, dummies)]
    solutions = [s for s in sp.solve(equations, list(states), dict=True)
                 if all(x in s for x in states)]
    if len(solutions) != 1:
        raise InputError(f"solving (xi, eta) = (xi_d, eta_symbols) for x gave "
                         f"{len(solutions)} complete solutions; pass inverse= instead")
    back = dict(zip(dummies, eta_symbols))
    return {x: solutions[0][x].xreplace(back) for x in states}


def zero_dynamics(
    f, G, h, x, eta, orders=None, *, reference=None, eta_symbols=None, inverse=None,
    solve_inverse=False, params=None, seed=0, simplify=False,
) -> ZeroDynamics:
    """Zero dynamics, or tracking dynamics, of a square control-affine system.

    The input u* = A(x)^-1 (v - b(x)) makes y_i^(r_i) = v_i; with v = 0 and
    ξ(x) = 0 it keeps y ≡ 0. Along the manifold ξ(x) = ξ_d the complement
    evolves as η' = L_f η + L_G η · u*.

    Parameters
    ----------
    f, G, h, x
        The system, see the module conventions; G must be square with h.
    eta : sequence of sympy.Expr
        The complement η(x), n - sum(orders) functions of the states such
        that x ↦ (ξ, η) is a local diffeomorphism (see
        :func:`check_local_diffeomorphism`).
    orders : sequence of m int, RelativeDegree, or None
        The relative degrees; None computes them with :func:`relative_degree`
        (with ``params`` and ``seed``); a RelativeDegree result is reused.
    reference : sequence of m sequences, optional, keyword-only
        Entry i is (y_d,i, y_d,i', ..., y_d,i^(r_i)) for output tracking:
        symbols or expressions (e.g. in time). Default: the zero dynamics.
    eta_symbols : sequence of k sympy symbols, optional
        Names of the η coordinates, needed with ``inverse`` or
        ``solve_inverse``. They may coincide with states.
    inverse : Mapping[Symbol, Expr], optional
        x on the manifold as a function of ``eta_symbols`` (and of the
        reference), every state a key.
    solve_inverse : bool
        Obtain ``inverse`` with :func:`sympy.solve` (small systems only).
    params : Mapping[Symbol, float], optional
        Parameter values for the numeric zero and rank tests.
    seed : int
        Seed of the random points of those tests.
    simplify : bool
        Apply :func:`sympy.simplify` to the results (small systems only).

    Returns
    -------
    ZeroDynamics

    Raises
    ------
    ValueError
        If A(x) is singular (no vector relative degree; a dynamic extension
        would be needed) or the dimensions do not fit.

    References
    ----------
    Isidori (1995), Sec. 4.3, Sec. 4.5 and Sec. 5.1; Khalil (2002), Sec. 13.2.
    """
    states = _states(x)
    n = len(states)
    f, G, h = _fields(f, n, "f"), _fields(G, n, "G"), _column(h, "h")
    m = G.cols
    if h.rows != m:
        raise InputError(f"zero dynamics need as many outputs as inputs, got {h.rows} and {m}")

    @functools.cache
    def sampler() -> GenericPoints:
        return GenericPoints(states, [*f, *G, *h], params=params, n_points=4, seed=seed,
                        dps=30, zero_tol=1e-20)

    if orders is None:
        orders = relative_degree(f, G, h, states, params=params, seed=seed)
    if isinstance(orders, RelativeDegree):
        chains, A, b = orders.output_derivatives, orders.decoupling_matrix, orders.drift
        rank, orders = orders.generic_rank, orders.orders
    else:
        orders = _orders(orders, m)
        chains, A, b = _structure(f, G, h, states, orders)
        rank = sampler().rank(A)
    if rank < m:
        raise InputError(f"the decoupling matrix has generic rank {rank} < {m}: "
                         "no vector relative degree, u* is not defined")
    k = n - sum(orders)
    eta = _column(eta, "eta")
    if eta.rows != k:
        raise InputError(f"eta must have n - sum(orders) = {k} entries, got {eta.rows}")

    if reference is None:
        xi_ref, v = [sp.S.Zero] * sum(orders), [sp.S.Zero] * m
    else:
        if len(reference) != m or any(len(ri) != r + 1 for ri, r in zip(reference, orders)):
            raise InputError(f"reference must hold, per output i, r_i + 1 entries "
                             f"(orders {orders})")
        xi_ref = [sp.sympify(e) for ri in reference for e in ri[:-1]]
        v = [sp.sympify(ri[-1]) for ri in reference]
    xi = sp.ImmutableMatrix(sum(orders), 1, [e for chain in chains for e in chain])
    xi_ref = sp.ImmutableMatrix(len(xi_ref), 1, xi_ref)
    v = sp.ImmutableMatrix(m, 1, v)

    u = solve_linear(A, v - b, sampler)
    rhs = []
    for e in eta:
        row = lie_row(e, f.row_join(G), states)
        rhs.append(sp.Add(row[0], *[g * uj for g, uj in zip(row[1:], u) if g != 0]))
    rhs = sp.ImmutableMatrix(k, 1, rhs)

    if inverse is not None and solve_inverse:
        raise InputError("give either inverse or solve_inverse=True, not both")
    if eta_symbols is not None:
        eta_symbols = _states(eta_symbols)
        if len(eta_symbols) != k:
            raise InputError(f"eta_symbols must have {k} entries, got {len(eta_symbols)}")
    elif inverse is not None or solve_inverse:
        raise InputError("inverse and solve_inverse need eta_symbols")
    if solve_inverse:
        inverse = _solve_inverse(xi - xi_ref, eta, eta_symbols, states)
    u_eta = rhs_eta = None
    if inverse is not None:
        inverse = {sp.sympify(key): sp.sympify(val) for key, val in inverse.items()}
        missing = [s for s in states if s not in inverse]
        if missing:
            raise InputError(f"inverse gives no expression for the states {missing}")
        u_eta, rhs_eta = u.xreplace(inverse), rhs.xreplace(inverse)
        inverse = MappingProxyType(inverse)

    if simplify:
        u, rhs = u.applyfunc(sp.simplify), rhs.applyfunc(sp.simplify)
        if inverse is not None:
            u_eta, rhs_eta = u_eta.applyfunc(sp.simplify), rhs_eta.applyfunc(sp.simplify)
    return ZeroDynamics(
        states=states, orders=orders, xi=xi, xi_reference=xi_ref, eta=eta, input=u,
        rhs=rhs, decoupling_matrix=A, drift=b, reference=v, eta_symbols=eta_symbols,
        inverse=inverse, input_eta=u_eta, rhs_eta=rhs_eta,
    )


def zero_dynamics_jacobian(dynamics: ZeroDynamics) -> sp.ImmutableMatrix:
    """Symbolic Jacobian ∂q/∂η of the zero dynamics η' = q(ξ_d, η).

    Parameters
    ----------
    dynamics : ZeroDynamics
        With ``rhs_eta`` available (an inverse map was given or solved).

    Returns
    -------
    sympy.ImmutableMatrix, shape (k, k)
    """
    if dynamics.rhs_eta is None:
        raise InputError("the zero dynamics are known in x only; give zero_dynamics an "
                         "inverse (or solve_inverse=True), or linearise with "
                         "coordinates='state'")
    if dynamics.dimension == 0:
        return sp.ImmutableMatrix(0, 0, [])
    return sp.ImmutableMatrix(dynamics.rhs_eta.jacobian(dynamics.eta_symbols))


def linearize_zero_dynamics(
    dynamics, point, *, coordinates=None, params=None, dps=30,
) -> ZeroDynamicsLinearization:
    """Linearisation of the zero dynamics at a point, e.g. an equilibrium.

    Parameters
    ----------
    dynamics : ZeroDynamics
        The zero dynamics (:func:`zero_dynamics`).
    point : Mapping or array_like
        With ``coordinates="eta"`` the values of ``eta_symbols`` (array of
        shape (k,)); with ``coordinates="state"`` a state on the manifold
        (array of shape (n,)).
    coordinates : {"eta", "state"}, optional, keyword-only
        ``"eta"`` differentiates ``rhs_eta`` symbolically. ``"state"`` needs
        no inverse map: with Φ = (ξ - ξ_d, η), the Jacobian is
        ∂(rhs)/∂x · [(∂Φ/∂x)^-1]_(:, sum(orders):), the derivative of the
        vector field along the manifold. Default: ``"eta"`` when
        ``rhs_eta`` is known, else ``"state"``.
    params : Mapping[Symbol, float], optional
        Values of the parameters (and of reference symbols).
    dps : int
        Decimal digits of the evaluation.

    Returns
    -------
    ZeroDynamicsLinearization

    References
    ----------
    Isidori (1995), Sec. 4.3 (local stability from the linear approximation).
    """
    if coordinates is None:
        coordinates = "eta" if dynamics.rhs_eta is not None else "state"
    if coordinates not in _COORDINATES:
        raise InputError(f"coordinates must be one of {_COORDINATES}, got {coordinates!r}")
    k, s = dynamics.dimension, sum(dynamics.orders)
    n = len(dynamics.states)
    if coordinates == "eta":
        jacobian = zero_dynamics_jacobian(dynamics)
        manifold = dynamics.manifold.xreplace(dict(dynamics.inverse))
        exprs = [*jacobian, *dynamics.rhs_eta, *manifold]
        variables, values = _point_values(point, dynamics.eta_symbols, params)
    else:
        phi = sp.ImmutableMatrix.vstack(dynamics.manifold, dynamics.eta)
        d_rhs = dynamics.rhs.jacobian(dynamics.states) if k else sp.ImmutableMatrix(0, n, [])
        exprs = [*d_rhs, *phi.jacobian(dynamics.states), *dynamics.rhs, *dynamics.manifold]
        variables, values = _point_values(point, dynamics.states, params)
    numeric = evaluate_at_points(exprs, variables, [values], dps)[0]
    if not np.all(np.isfinite(numeric)):
        raise InputError("the zero dynamics are undefined at the given point")
    if coordinates == "eta":
        matrix, rest = numeric[:k * k].reshape(k, k), numeric[k * k:]
    else:
        d_rhs, d_phi = numeric[:k * n].reshape(k, n), numeric[k * n:k * n + n * n].reshape(n, n)
        try:
            along_manifold = np.linalg.solve(d_phi, np.eye(n)[:, s:])
        except np.linalg.LinAlgError:
            raise InputError("x -> (xi, eta) is singular at the given point; "
                             "choose another eta (see check_local_diffeomorphism)") from None
        matrix, rest = d_rhs @ along_manifold, numeric[k * n + n * n:]
    return ZeroDynamicsLinearization(
        coordinates=coordinates,
        matrix=real_if_close(matrix),
        eigenvalues=np.linalg.eigvals(matrix).astype(complex),
        rhs_value=real_if_close(rest[:k]),
        manifold_residual=float(np.max(np.abs(rest[k:]), initial=0.0)),
    )
